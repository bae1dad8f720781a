"""Operation counts, and the modelled compute clock built on them.

Why: the virtual clock charges each node step its compute time (DESIGN.md, "Time"). Measured
CPU time of the same 3-5 ms local solve moved by -26% to +44% between identical runs on this
2-core host (caches, frequency, the other processes), and a phase costs its *slowest* active
node, so run-to-run noise could decide whether a time ordering (RIPPLE against parallel, say)
held. The standards ask that a scenario and its seed reproduce every
measurement, virtual times included. So by default (``time.compute: modelled``) a node step is
charged the cost of the operations it performed -- LM evaluations, assemblies and factorisations
with their sizes, LTI's yaw-search evaluations, feature matching and geometric verification --
priced per unit by :data:`COST_US`, a least-squares fit of measured CPU time on this
machine (``python tools/calibrate_compute.py``, which prints the fit and the time orderings under
both clocks). ``time.compute: measured`` keeps DESIGN.md's measured CPU time.

The counters are per process (the in-process executor steps its nodes one at a time; every
swarm UAV is its own process), and only ever grow: a step's cost is the difference of
:func:`modelled_s` before and after it, exactly as with a CPU clock.
"""

from __future__ import annotations

from collections import defaultdict

from uavrel.clock import CpuClock, cpu_time_s

#: Microseconds per unit of each counted operation: the non-negative least-squares fit of
#: ``python tools/calibrate_compute.py scenarios/sparse-20.yaml
#: scenarios/sparse-100.yaml --seeds 1 2`` and a 10-UAV sparse box, on the 2-core development machine (260k node steps of
#: every scheme and model plus whole-formation solves; R^2 0.996, modelled total 79.7 s against
#: 80.0 s measured). Zeros: the fit found no cost beyond the operation's other counts (the
#: counters stay, so a refit on other hardware can use them). Refit after changing hot code.
COST_US: dict[str, float] = {
    "node_step": 1.497,           # a node's phase step (dispatch, report)
    "absorb_msg": 4.811,          # one delivered message absorbed
    "lm_solve": 0.0,              # one LM solve: priors, gather, scatter, bookkeeping
    "eval": 492.4,                # one residual/Jacobian evaluation of a problem ...
    "eval_block": 33.11,          # ... per factor block (one type) in it ...
    "eval_factor": 2.28,          # ... per factor
    "assemble": 25.04,            # one normal-equation assembly ...
    "assemble_factor": 0.0,       # ... per factor
    "dense_solve": 37.87,         # one damped dense Cholesky ...
    "dense_dof3": 0.0,            # ... per dof^3 / 1000
    "sparse_solve": 207.3,        # one damped sparse LU ...
    "sparse_nnz": 101.7,          # ... per nonzero of H / 1000
    "graph_build": 0.0,           # building a local graph (neighbour sets, edge selection)
    "compile": 348.2,             # compiling a problem ...
    "compile_factor": 5.097,      # ... per factor
    "lti_cost": 46.05,            # one LTI placement-cost evaluation ...
    "lti_term": 5.98,             # ... per constraint in it
    "match": 0.0,                 # one descriptor matching of two feature sets ...
    "match_mpair": 0.0,           # ... per million descriptor pairs
    "verify": 18360,              # one geometric verification (RANSAC E and H, model choice) ...
    "verify_match": 0.0,          # ... per putative match ...
    "ransac_point": 0.0,          # ... per match RANSAC samples from
    "refine_step": 0.0,           # one Gauss-Newton step of a relative-pose refinement ...
    "refine_point": 0.0,          # ... per inlier in it
}

_counts: defaultdict[str, float] = defaultdict(float)
#: modelled_s() as of the last count, None once a count changed (every node asks at every phase
#: boundary, mostly with nothing counted in between; the sum is recomputed the same way when due)
_modelled: list[float | None] = [None]


def charge(kind: str, n: float = 1.0) -> None:
    """Count ``n`` units of operation ``kind`` (a key of :data:`COST_US`)."""
    if kind not in COST_US:
        raise KeyError(f"uncosted operation {kind!r}")
    _counts[kind] += n
    _modelled[0] = None


def counts() -> dict[str, float]:
    """A snapshot of this process's counters (for calibration)."""
    return dict(_counts)


def since(before: dict[str, float]) -> dict[str, float]:
    """The operations counted since the snapshot ``before`` (from :func:`counts`)."""
    return {k: v - before.get(k, 0.0) for k, v in _counts.items() if v != before.get(k, 0.0)}


def recharge(ops: dict[str, float]) -> None:
    """Count again operations whose result was reused from a cache: the node that asks would have
    computed it on its own processor (an in-process cache shared by every node is an artefact of
    running them in one process)."""
    for k, n in ops.items():
        _counts[k] += n
    _modelled[0] = None


def modelled_s() -> float:
    """Modelled compute seconds this process has spent so far (a :data:`~uavrel.clock.CpuClock`)."""
    if _modelled[0] is None:
        _modelled[0] = 1e-6 * sum(c * _counts[k] for k, c in COST_US.items() if k in _counts)
    return _modelled[0]


def compute_clock(kind: str) -> CpuClock:
    """The clock a node's steps are charged by: ``"modelled"`` (:func:`modelled_s`) or ``"measured"``
    (the thread's CPU time, :func:`uavrel.clock.cpu_time_s`)."""
    if kind == "modelled":
        return modelled_s
    if kind == "measured":
        return cpu_time_s
    raise ValueError(f"unknown compute clock {kind!r}; expected modelled or measured")
