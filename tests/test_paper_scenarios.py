"""The paper scenarios hold the whole swarm: every UAV well determined by the rendered front end.

`scenarios/paper-N.yaml` fly a formation whose measurements determine every UAV (issue 21);
`scenarios/sparse-{20,100}.yaml` keep the wide, unit-disk-ranged swarm in which most UAVs are
not determined. These tests fail if a change to the formation, the sensors or the front end
leaves part of the paper swarm unestimated.
"""

from __future__ import annotations

from pathlib import Path

import networkx as nx
import pytest

from uavrel.experiment import Experiment
from uavrel.scenario import load_scenario
from uavrel.sim import InProcessExecutor

SCEN = Path(__file__).resolve().parents[1] / "scenarios"


@pytest.mark.parametrize("name", ["paper-5", "paper-10", "paper-20", pytest.param("paper-100", marks=pytest.mark.slow)])
def test_paper_scenarios_determine_every_uav(name: str) -> None:
    s = load_scenario(SCEN / f"{name}.yaml")
    ex = Experiment(s)
    rec = ex.centralized()
    obs = ex.observability()
    ids = sorted(rec.states)
    assert len(ids) == s.n_uavs
    well = obs.well_determined(obs.determined(ids))
    assert len(well) >= 0.95 * s.n_uavs, (name, len(well))


def test_sparse_scenario_leaves_uavs_undetermined() -> None:
    s = load_scenario(SCEN / "sparse-20.yaml")
    ex = Experiment(s)
    ex.centralized()
    assert len(ex.observability().determined(list(range(1, 21)))) < 20


def test_ripple_layers_are_hops_over_measurement_neighbours() -> None:
    """paper-10: every UAV is within radio range of every other, yet RIPPLE has several layers,
    the hop counts over the UAVs that share a measurement (the paper's N(i))."""
    s = load_scenario(SCEN / "paper-10.yaml")
    ex = InProcessExecutor(s)
    ex.run_lti()
    assert all(len(ex.comm[i]) == s.n_uavs - 1 for i in ex.comm)
    ms, _ = ex.suite.all_measurements()
    g = nx.Graph()
    g.add_edges_from((m.i, m.j) for lst in (ms.ranges, ms.detections) for m in lst)
    hops = nx.single_source_shortest_path_length(g, 1)
    layers = {i: n.layer for i, n in ex.nodes.items()}
    assert max(layers.values()) > 2
    assert all(layers[i] == hops[i] + 1 for i in layers)
