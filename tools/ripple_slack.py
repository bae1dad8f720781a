"""How many of RIPPLE's phases a dependency-driven schedule could merge away.

    python tools/ripple_slack.py scenarios/paper-100.yaml --seeds 1 2 3 4

RIPPLE pays two phases per round (odd layers, then even layers) where parallel pays one. A node's
update reads only its local-graph neighbours' states, so an update whose neighbours did not move
in the previous phase could run one phase earlier with exactly the same result. This tool runs
PBM+RIPPLE, then re-times every update at the earliest phase its dependencies allow (one after the
later of its own previous update and its neighbours' latest updates before it in RIPPLE's order)
and prints RIPPLE's phase count beside that earliest schedule's. Equal counts mean the
parity order has no slack: the straggling nodes keep each other busy, and merging phases cannot
close RIPPLE's time gap to parallel (docs/ARCHITECTURE.md, "Known limits").
"""

from __future__ import annotations

import argparse

from uavrel.blas import pin_blas_threads  # noqa: E402

pin_blas_threads()

from uavrel.sim import InProcessExecutor  # noqa: E402

from _scenarios import load_seeds  # noqa: E402  (tools/, beside this script)


def earliest_phases(updates: list[list[int]], neighbours: dict[int, set[int]]) -> int:
    """Phases of the earliest schedule that keeps every update's inputs (see the module doc)."""
    last: dict[int, int] = {}
    for active in updates:
        placed = {i: 1 + max([last.get(i, 0)] + [last.get(j, 0) for j in neighbours.get(i, ())])
                  for i in active}
        last.update(placed)
    return max(last.values(), default=0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1])
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    a = ap.parse_args()
    scenarios = load_seeds(a.scenario, a.seeds, a.overrides)
    print("seed  RIPPLE phases  earliest-schedule phases  rounds")
    for seed in a.seeds:
        ex = InProcessExecutor(scenarios[seed], scheme="ripple", model="pbm")
        rec = ex.run()
        updates = [e["active"] for e in rec.events if e["ev"] == "phase" and e["kind"] == "iterate"]
        nb: dict[int, set[int]] = {}
        for i, n in ex.nodes.items():
            for j in (n.graph.neighbours if n.graph is not None else ()):
                nb.setdefault(i, set()).add(j)
                nb.setdefault(j, set()).add(i)
        rounds = max((n.iteration for n in ex.nodes.values()), default=0)
        print(f"{seed:4d}  {len(updates):13d}  {earliest_phases(updates, nb):24d}  {rounds:6d}", flush=True)


if __name__ == "__main__":
    main()
