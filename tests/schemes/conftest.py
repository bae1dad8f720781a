"""Fixtures of the scheme tests: phase reports and planners built by hand."""

from __future__ import annotations

from collections.abc import Callable, Collection, Mapping

import pytest

from uavrel.scenario import NetworkConfig
from uavrel.schemes.schedule import Phase, PhaseKind, PhaseReport, Planner


def report(uav: int, layer: int | None, *, phase: int = 0, stopped: bool = False, initialised: bool = True,
           pending_init: bool = False, pending_fix: bool = False, sent_bytes: int = 100, begin_s: float = 0.001,
           end_s: float = 0.0, iteration: int = 1, cost: float | None = 1.0) -> PhaseReport:
    """A node's report as the planner reads it (defaults: initialised, Init_cmd sent, running)."""
    return PhaseReport(uav=uav, phase=phase, begin_s=begin_s, end_s=end_s, sent_bytes=sent_bytes,
                       initialised=initialised, pending_init=pending_init, layer=layer, stopped=stopped,
                       iteration=iteration, cost=cost, pending_fix=pending_fix)


@pytest.fixture
def make_report() -> Callable[..., PhaseReport]:
    return report


PlannerFactory = Callable[..., tuple[Planner, Phase | None]]


@pytest.fixture
def planner_after_lti() -> PlannerFactory:
    """``make(scheme, comm, layers, stopped=(), dead=())``: a planner driven through LTI by hand-made
    reports (every UAV placed at ``layers[i]`` and its Init_cmd sent; ``stopped`` UAVs stopped;
    ``dead`` UAVs dropped before the iterations), and the first phase after LTI."""

    def make(scheme: str, comm: Mapping[int, set[int]], layers: Mapping[int, int], stopped: Collection[int] = (),
             dead: Collection[int] = (), net: NetworkConfig | None = None, sync: bool = False,
             ) -> tuple[Planner, Phase | None]:
        p = Planner(scheme, list(layers), comm, net or NetworkConfig(), sync=sync)
        reports = {i: report(i, layer, stopped=i in stopped) for i, layer in layers.items()}
        while True:
            phase = p.next_phase()
            assert phase is not None and phase.kind in (PhaseKind.LTI, PhaseKind.LTI_GRAPH), phase
            p.on_reports(phase, reports)
            if phase.kind == PhaseKind.LTI_GRAPH:
                break
        for i in dead:
            p.drop(i)
        return p, p.next_phase()

    return make
