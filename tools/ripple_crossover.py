"""Where on the radio/compute plane RIPPLE's time catches up with parallel's.

    python tools/ripple_crossover.py scenarios/paper-20.yaml --seeds 1 2 3 4
    python tools/ripple_crossover.py scenarios/paper-100.yaml --seeds 1 2 3 4

A phase costs its slowest active node's compute, its TDMA slots (each the air time of the phase's
largest message plus a guard) and one latency. RIPPLE pays about twice parallel's phases, each
with about half the slots (paper section V-C: 2(P-1)+h phases at Delta_L slots against P at
Delta). So the time ordering is decided by how the fixed cost per phase (compute + latency)
compares with the cost of a slot, and by the ratio of the rounds the two schemes need -- and
the paper fixes neither the radio's bitrate nor the onboard computer.

This tool runs PBM parallel, RIPPLE and sequential once per seed, then re-times the very same
phases (schedule.retime_ms: exact, since no decision of a run depends on the clock) on a grid of
bitrates and compute speeds, and prints RIPPLE/parallel (criterion <= 1.2) and RIPPLE/sequential
(<= 0.3) on each, beside parallel's own iteration time (the paper's Table II: 59 ms at 20 UAVs,
206 ms at 100), and the fastest radio on which RIPPLE/parallel <= 1.2 at the scenario's compute
speed. The scenario's own cell is marked with '*'. Last, it searches a finer grid of bitrate,
compute speed and latency for points where both time criteria hold at once: they pull apart
(RIPPLE/parallel falls as slots grow dear, RIPPLE/sequential falls as compute does).
"""

from __future__ import annotations

import argparse

from uavrel.blas import pin_blas_threads  # noqa: E402

pin_blas_threads()

import numpy as np  # noqa: E402

from uavrel.experiment import Config, Experiment  # noqa: E402
from uavrel.schemes.schedule import LTI_KINDS  # noqa: E402
from uavrel.schemes.schedule import retime_ms  # noqa: E402

from _scenarios import load_seeds  # noqa: E402  (tools/, beside this script)

SCHEMES = ("parallel", "ripple", "sequential")
BITRATES = (8e6, 2e6, 1e6, 5e5, 2.5e5, 1.1e5)       # 110 kbps: the long-range mode of DW1000-class UWB radios
COMPUTE = (1.0, 0.3, 0.1, 0.0)                       # x the scenario's charged compute time
FINE = np.geomspace(5e4, 2e7, 241)                   # bitrates searched for the crossover
# the plane searched for a point where both time criteria hold
PLANE_BITRATES = np.geomspace(5e4, 2e7, 53)
PLANE_COMPUTE = np.geomspace(0.01, 10.0, 31)
PLANE_LATENCY = (0.0, 0.5, 1.0, 2.0, 5.0)


