"""Learn an order of the 256 ORB tests for descriptor bit selection (``descriptor_bit_order: learned``).

Ground-truth correspondences come from geometry, not from descriptor matching (which would favour
the bits that already match): on random neighbour pairs over a *training* scene (scene seed
``--seed``, never a scenario's or the bench's), every keypoint of view i is lifted with its depth
buffer, projected into view j, and paired with the nearest keypoint of j within ``--radius`` px when
j's depth agrees (not occluded). Per test b: p_match(b), the probability the two descriptors of a
true pair differ at b, and p_rand(b) = 2 m (1 - m) with m the test's mean, the probability two
unrelated descriptors differ. A test's worth for matching is p_rand - p_match (it separates true
from false pairs); tests are taken greedily by worth, skipping one whose correlation with a test
already taken exceeds ``--max-corr`` (relaxed by 0.05 until 256 are taken), as rBRIEF chose its tests.

    OPENBLAS_NUM_THREADS=1 python tools/select_descriptor_bits.py --pairs 60 --seed 1001

prints the order as the tuple uavrel/vision/bitorder.py holds, and the worth of prefixes of it
against prefixes of OpenCV's own test order.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_vision import _pairs  # noqa: E402

from uavrel.camera import Camera, mounting  # noqa: E402
from uavrel.vision.config import RenderedConfig  # noqa: E402
from uavrel.vision.rendered import RenderedFrontEnd  # noqa: E402


def true_pairs(cam: Camera, Ti, dep_i, fi, Tj, dep_j, fj, radius: float) -> np.ndarray:
    """(m, 2) indices of geometric correspondences i -> j (nearest within radius, mutually unique)."""
    H, W = dep_i.shape
    uv = fi.keypoints_px.astype(float)
    ui, vi = np.clip(np.round(uv[:, 0]).astype(int), 0, W - 1), np.clip(np.round(uv[:, 1]).astype(int), 0, H - 1)
    z = dep_i[vi, ui].astype(float)
    ok = np.isfinite(z)
    p_c = np.column_stack([(uv[:, 0] - cam.cx) / cam.fx * z, (uv[:, 1] - cam.cy) / cam.fy * z, z])
    p_w = Ti.compose(cam.T_bc).apply(np.where(ok[:, None], p_c, 0.0))
    q_c = cam.world_to_camera(Tj, p_w)
    ok &= q_c[:, 2] > 1e-3
    proj = np.full((len(uv), 2), -1e6)
    proj[ok] = cam.project(q_c[ok])
    ok &= cam.in_image(proj)
    uj = np.clip(np.round(proj[:, 0]).astype(int), 0, W - 1); vj = np.clip(np.round(proj[:, 1]).astype(int), 0, H - 1)
    dj = dep_j[vj, uj]
    ok &= np.isfinite(dj) & (np.abs(dj - q_c[:, 2]) <= 0.03 * q_c[:, 2] + 0.5)
    idx = np.nonzero(ok)[0]
    if not len(idx) or not len(fj):
        return np.zeros((0, 2), int)
    d = np.linalg.norm(proj[idx, None, :] - fj.keypoints_px[None, :, :].astype(float), axis=2)
    nn = np.argmin(d, axis=1)
    close = d[np.arange(len(idx)), nn] <= radius
    pairs = np.column_stack([idx[close], nn[close]])
    _, first = np.unique(pairs[:, 1], return_index=True)   # one i per j
    return pairs[np.sort(first)]


def bits_of(desc: np.ndarray) -> np.ndarray:
    """(n, 32) uint8 -> (n, 256) 0/1, test b = bit b % 8 of byte b // 8 (OpenCV's packing)."""
    return np.unpackbits(desc, axis=1, bitorder="little")


def greedy_order(worth: np.ndarray, corr: np.ndarray, max_corr: float) -> list[int]:
    order: list[int] = []
    cand = list(np.argsort(-worth, kind="stable"))
    thr = max_corr
    while len(order) < len(worth):
        for b in list(cand):
            if not order or np.max(np.abs(corr[b, order])) <= thr:
                order.append(int(b)); cand.remove(b)
        thr += 0.05
    return order


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--pairs", type=int, default=60)
    ap.add_argument("--seed", type=int, default=1001, help="training scene seed (keep it apart from the scenarios)")
    ap.add_argument("--radius", type=float, default=1.5)
    ap.add_argument("--max-corr", type=float, default=0.2)
    args = ap.parse_args()
    cam = Camera(480.0, 480.0, 480.0, 270.0, 960, 540, mounting(20.0))
    fe = RenderedFrontEnd(cam, RenderedConfig(), args.seed)
    rng = np.random.default_rng(args.seed)
    all_bits, a_bits, b_bits = [], [], []
    for k, (Ti, Tj) in enumerate(_pairs(args.pairs, rng)):
        views = []
        for uid, T in ((2 * k + 1, Ti), (2 * k + 2, Tj)):
            img, dep = fe.render(uid, T, 0, with_depth=True)
            views.append((fe.extractor.extract(img), dep))
        (fi, di), (fj, dj) = views
        pr = true_pairs(cam, Ti, di, fi, Tj, dj, fj, args.radius)
        all_bits += [bits_of(fi.descriptors), bits_of(fj.descriptors)]
        a_bits.append(bits_of(fi.descriptors[pr[:, 0]])); b_bits.append(bits_of(fj.descriptors[pr[:, 1]]))
    X = np.concatenate(all_bits).astype(float)
    A, B = np.concatenate(a_bits), np.concatenate(b_bits)
    m = X.mean(axis=0)
    p_rand = 2 * m * (1 - m)
    p_match = (A != B).mean(axis=0)
    worth = p_rand - p_match
    corr = np.nan_to_num(np.corrcoef(X.T))
    order = greedy_order(worth, corr, args.max_corr)
    print(f"# {len(X)} descriptors, {len(A)} geometric correspondences over {args.pairs} pairs, scene seed {args.seed}")
    for k in (32, 64, 96, 128, 256):
        for name, o in (("learned", order), ("opencv", list(range(256)))):
            s = o[:k]
            print(f"# first {k:3d} ({name:7s}): mean p_rand {p_rand[s].mean():.3f}, p_match {p_match[s].mean():.3f}, "
                  f"worth {worth[s].mean():.3f}, mean |corr| {np.abs(corr[np.ix_(s, s)][np.triu_indices(k, 1)]).mean():.3f}")
    print("LEARNED = (")
    for i in range(0, 256, 16):
        print("    " + ", ".join(f"{b:3d}" for b in order[i:i + 16]) + ",")
    print(")")


if __name__ == "__main__":
    main()
