"""The two-level correction (schemes/coarse.py, schemes/sync.py) and the variants of issue 5.

* the convergecast + broadcast deliver exactly the global coarse system and step that one
  in-memory global problem gives at the same states;
* a candidate step that would raise the global cost is rejected, and nobody moves;
* variant runs are deterministic; every UAV sends at most two sync packets per cycle.
Quickstart-sized (7 UAVs) so the file runs in seconds.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

from uavrel.graph.problem import Problem, compile_problem
from uavrel.lie import Pose
from uavrel.scenario import load_scenario
from uavrel.schemes.coarse import (
    HIST,
    CellGrid,
    CoarseController,
    CoarseSums,
    System,
    apply_coarse,
    coarse_basis,
    coarse_system,
    history_increment,
    history_matrix,
    inverse_step,
    pack_step,
    round_increment,
    unpack_step,
)
from uavrel.schemes.schedule import SYNC_KINDS, PhaseKind
from uavrel.schemes.sync import reference_decision
from uavrel.schemes.variants import VARIANTS, variant_overrides, with_variant
from uavrel.sensors.suite import SensorSuite
from uavrel.sim import InProcessExecutor

QUICKSTART = Path(__file__).resolve().parents[2] / "scenarios" / "quickstart.yaml"
OV = ["n_uavs=7", "estimation.max_rounds=15"]


def _executor(variant: str = "coarse", extra: tuple[str, ...] = ()) -> InProcessExecutor:
    s = with_variant(load_scenario(QUICKSTART, [*OV, *extra]), variant)
    ex = InProcessExecutor(s, SensorSuite(s))
    ex.run_lti()
    return ex


def _global_problem(ex: InProcessExecutor):
    """One problem holding every edge some UAV owns (the distributed global cost), movers free."""
    movers = sorted(i for i, n in ex.nodes.items() if n.sync.mover)
    ranges, dets, cvs = {}, {}, {}
    for i in movers:
        cp = ex.nodes[i].sync.owned()
        if cp is None:
            continue
        ms = cp.problem.measurements
        ranges.update({(m.i, m.j): m for m in ms.ranges})
        dets.update({(m.i, m.j): m for m in ms.detections})
        cvs.update({(m.i, m.j): m for m in ms.common_views})
    from uavrel.graph.measurements import MeasurementSet
    ms = MeasurementSet(list(ranges.values()), list(dets.values()), list(cvs.values()))
    p = Problem(free=tuple(movers), fixed=frozenset({1}), measurements=ms, camera=ex.suite.camera,
                robust=ex.nodes[1].cfg.robust)
    return compile_problem(p), movers


def _step_until(ex: InProcessExecutor, pred):
    """Run phases until ``pred(phase)`` holds for the next phase; return it (not yet run)."""
    phase = ex.pending
    while phase is not None and not pred(phase):
        ex.step(phase)
        phase = ex.planner.next_phase()
    return phase


def test_inverse_step_undoes_the_step():
    rng = np.random.default_rng(4)
    p = Pose(apply_coarse(Pose.identity(), rng.normal(size=6), np.zeros(3)).R, rng.normal(size=3) * 50)
    pivot = rng.normal(size=3) * 100
    xi = {(1, 2): rng.normal(size=6) * [0.3, 0.3, 0.3, 20, 20, 20]}
    q = apply_coarse(apply_coarse(p, xi[(1, 2)], pivot), inverse_step(xi)[(1, 2)], pivot)
    assert np.allclose(q.t, p.t, atol=1e-9) and np.allclose(q.R, p.R, atol=1e-12)


def test_coarse_basis_is_the_derivative_of_the_step():
    rng = np.random.default_rng(3)
    pivot = rng.normal(size=3) * 100
    p = Pose(apply_coarse(Pose.identity(), rng.normal(size=6) * 0.3, np.zeros(3)).R, rng.normal(size=3) * 30)
    xi = rng.normal(size=6) * 1e-6
    q = apply_coarse(p, xi, pivot)
    from uavrel.lie import so3_log
    d = np.concatenate([so3_log(p.R.T @ q.R), q.t - p.t])
    assert np.allclose(d, coarse_basis(p, pivot) @ xi, atol=1e-10)


def test_history_part_commutes_with_the_cells_and_its_basis_is_the_derivative():
    """The history part (a right factor) and a cell correction (a left one) commute, so a step of
    both is undone exactly in any order; and coarse_system's HIST columns are its derivative."""
    rng = np.random.default_rng(8)
    p = Pose(apply_coarse(Pose.identity(), rng.normal(size=6), np.zeros(3)).R, rng.normal(size=3) * 50)
    prev = Pose(apply_coarse(p, rng.normal(size=6) * 0.01, np.zeros(3)).R, p.t - rng.normal(size=3))
    inc = round_increment(prev, p)
    assert np.allclose(prev.compose(history_increment(history_matrix([inc]), np.eye(6)[0])).t, p.t)
    D = history_matrix([inc, rng.normal(size=6) * 0.1])
    h = history_increment(D, rng.normal(size=6))
    xi, pivot = rng.normal(size=6) * [0.2, 0.2, 0.2, 5, 5, 5], rng.normal(size=3) * 80
    a = apply_coarse(p, xi, pivot).compose(h)
    b = apply_coarse(p.compose(h), xi, pivot)
    assert np.allclose(a.R, b.R, atol=1e-12) and np.allclose(a.t, b.t, atol=1e-9)
    back = apply_coarse(a.compose(h.inverse()), inverse_step({(0, 0): xi})[(0, 0)], pivot)
    assert np.allclose(back.R, p.R, atol=1e-12) and np.allclose(back.t, p.t, atol=1e-9)
    # derivative: the HIST block of B maps alpha to the solver's [dtheta (right), dt] at p
    from uavrel.lie import so3_log
    alpha = rng.normal(size=6) * 1e-6
    q = p.compose(history_increment(D, alpha))
    d = np.concatenate([so3_log(p.R.T @ q.R), q.t - p.t])
    assert np.allclose(d, np.vstack([D[:3], p.R @ D[3:]]) @ alpha, atol=1e-10)
    assert HIST < (-1000, 0)        # sorted before any geometric cell


