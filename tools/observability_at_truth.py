"""How many UAVs a scenario's measurements determine, independent of any estimator.

    python tools/observability_at_truth.py scenarios/paper-100.yaml [--seeds 1 2 3 4] [--set K=V ...]

Per seed: mean edges per UAV by type (each edge counted at both ends), the sizes of the
common-view graph's connected components (and UAV 1's), and the number of UAVs whose rotation
and position the full measurement set determines at the true poses (the same analysis as the
run summary's "determined": marginal std at most 30 deg and 50 m, uavrel/observability.py).
It separates "the estimator placed few UAVs" from "the measurements determine few UAVs".
"""

from __future__ import annotations

import argparse
import os
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import networkx as nx  # noqa: E402

from uavrel.graph.problem import compile_problem  # noqa: E402
from uavrel.observability import analyse  # noqa: E402
from uavrel.scenario import ScenarioError, load_scenario  # noqa: E402
from uavrel.sensors.suite import SensorSuite  # noqa: E402
from uavrel.sim import centralized_problem  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenario")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4])
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    a = ap.parse_args()
    for seed in a.seeds:
        try:
            s = load_scenario(a.scenario, [*a.overrides, f"seed={seed}"])
        except ScenarioError as exc:
            print(f"error: {exc}", file=sys.stderr)
            raise SystemExit(2) from None
        suite = SensorSuite(s)
        ms, _ = suite.all_measurements()
        ids = set(suite.world.ids)
        n = len(ids)
        g = nx.Graph()
        g.add_nodes_from(ids)
        g.add_edges_from((m.i, m.j) for m in ms.common_views)
        comps = sorted((len(c) for c in nx.connected_components(g)), reverse=True)
        p, _ = centralized_problem(s, suite, ids)
        obs = analyse(compile_problem(p), p.free, suite.world.poses_uav1(0))
        det = obs.determined(sorted(ids))
        print(f"seed {seed}: edges/UAV distance {2 * len(ms.ranges) / n:.2f} detection "
              f"{2 * len(ms.detections) / n:.2f} common-view {2 * len(ms.common_views) / n:.2f}; "
              f"common-view components {comps[:6]} (UAV 1's: {len(nx.node_connected_component(g, 1))}); "
              f"determined at the truth {len(det)}/{n}", flush=True)


if __name__ == "__main__":
    main()
