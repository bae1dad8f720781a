"""One-way latency of a StateRefresh_cmd through the runtime vs a raw Zenoh put of the same bytes.

Five processes on loopback, as in a swarm: three routers (``agents.router``: two open, one
with the run's authentication and access control; one router per path, so each carries the
same load), a receiver and the sender (this process). Messages of the three kinds alternate, so all see the same load:

* runtime: t0 -> ``codec.encode`` -> ``Bus.put`` (BLOCK, express) -> router -> the
  receiver's tiny callback -> its inbox queue -> main loop -> ``codec.decode`` ->
  ``LinkModel.deliver``; latency measured when the link layer has decided;
* runtime + auth: the same through the authenticating router, as UAV 1 to UAV 2 of a run
  with fresh credentials (uavrel/net/auth.py): user-password sessions, the run's
  access-control policy on the router, the run key's HMAC on every sample, checked on
  arrival;
* raw: t0 -> ``session.put`` of the same encoded bytes (t0 in the attachment) -> its own open
  router -> a plain Zenoh callback; latency measured on arrival.

Prints p50 / p90 / p99 of each in milliseconds, the ratio of the runtime's median to the
raw one (target <= 1.5) and of the authenticated runtime's to the runtime's (target <= 1.1).

    OPENBLAS_NUM_THREADS=1 python tools/bench_transport.py [--n 2000] [--rate-hz 200]
"""

from __future__ import annotations

import os

from uavrel.blas import pin_blas_threads  # noqa: E402

pin_blas_threads()

import argparse  # noqa: E402
import json  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import tempfile  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from uavrel.lie import Pose, so3_exp  # noqa: E402
from uavrel.net import auth  # noqa: E402
from uavrel.net.codec import Envelope, decode, encode  # noqa: E402
from uavrel.net.keys import Keys  # noqa: E402
from uavrel.net.link import LinkModel  # noqa: E402
from uavrel.net.zenoh_bus import BusConfig, open_bus  # noqa: E402
from uavrel.scenario import NetworkConfig  # noqa: E402
from uavrel.schemes.messages import StateRefresh  # noqa: E402

RUN = "bench-transport"
RUN_AUTH = "bench-transport-auth"


