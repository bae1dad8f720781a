"""``uavrel vision ...``: the front end on real images.

``vision relpose IMAGE_A IMAGE_B --camera FILE`` runs the same pipeline as a UAV agent —
ORB extraction, the Init_cmd compression round trip, matching, verification — on two
photographs and prints the pose of camera B in camera A's frame and the inlier count.
``--camera`` reads a Strecha ``*.camera`` file (then ``IMAGE_B.camera`` next to image B,
if present, gives the ground truth), a Middlebury ``*_par.txt`` (intrinsics and ground
truth of both), or a YAML/JSON file with ``fx, fy, cx, cy``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import cv2
import numpy as np
import typer

from uavrel.cli.common import Command, Group

from uavrel.lie import geodesic_deg, quat_from_R
from uavrel.vision.codec import decode_features, encode_features, raw_size_bytes
from uavrel.vision.config import RenderedConfig
from uavrel.vision.orb import OrbExtractor
from uavrel.vision.realviews import CameraFileError, View, relative_pose, view_for
from uavrel.vision.verify import VerifyDebug, VerifyParams, estimate_relative_pose

app = typer.Typer(cls=Group, no_args_is_help=True, help="Vision front end on real images.")


def _fail(msg: str) -> None:
    typer.echo(f"error: {msg}", err=True)
    raise typer.Exit(2)


def _views(image_a: Path, image_b: Path, camera: Path, camera_b: Path | None) -> tuple[View, View]:
    va = view_for(image_a, camera)
    if camera_b is not None:
        vb = view_for(image_b, camera_b)
    elif camera.name.endswith(".camera"):
        sibling = Path(str(image_b) + ".camera")
        vb = view_for(image_b, sibling) if sibling.exists() else View(image_b, va.K)
    else:
        vb = view_for(image_b, camera)
    return va, vb


@app.command("relpose", cls=Command)
def relpose(
    image_a: Annotated[Path, typer.Argument(help="first image (camera i)")],
    image_b: Annotated[Path, typer.Argument(help="second image (camera j)")],
    camera: Annotated[Path, typer.Option("--camera", help="camera file of image A (Strecha .camera, Middlebury _par.txt, or YAML fx/fy/cx/cy)")],
    camera_b: Annotated[Optional[Path], typer.Option("--camera-b", help="camera file of image B (default: derived from --camera)")] = None,
    features: Annotated[int, typer.Option("--features", min=10, help="ORB features per image (N_c)")] = 3000,
    min_inliers: Annotated[int, typer.Option("--min-inliers", min=5, help="an edge needs this many inliers")] = 15,
    save: Annotated[Optional[Path], typer.Option("--save", help="write a picture of the inlier matches here")] = None,
) -> None:
    """Relative pose of IMAGE_B's camera in IMAGE_A's camera frame, with inlier count."""
    for p in (image_a, image_b, camera) + ((camera_b,) if camera_b else ()):
        if not p.exists():
            _fail(f"{p}: no such file")
    try:
        va, vb = _views(image_a, image_b, camera, camera_b)
    except CameraFileError as exc:
        _fail(str(exc))
    imgs = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in (image_a, image_b)]
    for p, im in zip((image_a, image_b), imgs):
        if im is None:
            _fail(f"{p}: not an image OpenCV can read")
    cfg = RenderedConfig(n_features=features)
    ext = OrbExtractor.from_config(cfg)
    feats = [ext.extract(im) for im in imgs]
    blobs = [encode_features(f) for f in feats]
    feats = [decode_features(b) for b in blobs]  # what a neighbour would receive
    dbg = VerifyDebug()
    res = estimate_relative_pose(feats[0], feats[1], va.K, min_inliers, params=VerifyParams.from_config(cfg), debug=dbg)
    raw = sum(raw_size_bytes(f) for f in feats)
    typer.echo(f"features: {len(feats[0])} / {len(feats[1])}; payload {len(blobs[0])} + {len(blobs[1])} B "
               f"(raw {raw} B, ratio {raw / sum(len(b) for b in blobs):.2f}); matches {len(dbg.pairs)}")
    if save is not None:
        from uavrel.vision.draw import draw_matches
        cv2.imwrite(str(save), draw_matches(imgs[0], imgs[1], feats[0], feats[1], dbg.pairs, dbg.inlier_mask))
    if res is None:
        typer.echo(f"no edge: {dbg.reason}")
        raise typer.Exit(1)
    np.set_printoptions(precision=5, suppress=True)
    typer.echo(f"edge: model {res.model}, inliers {res.inliers} of {res.matches} matches, parallax {dbg.parallax_deg:.2f} deg")
    typer.echo(f"R_ci_cj (camera B in camera A):\n{res.R_ci_cj}")
    typer.echo(f"q_ci_cj [w x y z]: {quat_from_R(res.R_ci_cj)}")
    typer.echo(f"t_dir_ci (unit, A -> B, in A): {res.t_dir_ci}")
    if va.R_w2c is not None and vb.R_w2c is not None:
        R, d = relative_pose(va, vb)
        er = float(geodesic_deg(res.R_ci_cj, R))
        et = float(np.degrees(np.arccos(np.clip(res.t_dir_ci @ d, -1.0, 1.0))))
        typer.echo(f"ground truth: rotation {float(geodesic_deg(np.eye(3), R)):.2f} deg; "
                   f"error rotation {er:.3f} deg, translation direction {et:.3f} deg")
