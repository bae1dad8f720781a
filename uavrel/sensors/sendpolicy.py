"""The sending policy of common-view features: what of its own features a UAV publishes in Init_cmd.

Applied to the front end's output before the UAV uses its features at all, so a UAV matches
exactly the features its neighbours receive of it (the codec's round trip is exact on them), and
every node matching the same pair computes the same edge. Three lossy reductions, each behind its
own option of ``sensors.common_view`` (:class:`uavrel.scenario.CommonViewConfig`), then the choice
of lossless coder:

* ``feature_budget``: keep the strongest N by detector response (ORB's FAST/Harris score) — most
  inliers of a verified pair come from the strongest corners. Without responses (the synthetic
  front end) an evenly spaced subset in the front end's order is kept.
* ``descriptor_bits``: keep k of the 256 ORB tests, the first k of an order
  (``descriptor_bit_order``): OpenCV's pattern order ("pattern"), or one learned on rendered views
  for separating true correspondences from unrelated pairs ("learned", :mod:`uavrel.vision.bitorder`).
  Matching compares the kept bits only (``uavrel.vision.verify`` scales the Hamming ceiling to the width).
* ``keypoint_step_px``: keypoints rounded to a coarser grid (a power of two, 1/8 to 1 px).
* ``feature_coder``: the wire encoding (:mod:`uavrel.vision.codec`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from uavrel.scenario import CommonViewConfig
from uavrel.sensors.frontend import Features
from uavrel.vision.bitorder import LEARNED


def strongest(f: Features, budget: int) -> np.ndarray:
    """Indices (ascending) of the ``budget`` strongest features; all when there are no more than that."""
    n = len(f)
    if budget <= 0 or n <= budget:
        return np.arange(n)
    if f.response is None:
        return np.unique(np.linspace(0, n - 1, budget).round().astype(int))
    return np.sort(np.argsort(-np.asarray(f.response, np.float64), kind="stable")[:budget])


def select_bits(desc: np.ndarray, bits: int, order: str = "pattern") -> np.ndarray:
    """The first ``bits`` (a multiple of 8) tests of ``order`` of each descriptor, packed (n, bits / 8) uint8."""
    desc = np.asarray(desc, np.uint8)
    if bits >= 8 * desc.shape[1]:
        return desc
    if order == "pattern":
        return np.ascontiguousarray(desc[:, : bits // 8])
    tests = np.unpackbits(desc, axis=1, bitorder="little")[:, list(LEARNED[:bits])]
    return np.ascontiguousarray(np.packbits(tests, axis=1, bitorder="little"))


def features_to_send(f: Features, cfg: CommonViewConfig) -> Features:
    """The features a UAV publishes (and matches with), without responses (sorted by (v, u) for F3)."""
    keep = strongest(f, cfg.feature_budget)
    uv = np.asarray(f.keypoints_px, np.float64)[keep]
    step = cfg.keypoint_step_px
    uv = (np.round(uv / step) * step).astype(np.float32)
    desc = select_bits(np.asarray(f.descriptors)[keep], cfg.descriptor_bits, cfg.descriptor_bit_order)
    # format F3 needs (v, u) order; F2 codes any order (sorted is its compact form)
    order = np.lexsort((uv[:, 0], uv[:, 1])) if cfg.feature_coder != "f2" else np.arange(len(uv))
    return dataclasses.replace(f, keypoints_px=np.ascontiguousarray(uv[order]),
                               descriptors=np.ascontiguousarray(desc[order]), response=None, coder=cfg.feature_coder)


def features_to_match_own(f: Features, cfg: CommonViewConfig) -> Features:
    """A UAV's own features as it matches them against a neighbour's sent set when the pair is
    matched asymmetrically: every feature (no budget) at the front end's keypoint precision, but
    only the descriptor tests the neighbour sent (a Hamming distance compares the same tests on
    both sides). A budget on one side only keeps about its fraction of the correspondences, not
    its square."""
    desc = select_bits(np.asarray(f.descriptors), cfg.descriptor_bits, cfg.descriptor_bit_order)
    return dataclasses.replace(f, descriptors=np.ascontiguousarray(desc), response=None)
