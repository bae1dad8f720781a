"""Best rigid alignment of an estimate to ground truth, reflection allowed, and the
per-node error the 2018 paper reports (||p_i - p'_i||, metres).

Ranges cannot see a reflection, so evaluation minimises over O(3) (BASELINES.md 0).
"""

from __future__ import annotations

import numpy as np


def procrustes_o3(src: np.ndarray, dst: np.ndarray,
                  allow_reflection: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """(Q, t) minimising sum ||Q src_i + t - dst_i||^2 over Q in O(3) (or SO(3))."""
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    H = (src - cs).T @ (dst - cd)
    U, _, Vt = np.linalg.svd(H)
    Q = Vt.T @ U.T
    if not allow_reflection and np.linalg.det(Q) < 0:
        Vt[-1] *= -1
        Q = Vt.T @ U.T
    return Q, cd - Q @ cs


def align(est: np.ndarray, truth: np.ndarray, allow_reflection: bool = True) -> np.ndarray:
    """``est`` moved by the best rigid transform (with reflection) onto ``truth``."""
    Q, t = procrustes_o3(est, truth, allow_reflection)
    return est @ Q.T + t


def node_errors(est: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Per-node error after the best O(3) alignment, metres."""
    return np.linalg.norm(align(est, truth) - truth, axis=1)
