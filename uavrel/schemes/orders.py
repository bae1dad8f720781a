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
:mod:`uavrel.schemes.sync`) -- or None when the scheme has no more phases to give.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass

OrderFn = Callable[[int, list[int], Mapping[int, int], dict], "tuple[list[int], bool] | None"]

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
