"""Paper experiments whose rows are variants of one scenario: Table III (a measurement type absent),
Fig. 13 (Brownian motion over periods, NBM and PBM) and Fig. 14 (k UAVs with GNSS).

A row is a name and the scenario overrides that make it (:data:`TABLE3_ROWS`,
:func:`fig14_rows`). Every (size, seed, row) is one :class:`~uavrel.experiment.Experiment` on
``scenarios/paper-<N>.yaml`` with the row's overrides after the user's, running the paper's
method (PBM + RIPPLE) and the centralized baseline on identical measurements. Results are keyed
``(size, seed, "<row>/<config>")`` and cached like every paper run
(:mod:`uavrel.paper.cache`: the key hashes the row's resolved scenario, so a row is rerun only
when its inputs change).
"""

from __future__ import annotations

from pathlib import Path

from uavrel.experiment import Config, Experiment
from uavrel.paper.cache import ResultCache, key_inputs
from uavrel.paper.runs import EventFn, PaperError, RunSpec, scenario_path
from uavrel.scenario import Scenario, load_scenario, scenario_to_yaml

#: The configurations each row runs: the paper's method and the centralized reference.
SWEEP_CONFIGS = ("centralized", "ripple-pbm")

#: Table III rows (section VI-D): the full sensor set, then each measurement type absent in two
#: readings -- the sensor off (``enabled: false``: nothing measured, so LTI cannot use it and,
#: without UWB, no common view has a scale) and the edge type left out of every factor graph
#: while the sensors still measure it (``estimation.drop_edges``; the paper's "measurement edge
#: absent").
TABLE3_ROWS: dict[str, tuple[str, ...]] = {
    "full": (),
    "no_uwb": ("sensors.uwb.enabled=false",),
    "no_detection": ("sensors.detection.enabled=false",),
    "no_common_view": ("sensors.common_view.enabled=false",),
    "no_distance_edges": ("estimation.drop_edges=[distance]",),
    "no_detection_edges": ("estimation.drop_edges=[detection]",),
    "no_common_view_edges": ("estimation.drop_edges=[common_view]",),
}

#: Fig. 13 (section VI-E): every UAV takes a zero-mean Gaussian step each period. The paper gives the
#: step as "zero mean, t variance" and neither the step's size nor the number of steps; the choice
#: here (stated in the command's output): a 1 s period, so the x axis is time in seconds as in the
#: paper's Fig. 13e, a 5 m std per axis per step, so that after 20 steps two UAVs have moved apart by
#: about 5 * sqrt(2 * 20) = 32 m per axis (55 m in 3-D), more than twice the 25 m lattice spacing and
#: beyond the 50 m detection range -- the network thins visibly within the run, as Figs. 13a-c show.
#: Applied before the user's ``--set``, so ``--set motion.periods=3`` reduces it.
FIG13_MOTION: tuple[str, ...] = ("motion.model=brownian", "motion.sigma_m=5", "motion.yaw_sigma_deg=0",
                                 "motion.period_s=1", "motion.periods=20")
#: Fig. 13e compares the two local-graph models under RIPPLE; each period's row holds its centralized.
FIG13_CONFIGS = ("ripple-nbm", "ripple-pbm")

#: Fig. 14's GNSS counts k (those below the swarm size are run).
FIG14_KS = (0, 1, 2, 4, 6, 8, 10, 15, 19)


def fig14_ks(size: int) -> list[int]:
    return [k for k in FIG14_KS if k <= size - 1]


def fig14_rows(size: int) -> dict[str, tuple[str, ...]]:
    """k GNSS UAVs as initial values (the paper, ``gnss<k>``) and, for k >= 1, also as priors
    (beyond the paper, ``gnss<k>+prior``); k = 0 is the same run in both readings."""
    rows: dict[str, tuple[str, ...]] = {}
    for k in fig14_ks(size):
        rows[f"gnss{k}"] = (f"sensors.gnss.n_uavs={k}",)
    for k in fig14_ks(size):
        if k:
            rows[f"gnss{k}+prior"] = (f"sensors.gnss.n_uavs={k}", "sensors.gnss.prior=true")
    return rows


def rows_for(experiment: str, size: int) -> dict[str, tuple[str, ...]]:
    if experiment == "fig13":
        return {"brownian": ()}
    return TABLE3_ROWS if experiment == "table3" else fig14_rows(size)


def configs_for(experiment: str) -> tuple[str, ...]:
    return FIG13_CONFIGS if experiment == "fig13" else SWEEP_CONFIGS


def base_overrides(experiment: str) -> tuple[str, ...]:
    """The experiment's own settings, applied before the user's overrides (which may change them)."""
    return FIG13_MOTION if experiment == "fig13" else ()


def load_row_scenarios(experiment: str, scenario_dir: Path, sizes: list[int], seeds: list[int],
                       overrides: list[str]) -> dict[tuple[int, int, str], Scenario]:
    """Every (size, seed, row) scenario, loaded (and so validated) before any run starts."""
    for n in sizes:
        if not scenario_path(scenario_dir, n).is_file():
            raise PaperError(f"--sizes {n}: no scenario file {scenario_path(scenario_dir, n)}")
    base = base_overrides(experiment)
    return {(n, sd, row): load_scenario(scenario_path(scenario_dir, n), [*base, *overrides, *ov, f"seed={sd}"])
            for n in sizes for row, ov in rows_for(experiment, n).items() for sd in seeds}


def plan_rows(scenarios: dict[tuple[int, int, str], Scenario], configs: tuple[str, ...] = SWEEP_CONFIGS) -> list[RunSpec]:
    return [RunSpec(n, sd, f"{row}/{c}", scenario_to_yaml(s)) for (n, sd, row), s in scenarios.items()
            for c in configs]


def execute_rows(specs: list[RunSpec], scenarios: dict[tuple[int, int, str], Scenario], cache: ResultCache,
                 events: EventFn | None = None) -> dict[tuple[int, int, str], dict]:
    """Every spec's result, from the cache where its key is there, else run (and cached); one
    Experiment per (size, seed, row), so its configurations share measurements."""
    def emit(event: str, info: dict) -> None:
        if events is not None:
            events(event, info)

    results: dict[tuple[int, int, str], dict] = {}
    todo: dict[tuple[int, int, str], list[RunSpec]] = {}
    for sp in specs:
        hit = cache.get(sp.key)
        if hit is None:
            todo.setdefault((sp.size, sp.seed, sp.config.split("/", 1)[0]), []).append(sp)
        else:
            results[sp.size, sp.seed, sp.config] = hit
    emit("plan", {"total": len(specs), "cached": len(specs) - sum(len(g) for g in todo.values())})
    for (n, sd, row), group in todo.items():
        label = {"name": ""}

        def phase(name: str, d: dict) -> None:
            emit("phase", {**d, "label": label["name"], "config": name})

        exp = Experiment(scenarios[n, sd, row], progress=phase)
        for sp in group:
            label["name"] = f"paper-{n} seed {sd} {sp.config}"
            emit("start", {"label": label["name"]})
            scheme, _, model = sp.config.split("/", 1)[1].partition("-")
            _, res = exp.run(Config(scheme, model or "pbm"))
            cache.put(sp.key, {**key_inputs(sp.scenario_yaml, sp.config), "size": n, "seed": sd}, res)
            results[n, sd, sp.config] = res
            emit("done", {"label": label["name"]})
    return results
