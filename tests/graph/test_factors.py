"""Every factor's analytic Jacobian against central finite differences on the manifold."""

from __future__ import annotations

import numpy as np
import pytest

from uavrel.graph import factors as F
from uavrel.graph.measurements import CommonView, Detection, PosePrior, Range
from uavrel.lie import Pose, R_from_quat, so3_exp, so3_log

from .synth import CAMERA

H = 1e-6


def _retract(R, t, k, c, h):
    """Perturb coordinate c of tangent [dtheta, dt] of every factor's end, by h."""
    R, t = R.copy(), t.copy()
    if c < 3:
        e = np.zeros(3); e[c] = h
        R = R @ so3_exp(e)
    else:
        t[:, c - 3] += h
    return R, t


def fd_binary(fn, R_i, t_i, R_j, t_j, data):
    """(J_i, J_j) by central differences, shape (m, k, 6) each."""
    r0, _, _ = fn(R_i, t_i, R_j, t_j, data, jac=False)
    m, k = r0.shape
    Ji, Jj = np.zeros((m, k, 6)), np.zeros((m, k, 6))
    for c in range(6):
        Rp, tp = _retract(R_i, t_i, 0, c, H); Rm, tm = _retract(R_i, t_i, 0, c, -H)
        Ji[:, :, c] = (fn(Rp, tp, R_j, t_j, data, jac=False)[0] - fn(Rm, tm, R_j, t_j, data, jac=False)[0]) / (2 * H)
        Rp, tp = _retract(R_j, t_j, 0, c, H); Rm, tm = _retract(R_j, t_j, 0, c, -H)
        Jj[:, :, c] = (fn(R_i, t_i, Rp, tp, data, jac=False)[0] - fn(R_i, t_i, Rm, tm, data, jac=False)[0]) / (2 * H)
    return Ji, Jj


def check_binary(fn, R_i, t_i, R_j, t_j, data, tol=1e-5):
    r, Ji, Jj = fn(R_i, t_i, R_j, t_j, data, jac=True)
    assert np.all(np.isfinite(r)) and np.all(np.isfinite(Ji)) and np.all(np.isfinite(Jj))
    r2, _, _ = fn(R_i, t_i, R_j, t_j, data, jac=False)
    np.testing.assert_allclose(r, r2)
    Fi, Fj = fd_binary(fn, R_i, t_i, R_j, t_j, data)
    scale = max(1.0, np.abs(Fi).max(), np.abs(Fj).max())
    np.testing.assert_allclose(Ji, Fi, atol=tol * scale, rtol=0)
    np.testing.assert_allclose(Jj, Fj, atol=tol * scale, rtol=0)
    return r


def random_rotations(rng, m):
    q = rng.normal(size=(m, 4))
    return np.array([R_from_quat(x) for x in q])


def random_ends(rng, m, spread_m=20.0):
    return random_rotations(rng, m), rng.normal(0, spread_m, (m, 3)), random_rotations(rng, m), rng.normal(0, spread_m, (m, 3))


@pytest.mark.parametrize("seed", range(3))
def test_range_jacobian(seed):
    rng = np.random.default_rng(seed)
    R_i, t_i, R_j, t_j = random_ends(rng, 20)
    d = np.linalg.norm(t_i - t_j, axis=1) + rng.normal(0, 0.5, 20)
    data = F.RangeData.from_records([Range(0, 1, float(x), 0.1) for x in d])
    r = check_binary(F.range_residual, R_i, t_i, R_j, t_j, data)
    np.testing.assert_allclose(r[:, 0], (np.linalg.norm(t_i - t_j, axis=1) - d) / 0.1)


def test_range_coincident_ends_finite():
    R = np.eye(3)[None]
    t = np.zeros((1, 3))
    r, Ji, Jj = F.range_residual(R, t, R, t, F.RangeData(np.array([5.0]), np.array([0.1])))
    assert np.isfinite(r).all() and np.isfinite(Ji).all() and np.isfinite(Jj).all()


