"""Iteration orders: which running nodes iterate in each iteration phase, one function per scheme.

A scheme of the iteration is registered here once (:func:`iteration_order`) and then runs in both
executors: the planner (:mod:`uavrel.schemes.schedule`) asks the scheme's order for every
iteration phase, the scenario accepts its name as ``estimation.scheme``, and the swarm's scheduler
process plans it the same way. The paper's three (section V-B; DESIGN.md "TDMA and RIPPLE
parity") are below. A scheme outside this package is a module that registers its order on
import, named in the environment variable ``UAVREL_PLUGINS`` (comma-separated module names),
which every process imports before it resolves a scheme name; ``uavrel swarm up`` passes the
environment to its children.

An order gets the iteration phase's number ``k`` (1-based), the running nodes (initialised, not
stopped, alive; sorted by id), their RIPPLE layers and a dict it may keep state in for the run, and
returns ``(active, round_boundary)``: the nodes that iterate in this phase (an empty list skips
the phase) and whether a round of the scheme ends with it (where sync cycles go,
:mod:`uavrel.schemes.sync`) -- or None when the scheme has no more phases to give. A scheme with
stages (DGS, ASAPP) may return ``(running, False, "stage")``: a phase without radio in which every
running node moves to its next stage. The planner puts in ``state`` what an order may read besides
its arguments: ``comm`` (the radio graph), ``reports`` (every node's latest
:class:`~uavrel.schemes.schedule.PhaseReport`, a live view) and the scheme's settings from the
scenario (``baseline``, :func:`uavrel.schemes.assembly.make_planner`).

The two distributed baselines of the 2023 paper's Table II (BASELINES.md sections 1-2) are here
too; their node side is :mod:`uavrel.schemes.baseline_node`:

* ``dgs``: multicolour Gauss--Seidel sweeps (a greedy colouring of the radio graph among the
  running nodes, visited by layer then id; same-coloured nodes share no link, so updating them
  together keeps GS semantics -- BASELINES.md 1.4, our suggestion). After each sweep the planner
  acts as the monitor of the stopping rule, as the reference code checks all robots centrally: a
  stage ends when every running node's report is ``settled`` (after the stage's second sweep) or
  after ``max_sweeps``; a ``stage`` phase follows. Stage 0 rotations, then the pose passes.
* ``asapp``: the DGS stages capped at ``init_sweeps`` sweeps each (its initialisation, BASELINES.md
  2.5), a ``stage`` phase, then ``windows`` iteration phases, each a window of the Poisson clocks
  (every running node is announced; each draws its own ticks, :mod:`uavrel.schemes.baseline_node`),
  and a last ``stage`` phase that stops the nodes.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass

OrderFn = Callable[[int, list[int], Mapping[int, int], dict], "tuple[list[int], bool] | tuple[list[int], bool, str] | None"]

#: The environment variable naming plugin modules that register iteration orders.
PLUGINS_ENV = "UAVREL_PLUGINS"


@dataclass(frozen=True)
class IterationOrder:
    """A registered scheme: its order function and how many iteration phases a round may take
    (``phases_per_round(n_uavs)``, for the planner's phase limit)."""

    name: str
    choose: OrderFn
    phases_per_round: Callable[[int], int]


_ORDERS: dict[str, IterationOrder] = {}
_plugins_loaded: set[str] = set()


def iteration_order(name: str, phases_per_round: Callable[[int], int] = lambda n: 1):
    """Register the decorated function as scheme ``name``'s iteration order."""
    def register(fn: OrderFn) -> OrderFn:
        if name in _ORDERS or name == "centralized":
            raise ValueError(f"scheme {name!r} is already registered")
        _ORDERS[name] = IterationOrder(name, fn, phases_per_round)
        return fn
    return register


def _load_plugins() -> None:
    for mod in filter(None, (m.strip() for m in os.environ.get(PLUGINS_ENV, "").split(","))):
        if mod not in _plugins_loaded:
            _plugins_loaded.add(mod)
            importlib.import_module(mod)


def names() -> tuple[str, ...]:
    """Every registered scheme of the iteration (plugins included)."""
    _load_plugins()
    return tuple(_ORDERS)


def get(name: str) -> IterationOrder:
    _load_plugins()
    try:
        return _ORDERS[name]
    except KeyError:
        raise ValueError(f"unknown scheme {name!r}; expected one of {', '.join(_ORDERS)}") from None


def ripple_layers(k: int, max_layer: int) -> set[int]:
    """Active layers of RIPPLE phase k (1-based): the layers L <= k with L = k (mod 2)."""
    return {L for L in range(1, min(k, max_layer) + 1) if (k - L) % 2 == 0}


# --------------------------------------------------------------------- the paper's schemes
@iteration_order("parallel")
def parallel(k: int, running: list[int], layers: Mapping[int, int], state: dict) -> tuple[list[int], bool]:
    """Every running node, every phase; each phase is a round."""
    return running, True


@iteration_order("sequential", phases_per_round=lambda n: n)
def sequential(k: int, running: list[int], layers: Mapping[int, int], state: dict) -> tuple[list[int], bool]:
    """One node at a time by id, wrapping around; a round ends with the highest running id."""
    last = state.get("last", 0)
    later = [i for i in running if i > last]
    nxt = later[0] if later else running[0]
    state["last"] = nxt
    return [nxt], nxt == running[-1]


@iteration_order("ripple")
def ripple(k: int, running: list[int], layers: Mapping[int, int], state: dict) -> tuple[list[int], bool]:
    """Phase k activates the layers L <= k with L = k (mod 2): {1}, {2}, {1,3}, ...; a round is
    a pair of phases."""
    on = ripple_layers(k, max(layers.values(), default=1))
    return [i for i in running if layers.get(i) in on], k % 2 == 0


# --------------------------------------------------------------------- the baselines (Table II)
def _colours(running: list[int], layers: Mapping[int, int], comm: Mapping[int, set[int]]) -> dict[int, int]:
    """Greedy colouring of the radio graph among ``running``, in (layer, id) order."""
    colour: dict[int, int] = {}
    for i in sorted(running, key=lambda i: (layers.get(i, 0), i)):
        used = {colour[j] for j in comm.get(i, ()) if j in colour}
        colour[i] = next(c for c in range(len(running) + 1) if c not in used)
    return colour


def _staged(k: int, running: list[int], layers: Mapping[int, int], state: dict, asapp: bool):
    cfg = state["baseline"]
    if "colour" not in state:
        state.update(colour=_colours(running, layers, state["comm"]), stage=0, sweep=0, c=0, window=0,
                     pending_stage=False)
    if state.pop("pending_stage", False):
        state["stage"] += 1
        return running, False, "stage"
    dgs_stages = cfg["stages"]
    if state["stage"] < dgs_stages:
        colour = state["colour"]
        n_col = max(colour.values(), default=-1) + 1
        while state["c"] < n_col:
            c = state["c"]
            state["c"] += 1
            active = [i for i in running if colour.get(i) == c]
            if active:
                return active, False
        state["c"] = 0
        state["sweep"] += 1
        cap = cfg["init_sweeps"] if asapp else cfg["max_sweeps"]
        reports = state["reports"]
        settled = state["sweep"] >= 2 and all(reports[i].settled for i in running if i in reports)
        if settled or state["sweep"] >= cap:
            state.setdefault("stages_run", []).append({"stage": state["stage"], "sweeps": state["sweep"],
                                                       "settled": settled})
            state["sweep"] = 0
            state["pending_stage"] = True
        return [], True                          # a sweep ends: a round of the scheme
    if not asapp or state["stage"] > dgs_stages:
        return None
    if state["window"] >= cfg["windows"]:
        state["pending_stage"] = True             # stop
        return [], True
    state["window"] += 1
    return running, True


@iteration_order("dgs", phases_per_round=lambda n: 10**9)
def dgs(k: int, running: list[int], layers: Mapping[int, int], state: dict):
    """DGS's multicolour sweeps, stage by stage (module doc)."""
    return _staged(k, running, layers, state, asapp=False)


@iteration_order("asapp", phases_per_round=lambda n: 10**9)
def asapp(k: int, running: list[int], layers: Mapping[int, int], state: dict):
    """ASAPP after its DGS initialisation: one iteration phase per Poisson window (module doc)."""
    return _staged(k, running, layers, state, asapp=True)