def receiver(loc: str, loc_auth: str, loc_raw: str, creds: str, n: int) -> None:
    import zenoh

    keys, keys_auth = Keys(RUN), Keys(RUN_AUTH)
    link = LinkModel(NetworkConfig(), 1, {1: np.zeros(3), 2: np.array([30.0, 0.0, 0.0])})
    raw_lat: list[float] = []
    with open_bus(BusConfig("client", connect=(loc,))) as bus, \
            open_bus(BusConfig("client", connect=(loc_auth,), **auth.bus_fields(auth.load(Path(creds))))) as abus, \
            open_bus(BusConfig("client", connect=(loc_raw,))) as rbus:
        abus.inbox = bus.inbox          # one inbox, one loop, as an agent has
        bus.subscribe(keys.radio(1, "state"))
        abus.subscribe(keys_auth.radio(1, "state"))

        def on_raw(s: zenoh.Sample) -> None:
            raw_lat.append((time.time_ns() - int(s.attachment.to_bytes())) / 1e6)

        raw_sub = rbus.session.declare_subscriber(f"uavrel/{RUN}/raw", on_raw)
        sys.stdout.write("ready\n")
        sys.stdout.flush()
        rt_lat: list[float] = []
        auth_lat: list[float] = []
        deadline = time.monotonic() + 120
        while (len(rt_lat) < n or len(raw_lat) < n or len(auth_lat) < n) and time.monotonic() < deadline:
            ev = bus.recv(0.5)
            if ev is None:
                continue
            env = decode(ev.payload)
            d = link.deliver(env.msg.src, 2, env.phase, len(ev.payload))
            if d.delivered:
                (auth_lat if ev.key.startswith(keys_auth.base + "/") else rt_lat).append(
                    (time.time_ns() - env.tw_ns) / 1e6)
        raw_sub.undeclare()
        unauth = abus.unauthenticated
    sys.stdout.write(json.dumps({"runtime": rt_lat, "auth": auth_lat, "raw": raw_lat, "unauth": unauth}) + "\n")
    sys.stdout.flush()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--rate-hz", type=float, default=200.0)
    ap.add_argument("--role", default="sender")
    ap.add_argument("--loc", default="")
    ap.add_argument("--loc-auth", default="")
    ap.add_argument("--creds", default="")
    ap.add_argument("--loc-raw", default="")
    a = ap.parse_args()
    if a.role == "receiver":
        receiver(a.loc, a.loc_auth, a.loc_raw, a.creds, a.n)
        return
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    tmp = Path(tempfile.mkdtemp(prefix="bench-transport-"))
    creds = auth.generate(tmp, RUN_AUTH, 2)
    locfile, locfile_auth, locfile_raw = tmp / "router.json", tmp / "router-auth.json", tmp / "router-raw.json"
    router = subprocess.Popen([sys.executable, "-m", "agents.router", "--locator-file", str(locfile)], env=env,
                              start_new_session=True, cwd=ROOT)
    router_raw = subprocess.Popen([sys.executable, "-m", "agents.router", "--locator-file", str(locfile_raw)], env=env,
                                  start_new_session=True, cwd=ROOT)
    router_auth = subprocess.Popen([sys.executable, "-m", "agents.router", "--locator-file", str(locfile_auth),
                                    "--credentials", str(creds / "router.json")], env=env,
                                   start_new_session=True, cwd=ROOT)
    recv = None
    try:
        while not (locfile.exists() and locfile_auth.exists() and locfile_raw.exists()):
            assert None is router.poll() is router_auth.poll() is router_raw.poll(), "a router exited"
            time.sleep(0.02)
        loc = json.loads(locfile.read_text())["locators"][0]
        loc_auth = json.loads(locfile_auth.read_text())["locators"][0]
        loc_raw = json.loads(locfile_raw.read_text())["locators"][0]
        recv = subprocess.Popen([sys.executable, __file__, "--role", "receiver", "--loc", loc, "--loc-auth", loc_auth,
                                 "--loc-raw", loc_raw,
                                 "--creds", str(creds / auth.cred_name(2)), "--n", str(a.n)],
                                env=env, stdout=subprocess.PIPE, text=True, start_new_session=True)
        assert recv.stdout is not None and recv.stdout.readline().strip() == "ready"
        keys, keys_auth = Keys(RUN), Keys(RUN_AUTH)
        pose = Pose(so3_exp(np.array([0.1, -0.2, 0.3])), np.array([12.5, -3.25, 40.0]))
        with open_bus(BusConfig("client", connect=(loc,))) as bus, \
                open_bus(BusConfig("client", connect=(loc_auth,),
                                   **auth.bus_fields(auth.load(creds / auth.cred_name(1)))), attempts=20) as abus, \
                open_bus(BusConfig("client", connect=(loc_raw,))) as rbus:
            time.sleep(0.5)   # let the receiver's subscriptions propagate before timing
            period = 1.0 / a.rate_hz
            sizes = set()
            for k in range(a.n):
                for b, ks in ((bus, keys), (abus, keys_auth))[::1 if k % 2 else -1]:   # either goes first
                    t0 = time.time_ns()
                    data = encode(Envelope(StateRefresh(1, k, pose), k + 1, k + 1, 0, 0, t0))
                    b.put(ks.radio(1, "state"), data)
                    sizes.add(len(data))
                t1 = time.time_ns()
                rbus.session.put(f"uavrel/{RUN}/raw", data, attachment=str(t1).encode(),
                                congestion_control=__import__("zenoh").CongestionControl.BLOCK, express=True)
                time.sleep(period)
            out, _ = recv.communicate(timeout=120)
        res = json.loads(out.strip().splitlines()[-1])
    finally:
        for p in (recv, router, router_auth, router_raw):
            if p is not None and p.poll() is None:
                p.terminate()
                p.wait(5)
        shutil.rmtree(tmp, ignore_errors=True)
    rt, ra, raw = np.array(res["runtime"]), np.array(res["auth"]), np.array(res["raw"])
    print(f"StateRefresh_cmd envelope: {sorted(sizes)} bytes; {len(rt)} runtime / {len(ra)} authenticated / "
          f"{len(raw)} raw messages at {a.rate_hz:.0f} Hz each, interleaved; {res['unauth']} failed the MAC")
    print(f"{'path':<34}{'p50 ms':>9}{'p90 ms':>9}{'p99 ms':>9}")
    for name, v in (("runtime (codec+bus+link)", rt), ("runtime + auth (usrpwd+ACL+MAC)", ra), ("raw zenoh put", raw)):
        print(f"{name:<34}{np.percentile(v, 50):9.3f}{np.percentile(v, 90):9.3f}{np.percentile(v, 99):9.3f}")
    print(f"overhead ratio p50: {np.percentile(rt, 50) / np.percentile(raw, 50):.2f}x  "
          f"p90: {np.percentile(rt, 90) / np.percentile(raw, 90):.2f}x  (target <= 1.5x)")
    print(f"auth cost p50: {np.percentile(ra, 50) / np.percentile(rt, 50):.3f}x  "
          f"p90: {np.percentile(ra, 90) / np.percentile(rt, 90):.3f}x  (target <= 1.10x)")


if __name__ == "__main__":
    main()
