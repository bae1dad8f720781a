"""One experiment on one set of measurements: schemes and models side by side.

This is the library call behind ``uavrel sim``: it builds the sensors once, runs LTI
and the requested schemes on identical measurements, solves the centralized baseline
for reference (so every distributed summary carries its distance to it), analyses
observability, and writes one run directory per configuration.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from uavrel.clock import wall_time_s
from uavrel.coverage import explain_undetermined
from uavrel.graph.problem import compile_problem
from uavrel.lie import Pose
from uavrel.net.link import air_time_ms
from uavrel.observability import Observability, analyse
from uavrel.rundir import write_inputs, write_summary, write_traces
from uavrel.scenario import Scenario
from uavrel.sensors.suite import SensorSuite
from uavrel.schemes.variants import ALL_SCHEMES_VARIANTS, BASELINE_VARIANTS, VARIANTS, with_variant
from uavrel.runtime.record import RunRecord
from uavrel.schemes.assembly import centralized_problem, online_periods
from uavrel.periods import period_results, truth_periods
from uavrel.sim import InProcessExecutor
from uavrel.summary import build_summary, per_round

log = logging.getLogger(__name__)

SCHEMES = ("centralized", "sequential", "parallel", "ripple")
MODELS = ("nbm", "pbm")
#: The Table II baselines (schemes/baseline_node.py): no NBM/PBM model; run once each in a comparison.
BASELINES = ("dgs", "asapp")


@dataclass(frozen=True)
class Config:
    scheme: str
    model: str
    variant: str | None = None

    @property
    def name(self) -> str:
        if self.scheme == "centralized":
            return "centralized"
        if self.scheme in BASELINES:
            return "-".join(x for x in (self.scheme, self.variant) if x)
        return "-".join(x for x in (self.scheme, self.model, self.variant) if x)


def compare_configs(variants: bool = False) -> list[Config]:
    """The paper's schemes and models and the two Table II baselines (DGS, ASAPP); with ``variants``
    also the variants beyond the paper (PBM; :mod:`uavrel.schemes.variants`): every variant on RIPPLE,
    :data:`~uavrel.schemes.variants.ALL_SCHEMES_VARIANTS` on every scheme, and each baseline's own."""
    out = [Config("centralized", "pbm")] + [Config(s, m) for s in SCHEMES[1:] for m in MODELS]
    out += [Config(b, "pbm") for b in BASELINES]
    if variants:
        out += [Config("ripple", "pbm", v) for v in VARIANTS if v not in BASELINE_VARIANTS]
        out += [Config(b, "pbm", v) for v, b in BASELINE_VARIANTS.items()]
        out += [Config(s, "pbm", v) for v in ALL_SCHEMES_VARIANTS for s in SCHEMES[1:] if s != "ripple"]
    return out


def radio_cost(nbytes: dict, bitrate_bps: float) -> dict:
    """Air time per UAV of what it sent, by phase (ms): the init figure is its Init_cmd's share of
    LTI's virtual time (one TDMA slot each), the iteration figure that of the iterations."""
    return {"bitrate_bps": bitrate_bps,
            "init_air_ms_per_uav_mean": air_time_ms(nbytes["init_per_uav_mean"], bitrate_bps),
            "iteration_air_ms_per_uav_mean": air_time_ms(nbytes["iteration_per_uav_mean"], bitrate_bps)}


def sensor_use(s: Scenario, suite: SensorSuite) -> dict:
    """Which measurement types a run had and how its GNSS fixes were used (a summary's ``sensors``):
    per type its ``enabled`` flag and dropout rate; GNSS: the UAVs with a fix, its noise, and
    ``use`` -- "initial values" (the paper's section VI-F) or "initial values + priors"."""
    se = s.sensors
    out: dict = {k: {"enabled": c.enabled, "dropout": c.dropout}
                 for k, c in (("uwb", se.uwb), ("detection", se.detection), ("common_view", se.common_view))}
    g = se.gnss
    out["gnss"] = {"n_uavs": g.n_uavs, "uavs": list(suite.gnss_uavs), "sigma_m": g.sigma_m,
                   "use": "none" if not g.n_uavs else ("initial values + priors" if g.prior else "initial values")}
    return out


def step_over_bound(ratios: dict[int, float], n_uavs: int) -> dict:
    """ASAPP's constant step against the bound its convergence theorem needs (step < 1 / L, L the
    UAV's Lipschitz bound): on how many UAVs it is exceeded, and by how much (one line for the run
    rather than one per UAV)."""
    r = sorted(ratios.values())
    return {"uavs": len(r), "of": n_uavs, "min_ratio": r[0], "max_ratio": r[-1],
            "uav_max": max(ratios, key=lambda i: (ratios[i], -i))}


