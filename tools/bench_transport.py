"""One-way latency of a StateRefresh_cmd through the runtime vs a raw Zenoh put of the same bytes.

Three processes on loopback, as in a swarm: a router (``agents.router``), a receiver and
the sender (this process). Messages of the two kinds alternate, so both see the same load:

* runtime: t0 -> ``codec.encode`` -> ``Bus.put`` (BLOCK, express) -> router -> the
  receiver's tiny callback -> its inbox queue -> main loop -> ``codec.decode`` ->
  ``LinkModel.deliver``; latency measured when the link layer has decided;
* raw: t0 -> ``session.put`` of the same encoded bytes (t0 in the attachment) -> router ->
  a plain Zenoh callback; latency measured on arrival.

Prints p50 / p90 / p99 of both in milliseconds and the ratio of the medians (target <= 1.5).

    OPENBLAS_NUM_THREADS=1 python tools/bench_transport.py [--n 2000] [--rate-hz 200]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from uavrel.lie import Pose, so3_exp  # noqa: E402
from uavrel.net.codec import decode, encode  # noqa: E402
from uavrel.net.keys import Keys  # noqa: E402
from uavrel.net.link import LinkModel  # noqa: E402
from uavrel.net.zenoh_bus import BusConfig, open_bus  # noqa: E402
from uavrel.scenario import NetworkConfig  # noqa: E402
from uavrel.schemes.messages import StateRefresh  # noqa: E402

RUN = "bench-transport"


def receiver(loc: str, n: int) -> None:
    import zenoh

    keys = Keys(RUN)
    link = LinkModel(NetworkConfig(), 1, {1: np.zeros(3), 2: np.array([30.0, 0.0, 0.0])})
    raw_lat: list[float] = []
    with open_bus(BusConfig("client", connect=(loc,))) as bus:
        bus.subscribe(keys.radio(1, "state"))

        def on_raw(s: zenoh.Sample) -> None:
            raw_lat.append((time.time_ns() - int(s.attachment.to_bytes())) / 1e6)

        raw_sub = bus.session.declare_subscriber(f"uavrel/{RUN}/raw", on_raw)
        sys.stdout.write("ready\n")
        sys.stdout.flush()
        rt_lat: list[float] = []
        deadline = time.monotonic() + 120
        while (len(rt_lat) < n or len(raw_lat) < n) and time.monotonic() < deadline:
            ev = bus.recv(0.5)
            if ev is None:
                continue
            env = decode(ev.payload)
            d = link.deliver(env.msg.src, 2, env.phase, len(ev.payload))
            if d.delivered:
                rt_lat.append((time.time_ns() - env.tw_ns) / 1e6)
        raw_sub.undeclare()
    sys.stdout.write(json.dumps({"runtime": rt_lat, "raw": raw_lat}) + "\n")
    sys.stdout.flush()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--rate-hz", type=float, default=200.0)
    ap.add_argument("--role", default="sender")
    ap.add_argument("--loc", default="")
    a = ap.parse_args()
    if a.role == "receiver":
        receiver(a.loc, a.n)
        return
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    locfile = Path(f"/tmp/bench-transport-{os.getpid()}.json")
    router = subprocess.Popen([sys.executable, "-m", "agents.router", "--locator-file", str(locfile)], env=env,
                              start_new_session=True, cwd=ROOT)
    recv = None
    try:
        while not locfile.exists():
            time.sleep(0.02)
        loc = json.loads(locfile.read_text())["locators"][0]
        recv = subprocess.Popen([sys.executable, __file__, "--role", "receiver", "--loc", loc, "--n", str(a.n)],
                                env=env, stdout=subprocess.PIPE, text=True, start_new_session=True)
        assert recv.stdout is not None and recv.stdout.readline().strip() == "ready"
        keys = Keys(RUN)
        pose = Pose(so3_exp(np.array([0.1, -0.2, 0.3])), np.array([12.5, -3.25, 40.0]))
        with open_bus(BusConfig("client", connect=(loc,))) as bus:
            time.sleep(0.5)   # let the receiver's subscriptions propagate before timing
            period = 1.0 / a.rate_hz
            sizes = set()
            for k in range(a.n):
                t0 = time.time_ns()
                data = encode(StateRefresh(1, k, pose), k + 1, k + 1, 0, 0, t0)
                bus.put(keys.radio(1, "state"), data)
                sizes.add(len(data))
                t1 = time.time_ns()
                bus.session.put(f"uavrel/{RUN}/raw", data, attachment=str(t1).encode(),
                                congestion_control=__import__("zenoh").CongestionControl.BLOCK, express=True)
                time.sleep(period)
            out, _ = recv.communicate(timeout=120)
        res = json.loads(out.strip().splitlines()[-1])
    finally:
        for p in (recv, router):
            if p is not None and p.poll() is None:
                p.terminate()
                p.wait(5)
        locfile.unlink(missing_ok=True)
    rt, raw = np.array(res["runtime"]), np.array(res["raw"])
    print(f"StateRefresh_cmd envelope: {sorted(sizes)} bytes; {len(rt)} runtime / {len(raw)} raw messages "
          f"at {a.rate_hz:.0f} Hz each, alternating")
    print(f"{'path':<28}{'p50 ms':>9}{'p90 ms':>9}{'p99 ms':>9}")
    for name, v in (("runtime (codec+bus+link)", rt), ("raw zenoh put", raw)):
        print(f"{name:<28}{np.percentile(v, 50):9.3f}{np.percentile(v, 90):9.3f}{np.percentile(v, 99):9.3f}")
    print(f"overhead ratio p50: {np.percentile(rt, 50) / np.percentile(raw, 50):.2f}x  "
          f"p90: {np.percentile(rt, 90) / np.percentile(raw, 90):.2f}x  (target <= 1.5x)")


if __name__ == "__main__":
    main()
