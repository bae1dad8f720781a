"""The PNGs of ``uavrel report`` (uavrel/plots.py), read off the matplotlib figures before they are
saved: integer ticks for integer quantities, every axis labelled, a legend on every panel in
words, a two-view topology with one legend entry per layer (issue 18's "Plots")."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from uavrel import plots
from uavrel.report import _events, latencies, make_report


@pytest.fixture(scope="module")
def run(synthetic_sim_run: Path) -> Path:
    return synthetic_sim_run


@pytest.fixture
def figures(monkeypatch) -> dict:
    """Each figure a plot function draws, by file name, kept open for the test."""
    import matplotlib.pyplot as plt

    kept: dict = {}

    def keep(fig, path: Path) -> Path:
        kept[path.name] = fig
        fig.canvas.draw()           # tick labels exist only once drawn
        return path

    monkeypatch.setattr(plots, "_save", keep)
    yield kept
    for fig in kept.values():
        plt.close(fig)


def _load(run: Path) -> tuple[dict, dict, list[dict]]:
    return (json.loads((run / "summary.json").read_text()), json.loads((run / "truth.json").read_text()),
            _events(run))


def _labelled_with_legend(fig) -> None:
    for a in fig.axes:
        assert a.get_xlabel() and a.get_ylabel() and a.get_title(), (a.get_xlabel(), a.get_ylabel(), a.get_title())
        leg = a.get_legend()
        assert leg is not None and leg.get_texts(), a.get_title()
        for t in leg.get_texts():
            assert "_cmd" not in t.get_text() and "StateRefresh" not in t.get_text(), t.get_text()


def _ticks(axis) -> list[float]:
    lo, hi = axis.get_view_interval()
    return [t for t in axis.get_majorticklocs() if lo <= t <= hi]


def test_packets_per_uav_ticks_are_uav_ids_and_the_legend_is_words(run, figures) -> None:
    s, _, ev = _load(run)
    plots.packets_per_uav(run, s, ev)
    fig = figures["packets_per_uav.png"]
    (a,) = fig.axes
    assert _ticks(a.xaxis) == list(range(1, s["n_uavs"] + 1))      # not 0 and 16, which are no UAVs
    assert all(float(t).is_integer() for t in _ticks(a.yaxis))
    _labelled_with_legend(fig)
    words = [t.get_text() for t in a.get_legend().get_texts()]
    assert any(w.startswith("initialisation message") for w in words)
    assert any(w.startswith("state update") for w in words)


def test_convergence_has_integer_rounds_from_lti_and_legends(run, figures) -> None:
    s, _, _ = _load(run)
    plots.convergence(run, s)
    fig = figures["convergence.png"]
    assert len(fig.axes) == 2
    for a, unit in zip(fig.axes, ("(m)", "(deg)")):
        ticks = _ticks(a.xaxis)
        assert ticks and all(float(t).is_integer() for t in ticks), ticks
        assert 0 in ticks and max(ticks) <= s["rounds"]              # round 0: after LTI
        assert unit in a.get_ylabel()
    _labelled_with_legend(fig)


def test_topology_is_two_views_with_a_legend_entry_per_layer(run, figures) -> None:
    s, truth, _ = _load(run)
    plots.topology(run, s, truth["periods"][0]["poses"])
    fig = figures["topology.png"]
    assert len(fig.axes) == 2                     # top and side, no continuous colour bar
    top, side = fig.axes
    assert "y" in top.get_ylabel() and "z" in side.get_ylabel()
    for a in fig.axes:
        assert "(m)" in a.get_xlabel() and "(m)" in a.get_ylabel()
    _labelled_with_legend(fig)
    for a in fig.axes:
        words = [t.get_text() for t in a.get_legend().get_texts()]
        layers = sorted(set(s["layers"].values()))
        assert [w for w in words if "layer" in w] == [
            f"true position, layer {v}" + (" (UAV 1, the reference)" if v == 1 else "") for v in layers]
        assert any(w.startswith("estimate") for w in words)


def test_latency_of_a_sim_run_has_no_empty_wall_panel(run, figures) -> None:
    s, _, ev = _load(run)
    plots.latency(run, latencies(ev), wall_measured=False)
    fig = figures["latency.png"]
    assert len(fig.axes) == 1
    (a,) = fig.axes
    assert "(ms)" in a.get_xlabel() and a.get_ylabel() == "messages received"
    _labelled_with_legend(fig)


def test_latency_of_a_swarm_run_labels_both_panels(run, figures) -> None:
    _, _, ev = _load(run)
    lat = latencies(ev)
    lat[("wall", "iteration")] = [1.0, 2.0, 3.5]        # as a swarm's agents stamp them
    plots.latency(run, lat, wall_measured=True)
    fig = figures["latency.png"]
    assert len(fig.axes) == 2
    for a in fig.axes:
        assert "(ms)" in a.get_xlabel() and a.get_ylabel() == "messages received"
    _labelled_with_legend(fig)


def test_convergence_compare_has_a_legend_on_each_panel_and_explains_the_lti_line(run, figures) -> None:
    s, _, _ = _load(run)
    c = {**s, "scheme": "centralized", "model": "pbm"}
    plots.convergence_compare(run, {"centralized": c, "ripple-pbm": s})
    fig = figures["convergence_compare.png"]
    assert len(fig.axes) == 2
    _labelled_with_legend(fig)
    for a in fig.axes:
        words = [t.get_text() for t in a.get_legend().get_texts()]
        assert "LTI start" not in words
        assert "after LTI initialisation: where every scheme starts" in words
        assert "ripple-pbm" in words


def test_report_writes_each_plot(run) -> None:
    rep = make_report(run)
    assert {p.name for p in rep.plots} == {"convergence.png", "packets_per_uav.png", "topology.png", "latency.png"}
    assert all(p.stat().st_size > 10_000 for p in rep.plots)
