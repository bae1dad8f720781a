"""The scheduler's wait for its scenario file (agents/scheduler.py ``wait_for_file``): the launcher
starts it before it has measured every UAV and written ``scenario.yaml``."""

from __future__ import annotations

import threading
import time

from agents.scheduler import wait_for_file


class _Flag:
    def __init__(self, value: bool = False) -> None:
        self.value = value

    def __bool__(self) -> bool:
        return self.value


class _Parent:
    def __init__(self, gone: bool = False) -> None:
        self.gone = gone

    def orphaned(self) -> bool:
        return self.gone


def test_returns_once_the_file_appears(tmp_path):
    path = tmp_path / "scenario.yaml"
    threading.Timer(0.2, path.write_text, args=("x",)).start()
    t0 = time.monotonic()
    assert wait_for_file(path, 10.0, _Flag(), _Parent())
    assert 0.15 <= time.monotonic() - t0 < 5.0


def test_gives_up_at_its_timeout_on_a_signal_or_without_its_parent(tmp_path):
    path = tmp_path / "scenario.yaml"
    t0 = time.monotonic()
    assert not wait_for_file(path, 0.3, _Flag(), _Parent())
    assert time.monotonic() - t0 >= 0.3
    assert not wait_for_file(path, 10.0, _Flag(True), _Parent())
    assert not wait_for_file(path, 10.0, _Flag(), _Parent(gone=True))
    path.write_text("x")
    assert wait_for_file(path, 0.0, _Flag(True), _Parent(gone=True))     # there: no wait at all
