"""Property tests of the SO(3)/SE(3) helpers in uavrel.lie."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from uavrel.lie import (
    Pose, R_from_quat, R_from_ypr, geodesic_deg, hat, project_so3, quat_from_R, right_jacobian_inv, so3_exp,
    so3_log, wrap_angle_deg, ypr_from_R,
)

finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
unit = st.floats(-1.0, 1.0, allow_nan=False)
vec3 = st.tuples(finite, finite, finite).map(np.array)


@st.composite
def axis_angle(draw, lo=0.0, hi=np.pi - 1e-6):
    """A rotation vector with angle in [lo, hi]; the angle strategy mixes tiny and near-pi values."""
    ax = np.array(draw(st.tuples(unit, unit, unit)))
    if np.linalg.norm(ax) < 1e-3:
        ax = np.array([0.0, 0.0, 1.0])
    ax = ax / np.linalg.norm(ax)
    kind = draw(st.sampled_from(["any", "small", "near_pi"]))
    if kind == "small":
        th = draw(st.floats(0.0, 1e-5))
    elif kind == "near_pi":
        th = hi - draw(st.floats(0.0, 1e-3))
    else:
        th = draw(st.floats(lo, hi))
    return ax * max(lo, min(hi, th))


@st.composite
def rotation(draw):
    return so3_exp(draw(axis_angle(hi=np.pi)))


@st.composite
def pose(draw):
    return Pose(draw(rotation()), draw(vec3))


@given(axis_angle())
def test_exp_log_round_trip(w):
    R = so3_exp(w)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) > 0
    np.testing.assert_allclose(so3_log(R), w, atol=1e-9)


@given(st.lists(axis_angle(hi=np.pi), min_size=1, max_size=6))
def test_log_batch_matches_single_and_exp_log_exp(ws):
    W = np.array(ws)
    Rs = so3_exp(W)
    L = so3_log(Rs)
    for k, w in enumerate(ws):
        np.testing.assert_allclose(L[k], so3_log(so3_exp(w)), atol=1e-12)
        np.testing.assert_allclose(so3_exp(L[k]), Rs[k], atol=1e-9)   # at pi, w and -w are the same rotation
    assert np.all(np.linalg.norm(L, axis=1) <= np.pi + 1e-12)


@given(rotation())
def test_quaternion_round_trip(R):
    q = quat_from_R(R)
    assert abs(np.linalg.norm(q) - 1.0) < 1e-12 and q[0] >= 0
    np.testing.assert_allclose(R_from_quat(q), R, atol=1e-10)
    np.testing.assert_allclose(R_from_quat(-3.0 * q), R, atol=1e-10)   # scale and sign do not matter


@given(pose(), pose(), pose(), vec3)
def test_compose_inverse_apply(A, B, C, p):
    I = A.compose(A.inverse())
    np.testing.assert_allclose(I.R, np.eye(3), atol=1e-10)
    np.testing.assert_allclose(I.t, 0, atol=1e-9)
    L, Rr = A.compose(B).compose(C), A.compose(B.compose(C))
    np.testing.assert_allclose(L.R, Rr.R, atol=1e-10)
    np.testing.assert_allclose(L.t, Rr.t, atol=1e-8)
    np.testing.assert_allclose(A.compose(B).apply(p), A.apply(B.apply(p)), atol=1e-8)
    back = Pose.from_dict(A.to_dict())
    np.testing.assert_allclose(back.R, A.R, atol=1e-10)
    np.testing.assert_allclose(back.t, A.t)


@given(pose(), st.tuples(unit, unit, unit, unit, unit, unit).map(np.array))
def test_retract_is_right_perturbation(T, d):
    T2 = T.retract(d)
    np.testing.assert_allclose(T2.R, T.R @ so3_exp(d[:3]), atol=1e-12)
    np.testing.assert_allclose(T2.t, T.t + d[3:])


@settings(max_examples=60)
@given(axis_angle(hi=np.pi - 0.05))
def test_right_jacobian_inverse_against_finite_differences(w):
    h = 1e-6
    J = right_jacobian_inv(w)
    Jfd = np.zeros((3, 3))
    for k in range(3):
        e = np.zeros(3); e[k] = h
        Jfd[:, k] = (so3_log(so3_exp(w) @ so3_exp(e)) - so3_log(so3_exp(w) @ so3_exp(-e))) / (2 * h)
    np.testing.assert_allclose(J, Jfd, atol=2e-6 * max(1.0, np.abs(Jfd).max()))


@given(st.floats(-np.pi, np.pi), st.floats(-np.pi / 2 + 1e-3, np.pi / 2 - 1e-3), st.floats(-np.pi, np.pi))
def test_ypr_round_trip(y, p, r):
    R = R_from_ypr(y, p, r)
    ypr = ypr_from_R(R)
    np.testing.assert_allclose(R_from_ypr(*ypr), R, atol=1e-9)
    d = wrap_angle_deg(np.degrees(ypr - np.array([y, p, r])))
    np.testing.assert_allclose(d, 0, atol=1e-5)


@given(st.floats(-1e5, 1e5, allow_nan=False))
def test_wrap_angle_deg(a):
    w = float(wrap_angle_deg(a))
    assert -180.0 < w <= 180.0
    k = (a - w) / 360.0
    assert abs(k - round(k)) < 1e-9 * max(1.0, abs(a))


@given(rotation(), axis_angle(hi=np.pi - 1e-3))
def test_geodesic_deg_is_the_log_angle(R, w):
    assert abs(geodesic_deg(R, R @ so3_exp(w)) - np.degrees(np.linalg.norm(w))) < 1e-5


@given(vec3, vec3)
def test_hat_is_cross_product(v, u):
    np.testing.assert_allclose(hat(v) @ u, np.cross(v, u), atol=1e-9 * (1 + np.abs(v).max() * np.abs(u).max()))


@given(rotation(), st.tuples(*[unit] * 9).map(lambda x: 0.05 * np.array(x).reshape(3, 3)))
def test_project_so3(R, E):
    np.testing.assert_allclose(project_so3(R), R, atol=1e-10)
    P = project_so3(R + E)
    np.testing.assert_allclose(P @ P.T, np.eye(3), atol=1e-10)
    assert np.linalg.det(P) > 0
