"""Receive-path benchmark: CPU per radio message of one receiving process, by handler kind.

A router, a publisher and a receiver (its own process, the agents' ``ZENOH_RUNTIME``) with
``--subs`` radio subscriptions (an agent at paper-100 has about 40) and one command subscription,
all through :class:`uavrel.net.zenoh_bus.ZenohBus` with a run key (every message's tag checked).
The publisher sends ``--msgs`` radio messages round-robin over the subscriptions, a command after
every ``--subs`` of them (as a phase's close follows its slots); the receiver takes every event
from its inbox and reports the CPU its threads used (``/proc/self/task/*/schedstat``) per radio
message, for the four combinations of: handlers on Python threads of their own (Zenoh's default
for a plain callable) or on the session's receive thread (``direct``); radio subscriptions that
wake the loop (``wake=True``) or wait for the next command (``quiet``, ``wake=False``). Each
combination runs ``--rounds`` times, interleaved, so a change of the host's load hits them alike.

    OPENBLAS_NUM_THREADS=1 python tools/bench_rx.py
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
KEY = b"k" * 32


def _cpu_s() -> float:
    """CPU time of every thread of this process so far (s)."""
    ns = 0
    for t in Path("/proc/self/task").iterdir():
        try:
            ns += int((t / "schedstat").read_text().split()[0])
        except OSError:
            continue            # a thread that ended between the listing and the read
    return ns / 1e9


def _receiver(loc: str, direct: bool, quiet: bool, n_msgs: int, n_subs: int, q) -> None:
    from uavrel.net.zenoh_bus import SMALL_RUNTIME, BusConfig, _indirect, open_bus

    os.environ["ZENOH_RUNTIME"] = SMALL_RUNTIME
    bus = open_bus(BusConfig("client", connect=(loc,), mac_key=KEY))
    if not direct:
        bus._handler = _indirect
    for j in range(n_subs):
        bus.subscribe(f"bench/radio/{j}/*", wake=not quiet)
    bus.subscribe("bench/cmd")
    q.put("ready")
    got, c0 = 0, None
    while got < n_msgs:
        ev = bus.recv(0.25, wake_all=False)
        if ev is None:
            continue
        if c0 is None:          # the first command: the clock starts
            c0 = _cpu_s()
            continue
        got += "radio" in ev.key
    q.put(_cpu_s() - c0)
    bus.close()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--msgs", type=int, default=3000)
    ap.add_argument("--subs", type=int, default=40)
    ap.add_argument("--rounds", type=int, default=2)
    a = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    from uavrel.net.zenoh_bus import BusConfig, open_bus

    combos = [(d, w) for w in (False, True) for d in (False, True)]
    res: dict[tuple[bool, bool], list[float]] = {c: [] for c in combos}
    ctx = mp.get_context("spawn")
    with open_bus(BusConfig("router", listen=("tcp/127.0.0.1:0",), adminspace=True)) as router:
        loc = next(x for x in router.locators() if "127.0.0.1" in x)
        for _ in range(a.rounds):
            for direct, quiet in combos:
                q = ctx.Queue()
                p = ctx.Process(target=_receiver, args=(loc, direct, quiet, a.msgs, a.subs, q))
                p.start()
                assert q.get(timeout=60) == "ready"
                with open_bus(BusConfig("client", connect=(loc,), mac_key=KEY)) as pub:
                    time.sleep(0.5)                 # the receiver's declarations reach the router
                    pub.put("bench/cmd", b"start")
                    payload = os.urandom(300)
                    for i in range(a.msgs):
                        pub.put(f"bench/radio/{i % a.subs}/state", payload)
                        if i % a.subs == a.subs - 1:
                            time.sleep(0.004)
                            pub.put("bench/cmd", b"close")
                    cpu = q.get(timeout=120)
                p.join()
                res[(direct, quiet)].append(cpu / a.msgs * 1e6)
    print(f"receiver CPU per radio message (us), {a.subs} radio subscriptions, {a.msgs} messages, "
          f"{a.rounds} interleaved rounds; load {os.getloadavg()[0]:.1f}")
    for (direct, quiet), v in res.items():
        print(f"  handlers {'direct (receive thread)' if direct else 'a Python thread each':<24} "
              f"radio {'quiet (wake=False)' if quiet else 'waking':<19} median {statistics.median(v):6.1f}  "
              f"all {', '.join(f'{x:.1f}' for x in v)}")


if __name__ == "__main__":
    main()
