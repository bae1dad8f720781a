"""Named variants of the iteration schemes beyond the paper, and the local-step maths.

A variant is a set of ``estimation`` fields applied on top of a scenario, so a variant run is
an ordinary run of that scenario (both executors, same measurements) and the CLI can compare
them side by side (``uavrel sim SCENARIO --compare --variants``). The run directory of a
variant is ``<scheme>-<model>-<variant>`` (DESIGN.md "Run directory").

* ``coarse``  -- the two-level correction once per round plus the global stopping rule
  (:mod:`uavrel.schemes.coarse`, :mod:`uavrel.schemes.sync`), one rigid correction for the
  whole formation;
* ``cells``   -- the same with one rigid correction per cell of :data:`CELL_M` metres (the
  aggregation coarse space that removes LTI's hop-by-hop drift on deep formations);
* ``cells+hist+polish`` -- ``cells+polish`` whose coarse step also weights each UAV's last
  :data:`HISTORY` round increments (acceleration across rounds, in the same packets);
* ``fine+hist+polish`` -- the same on cells of :data:`FINE_CELL_M` metres, cycles alternating
  with the grid staggered by half a cell (docs/ARCHITECTURE.md measures it beside the others);
* ``gstop``   -- the global stopping rule alone (same convergecast, the cost only);
* ``polish`` -- PBM with every local step finished by an NBM solve of the own pose (NBM's fixed
  point, the centralized optimum; no extra packets), alone and on top of ``coarse``;
* ``relax``, ``momentum`` -- over-relaxation / heavy-ball of each UAV's own local step, alone
  (paper's per-node stop) and on top of ``coarse``;
* ``information`` (DGS) -- pose edges weighted by the sensors' information instead of unit weights;
* ``lipschitz`` (ASAPP) -- each UAV's step capped at 1 / its block's Lipschitz bound (the paper's
  5e-4 is far above it on our measurement weights).
"""

from __future__ import annotations

import numpy as np

from uavrel.lie import Pose, so3_exp, so3_log

RELAX = 1.5          # over-relaxation factor measured (tools/bench_coarse.py)
MOMENTUM = 0.5       # heavy-ball weight measured

GSTOP = {"stop": "global", "global_stop_tol": 1e-3}    # tolerance measured in tools/bench_coarse.py
#: Coarse cell size (m): twice the UWB range, so a cell holds a few hops of UAVs. Measured on
#: lattice-100 (coarse+polish, 60 rounds): 150 m cost 163.4, 200 m 163.7, one cell 425 (optimum 154).
CELL_M = 200.0
#: The fine grid: cells of one UWB range, alternating with the grid staggered by half a cell. A
#: soft cluster hanging off the formation by a hinge UAV (sparse-20 seed 3: seven UAVs 1.5 m off
#: the optimum, cost 0.11 above it) is cut by any 200 m grid, so its cells cannot move it without
#: stretching the stiff ranges at the hinge. Measured with tools/bench_coarse.py (README figures).
FINE_CELL_M = 100.0
#: Rounds of history the coarse step weights (coarse_history).
HISTORY = 6

VARIANTS: dict[str, dict] = {
    "coarse": {"coarse": True, **GSTOP},
    "gstop": dict(GSTOP),
    "polish": {"polish": True},
    "coarse+polish": {"coarse": True, **GSTOP, "polish": True},
    "cells": {"coarse": True, "coarse_cell_m": CELL_M, **GSTOP},
    "cells+polish": {"coarse": True, "coarse_cell_m": CELL_M, **GSTOP, "polish": True},
    "cells+hist+polish": {"coarse": True, "coarse_cell_m": CELL_M, "coarse_history": HISTORY, **GSTOP, "polish": True},
    "fine+hist+polish": {"coarse": True, "coarse_cell_m": FINE_CELL_M, "coarse_shift": True,
                         "coarse_history": HISTORY, **GSTOP, "polish": True},
    "relax": {"relax": RELAX},
    "momentum": {"momentum": MOMENTUM},
    "coarse+relax": {"coarse": True, **GSTOP, "relax": RELAX},
    "coarse+momentum": {"coarse": True, **GSTOP, "momentum": MOMENTUM},
    # the Table II baselines (schemes dgs / asapp; uavrel/schemes/baseline_node.py)
    "information": {"dgs_weights": "information"},          # DGS pose edges weighted by the sensors
    "lipschitz": {"asapp_step_rule": "lipschitz"},           # ASAPP step min(5e-4, 1 / Lipschitz bound)
}

#: The baselines' own variants, and the scheme each applies to (``--compare --variants`` runs them there only).
BASELINE_VARIANTS = {"information": "dgs", "lipschitz": "asapp"}

#: The variants ``--compare --variants`` runs on every iteration scheme (the rest on RIPPLE only).
ALL_SCHEMES_VARIANTS = ("fine+hist+polish",)


def variant_overrides(name: str) -> list[str]:
    """The variant as ``--set`` style overrides (estimation.KEY=VALUE)."""
    if name not in VARIANTS:
        raise ValueError(f"unknown variant {name!r}; expected one of {', '.join(VARIANTS)}")
    return [f"estimation.{k}={str(v).lower() if isinstance(v, bool) else v}" for k, v in VARIANTS[name].items()]


def with_variant(scenario, name: str | None):
    """A copy of ``scenario`` (a :class:`~uavrel.scenario.Scenario`) with the variant applied."""
    if not name:
        return scenario
    if name not in VARIANTS:
        raise ValueError(f"unknown variant {name!r}; expected one of {', '.join(VARIANTS)}")
    return with_estimation(scenario, **VARIANTS[name])


def with_estimation(scenario, **fields):
    """A copy of ``scenario`` with these ``estimation`` fields replaced and validated again;
    ``scenario`` itself when nothing changes."""
    if all(getattr(scenario.estimation, k) == v for k, v in fields.items()):
        return scenario
    est = type(scenario.estimation).model_validate({**scenario.estimation.model_dump(), **fields})
    return scenario.model_copy(update={"estimation": est})


def relax_step(old: Pose, new: Pose, relax: float, momentum: float,
               last: np.ndarray | None) -> tuple[Pose, np.ndarray]:
    """Over-relaxed / heavy-ball local step: ``old (+) (relax * (new (-) old) + momentum * last)``.

    The step is in ``old``'s tangent (right perturbation of R, additive t); returns the pose and
    the step taken (the next call's ``last``).
    """
    d = np.concatenate([so3_log(old.R.T @ new.R), new.t - old.t])
    step = relax * d
    if momentum and last is not None:
        step = step + momentum * last
    return Pose(old.R @ so3_exp(step[:3]), old.t + step[3:]), step
