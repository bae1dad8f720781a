"""net/inbox.py: the session's FIFO, bounded, whose quiet put does not end a wait."""

from __future__ import annotations

import threading
import time

from uavrel.net.inbox import Inbox


def test_items_come_out_oldest_first_and_a_full_inbox_refuses() -> None:
    box: Inbox[int] = Inbox(maxsize=2)
    assert box.put(1) and box.put(2, wake=False)
    assert not box.put(3)                                  # full: refused, nothing appended
    assert box.qsize() == 2 and box.pending() == [1, 2]
    assert [box.get(0), box.get(0), box.get(0)] == [1, 2, None]


def _waiter(box: Inbox[str], timeout_s: float, out: list) -> threading.Thread:
    def run() -> None:
        t0 = time.monotonic()
        out.append((box.get(timeout_s), time.monotonic() - t0))
    th = threading.Thread(target=run)
    th.start()
    time.sleep(0.1)                                        # the waiter is now waiting
    return th


def test_a_waking_put_ends_the_wait_at_once() -> None:
    box: Inbox[str] = Inbox()
    out: list = []
    th = _waiter(box, 10.0, out)
    box.put("a")
    th.join(5)
    assert out and out[0][0] == "a" and out[0][1] < 5


def test_a_quiet_put_waits_for_the_timeout_or_the_next_waking_put() -> None:
    box: Inbox[str] = Inbox()
    out: list = []
    th = _waiter(box, 0.6, out)
    box.put("quiet", wake=False)
    th.join(5)
    assert out[0][0] == "quiet" and out[0][1] >= 0.55       # found at the timeout, not before
    out.clear()
    th = _waiter(box, 10.0, out)
    box.put("q2", wake=False)
    time.sleep(0.2)
    assert not out                                         # still asleep
    box.put("loud")
    th.join(5)
    assert out[0][0] == "q2" and box.pending() == ["loud"]  # woken, it takes the oldest
