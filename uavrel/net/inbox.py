"""The bounded inbox of one process's Zenoh session: a FIFO whose put may leave a waiting get asleep.

The session's receive threads append every event in arrival order; the process's one loop takes
the oldest. A quiet event (a radio sample the loop does not need until the phase closes) is
queued without waking a wait that asked not to be woken by it: it waits in its place until the
next waking event, the wait's timeout, or a wait that takes every event. ``queue.Queue`` offers
no put without its notify, so this is a deque under a condition variable of its own.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import Generic, TypeVar

T = TypeVar("T")


class Inbox(Generic[T]):
    """FIFO of at most ``maxsize`` items (0: unbounded), safe between threads."""

    def __init__(self, maxsize: int = 0) -> None:
        self.maxsize = maxsize
        self._items: deque[T] = deque()
        self._ready = threading.Condition(threading.Lock())

    def put(self, item: T, wake: bool = True) -> bool:
        """Append ``item``; False (and nothing appended) when the inbox is full. ``wake=False``
        leaves a waiting :meth:`get` asleep (it finds the item when it next wakes)."""
        with self._ready:
            if 0 < self.maxsize <= len(self._items):
                return False
            self._items.append(item)
            if wake:
                self._ready.notify()
            return True

    def get(self, timeout_s: float | None) -> T | None:
        """The oldest item, waiting up to ``timeout_s`` (None: without limit; 0 or less: not at
        all) for one to be there when woken or at the timeout; None if there is none by then."""
        with self._ready:
            if timeout_s is None:
                while not self._items:
                    self._ready.wait()
            elif not self._items and timeout_s > 0:
                deadline = time.monotonic() + timeout_s
                while not self._items:
                    left = deadline - time.monotonic()
                    if left <= 0:
                        break
                    self._ready.wait(left)
            return self._items.popleft() if self._items else None

    def qsize(self) -> int:
        with self._ready:
            return len(self._items)

    def pending(self) -> list[T]:
        """A copy of the items waiting, oldest first (for tests and diagnostics)."""
        with self._ready:
            return list(self._items)