def iteration_phases(rec) -> list[dict]:
    return [e for e in rec.events if e["ev"] == "phase" and e["kind"] not in LTI_KINDS]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1])
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="scenario override, as for uavrel sim (repeatable)")
    a = ap.parse_args()
    scenarios = load_seeds(a.scenario, a.seeds, a.overrides)
    ratios: dict[tuple[float, float], list[tuple[float, float]]] = {}
    for seed in a.seeds:
        s = scenarios[seed]
        exp = Experiment(s)
        runs = {m: exp.run(Config(m, "pbm")) for m in SCHEMES}
        ph = {m: iteration_phases(runs[m][0]) for m in SCHEMES}

        def times(bitrate: float, compute: float, latency: float | None = None) -> dict[str, float]:
            upd = {"bitrate_bps": float(bitrate)} | ({} if latency is None else {"latency_ms": float(latency)})
            net = s.network.model_copy(update=upd)
            return {m: retime_ms(ph[m], net, compute) for m in SCHEMES}

        own = times(s.network.bitrate_bps, 1.0)
        assert abs(own["ripple"] - runs["ripple"][1]["iteration_virtual_time_ms"]) < 1e-6 * own["ripple"]
        sl = {m: sum(p["slots"] for p in ph[m]) for m in SCHEMES}
        print(f"seed {seed}: PBM rounds parallel {runs['parallel'][1]['rounds']} / RIPPLE "
              f"{runs['ripple'][1]['rounds']};  phases {len(ph['parallel'])} / {len(ph['ripple'])};  "
              f"slots {sl['parallel']} / {sl['ripple']};  scenario radio {s.network.bitrate_bps:.3g} bit/s, "
              f"latency {s.network.latency_ms:g} ms, guard {s.network.guard_ms:g} ms")
        print("  compute x  | RIPPLE/par (RIPPLE/seq) [parallel ms] at bit/s " +
              "  ".join(f"{b:>17.3g}" for b in BITRATES))
        for c in COMPUTE:
            cells = []
            for b in BITRATES:
                t = times(b, c)
                rp, rs = t["ripple"] / t["parallel"], t["ripple"] / t["sequential"]
                ratios.setdefault((c, b), []).append((rp, rs))
                mark = "*" if c == 1.0 and b == s.network.bitrate_bps else " "
                cells.append(f"{rp:4.2f} ({rs:4.2f}) [{t['parallel']:5.0f}]{mark}")
            print(f"  {c:9.1f}  |{'':46s}" + "  ".join(f"{x:>17s}" for x in cells))
        ok = [b for b in FINE if (lambda t: t["ripple"] <= 1.2 * t["parallel"])(times(b, 1.0))]
        if ok:
            b = max(ok)
            t = times(b, 1.0)
            print(f"  RIPPLE/par <= 1.2 at compute x1 needs a radio of at most {b:.3g} bit/s "
                  f"(a {t['parallel']:.0f} ms parallel run; RIPPLE/seq there {t['ripple'] / t['sequential']:.2f})",
                  flush=True)
        else:
            print(f"  RIPPLE/par > 1.2 at compute x1 on every radio from {FINE[0]:.3g} to {FINE[-1]:.3g} bit/s",
                  flush=True)
        both = []
        for lat in PLANE_LATENCY:
            for c in PLANE_COMPUTE:
                for b in PLANE_BITRATES:
                    t = times(b, c, lat)
                    if t["ripple"] <= 1.2 * t["parallel"] and t["ripple"] <= 0.3 * t["sequential"]:
                        both.append((lat, c, b, t))
        n = len(PLANE_LATENCY) * len(PLANE_COMPUTE) * len(PLANE_BITRATES)
        plane = (f"bit/s {PLANE_BITRATES[0]:.3g}-{PLANE_BITRATES[-1]:.3g} x compute x{PLANE_COMPUTE[0]:g}-"
                 f"x{PLANE_COMPUTE[-1]:g} x latency {'/'.join(f'{x:g}' for x in PLANE_LATENCY)} ms")
        if both:
            lat, c, b, t = min(both, key=lambda x: abs(np.log(x[1])) + abs(np.log(x[2] / s.network.bitrate_bps)))
            print(f"  both time criteria hold at {len(both)} of {n} points of {plane}; nearest the scenario: "
                  f"{b:.3g} bit/s, compute x{c:.2g}, latency {lat:g} ms (RIPPLE/par "
                  f"{t['ripple'] / t['parallel']:.2f}, RIPPLE/seq {t['ripple'] / t['sequential']:.2f})", flush=True)
        else:
            print(f"  both time criteria hold nowhere on {plane} ({n} points)", flush=True)
    if len(a.seeds) > 1:
        print("mean over seeds: RIPPLE/par (RIPPLE/seq)")
        for c in COMPUTE:
            cells = [f"{np.mean([r[0] for r in ratios[c, b]]):4.2f} ({np.mean([r[1] for r in ratios[c, b]]):4.2f})"
                     for b in BITRATES]
            print(f"  compute x{c:3.1f} " + "  ".join(f"{b:.3g}: {x}" for b, x in zip(BITRATES, cells)))


if __name__ == "__main__":
    main()
