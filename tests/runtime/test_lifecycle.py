"""Process entry points: logging set-up never ends a process before it can report its fault."""

from __future__ import annotations

import logging
from pathlib import Path

from uavrel.runtime.lifecycle import setup_logging


def test_an_unopenable_log_file_falls_back_to_stderr(tmp_path: Path, capsys) -> None:
    blocker = tmp_path / "not-a-dir"
    blocker.write_text("x")                      # the log's parent is a file: mkdir fails
    root = logging.getLogger()
    saved = root.handlers[:]
    try:
        root.handlers.clear()
        setup_logging("info", blocker / "log" / "uav-001.log")
        assert any(isinstance(h, logging.StreamHandler) and not isinstance(h, logging.FileHandler)
                   for h in root.handlers)
    finally:
        root.handlers[:] = saved
    assert "cannot open the log" in capsys.readouterr().err
