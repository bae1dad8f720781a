"""GNSS fixes (uavrel/sensors/gnss.py): which UAVs, their noise, their use as initial values and
as priors, and the scenario's checks."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from uavrel import cli
from uavrel.experiment import Config, Experiment
from uavrel.graph.problem import compile_problem
from uavrel.scenario import ScenarioError, load_scenario, parse_scenario
from uavrel.schemes.assembly import centralized_problem
from uavrel.sensors.gnss import gnss_uavs
from uavrel.sensors.suite import SensorSuite
from uavrel.sim import InProcessExecutor
from swarm_helpers import SCENARIOS

SYNTH = SCENARIOS / "synthetic-quickstart.yaml"
SMALL = ["n_uavs=6", "estimation.max_rounds=10"]


def test_gnss_config_is_checked(monkeypatch, capsys) -> None:
    assert parse_scenario({}).sensors.gnss.sigma_m == pytest.approx(np.sqrt(0.1))     # the paper: variance 0.1
    with pytest.raises(ScenarioError, match=r"gnss.n_uavs must be at most n_uavs - 1 = 9"):
        parse_scenario({"n_uavs": 10, "sensors": {"gnss": {"n_uavs": 10}}})
    with pytest.raises(ScenarioError, match=r"sensors.gnss.sigma_m"):
        parse_scenario({"sensors": {"gnss": {"n_uavs": 2, "sigma_m": 0}}})
    with pytest.raises(ScenarioError, match=r"sensors.gnss.n_uavs"):
        parse_scenario({"sensors": {"gnss": {"n_uavs": -1}}})
    with pytest.raises(ScenarioError, match=r"dgs baseline has no local graph"):
        parse_scenario({"estimation": {"scheme": "dgs"}, "sensors": {"gnss": {"n_uavs": 2, "prior": True}}})
    monkeypatch.setattr(sys, "argv", ["uavrel", "sim", str(SYNTH), "--set", "sensors.gnss.n_uavs=10", "-q"])
    with pytest.raises(SystemExit) as exc:
        cli.main()
    err = capsys.readouterr().err.strip().splitlines()
    assert exc.value.code == 2 and len(err) == 1 and "sensors.gnss.n_uavs must be at most" in err[0]


def test_the_gnss_uavs_are_a_seeded_nested_choice_without_uav_1() -> None:
    cfgs = [parse_scenario({"n_uavs": 20, "sensors": {"gnss": {"n_uavs": k}}}).sensors.gnss for k in range(20)]
    sets = [set(gnss_uavs(c, 3, 20)) for c in cfgs]
    assert [len(x) for x in sets] == list(range(20))
    assert all(a < b for a, b in zip(sets, sets[1:]))                     # nested in k
    assert 1 not in sets[-1] and sets[-1] == set(range(2, 21))
    assert gnss_uavs(cfgs[5], 3, 20) == gnss_uavs(cfgs[5], 3, 20) != gnss_uavs(cfgs[5], 4, 20)


def test_a_fix_is_the_truth_in_uav_1s_frame_plus_the_configured_noise() -> None:
    s = load_scenario(SYNTH, ["sensors.gnss.n_uavs=9", "sensors.gnss.sigma_m=0.5"])
    suite = SensorSuite(s)
    err = []
    for period in range(30):
        truth = suite.world.poses_uav1(period)
        for i in suite.gnss_uavs:
            err.append(np.asarray(suite.gnss(i, period).t_m) - truth[i].t)
    err = np.array(err)
    assert abs(err.std() - 0.5) < 0.05 and np.all(np.abs(err.mean(axis=0)) < 0.1)
    assert suite.gnss(1) is None and suite.own(suite.gnss_uavs[0]).gnss == suite.gnss(suite.gnss_uavs[0])


def test_gnss_as_initial_values_places_each_gnss_uav_at_its_fix() -> None:
    s = load_scenario(SYNTH, [*SMALL, "sensors.gnss.n_uavs=3"])
    ex = InProcessExecutor(s)
    ex.run_lti()
    g = ex.suite.gnss_uavs
    assert len(g) == 3
    for i in g:
        assert ex.nodes[i].pose is not None
        assert np.allclose(ex.nodes[i].init_pose.t, ex.suite.gnss(i).t_m)   # announced in its Init_cmd
    base = InProcessExecutor(load_scenario(SYNTH, SMALL))
    base.run_lti()
    assert not any(np.allclose(base.nodes[i].pose.t, ex.suite.gnss(i).t_m) for i in g)
    # initial values only: the centralized problem has no GNSS factor
    p, _ = centralized_problem(s, ex.suite, set(ex.suite.world.ids))
    assert p.positions == ()


def test_gnss_priors_pull_the_estimate_to_accurate_fixes_and_are_labelled() -> None:
    sets = [*SMALL, "sensors.gnss.n_uavs=5", "sensors.gnss.sigma_m=0.005"]
    plain = Experiment(load_scenario(SYNTH, sets))
    prior = Experiment(load_scenario(SYNTH, [*sets, "sensors.gnss.prior=true"]))
    p, _ = centralized_problem(prior.s, prior.suite, set(prior.suite.world.ids))
    assert {q.i for q in p.positions} == set(prior.suite.gnss_uavs)
    assert "position" in {b.name for b in compile_problem(p).blocks}
    _, a = plain.run(Config("ripple", "pbm"))
    _, b = prior.run(Config("ripple", "pbm"))
    _, c = prior.run(Config("centralized", "pbm"))
    assert a["sensors"]["gnss"]["use"] == "initial values" and b["sensors"]["gnss"]["use"] == "initial values + priors"
    # 5 mm fixes on every UAV but UAV 1: as priors they hold the estimate near the truth
    assert b["rmse_all"]["rmse_t_m"] < 0.05 and c["rmse_all"]["rmse_t_m"] < 0.05
    assert b["rmse_all"]["rmse_t_m"] < a["rmse_all"]["rmse_t_m"]
