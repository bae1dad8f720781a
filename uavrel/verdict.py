"""The run's verdict, one rule for both executors (docs/RUNTIME.md, "Verdict and exit codes").

A run is ``converged`` only when a quorum of UAVs is alive to the end with an estimate of its
own and every alive UAV stopped by the rule; each UAV's stop reason says why it ended.
"""

from __future__ import annotations

#: Stop reasons that count as converged: every node that iterates stopped by the threshold.
CONVERGED_STOPS = ("root", "threshold", "nothing_to_solve", "uninitialised", "lti_guess", "lti_yaw_ambiguous")


#: Stop reasons of a UAV that holds an estimate of its own (LTI placed it, not as a guess) and so
#: counts towards the quorum; "died" / "dropped" are a swarm's crashed and dropped UAVs.
ESTIMATED_STOPS = ("root", "threshold", "nothing_to_solve", "round_limit", "running")
LOST_STOPS = ("died", "dropped", "no_final_record")


def quorum_needed(n_uavs: int) -> int:
    """More than half of the UAVs (docs/RUNTIME.md, "Verdict and exit codes")."""
    return n_uavs // 2 + 1


def verdict(stop_reasons: dict[int, str], n_uavs: int) -> tuple[bool, str]:
    """The run's verdict, the same rule in both executors: converged only when a quorum (more than
    half of the ``n_uavs``) is alive to the end and holds an estimate of its own, and every alive UAV
    stopped by the rule (:data:`CONVERGED_STOPS`). Returns (converged, one line saying why not)."""
    alive = {i: r for i, r in stop_reasons.items() if r not in LOST_STOPS}
    lost = sorted(i for i in stop_reasons if i not in alive) + \
        [i for i in range(1, n_uavs + 1) if i not in stop_reasons]
    estimated = [i for i, r in alive.items() if r in ESTIMATED_STOPS]
    need = quorum_needed(n_uavs)
    if len(estimated) < need:
        why = f"no quorum: {len(estimated)} of {n_uavs} UAVs alive with an estimate, {need} needed"
        if lost:
            why += f" ({len(lost)} crashed or dropped: {', '.join(map(str, lost[:10]))})"
        return False, why
    running = sorted(i for i, r in alive.items() if r not in CONVERGED_STOPS)
    if running:
        return False, (f"did not converge: {len(running)} UAV(s) did not stop by the rule "
                       f"(round limit or still running): {', '.join(map(str, running[:10]))}")
    return True, ""
