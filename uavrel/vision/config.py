"""Settings of the rendered-image ORB front end; the defaults are the documentation.

The lead embeds :class:`RenderedConfig` in the scenario schema
(``sensors.common_view.rendered``); unknown keys are rejected there with their path.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field, model_validator


class RenderedConfig(BaseModel):
    """Scene, renderer, ORB, matching and verification settings of the rendered front end."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    # --- scene (built locally by every agent from the scenario seed; never sent) ---
    scene_size_m: float = Field(
        2048.0, gt=0.0,
        description="side of the square, periodic scene tile centred on the world origin (m); "
        "must exceed the formation extent plus the camera's far range so no view sees a repeat",
    )
    texel_m: float = Field(0.5, gt=0.0, description="ground texture resolution (m per texel)")
    detail_texel_m: float = Field(0.125, gt=0.0, description="fine detail texture resolution (m per texel)")
    detail_period_m: float = Field(
        128.0, gt=0.0, description="period of the (rotated) fine detail layer (m); it shows only within ~150 m of "
        "a camera, under a non-repeating ground, and a whole period is 1.3 MB of tiles")
    detail_fade_m: tuple[float, float] = Field(
        (0.25, 0.6), description="detail layer fully on below / off above this pixel footprint (m)"
    )
    terrain_amplitude_m: float = Field(6.0, ge=0.0, description="terrain relief: peak height above z = 0 (m)")
    terrain_wavelength_m: float = Field(400.0, gt=0.0, description="longest relief wavelength (m)")
    fields_per_km2: float = Field(500.0, ge=0.0, description="patchwork polygons (fields, lots) per km²")
    trees_per_km2: float = Field(12000.0, ge=0.0, description="trees and bushes per km²")
    roads_per_km2: float = Field(12.0, ge=0.0, description="road polylines per km²")
    towns_per_km2: float = Field(1.5, ge=0.0, description="building clusters per km²")
    buildings_per_town: tuple[int, int] = Field((15, 60), description="buildings per cluster, uniform range")
    scattered_buildings_per_km2: float = Field(20.0, ge=0.0, description="isolated buildings per km²")
    building_height_m: tuple[float, float] = Field(
        (3.0, 14.0), description="building heights above local terrain (keep under the lowest flight altitude)"
    )
    building_size_m: tuple[float, float] = Field((6.0, 30.0), description="building footprint side range (m)")
    # --- renderer ---
    near_m: float = Field(0.5, gt=0.0, description="near clipping plane (m)")
    far_m: float = Field(900.0, gt=0.0, description="ground beyond this range is sky/haze (m)")
    haze_m: float = Field(1200.0, gt=0.0, description="aerial-perspective extinction length (m)")
    coarse_step_px: int = Field(4, ge=1, le=16, description="ray/terrain intersection grid step, upsampled (px)")
    terrain_iterations: int = Field(4, ge=0, le=20, description="fixed-point ray/terrain iterations")
    noise_sigma: float = Field(2.0, ge=0.0, description="per-image Gaussian pixel noise (grey levels)")
    blur_sigma_px: float = Field(0.0, ge=0.0, description="Gaussian blur of the rendered image (px); 0 = off")
    exposure_spread: float = Field(0.15, ge=0.0, lt=1.0, description="per-UAV gain uniform in 1 ± spread")
    brightness_spread: float = Field(10.0, ge=0.0, description="per-UAV offset uniform in ± spread (grey levels)")
    cv_threads: int = Field(
        1, ge=0, description="cv2.setNumThreads for the process holding this front end (process-wide): one "
        "thread, as each UAV agent is one process sharing few cores with its neighbours (0 = OpenCV's default)",
    )
    # --- ORB ---
    n_features: int = Field(1000, ge=10, description="N_c, ORB features per image")
    orb_scale_factor: float = Field(1.2, gt=1.0)
    orb_levels: int = Field(6, ge=1, description="pyramid levels (6 x 1.2: a 2.5x scale range, more than the "
                            "altitude spread of a formation; 8 cost 8% more time and gave no more edges)")
    orb_fast_threshold: int = Field(20, ge=1, description="FAST threshold (12 found 2x the corners for the same "
                                    "edges and accuracy, at 25% more extraction time)")
    orb_score: str = Field("fast", pattern="^(fast|harris)$", description="keypoint ranking (FAST score: cheaper "
                           "than Harris and as good here)")
    orb_oversample: float = Field(
        1.0, ge=1.0, description="detect this many times n_features, then keep a spatially even subset over "
        "grid_cells (1.0: ORB's own per-level selection, one pyramid instead of two; measured as accurate)")
    grid_cells: tuple[int, int] = Field((8, 6), description="cells (x, y) of the even-distribution grid")
    # --- matching ---
    ratio: float = Field(0.9, gt=0.0, le=1.0, description="Lowe ratio test (1.0 = off)")
    cross_check: bool = Field(False, description="also require mutual best matches (one more matching pass)")
    max_hamming: int = Field(80, ge=0, le=256, description="reject matches with a larger Hamming distance")
    # --- verification ---
    ransac_threshold_px: float = Field(1.0, gt=0.0, description="E / H RANSAC inlier threshold (px)")
    ransac_prob: float = Field(0.999, gt=0.0, lt=1.0)
    ransac_method: str = Field(
        "usac_fast", pattern="^(ransac|magsac|lmeds|usac_fast|usac_default|usac_accurate|usac_prosac)$",
        description="cv2 robust estimator of E and H (usac_fast: as accurate as magsac on the bench pairs, E in ~60% of its time)")
    ransac_pool_ratio: float = Field(
        0.8, gt=0.0, le=1.0, description="RANSAC draws its hypotheses from matches with a Lowe ratio below this "
        "(all matches score them); a pool smaller than min_matches falls back to all matches",
    )
    ransac_pool_max_iters: int = Field(
        200, ge=10, description="iteration cap of the pool pass (200: same edges as 500 on the bench); a pair it cannot verify is retried with "
        "hypotheses from all matches (OpenCV's default cap, 1000)",
    )
    homography_ratio: float = Field(0.45, gt=0.0, lt=1.0, description="choose H when S_H/(S_H+S_E) exceeds this (ORB-SLAM)")
    min_parallax_deg: float = Field(0.5, ge=0.0, description="median triangulation angle of inliers must exceed this")
    min_inlier_ratio: float = Field(0.25, ge=0.0, le=1.0, description="inliers after cheirality / matches must exceed this")
    max_model_disagreement_deg: float = Field(
        5.0, gt=0.0, description="when H and E both fit well, their rotations must agree within this"
    )
    ambiguity_margin: float = Field(
        10.0, ge=0.0, description="a different pose must cost this many per-match residual variances more than the "
        "best, else the pair is ambiguous (planar two-fold ambiguity) and rejected",
    )
    max_gravity_error_deg: float = Field(
        3.0, gt=0.0, description="with up-vector hints, candidate rotations must align them within this"
    )
    max_sigma_rot_deg: float = Field(
        0.6, gt=0.0, description="reject a pose whose fit gives a rotation sigma above this (deg per axis): "
        "weakly constrained fits are where wrong poses pass the other checks",
    )
    refine: bool = Field(True, description="Levenberg-Marquardt refinement of (R, t) on the inliers (eq. 3)")
    # --- edge uncertainty handed to the factors ---
    edge_sigma: str = Field(
        "fit", pattern="^(fit|fixed)$", description="fit: each edge's rotation / direction sigma from its own "
        "fit covariance (scaled, floored); fixed: common_view.sigma_rot_deg / sigma_dir_deg for every edge",
    )
    edge_sigma_scale: float = Field(
        1.5, gt=0.0, description="fit sigmas x this (first-order covariance is optimistic: keypoint "
        "quantisation and rendering make errors heavier-tailed; measured by tools/bench_vision.py)",
    )
    edge_sigma_floor_deg: float = Field(0.05, ge=0.0, description="no edge sigma below this (deg per axis)")

    @model_validator(mode="after")
    def _check(self) -> "RenderedConfig":
        if self.far_m <= self.near_m:
            raise ValueError("far_m must exceed near_m")
        for name in ("buildings_per_town", "building_height_m", "building_size_m", "detail_fade_m"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ValueError(f"{name}: lower bound exceeds upper bound")
        return self
