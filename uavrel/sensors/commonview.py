"""Common-view edges: a verified camera-frame relative pose turned into a body-frame edge.

The front end gives camera j's pose in camera i's frame up to scale. With the camera
mounting T_bc (the same on every UAV) and the UWB range d_ij, the scale is restored so
that the *body* centres are d_ij apart (eq. 7), and the result is expressed as
R_ij = R_i^T R_j and the unit direction from i to j in i's body frame.
"""

from __future__ import annotations

import numpy as np

from uavrel.camera import Camera
from uavrel.graph.measurements import CommonView
from uavrel.scenario import CommonViewConfig
from uavrel.sensors.frontend import Features
from uavrel.vision.verify import RelPoseCam, VerifyParams, edge_sigmas, estimate_relative_pose


def body_edge(rel: RelPoseCam, camera: Camera, d_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(R_ij, t_dir_ij) in body frames from a camera-frame relative pose and the range."""
    R_bc, t_bc = camera.T_bc.R, camera.T_bc.t
    R_ij = R_bc @ rel.R_ci_cj @ R_bc.T
    a = R_bc @ rel.t_dir_ci
    k = t_bc - R_ij @ t_bc
    ak = float(a @ k)
    disc = ak * ak - float(k @ k) + d_m * d_m
    s = -ak + np.sqrt(max(disc, 0.0))
    b = s * a + k
    n = np.linalg.norm(b)
    return R_ij, (b / n if n > 1e-9 else a)


def common_view_edge(
    i: int, feat_i: Features, j: int, feat_j: Features, d_m: float, sigma_d_m: float,
    camera: Camera, cfg: CommonViewConfig,
) -> CommonView | None:
    """The edge (i, j) if the pair verifies with at least ``min_matches`` inliers, else None."""
    # the rendered front end's matching/verification settings live in its config; the
    # synthetic front end uses the verifier's defaults
    params = VerifyParams.from_config(cfg.rendered) if cfg.front_end == "rendered" else None
    up_ci = up_cj = None
    if cfg.gravity_hint and feat_i.up_body is not None and feat_j.up_body is not None:
        # the IMUs' up directions, in each camera's frame
        up_ci = camera.T_bc.R.T @ np.asarray(feat_i.up_body, float)
        up_cj = camera.T_bc.R.T @ np.asarray(feat_j.up_body, float)
    rel = estimate_relative_pose(feat_i, feat_j, camera.K, min_inliers=cfg.min_matches, params=params,
                                 up_ci=up_ci, up_cj=up_cj)
    if rel is None:
        return None
    R_ij, t_dir = body_edge(rel, camera, d_m)
    sig = (np.radians(cfg.sigma_rot_deg), np.radians(cfg.sigma_dir_deg))
    if cfg.front_end == "rendered" and cfg.rendered.edge_sigma == "fit":
        # per-edge sigmas from the fit covariance (rotation angles and sigmas are frame-invariant)
        sig = edge_sigmas(rel, cfg.rendered.edge_sigma_scale, np.radians(cfg.rendered.edge_sigma_floor_deg)) or sig
    return CommonView(
        i, j, R_ij, t_dir, float(d_m), float(sig[0]), float(sig[1]), float(sigma_d_m), int(rel.inliers),
    )