def _detection_setup(rng, m, behind=False):
    R_i, t_i, R_j, _ = random_ends(rng, m)
    T_bc = CAMERA.T_bc
    t_j = np.empty((m, 3))
    for k in range(m):
        dirc = np.array([rng.uniform(-0.6, 0.6), rng.uniform(-0.3, 0.3), 1.0])
        depth = rng.uniform(0.05, 0.45) if behind else rng.uniform(2.0, 60.0)
        if behind:
            dirc[2] = rng.choice([-1.0, 0.3])  # behind the camera or closer than z_min
        p_c = dirc * depth
        t_j[k] = Pose(R_i[k], t_i[k]).compose(T_bc).apply(p_c)
    u = rng.uniform([0, 0], [960, 540], (m, 2))
    data = F.DetectionData.from_records([Detection(0, 1, (float(a), float(b)), 2.0) for a, b in u], CAMERA)
    return R_i, t_i, R_j, t_j, data


@pytest.mark.parametrize("seed", range(3))
def test_detection_jacobian(seed):
    rng = np.random.default_rng(seed)
    R_i, t_i, R_j, t_j, data = _detection_setup(rng, 20)
    r = check_binary(F.detection_residual, R_i, t_i, R_j, t_j, data)
    # Against the camera model: r = (project(world_to_camera) - u) / sigma.
    for k in range(3):
        p_c = CAMERA.world_to_camera(Pose(R_i[k], t_i[k]), t_j[k])
        np.testing.assert_allclose(r[k], (CAMERA.project(p_c)[0] - data.u_px[k]) / 2.0, rtol=1e-10, atol=1e-9)


def test_detection_clamped_depth_is_finite_and_consistent():
    rng = np.random.default_rng(7)
    R_i, t_i, R_j, t_j, data = _detection_setup(rng, 12, behind=True)
    r, Ji, _ = F.detection_residual(R_i, t_i, R_j, t_j, data)
    assert np.isfinite(r).all() and np.isfinite(Ji).all()
    check_binary(F.detection_residual, R_i, t_i, R_j, t_j, data)


