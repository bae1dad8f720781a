"""A standalone router-mode Zenoh process, one per extra host: ``python -m agents.router``.

On a second host (or network namespace) it links to the scheduler's router and serves
that host's agents on loopback (ZENOH.md section 11: one router per host, routers linked,
UAVs clients of their local router). It writes its real locators to ``--locator-file``
and runs until SIGINT / SIGTERM or until its parent is gone.

With ``--credentials RUN/auth/router.json`` (a copy of the run's ``auth/`` directory on
that host) it authenticates to the scheduler's router as user ``router``, requires the
run's user-password pairs from its own clients and enforces the run's access-control
policy on them (uavrel/net/auth.py); the scheduler's router, named by its fixed Zenoh id,
is its trusted upstream. Without ``--credentials`` it is an open router (benchmarks only:
the scheduler's router refuses it).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from uavrel.runtime.lifecycle import EXIT_OK, EXIT_USAGE, ParentWatch, StopFlag
from uavrel.net import auth
from uavrel.net.zenoh_bus import BusConfig, BusError, open_bus


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m agents.router", description="A Zenoh router for one host.")
    p.add_argument("--listen", action="append", default=[], help="default tcp/127.0.0.1:0")
    p.add_argument("--connect", action="append", default=[], help="the scheduler's router (repeatable)")
    p.add_argument("--locator-file", type=Path, default=None)
    p.add_argument("--credentials", type=Path, default=None, help="the run's auth/router.json")
    p.add_argument("--lease-ms", type=int, default=None,
                   help="Zenoh link lease (ms); use the run's --lease-ms, or a partition is noticed only "
                        "after Zenoh's default 10 s (a router closes a link after the lease its peer declared)")
    p.add_argument("--no-parent-watch", action="store_true")
    a = p.parse_args(argv)
    stop = StopFlag().install()
    parent = ParentWatch(not a.no_parent_watch)
    try:
        fields = auth.bus_fields(auth.load(a.credentials), "router") if a.credentials is not None else {}
        fields.pop("mac_key", None)       # a router only relays: it neither signs nor verifies
        bus = open_bus(BusConfig("router", listen=tuple(a.listen or ["tcp/127.0.0.1:0"]), connect=tuple(a.connect),
                                 lease_ms=a.lease_ms, adminspace=True, **fields), attempts=3)
    except (BusError, ValueError) as exc:
        sys.stderr.write(f"error: {exc}\n")
        return EXIT_USAGE
    try:
        locs = bus.locators()
        if a.locator_file is not None:
            tmp = a.locator_file.with_suffix(".tmp")
            tmp.write_text(json.dumps({"locators": locs, "pid": os.getpid()}))
            os.replace(tmp, a.locator_file)
        else:
            sys.stdout.write(json.dumps({"locators": locs}) + "\n")
            sys.stdout.flush()
        while not stop and not parent.orphaned():
            stop.event.wait(0.2)
        return EXIT_OK
    finally:
        bus.close()


if __name__ == "__main__":
    sys.exit(main())
