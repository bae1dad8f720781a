"""Field-by-field comparison of two summary.json documents (the executors' equality, issue 19)."""

from __future__ import annotations

import math

#: Fields that differ between executors by nature: wall-clock times and who ran it.
EXECUTOR_FIELDS = ("wall_time_s", "executor", "swarm", "tracker")


def summary_diff(a: object, b: object, path: str = "", rel: float = 1e-9) -> list[str]:
    """Every difference between ``a`` and ``b`` (floats to ``rel``), skipping :data:`EXECUTOR_FIELDS`
    and any field whose name says it is a wall time."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            if k in EXECUTOR_FIELDS or "wall" in k:
                continue
            if k not in a or k not in b:
                out.append(f"{path}/{k}: only in {'the first' if k in a else 'the second'}")
            else:
                out += summary_diff(a[k], b[k], f"{path}/{k}", rel)
        return out
    if isinstance(a, list) and isinstance(b, list):
        out = [f"{path}: {len(a)} items against {len(b)}"] if len(a) != len(b) else []
        for i, (x, y) in enumerate(zip(a, b)):
            out += summary_diff(x, y, f"{path}[{i}]", rel)
        return out
    if isinstance(a, float) and isinstance(b, (int, float)) or isinstance(b, float) and isinstance(a, (int, float)):
        if a == b or (math.isnan(a) and math.isnan(b)) or abs(a - b) <= rel * max(1.0, abs(a), abs(b)):
            return []
        return [f"{path}: {a!r} against {b!r}"]
    return [] if a == b else [f"{path}: {a!r} against {b!r}"]