def _rotation_data_with_error_angle(rng, R_i, R_j, angles):
    """R_ij such that Log(R_ij^T R_i^T R_j) has the given angles."""
    m = len(angles)
    axes = rng.normal(size=(m, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    E = so3_exp(axes * np.asarray(angles)[:, None])
    R_ij = np.swapaxes(R_i, 1, 2) @ R_j @ np.swapaxes(E, 1, 2)
    return F.RotationData(R_ij, np.full(m, np.radians(1.0)))


@pytest.mark.parametrize("angles", [
    np.linspace(0.01, 3.0, 20),            # generic
    np.full(5, 1e-9), np.full(5, 1e-6),    # small error angle
    np.full(5, np.pi - 1e-3),              # near pi
])
def test_rotation_jacobian(angles):
    rng = np.random.default_rng(11)
    R_i, t_i, R_j, t_j = random_ends(rng, len(angles))
    data = _rotation_data_with_error_angle(rng, R_i, R_j, angles)
    r = check_binary(F.rotation_residual, R_i, t_i, R_j, t_j, data)
    np.testing.assert_allclose(np.linalg.norm(r, axis=1) * np.radians(1.0), angles, rtol=1e-6, atol=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_translation_jacobian(seed):
    rng = np.random.default_rng(seed)
    R_i, t_i, R_j, t_j = random_ends(rng, 20)
    recs = []
    for k in range(20):
        dv = rng.normal(size=3)
        recs.append(CommonView(0, 1, np.eye(3), dv / np.linalg.norm(dv), float(rng.uniform(1, 50)),
                               np.radians(1.0), np.radians(2.0), 0.1, 30))
    data = F.TranslationData.from_records(recs)
    check_binary(F.translation_residual, R_i, t_i, R_j, t_j, data)
    np.testing.assert_allclose(data.sigma_m, np.sqrt(0.1**2 + (data.d_m * np.radians(2.0)) ** 2))


@pytest.mark.parametrize("angles", [np.linspace(0.01, 3.0, 10), np.full(4, 1e-9), np.full(4, np.pi - 1e-3)])
def test_prior_jacobian(angles):
    rng = np.random.default_rng(5)
    m = len(angles)
    R = random_rotations(rng, m)
    t = rng.normal(0, 10, (m, 3))
    axes = rng.normal(size=(m, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    R0 = R @ np.swapaxes(so3_exp(axes * angles[:, None]), 1, 2)
    priors = [PosePrior(0, Pose(R0[k], t[k] + rng.normal(size=3)), np.radians(2.0), 0.5) for k in range(m)]
    data = F.PriorData.from_records(priors)
    r, J = F.prior_residual(R, t, data)
    Jfd = np.zeros_like(J)
    for c in range(6):
        Rp, tp = _retract(R, t, 0, c, H); Rm, tm = _retract(R, t, 0, c, -H)
        Jfd[:, :, c] = (F.prior_residual(Rp, tp, data, jac=False)[0] - F.prior_residual(Rm, tm, data, jac=False)[0]) / (2 * H)
    np.testing.assert_allclose(J, Jfd, atol=1e-5 * max(1.0, np.abs(Jfd).max()))
    np.testing.assert_allclose(np.linalg.norm(r[:, :3], axis=1) * np.radians(2.0), angles, rtol=1e-6, atol=1e-12)


def _relpose_records(rng, m, angles=None):
    recs = []
    for k in range(m):
        ang = rng.uniform(0, 3) if angles is None else angles[k]
        ax = rng.normal(size=3)
        Z = Pose(so3_exp(ax / np.linalg.norm(ax) * ang), rng.normal(0, 3, 3))
        A = rng.normal(size=(6, 6))
        recs.append(F.RelativePose(0, 1, Z, A @ A.T + 6 * np.eye(6)))
    return recs


@pytest.mark.parametrize("cost", ["geodesic", "chordal"])
def test_relative_pose_jacobian(cost):
    rng = np.random.default_rng(3)
    R_i, t_i, R_j, t_j = random_ends(rng, 15, spread_m=5.0)
    recs = _relpose_records(rng, 15)
    if cost == "geodesic":
        check_binary(F.relpose_residual, R_i, t_i, R_j, t_j, F.RelPoseData.from_records(recs))
    else:
        check_binary(F.chordal_residual, R_i, t_i, R_j, t_j, F.ChordalData.from_records(recs))


def test_relative_pose_geodesic_zero_at_measurement_and_whitened():
    rng = np.random.default_rng(4)
    R_i, t_i, _, _ = random_ends(rng, 6)
    recs = _relpose_records(rng, 6)
    R_j = np.array([R_i[k] @ recs[k].pose.R for k in range(6)])
    t_j = np.array([t_i[k] + R_i[k] @ recs[k].pose.t for k in range(6)])
    data = F.RelPoseData.from_records(recs)
    r, _, _ = F.relpose_residual(R_i, t_i, R_j, t_j, data)
    np.testing.assert_allclose(r, 0, atol=1e-9)
    # Off the measurement: ||r||^2 = e^T Lam e with e = [t error in i's... frame, Log].
    t_j2 = t_j + rng.normal(size=(6, 3))
    r, _, _ = F.relpose_residual(R_i, t_i, R_j, t_j2, data)
    for k in range(6):
        e_t = recs[k].pose.R.T @ (R_i[k].T @ (t_j2[k] - t_i[k]) - recs[k].pose.t)
        e = np.concatenate([e_t, so3_log(recs[k].pose.R.T @ R_i[k].T @ R_j[k])])
        np.testing.assert_allclose(r[k] @ r[k], e @ recs[k].information @ e, rtol=1e-9)


def test_kappa_tau_isotropic():
    info = np.diag([100.0, 100, 100, 25, 25, 25])[None]
    kappa, tau = F.kappa_tau(info)
    np.testing.assert_allclose(tau, 100.0)
    np.testing.assert_allclose(kappa, 12.5)


@pytest.mark.parametrize("kind", ["generic", "tiny", "zero", "near_pi", "pi"])
def test_log_jrinv_matches_lie(kind):
    from uavrel.lie import right_jacobian_inv

    rng = np.random.default_rng(21)
    axes = rng.normal(size=(30, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    th = {"generic": rng.uniform(0, 3.1, 30), "tiny": 10 ** rng.uniform(-12, -4, 30), "zero": np.zeros(30),
          "near_pi": np.pi - 10 ** rng.uniform(-9, -3, 30), "pi": np.full(30, np.pi)}[kind]
    M = so3_exp(axes * th[:, None])
    phi, J = F.log_jrinv(M)
    np.testing.assert_allclose(so3_exp(phi), M, atol=1e-12)
    np.testing.assert_allclose(phi, so3_log(M), atol=1e-9)
    np.testing.assert_allclose(J, right_jacobian_inv(phi), atol=1e-9)
    assert np.isfinite(J).all()
