"""Tracking regimes as files: ``scenarios/formation/*.yaml`` -> a motion configuration.

A regime file names its ``kind`` (``expanding``: the paper's swarm that starts small and
spreads out, :class:`~uavrel.formation.generate.ExpandingConfig`; ``fast``: the wall-bounded
fast regime, :class:`~uavrel.formation.generate.MotionConfig`) and that configuration's
fields; the comments in each file give the reason for every value. Unknown keys, missing
kinds and unreadable files are one-line :class:`RegimeError`s.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import yaml

from uavrel.formation.generate import ExpandingConfig, MotionConfig

REGIME_DIR = Path(__file__).resolve().parents[2] / "scenarios" / "formation"
KINDS = {"expanding": ExpandingConfig, "fast": MotionConfig}
#: the names ``--regime`` accepts besides a path
NAMED = {"expanding": "jsac18-expanding.yaml", "fast": "jsac18-fast.yaml"}


class RegimeError(ValueError):
    """A regime file that cannot be used (one line)."""


def regime_path(name_or_path: str) -> Path:
    """``expanding`` / ``fast`` (the files in scenarios/formation/) or a path."""
    if name_or_path in NAMED:
        return REGIME_DIR / NAMED[name_or_path]
    return Path(name_or_path)


def load_regime(name_or_path: str) -> ExpandingConfig | MotionConfig:
    path = regime_path(name_or_path)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise RegimeError(f"regime {name_or_path}: cannot read {path} ({exc.__class__.__name__})") from None
    except yaml.YAMLError as exc:
        raise RegimeError(f"regime {path}: not YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(data, dict) or data.get("kind") not in KINDS:
        raise RegimeError(f"regime {path}: needs 'kind: {' | '.join(KINDS)}'")
    cls = KINDS[data.pop("kind")]
    names = {f.name: f for f in dataclasses.fields(cls)}
    bad = sorted(set(data) - set(names))
    if bad:
        raise RegimeError(f"regime {path}: unknown key(s) {', '.join(bad)} (known: {', '.join(names)})")
    try:
        vals = {k: (int(v) if names[k].type in ("int", int) else float(v)) for k, v in data.items()}
    except (TypeError, ValueError):
        raise RegimeError(f"regime {path}: every value must be a number") from None
    cfg = cls(**vals)
    if cfg.n < 5 or cfg.slots < 2 or cfg.dt_s <= 0 or cfg.max_speed_mps <= 0 or cfg.cube_m <= 0:
        raise RegimeError(f"regime {path}: needs n >= 5, slots >= 2 and positive dt_s, max_speed_mps, cube_m")
    return cfg


def regime_name(cfg) -> str:
    return "expanding" if isinstance(cfg, ExpandingConfig) else "fast"
