"""EKF and WCKF on a straight-line (constant-velocity) formation with ranges between all UAVs."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from uavrel.formation.align import node_errors
from uavrel.formation.ekf import EKFTracker, KfConfig
from uavrel.formation.rangegraph import measure_ranges
from uavrel.formation.wckf import WCKFTracker, WckfConfig


def _straight_line(n: int = 10, slots: int = 15):
    rng = np.random.default_rng(21)
    p0 = rng.uniform(0, 40, size=(n, 3))
    v = rng.normal(0, 3, size=(n, 3))
    return np.array([p0 + t * v for t in range(slots)]), v


@pytest.mark.parametrize("make", [
    lambda kf: EKFTracker(kf),
    lambda kf: WCKFTracker(WckfConfig(kf=kf)),
    lambda kf: WCKFTracker(WckfConfig(kf=replace(kf, noise_gain="euler"), maneuver=True)),
], ids=["ekf", "wckf", "wckf_euler_maneuver"])
def test_tracks_straight_line_motion(make):
    traj, _ = _straight_line()
    sigma = 0.2
    tr = make(KfConfig(range_sigma_m=sigma, sigma_a_mps2=0.5, sigma_v0_mps=5.0))
    errs, pred_errs = [], []
    for t, X in enumerate(traj):
        g = measure_ranges(X, 1e3, sigma, np.random.default_rng(100 + t))
        if t > 0:                                   # the prediction before the update
            st = tr.state
            pred = st.p + st.v * 1.0
            pred_errs.append(node_errors(pred, X).mean())
        est = tr.step([(int(i), int(j), float(d)) for (i, j), d in zip(g.edges, g.d_m)], float(t))
        errs.append(node_errors(np.array([est[i] for i in range(len(X))]), X).mean())
    assert max(errs[-5:]) < 0.5                     # metres, with 0.2 m range noise
    # the velocity is learnt: late predictions are far better than the first one
    assert np.mean(pred_errs[-5:]) < 0.3 * pred_errs[0]


def test_wckf_accepts_new_ids_and_returns_all():
    traj, _ = _straight_line(n=8, slots=3)
    tr = WCKFTracker(WckfConfig(kf=KfConfig(range_sigma_m=0.1)))
    ids = [10 + 3 * k for k in range(8)]
    for t, X in enumerate(traj):
        g = measure_ranges(X, 1e3, 0.1, np.random.default_rng(t))
        ranges = [(ids[i], ids[j], float(d)) for (i, j), d in zip(g.edges, g.d_m)]
        if t == 0:
            ranges = [r for r in ranges if ids[7] not in r[:2]]      # last UAV joins later
        out = tr.step(ranges, float(t))
    assert sorted(out) == ids
    est = np.array([out[i] for i in ids])
    assert node_errors(est, traj[-1]).max() < 0.5


def test_edge_aggregation_follows_eqs_15_16():
    from uavrel.formation.patches import Component
    from uavrel.formation.wckf import aggregate_edges
    I = np.eye(3)
    # pair (0, 1) seen by a patch (weight 1, as 1 -> 0) and an LMCC (weight 3, as 0 -> 1)
    c1 = Component(np.array([1, 0]), np.array([[0.0, 0, 0], [-2.0, 0, 0]]), np.array([[0, 1]]), 1.0, "patch")
    c2 = Component(np.array([0, 1, 2]), np.array([[1.0, 0, 0], [0.0, 0, 0], [0, 5.0, 0]]),
                   np.array([[0, 1], [1, 2]]), 3.0, "lmcc", 0.1)
    r2 = np.array([3 * 4.0, 3 * 0.5, 0.0])          # per-term squared residuals -> 4, 0.5 (floored 1)
    o = aggregate_edges([c1, c2], np.stack([I, I]), r2, 1.0, np.array([10, 11, 12]))
    assert o.a.tolist() == [10, 11] and o.b.tolist() == [11, 12]
    # z_01 = p_0 - p_1 = (1 * (-2,0,0) + 3 * (1,0,0)) / 4 ; var = (1 * 4 + 9 * 1) / 16
    assert np.allclose(o.z[0], [0.25, 0, 0]) and np.isclose(o.var[0], 13 / 16)
    assert np.allclose(o.z[1], [0, -5.0, 0]) and np.isclose(o.var[1], 1.0)
    P = np.array([[0.0, 0, 0], [-1.0, 0, 0], [0, 4, 0]])
    o2 = aggregate_edges([c1, c2], np.stack([I, I]), r2, 1.0, np.array([10, 11, 12]), positions=P)
    assert np.allclose(o2.z, [[1.0, 0, 0], [-1.0, -4.0, 0]]) and np.allclose(o2.var, o.var)


def test_process_noise_gain():
    from uavrel.formation.ekf import CVState, KfConfig
    covs = {}
    for gain in ("midpoint", "euler"):
        st = CVState(KfConfig(sigma_a_mps2=2.0, sigma_p0_m=0.0, sigma_v0_mps=0.0, noise_gain=gain))
        st.add(0, np.zeros(3))
        st.predict(0.0)
        st.predict(1.0)
        covs[gain] = st.P
    assert np.isclose(covs["midpoint"][0, 0], 4.0 / 4) and np.isclose(covs["euler"][0, 0], 4.0)
    assert np.isclose(covs["midpoint"][3, 3], 4.0) and np.isclose(covs["euler"][3, 3], 4.0)
    assert np.isclose(covs["midpoint"][0, 3], 2.0) and np.isclose(covs["euler"][0, 3], 4.0)


def test_along_range_replaces_the_edge_component_by_the_range():
    from uavrel.formation.wckf import EdgeObservations, along_range
    o = EdgeObservations(np.array([0, 1]), np.array([1, 2]), np.array([[3.0, 4.0, 0.0], [0.0, 0.0, 2.0]]),
                         np.array([9.0, 4.0]))
    a = along_range(o, np.array([10.0, 2.5]), 0.25)
    # the direction of each snapshot edge is kept, its length becomes the measured range
    assert np.allclose(a.z, [[6.0, 8.0, 0.0], [0.0, 0.0, 2.5]])
    assert np.allclose(a.u, [[0.6, 0.8, 0.0], [0.0, 0.0, 1.0]])
    assert np.allclose(a.var_along, 0.25) and np.allclose(a.var, o.var)


def test_control_frame_recovers_a_mirrored_rotation():
    from uavrel.formation.ekf import ControlFrame
    from uavrel.lie import so3_exp
    rng = np.random.default_rng(2)
    Q = so3_exp(np.array([0.3, -1.1, 0.7])) @ np.diag([1.0, 1.0, -1.0])     # world -> filter, det -1
    f = ControlFrame(window=5, min_periods=3)
    for k in range(4):
        du = rng.normal(0, 3, size=(20, 3))
        f.add(du @ Q.T + rng.normal(0, 0.3, size=(20, 3)) + 5.0, du)     # common offset ignored
        assert (f.Q is None) == (k < 2)
    assert np.abs(f.Q - Q).max() < 0.05


@pytest.mark.parametrize("make", [lambda kf: EKFTracker(kf), lambda kf: WCKFTracker(WckfConfig(kf=kf))],
                         ids=["ekf", "wckf"])
def test_known_accelerations_improve_tracking_of_a_manoeuvring_formation(make):
    """Every UAV accelerates hard (4 m/s^2 per axis, new each second): with the accelerations
    given (eq. 12's B u) the filter predicts the manoeuvre once it has found the rotation of
    its anchor-free frame, and tracks better than treating them as process noise."""
    from uavrel.formation.ekf import tracking_kf
    rng = np.random.default_rng(8)
    n, slots, sigma = 10, 16, 2.0
    p = rng.uniform(0, 40, size=(n, 3))
    v = rng.normal(0, 3, size=(n, 3))
    traj, acc = [], []
    for _ in range(slots):
        traj.append(p.copy())
        a = rng.normal(0, 4.0, size=(n, 3))
        acc.append(a)
        v = v + a
        p = p + v                                     # velocity first, as the benchmark's generator
    errs = {}
    for use in (False, True):
        tr = make(tracking_kf(sigma, sigma_a_mps2=4.0, sigma_a_control_mps2=0.5))
        e = []
        for t, X in enumerate(traj):
            g = measure_ranges(X, 1e3, sigma, np.random.default_rng(300 + t))
            u = {k: acc[t - 1][k] for k in range(n)} if use and t > 0 else None
            est = tr.step([(int(i), int(j), float(d)) for (i, j), d in zip(g.edges, g.d_m)], float(t), u)
            e.append(node_errors(np.array([est[i] for i in range(n)]), X).mean())
        errs[use] = np.mean(e[8:])
        if use:
            assert tr.state.frame.Q is not None
    assert errs[True] < 0.8 * errs[False]


def _dense_update(P: np.ndarray, x: np.ndarray, a, b, z, Qblocks) -> tuple[np.ndarray, np.ndarray]:
    """Eqs. 17-20 written out in the observation space (3e x 3e S), the textbook form."""
    e, n6 = len(a), len(x)
    H = np.zeros((3 * e, n6))
    Q = np.zeros((3 * e, 3 * e))
    for k in range(e):
        for c in range(3):
            H[3 * k + c, 3 * a[k] + c] = 1.0
            H[3 * k + c, 3 * b[k] + c] = -1.0
        Q[3 * k:3 * k + 3, 3 * k:3 * k + 3] = Qblocks[k]
    S = H @ P @ H.T + Q
    K = P @ H.T @ np.linalg.inv(S)
    IKH = np.eye(n6) - K @ H
    return x + K @ (z.ravel() - H @ x), IKH @ P @ IKH.T + K @ Q @ K.T


@pytest.mark.parametrize("aniso", [False, True])
def test_update_in_position_space_equals_the_textbook_kalman_update(aniso):
    """WCKF's update works in the 3n-dimensional position space (wckf._update doc); it must be
    the same Kalman update as the explicit 3e x 3e one, including a state whose translation
    variance is huge (the unobservable gauge) and nodes no edge touches."""
    from uavrel.formation.wckf import EdgeObservations

    rng = np.random.default_rng(5)
    n = 7
    tr = WCKFTracker(WckfConfig(adaptive_noise=False))
    st = tr.state
    for k in range(n):
        st.add(k, rng.normal(size=3) * 10)
    st.v = rng.normal(size=(n, 3))
    A = rng.normal(size=(6 * n, 6 * n))
    T = np.kron(np.ones((n, 1)), np.eye(3))                  # common translation of the positions
    P = A @ A.T / n + 1e4 * np.vstack([T, np.zeros_like(T)]) @ np.vstack([T, np.zeros_like(T)]).T
    st.P = P.copy()
    a = np.array([0, 0, 1, 2, 3, 4, 1])
    b = np.array([1, 2, 2, 3, 4, 5, 5])                       # node 6 is observed by no edge
    z = rng.normal(size=(len(a), 3)) * 5
    var = rng.uniform(0.5, 3.0, size=len(a))
    if aniso:
        u = rng.normal(size=(len(a), 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        va = rng.uniform(0.2, 1.0, size=len(a))
        o = EdgeObservations(a, b, z, var, u, va)
        Uo = u[:, :, None] * u[:, None, :]
        Qb = va[:, None, None] * Uo + var[:, None, None] * (np.eye(3)[None] - Uo)
    else:
        o = EdgeObservations(a, b, z, var)
        Qb = var[:, None, None] * np.eye(3)[None]
    x0 = st.mean()
    x_ref, P_ref = _dense_update(P, x0, a, b, z, Qb)
    tr._update(o)
    assert np.abs(st.mean() - x_ref).max() < 1e-10
    assert np.abs(st.P - P_ref).max() < 1e-10 * np.abs(P_ref).max()