def test_sparse_system_and_step_round_trip_and_reject_garbage():
    rng = np.random.default_rng(5)
    s = System(3.5, True)
    for c in [(0, 0), (1, -1), (2, 0)]:
        s.g[c] = rng.normal(size=6)
    a = rng.normal(size=(6, 6))
    s.H[((0, 0), (0, 0))] = a + a.T
    s.H[((0, 0), (1, -1))] = rng.normal(size=(6, 6))
    t = System.unpack(s.pack())
    assert t.cost == s.cost and t.g.keys() == s.g.keys() and t.H.keys() == s.H.keys()
    f32 = lambda v: v.astype(np.float32).astype(float)  # noqa: E731 -- the radio carries float32
    assert all(np.array_equal(t.g[c], f32(s.g[c])) for c in s.g)
    assert all(np.array_equal(t.H[k], f32(s.H[k])) for k in s.H)
    assert t.pack() == s.pack()
    assert System.unpack((2.0,)).full is False
    xi = {(0, 0): rng.normal(size=6), (-3, 4): rng.normal(size=6)}
    back = unpack_step(pack_step(xi))
    assert back.keys() == xi.keys() and all(np.array_equal(back[c], f32(xi[c])) for c in xi)
    assert pack_step(back) == pack_step(xi)
    for bad in ((), (1.0, 5.0), (1.0, 1.0, 0.5, 0.0, *[0.0] * 6, 0.0), (float("nan"),)):
        with pytest.raises(ValueError):
            System.unpack(bad)
    with pytest.raises(ValueError):
        unpack_step((2.0, 0.0, 0.0, *[0.0] * 6))


