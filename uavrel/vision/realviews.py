"""Loaders for the real calibrated photographs in ``../shared/data/real-views/``.

Conventions (that set's README, checked numerically there):

* Strecha ``*.camera``: nine lines — K (3 rows), distortion (1 row), R (3 rows,
  camera -> world), C (camera centre in the world), ``width height``.
  World -> camera is R_w2c = Rᵀ, t_w2c = -Rᵀ C.
* Middlebury ``*_par.txt``: first line the count, then per image
  ``name k11..k33 r11..r33 t1 t2 t3`` with P = K [R | t] (R, t world -> camera).
* A plain camera file of our own: YAML/JSON with ``fx, fy, cx, cy`` (and optionally
  ``width, height``), or the ``camera`` block of a run's measurements.json.

The relative pose of view j in view i, in the convention of
:class:`uavrel.vision.verify.RelPoseCam` (camera j's pose in camera i's frame), is
R_ci_cj = R_i R_jᵀ and the unit direction from C_i to C_j expressed in camera i,
R_i (C_j - C_i) / |C_j - C_i|.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml


class CameraFileError(ValueError):
    """A camera file that cannot be read; the message is one line for the user."""


@dataclass(frozen=True)
class View:
    """One calibrated image: path, intrinsics K, world -> camera (R, t); R/t None when unknown."""

    image: Path
    K: np.ndarray
    R_w2c: np.ndarray | None = None
    t_w2c: np.ndarray | None = None

    @property
    def centre(self) -> np.ndarray:
        return -self.R_w2c.T @ self.t_w2c


def _floats(lines: list[str]) -> list[list[float]]:
    return [[float(x) for x in ln.split()] for ln in lines]


def read_strecha_camera(path: Path, image: Path | None = None) -> View:
    """A Strecha ``*.camera`` file -> View (image defaults to the file name without ``.camera``)."""
    try:
        rows = _floats([ln for ln in Path(path).read_text().splitlines() if ln.strip()])
        K = np.array(rows[0:3], dtype=float)
        R_c2w = np.array(rows[4:7], dtype=float)
        C = np.array(rows[7], dtype=float)
        if K.shape != (3, 3) or R_c2w.shape != (3, 3) or C.shape != (3,):
            raise ValueError("bad block shapes")
    except (OSError, ValueError, IndexError) as exc:
        raise CameraFileError(f"{path}: not a Strecha camera file ({exc})") from exc
    img = Path(image) if image is not None else Path(str(path)[: -len(".camera")])
    return View(img, K, R_c2w.T, -R_c2w.T @ C)


def read_middlebury_par(path: Path) -> dict[str, View]:
    """A Middlebury ``*_par.txt`` -> {image name: View} for images present next to it."""
    path = Path(path)
    try:
        lines = [ln for ln in path.read_text().splitlines() if ln.strip()]
        out: dict[str, View] = {}
        for ln in lines[1:]:
            parts = ln.split()
            name, vals = parts[0], np.array([float(x) for x in parts[1:]], dtype=float)
            if vals.shape != (21,):
                raise ValueError(f"line for {name} has {vals.size} numbers, expected 21")
            img = path.parent / name
            if img.exists():
                out[name] = View(img, vals[0:9].reshape(3, 3), vals[9:18].reshape(3, 3), vals[18:21])
    except (OSError, ValueError, IndexError) as exc:
        raise CameraFileError(f"{path}: not a Middlebury parameter file ({exc})") from exc
    return out


def read_plain_camera(path: Path) -> np.ndarray:
    """K from a YAML/JSON camera file (fx, fy, cx, cy; or a measurements.json ``camera`` block)."""
    try:
        data = yaml.safe_load(Path(path).read_text())
        if isinstance(data, dict) and "camera" in data and isinstance(data["camera"], dict):
            data = data["camera"]
        fx, fy, cx, cy = (float(data[k]) for k in ("fx", "fy", "cx", "cy"))
    except (OSError, yaml.YAMLError, TypeError, KeyError, ValueError) as exc:
        raise CameraFileError(f"{path}: expected a camera file with fx, fy, cx, cy ({exc})") from exc
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def view_for(image: Path, camera_file: Path) -> View:
    """The View of ``image`` described by ``camera_file`` (Strecha, Middlebury or plain)."""
    image, camera_file = Path(image), Path(camera_file)
    name = camera_file.name
    if name.endswith(".camera"):
        return read_strecha_camera(camera_file, image)
    if name.endswith("_par.txt"):
        views = read_middlebury_par(camera_file)
        if image.name not in views:
            raise CameraFileError(f"{camera_file}: no entry for {image.name}")
        return views[image.name]
    return View(image, read_plain_camera(camera_file))


def strecha_set(folder: Path) -> list[View]:
    """All views of a Strecha folder, in file-name order."""
    return [read_strecha_camera(p) for p in sorted(Path(folder).glob("*.camera"))]


def middlebury_set(folder: Path) -> list[View]:
    """All present views of a Middlebury folder, in file-name order."""
    par = sorted(Path(folder).glob("*_par.txt"))
    if not par:
        raise CameraFileError(f"{folder}: no *_par.txt")
    views = read_middlebury_par(par[0])
    return [views[k] for k in sorted(views)]


def relative_pose(vi: View, vj: View) -> tuple[np.ndarray, np.ndarray]:
    """Ground-truth (R_ci_cj, unit direction C_i -> C_j in camera i) of view j in view i."""
    R = vi.R_w2c @ vj.R_w2c.T
    d = vi.R_w2c @ (vj.centre - vi.centre)
    return R, d / np.linalg.norm(d)


def dump_json(view: View) -> str:
    """A one-line JSON description (for logs)."""
    return json.dumps({"image": str(view.image), "K": view.K.tolist()})
