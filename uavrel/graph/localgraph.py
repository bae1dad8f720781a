"""Local graphs of one node: NBM (eq. 8) and PBM (eq. 9).

NBM: node i is the only variable; its neighbours are held at their latest received
states, and only the edges between i and its neighbours enter.
PBM: the edges among the neighbours enter too, which only matters if the neighbours'
poses are variables of i's local problem (DESIGN.md correction). Node i keeps only its
own result. The gauge of the PBM problem is fixed by the root when it is in the patch
and otherwise by priors on the neighbours' last broadcast states (``prior_ids``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from uavrel.graph.measurements import MeasurementSet

Model = Literal["nbm", "pbm"]


@dataclass(frozen=True)
class LocalGraph:
    owner: int
    model: Model
    neighbours: tuple[int, ...]
    measurements: MeasurementSet
    free: tuple[int, ...]
    fixed: frozenset[int]
    prior_ids: tuple[int, ...]

    def edge_counts(self) -> dict[str, int]:
        """Edges by type (paper Table I)."""
        return self.measurements.counts()


def build_local_graph(owner: int, model: Model, neighbours: set[int] | tuple[int, ...], known: MeasurementSet,
                      root: int = 1) -> LocalGraph:
    """The local graph of ``owner`` from the measurements it knows."""
    nb = tuple(sorted(set(neighbours) - {owner}))
    nbs = set(nb)
    ms = known.touching(owner, nbs)
    if model == "pbm":
        among = known.between(nbs)
        ms = MeasurementSet(ms.ranges + among.ranges, ms.detections + among.detections,
                            ms.common_views + among.common_views)
        free = tuple(i for i in (owner, *nb) if i != root)
        fixed = frozenset({root} & ({owner} | nbs))
        priors = tuple(i for i in nb if i != root)
    else:
        free = (owner,) if owner != root else ()
        fixed = frozenset(nbs | ({owner} if owner == root else set()))
        priors = ()
    return LocalGraph(owner, model, nb, ms, free, fixed, priors)


def observation_neighbours(owner: int, known: MeasurementSet, candidates: set[int]) -> set[int]:
    """Candidates linked to ``owner`` by at least one measurement (either direction)."""
    out: set[int] = set()
    for lst in (known.ranges, known.detections, known.common_views):
        for m in lst:
            if m.i == owner and m.j in candidates:
                out.add(m.j)
            elif m.j == owner and m.i in candidates:
                out.add(m.i)
    return out
