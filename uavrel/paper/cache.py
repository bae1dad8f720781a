"""Result cache of the paper experiments: one JSON file per run, keyed by everything it depends on.

A run's key hashes the resolved scenario (YAML with defaults filled in, seed and overrides
applied), the configuration, the uavrel version and a hash of the uavrel/ source tree, so any
change to the inputs or to the code makes a new key and an old result is never read for it.
The files that only format results (:data:`PRESENTATION`) are left out of the hash, so editing a
table's layout reuses the runs. Files live in ``DIR/cache/<key>.json``; a file that cannot be
read counts as a miss.
"""

from __future__ import annotations

import hashlib
import json
import os
from functools import lru_cache
from pathlib import Path

import uavrel

PACKAGE_DIR = Path(uavrel.__file__).resolve().parent
#: Package files that turn results into tables and text, not part of any run (paths in the package;
#: one ending in ``/`` stands for the whole folder: the command line only parses and prints).
PRESENTATION = frozenset({"paper/tables.py", "paper/sweep_tables.py", "paper/values.py", "cli/"})


def _presentation(rel: str) -> bool:
    return any(rel == p or (p.endswith("/") and rel.startswith(p)) for p in PRESENTATION)


@lru_cache(maxsize=4)
def source_hash(root: Path = PACKAGE_DIR) -> str:
    """SHA-256 over every file of the package tree (relative path and bytes), bytecode and
    :data:`PRESENTATION` left out."""
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root).as_posix()
        if not p.is_file() or "__pycache__" in p.parts or p.suffix in (".pyc", ".pyo") or _presentation(rel):
            continue
        h.update(rel.encode() + b"\0")
        h.update(hashlib.sha256(p.read_bytes()).digest())
    return h.hexdigest()


def key_inputs(scenario_yaml: str, config: str) -> dict:
    """What a run's result depends on (the cache key is the hash of this)."""
    return {"scenario": scenario_yaml, "config": config, "uavrel_version": uavrel.__version__,
            "source_sha256": source_hash()}


def cache_key(scenario_yaml: str, config: str) -> str:
    blob = json.dumps(key_inputs(scenario_yaml, config), sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()[:32]


class ResultCache:
    """``DIR/cache/<key>.json`` files; counts the hits and misses of :meth:`get`."""

    def __init__(self, out_dir: Path) -> None:
        self.dir = Path(out_dir) / "cache"
        self.hits = 0
        self.misses = 0

    def path(self, key: str) -> Path:
        return self.dir / f"{key}.json"

    def peek(self, key: str) -> dict | None:
        """The cached result, without counting."""
        try:
            rec = json.loads(self.path(key).read_text())
        except (OSError, ValueError):
            return None
        return rec.get("result") if isinstance(rec, dict) and isinstance(rec.get("result"), dict) else None

    def get(self, key: str) -> dict | None:
        res = self.peek(key)
        if res is None:
            self.misses += 1
        else:
            self.hits += 1
        return res

    def put(self, key: str, inputs: dict, result: dict) -> None:
        """Write atomically (a killed run leaves no half file behind)."""
        self.dir.mkdir(parents=True, exist_ok=True)
        tmp = self.path(key).with_suffix(f".tmp{os.getpid()}")
        tmp.write_text(json.dumps({"inputs": inputs, "result": result}))
        os.replace(tmp, self.path(key))