@pytest.mark.parametrize("cell_m,history,shift", [(0.0, 0, False), (60.0, 0, False), (60.0, 6, True)])
def test_convergecast_delivers_the_exact_global_step(cell_m, history, shift):
    ex = _executor("coarse", (f"estimation.coarse_cell_m={cell_m}", f"estimation.coarse_history={history}",
                              f"estimation.coarse_shift={str(shift).lower()}"))
    cp, movers = _global_problem(ex)
    root = ex.nodes[1]
    # turn and shift the movers off their LTI placement so the coarse steps have work to do
    off = {ex.nodes[i].sync.cell(i): np.array([0.0, 0.0, 0.03, 3.0, -2.0, 0.5]) for i in movers}
    for n in ex.nodes.values():
        n.sync.move_all(off)
    checked = 0
    for _ in range(3):       # three cycles: the first has no candidate, the later ones test one
        phase = _step_until(ex, lambda ph: ph.kind == PhaseKind.COARSE_DOWN and 1 in ph.active)
        assert phase is not None
        states = {i: ex.nodes[i].pose for i in movers}
        states[1] = Pose.identity()
        ref_ctrl = copy.deepcopy(root.sync.ctrl)
        grid = root.sync.grid                  # this cycle's (staggered on odd cycles with shift)
        assert grid == CellGrid(cell_m, cell_m / 2 if shift and root.sync.cycle % 2 else 0.0)
        cells = {i: ex.nodes[i].sync.cell(i, grid) for i in movers}
        cg = root.sync.cand_grid
        cand_cells = None if cg is None else ({i: ex.nodes[i].sync.cell(i, cg) for i in movers}, cg)
        # each mover's own record of its round increments (its neighbours keep the same copies)
        hist = {i: ex.nodes[i].sync.history_basis([i])[i] for i in movers} if history else None
        if history and checked:
            assert any(np.any(D) for D in hist.values())      # the later cycles carry increments
        ref = reference_decision(cp, states, root.sync.cand, ref_ctrl, cells, grid, hist=hist,
                                 cand_right=root.sync.cand_right, cand_cells=cand_cells)
        got = root.sync.acc
        assert got.n == len(movers)
        want = coarse_system(cp, states, cells, grid, hist=hist)
        assert got.at_x.cost == pytest.approx(want.cost, rel=1e-9)
        assert got.at_x.g.keys() == want.g.keys() and set(got.at_x.H) >= set(want.H)
        # float32 on the radio: partial sums rounded at every hop
        scale = max(np.abs(v).max() for v in want.H.values())
        assert all(np.allclose(got.at_x.g[c], want.g[c], rtol=1e-5, atol=1e-6 * scale) for c in want.g)
        assert all(np.allclose(got.at_x.H[k], want.H.get(k, 0.0), rtol=1e-5, atol=1e-6 * scale) for k in got.at_x.H)
        if cell_m > 0:
            assert len(want.g) > 1        # the test exercises several cells
        ex.step(phase)
        ex.pending = ex.planner.next_phase()
        d = root.sync.down
        assert d.accept == ref.accept and d.stop == ref.stop
        got_xi = unpack_step(d.xi)
        assert got_xi.keys() == ref.xi.keys()
        assert all(np.allclose(got_xi[c], ref.xi[c], rtol=1e-4, atol=1e-7) for c in ref.xi if c != HIST)
        if history:
            # the history weights of nearly parallel increments are ill-conditioned (the radio's
            # float32 moves them), the motion they give each UAV is not
            for i in movers:
                want_m, got_m = hist[i] @ ref.xi[HIST], hist[i] @ got_xi[HIST]
                assert np.allclose(got_m, want_m, rtol=1e-3, atol=1e-4 * max(np.abs(want_m).max(), 1e-9)), \
                    (i, got_m, want_m)
        # the broadcast reaches every mover with the same candidate
        phase = _step_until(ex, lambda ph: ph.kind not in SYNC_KINDS)
        undo = inverse_step(got_xi)
        for i in movers:
            cand = ex.nodes[i].sync.cand
            assert cand.keys() == undo.keys() and all(np.array_equal(cand[c], undo[c]) for c in cand), i
        checked += 1
        ex.pending = phase
    assert checked == 3


