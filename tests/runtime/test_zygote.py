"""The zygote (uavrel/runtime/zygote.py): what forked agents start from is the scheduler's
scenario and the launcher's read-only sensor parts, with the measurements it made for
measurements.json (each agent reads only its own)."""

from __future__ import annotations

import gc
import os
import sys
from pathlib import Path

from uavrel.experiment import Experiment
from uavrel.rundir import write_inputs
from uavrel.runtime.procs import ProcSpec, Supervisor
from uavrel.runtime.zygote import AGENT_ENTRY, Zygote
from uavrel.scenario import load_scenario, scenario_to_yaml

from test_procs import in_fresh_pytest

ROOT = Path(__file__).resolve().parents[2]
SYNTH = ROOT / "scenarios" / "synthetic-quickstart.yaml"


def _zygote(tmp_path: Path, overrides: list[str] | None = None) -> tuple[Zygote, Experiment]:
    s = load_scenario(SYNTH, overrides or [])
    exp = Experiment(s)
    ms, _ = exp.suite.all_measurements(0)
    write_inputs(tmp_path, s, [(0, 0.0, exp.truth)], ms, exp.suite.camera)
    return Zygote.prepare(tmp_path, s, exp.suite), exp


def test_the_zygote_holds_the_schedulers_scenario_and_the_agent_entry(tmp_path):
    z, exp = _zygote(tmp_path, ["n_uavs=6"])
    # what the scheduler will send (agents/scheduler.py loads RUN/scenario.yaml), byte for byte
    assert z.scenario_yaml == scenario_to_yaml(load_scenario(tmp_path / "scenario.yaml"))
    assert z.scenario == exp.s
    assert z.entry is sys.modules[AGENT_ENTRY[0]].main
    assert z.suite is exp.suite                  # the launcher's own suite: nothing built twice


def test_an_agents_suite_shares_the_read_only_parts_and_measures_for_itself(tmp_path):
    z, exp = _zygote(tmp_path, ["n_uavs=6"])
    mine = z.suite.shared(edges=True)
    assert mine.world is exp.suite.world and mine.front_end is exp.suite.front_end
    assert mine._own_cache == {} and exp.suite._own_cache     # its own measurements: computed again
    assert mine._cv_cache is exp.suite._cv_cache               # the edges: read, as sim's nodes do
    assert z.suite.shared()._cv_cache == {}
    a, b = mine.own(3), exp.suite.own(3)
    assert a is not b and a.ranges == b.ranges and (a.features.descriptors == b.features.descriptors).all()


def test_a_forked_agents_suite_reads_the_launchers_measurements(tmp_path):
    """What the launcher measured for measurements.json is what each UAV measures (the test above):
    a forked agent reads its own instead of rendering and extracting it again."""
    z, exp = _zygote(tmp_path, ["n_uavs=6"])
    mine = z.suite.shared(edges=True, own=True)
    assert mine._own_cache is exp.suite._own_cache and mine.own(3) is exp.suite.own(3)
    fresh = z.suite.shared().own(3)
    assert fresh.ranges == mine.own(3).ranges and fresh.detections == mine.own(3).detections
    assert (fresh.features.descriptors == mine.own(3).features.descriptors).all()
    assert (fresh.features.keypoints_px == mine.own(3).features.keypoints_px).all()


def test_a_forked_agent_gets_its_arguments_and_the_shared_suite(tmp_path, request):
    """The child runs the entry with its own argv and a fresh shared suite; the launcher's heap is
    frozen while it forks and unfrozen after."""
    if in_fresh_pytest(request):
        return
    z, exp = _zygote(tmp_path, ["n_uavs=6"])
    out = tmp_path / "child.txt"

    def entry(argv, known):
        text, scen, suite = known
        out.write_text(f"{argv} {text == z.scenario_yaml} {suite.front_end is z.suite.front_end} "
                       f"{len(suite._own_cache)} {gc.get_freeze_count() > 0} {os.getpid()}")
        return 7

    z = Zygote(entry, z.scenario_yaml, z.scenario, z.suite)
    sup = Supervisor()
    with z.frozen():
        assert gc.get_freeze_count() > 0
        c = sup.start(ProcSpec("uav-003", ("-",)), fork=z.agent(["--uav", "3"]))
    assert gc.get_freeze_count() == 0
    assert sup.wait([c], 30) and c.poll() == 7
    assert out.read_text() == f"['--uav', '3'] True True 6 True {c.pid}"     # the launcher's 6 UAVs' measurements
