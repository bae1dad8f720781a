"""The runs behind the 2018 paper's experiments (``uavrel paper jsac18-*``), cached one trial each.

A trial is one static topology (Fig. 7) or one tracking run of 100 slots (Tables III-IV,
Fig. 10) in one (R, sigma) setting, computed by :mod:`uavrel.formation.bench`. Its cache key
hashes the trial's settings (regime, controls, methods, seed, index) and :func:`code_hash`
of ``uavrel/formation/``, so a result is reused exactly when nothing it
depends on changed; docstrings and comments are left out of that hash (it is taken over the
syntax tree), so documenting the code does not throw 30 runs away. Trials run in a pool of
worker processes, run index outermost, so an interrupted command leaves every setting with
about the same number of runs in the cache.
"""

from __future__ import annotations

import ast
import hashlib
import json
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from functools import lru_cache

from uavrel.formation.bench import (MethodConfigs, StaticSettings, TrackingSettings,
                                    settings_to_json, static_trial, tracking_trial)
from uavrel.paper.cache import PACKAGE_DIR, ResultCache

EventFn = Callable[[str, dict], None]
#: formation modules that only read, format or configure (their inputs are in a trial's settings)
PRESENTATION = frozenset({"tables.py", "paper_values.py", "regime.py"})


def _strip_docstrings(tree: ast.AST) -> ast.AST:
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.Expr) \
                and isinstance(getattr(body[0], "value", None), ast.Constant) \
                and isinstance(body[0].value.value, str):
            node.body = body[1:] or [ast.Pass()]
    return tree


@lru_cache(maxsize=2)
def code_hash() -> str:
    """SHA-256 over the syntax trees (docstrings removed) of uavrel/formation/*.py but
    :data:`PRESENTATION`. :func:`run_trial` only calls the benchmark's trial functions with the
    default :class:`~uavrel.formation.bench.MethodConfigs`, so it adds nothing to hash."""
    h = hashlib.sha256()
    files = sorted(p for p in (PACKAGE_DIR / "formation").glob("*.py") if p.name not in PRESENTATION)
    for p in files:
        tree = _strip_docstrings(ast.parse(p.read_text()))
        h.update(p.name.encode() + b"\0" + ast.dump(tree).encode())
    return h.hexdigest()


def _num(x: float) -> int | float:
    """55 and 55.0 are one setting: whole numbers as ints in a key."""
    return int(x) if float(x).is_integer() else float(x)


@dataclass(frozen=True)
class Trial:
    kind: str                      # "static" | "tracking"
    R: float
    sigma: float
    index: int                     # topology or run
    settings: StaticSettings | TrackingSettings

    def inputs(self) -> dict:
        s = settings_to_json(self.settings)
        for k in ("runs", "topologies", "radii_m", "sigmas_m", "settings"):
            s.pop(k, None)         # counts and sweeps: not part of one trial
        return {"kind": self.kind, "R": _num(self.R), "sigma": _num(self.sigma), "index": self.index,
                "settings": s, "code": code_hash()}

    @property
    def key(self) -> str:
        blob = json.dumps(self.inputs(), sort_keys=True).encode()
        return "jsac18-" + hashlib.sha256(blob).hexdigest()[:32]

    @property
    def label(self) -> str:
        return f"{self.kind} R{self.R:g} sigma{self.sigma:g} #{self.index}"


def static_trials(s: StaticSettings) -> list[Trial]:
    return [Trial("static", R, sg, k, s) for k in range(s.topologies)
            for R in s.radii_m for sg in s.sigmas_m]


def tracking_trials(s: TrackingSettings) -> list[Trial]:
    return [Trial("tracking", R, sg, k, s) for k in range(s.runs) for R, sg in s.settings]


def run_trial(t: Trial) -> dict:
    """One trial, in a worker process (BLAS pinned to one thread there)."""
    from uavrel.blas import pin_blas_threads

    pin_blas_threads()
    if t.kind == "static":
        return static_trial(t.settings, t.R, t.sigma, t.index, MethodConfigs())
    return tracking_trial(t.settings, t.R, t.sigma, t.index, MethodConfigs())


def execute(trials: list[Trial], cache: ResultCache, workers: int = 1,
            events: EventFn | None = None, compute: bool = True) -> dict[Trial, dict]:
    """Every trial's result, from the cache or computed (and cached as soon as it finishes).
    With ``compute=False`` only the cached ones (a partial table from an unfinished run)."""
    ev = events or (lambda kind, info: None)
    out: dict[Trial, dict] = {}
    todo = []
    for t in trials:
        hit = cache.get(t.key)
        if hit is None:
            todo.append(t)
        else:
            out[t] = hit
    if not compute:
        todo = []
        trials = list(out)
    ev("plan", {"total": len(trials), "cached": len(trials) - len(todo)})
    if not todo:
        return out
    if workers <= 1:
        for t in todo:
            ev("start", {"label": t.label})
            out[t] = run_trial(t)
            cache.put(t.key, t.inputs(), out[t])
            ev("done", {"label": t.label})
        return out
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futs = {pool.submit(run_trial, t): t for t in todo}
        for f in as_completed(futs):
            t = futs[f]
            out[t] = f.result()
            cache.put(t.key, t.inputs(), out[t])
            ev("done", {"label": t.label})
    return out


def default_workers() -> int:
    """Worker processes: UAVREL_WORKERS, else the CPUs this process may use, at most 2."""
    env = os.environ.get("UAVREL_WORKERS")
    if env and env.isdigit() and int(env) > 0:
        return int(env)
    return max(1, min(2, len(os.sched_getaffinity(0))))