def test_a_step_that_raises_the_cost_is_rejected_and_nobody_moves():
    def sys(cost, g=None):
        s = System(cost, g is not None)
        if g is not None:
            s.g[(0, 0)] = g
            s.H[((0, 0), (0, 0))] = np.eye(6)
        return s

    # the candidate is the undoing of the step in force: taken only when it lowers the cost
    c = CoarseController()
    c.cand = {(0, 0): np.full(6, 0.01)}
    lam = c.lam
    d = c.decide(CoarseSums(3, sys(10.0, np.ones(6)), 3, sys(12.0, np.ones(6))))
    assert not d.accept and c.lam < lam and d.cost == 10.0      # the step stays
    c.cand = {(0, 0): np.full(6, 0.01)}
    lam = c.lam
    d = c.decide(CoarseSums(3, sys(10.0, np.ones(6)), 3, sys(9.0, -0.01 * np.ones(6))))
    assert d.accept and d.cost == 9.0 and c.lam > lam   # undone; the next step from the states kept
    assert np.allclose(d.xi[(0, 0)], np.linalg.solve(np.eye(6) * (1 + c.lam), 0.01 * np.ones(6)))
    assert all(np.allclose(c.cand[k], inverse_step(d.xi)[k]) for k in d.xi)
    c.cand = {(0, 0): np.full(6, 0.01)}   # lost packets: the candidate was costed over fewer UAVs -> no undo
    assert not c.decide(CoarseSums(3, sys(10.0), 2, sys(1.0))).accept

    # in a run: every UAV applies a large bad step (0.3 rad, 30 m); the next cycle undoes it
    ex = _executor("coarse")
    phase = _step_until(ex, lambda ph: ph.kind == PhaseKind.COARSE_UP)
    bad = {(0, 0): np.array([0.3, 0.0, 0.0, 0.0, 30.0, 0.0])}
    before = {i: n.pose for i, n in ex.nodes.items() if n.pose is not None}
    for n in ex.nodes.values():
        n.sync.move_all(bad)
        n.sync.cand = inverse_step(bad)
    ex.nodes[1].sync.ctrl.cand = inverse_step(bad)
    ex.pending = phase
    _step_until(ex, lambda ph: ph.kind not in SYNC_KINDS)
    down = ex.nodes[1].sync.down
    assert down.accept is True
    new = unpack_step(down.xi) if down.xi is not None else {}
    for i, p in before.items():      # back where they were, plus only the (small) new step
        n = ex.nodes[i]
        want = n.sync.moved(i, p, new) if n.sync.mover else p
        assert np.allclose(n.pose.t, want.t, atol=1e-9) and np.allclose(n.pose.R, want.R, atol=1e-12), i
    assert all(np.linalg.norm(v[:3]) <= 0.05 + 1e-12 for v in new.values())


@pytest.mark.parametrize("variant", ["coarse+polish", "gstop", "fine+hist+polish"])
def test_variants_are_deterministic_and_send_at_most_two_sync_packets_per_cycle(variant):
    runs = []
    for _ in range(2):
        ex = _executor(variant)
        ex.run_iterations()
        runs.append(ex.record)
    a, b = runs
    assert set(a.states) == set(b.states)
    for i in a.states:
        assert np.array_equal(a.states[i].t, b.states[i].t) and np.array_equal(a.states[i].R, b.states[i].R)
    pk = lambda r: sorted((e["uav"], e["type"], e["phase"], e["bytes"]) for e in r.events if e["ev"] == "sent")
    assert pk(a) == pk(b)
    sync_phases = {e["phase"]: e["kind"] for e in a.events if e["ev"] == "phase"}
    cycles = a.sync
    assert cycles and all(d["n"] > 0 for d in cycles)
    per_uav: dict[int, int] = {}
    for e in a.events:
        if e["ev"] == "sent" and e["type"] in ("cup", "cdown"):
            assert sync_phases[e["phase"]] in SYNC_KINDS
            per_uav[e["uav"]] = per_uav.get(e["uav"], 0) + 1
    assert per_uav and max(per_uav.values()) <= 2 * len(cycles)
    assert a.converged and cycles[-1]["stop"]       # the global rule ended the run


def test_variant_names_and_overrides():
    s = load_scenario(QUICKSTART)
    for name in VARIANTS:
        v = with_variant(s, name)
        assert v.estimation.model_dump() != s.estimation.model_dump()
        assert load_scenario(QUICKSTART, variant_overrides(name)).estimation == v.estimation
    with pytest.raises(ValueError):
        with_variant(s, "nope")


@pytest.mark.parametrize("variant", ["cells+polish", "fine+hist+polish"])
def test_cells_variant_survives_packet_loss(variant):
    """Lost cup/cdown packets: the root compares like with like (counts), steps only from complete
    sums, and its global stopping rule still fires before the round limit."""
    ex = _executor(variant, ("network.loss=0.1", "n_uavs=10", "estimation.max_rounds=40"))
    ex.run_iterations()
    rec = ex.record
    drops = [e for e in rec.events if e["ev"] == "drop" and e.get("type") in ("cup", "cdown")]
    assert drops, "the test needs lost sync packets"
    assert rec.sync and all(np.isfinite(d["cost"]) for d in rec.sync)
    assert all(n.stopped for n in ex.nodes.values() if n.pose is not None)
    assert rec.sync[-1]["stop"] and max(n.iteration for n in ex.nodes.values()) < 40
    from uavrel.metrics import accuracy
    truth = ex.suite.world.poses_uav1(0)
    ids = [i for i in rec.states if not ex.nodes[i].guess]
    acc = accuracy(rec.states, truth, ids)
    assert acc.rmse_t_m < 3.0 and acc.rmse_r_deg < 2.0     # lossless: about 0.81 m / 0.52 deg on these UAVs
