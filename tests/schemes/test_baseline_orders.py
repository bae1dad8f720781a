"""The dgs and asapp iteration orders (schemes/orders.py): multicolour sweeps, the monitor's stage
phases, the sweep caps, ASAPP's windows."""

from __future__ import annotations

from dataclasses import replace

from uavrel.schemes import orders
from uavrel.schemes.schedule import PhaseReport

COMM = {2: {3, 4}, 3: {2, 5}, 4: {2}, 5: {3}}
RUNNING = [2, 3, 4, 5]
LAYERS = {2: 1, 3: 2, 4: 2, 5: 3}


def _report(i: int, settled: bool) -> PhaseReport:
    return PhaseReport(i, 1, 0.0, 0.0, 0, True, False, LAYERS[i], False, 0, None, 0.0, False, settled)


def _drive(name: str, settle_after: int | None, cfg: dict, limit: int = 500) -> list:
    reports = {i: _report(i, False) for i in RUNNING}
    state = {"comm": COMM, "reports": reports, "baseline": cfg}
    out, sweeps = [], 0
    for k in range(1, limit):
        r = orders.get(name).choose(k, RUNNING, LAYERS, state)
        if r is None:
            return out
        out.append(r)
        if r[1] and not r[0]:                       # a sweep ended
            sweeps += 1
        if len(r) > 2:
            sweeps = 0
        settled = settle_after is not None and sweeps >= settle_after
        for i in r[0]:
            reports[i] = replace(reports[i], settled=settled)
    raise AssertionError("the order did not end")


CFG = {"stages": 3, "max_sweeps": 7, "init_sweeps": 2, "windows": 4}


def test_colour_classes_share_no_link_and_cover_the_running_nodes():
    col = orders._colours(RUNNING, LAYERS, COMM)
    assert all(col[i] != col[j] for i in COMM for j in COMM[i])
    assert set(col) == set(RUNNING)


def test_dgs_stages_end_when_every_node_settled_or_at_the_cap():
    phases = _drive("dgs", settle_after=1, cfg=CFG)
    stages = [p for p in phases if len(p) > 2]
    assert len(stages) == 3 and all(p[0] == RUNNING and p[2] == "stage" for p in stages)
    sweep: list[int] = []                              # each sweep's active sets partition the running nodes
    for p in phases:
        if len(p) > 2:
            continue
        if p[0]:
            sweep += p[0]
        elif p[1]:
            assert sorted(sweep) == RUNNING and len(sweep) == len(set(sweep))
            sweep = []
    # each stage: sweep 1 unsettled, sweep 2 settled -> 2 sweeps per stage
    ends = [p for p in phases if p[1] and not p[0]]
    assert len(ends) == 6
    never = _drive("dgs", settle_after=None, cfg=CFG)
    assert len([p for p in never if p[1] and not p[0]]) == 3 * CFG["max_sweeps"]


def test_asapp_caps_its_dgs_start_then_runs_its_windows_and_stops():
    phases = _drive("asapp", settle_after=None, cfg=CFG)
    stages = [k for k, p in enumerate(phases) if len(p) > 2]
    assert len(stages) == 4                             # 3 DGS stages, then the stop after the windows
    windows = [p for p in phases[stages[2] + 1:stages[3]] if p[0]]
    assert len(windows) == CFG["windows"] and all(p[0] == RUNNING for p in windows)
    assert len([p for p in phases[:stages[2]] if p[1] and not p[0]]) == 3 * CFG["init_sweeps"]