class Experiment:
    """Runs configurations of one scenario on identical measurements."""

    def __init__(self, scenario: Scenario, progress: Callable[[str, dict], None] | None = None) -> None:
        self.s = scenario
        self.suite = SensorSuite(scenario)
        self.truth = self.suite.world.poses_uav1(0)
        self.progress = progress
        self._central: RunRecord | None = None
        self._obs: Observability | None = None

    def centralized(self) -> RunRecord:
        if self._central is None:
            t0 = wall_time_s()
            ex = InProcessExecutor(self.s, self.suite, scheme="centralized",
                                   progress=self._cb("centralized"))
            rec = ex.run()
            rec.wall_s = wall_time_s() - t0
            self._central = rec
            # Which nodes the measurements determine is a property of the measurements and the
            # geometry, so it is analysed at the true poses (an emulator knows them), not at a
            # solution that may sit in a local minimum.
            p, _ = centralized_problem(self.s, self.suite, set(rec.states))
            self._obs = analyse(compile_problem(p), p.free, {i: self.truth[i] for i in rec.states})
        return self._central

    def observability(self) -> Observability:
        self.centralized()
        assert self._obs is not None
        return self._obs

    def _cb(self, name: str):
        if self.progress is None:
            return None
        return lambda d: self.progress(name, d)

    def run(self, cfg: Config) -> tuple[RunRecord, dict]:
        central = self.centralized()
        if cfg.scheme == "centralized":
            rec = central
        else:
            t0 = wall_time_s()
            ex = InProcessExecutor(with_variant(self.s, cfg.variant), self.suite, scheme=cfg.scheme,
                                   model=cfg.model, progress=self._cb(cfg.name))
            rec = ex.run()
            rec.wall_s = wall_time_s() - t0
        return rec, self.summarise(cfg, rec, central.states)

    def summarise(self, cfg: Config, rec: RunRecord, central: dict[int, Pose] | None, executor: str = "sim") -> dict:
        if online_periods(self.s, cfg.scheme) > 1:
            return self._summarise_periods(cfg, rec, executor)
        obs = self.observability()
        # RMSEs "over the determined nodes": determined by the measurements and estimated (LTI's
        # last-resort guesses keep their guess in every scheme and are counted in rmse_all only)
        determined = [i for i in obs.determined(sorted(rec.states)) if i not in self.centralized().guesses]
        summary = build_summary(
            scheme=cfg.scheme, model=cfg.model, variant=cfg.variant, n_uavs=self.s.n_uavs, seed=self.s.seed,
            converged=rec.converged, events=rec.events, states=rec.states, lti_states=rec.lti_states,
            truth=self.truth, determined=determined, edges=rec.edges, virtual_ms=rec.virtual_ms,
            lti_virtual_ms=rec.lti_virtual_ms, wall_s=rec.wall_s, observability=obs.to_dict(),
            layers=rec.layers, init_methods=rec.init_methods, stop_reasons=rec.stop_reasons,
            centralized=None if cfg.scheme == "centralized" else central, executor=executor, sync=rec.sync,
            well_determined=obs.well_determined(determined), compute_clock=self.s.time.compute,
            time_accounting=self.s.time.accounting,
        )
        summary["radio"] = radio_cost(summary["bytes"], self.s.network.bitrate_bps)
        summary["sensors"] = sensor_use(self.s, self.suite)
        if rec.step_ratios:
            summary["asapp_step_over_bound"] = step_over_bound(rec.step_ratios, self.s.n_uavs)
        # every UAV outside the determined set, with the measurement it lacks (uavrel/coverage.py)
        ms, _ = self.suite.all_measurements(0)
        summary["undetermined"] = explain_undetermined(
            ms, range(1, self.s.n_uavs + 1), determined, obs, init_methods=rec.init_methods,
            estimated=set(rec.states), guesses=self.centralized().guesses)
        return summary

    def _summarise_periods(self, cfg: Config, rec: RunRecord, executor: str) -> dict:
        """An online run (motion.periods > 1): the top-level figures are the last period's (its
        states, truth, determined UAVs and centralized solution; packets, bytes and virtual times
        are the whole run's), and ``periods`` has one row per period (uavrel/periods.py)."""
        results = period_results(with_variant(self.s, cfg.variant), self.suite, rec)
        last = results[-1]
        summary = build_summary(
            scheme=cfg.scheme, model=cfg.model, variant=cfg.variant, n_uavs=self.s.n_uavs, seed=self.s.seed,
            converged=rec.converged, events=rec.events, states=last.states, lti_states=last.lti_states,
            truth=last.truth, determined=last.determined, edges=rec.edges, virtual_ms=rec.virtual_ms,
            lti_virtual_ms=rec.lti_virtual_ms, wall_s=rec.wall_s, observability=last.obs.to_dict(),
            layers=rec.layers, init_methods=rec.init_methods, stop_reasons=rec.stop_reasons,
            centralized=last.central, executor=executor, sync=rec.sync,
            well_determined=last.obs.well_determined(last.determined), compute_clock=self.s.time.compute,
            time_accounting="physical",
        )
        # the rounds of the last period alone (every period's iterations count from 1)
        summary["per_round"] = per_round(last.events, last.truth, last.lti_states, last.determined)
        summary["rounds"] = last.row["rounds"]
        summary["radio"] = radio_cost(summary["bytes"], self.s.network.bitrate_bps)
        if rec.step_ratios:
            summary["asapp_step_over_bound"] = step_over_bound(rec.step_ratios, self.s.n_uavs)
        ms, _ = self.suite.all_measurements(last.row["period"])
        summary["undetermined"] = explain_undetermined(
            ms, range(1, self.s.n_uavs + 1), last.determined, last.obs, init_methods=rec.init_methods,
            estimated=set(last.states), guesses=last.guesses)
        summary["periods"] = [r.row for r in results]
        return summary

    def truth_periods(self) -> list:
        """Truth of every period the scenario estimates, for truth.json."""
        return truth_periods(self.suite, self.s, self.s.motion.periods)

    def write(self, run: Path, rec: RunRecord, summary: dict) -> None:
        ms, _ = self.suite.all_measurements(0)
        s = with_variant(self.s, summary.get("variant"))     # the scenario as this run resolved it
        write_inputs(run, s, self.truth_periods(), ms, self.suite.camera)
        write_traces(run, rec.traces)
        write_summary(run, summary)
