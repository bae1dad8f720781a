"""The runs behind the paper experiments: which ones, and running them (or reading them from the cache).

Two kinds of run, both on one scenario and seed:

* a configuration of :class:`~uavrel.experiment.Experiment` (``centralized``, ``parallel-pbm``,
  ``sequential-pbm``, ``ripple-pbm``): the summary dict ``uavrel sim --compare`` writes for it;
* ``graphs`` (Table I): LTI under NBM and under PBM, then every node's local graph -- its mean
  edge counts by type and the time a node spends building it (see :func:`local_graphs`).

Every run of one scenario and seed shares one :class:`~uavrel.experiment.Experiment`, so the
schemes see identical measurements, as in ``uavrel sim --compare``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from uavrel.experiment import Config, Experiment
from uavrel.paper.cache import ResultCache, cache_key, key_inputs
from uavrel.scenario import Scenario, load_scenario, scenario_to_yaml
from uavrel.sensors.suite import SensorSuite
from uavrel.sim import InProcessExecutor
from uavrel.workmeter import compute_clock

#: The configurations the paper experiments run (Table II's methods that uavrel has).
TABLE2_CONFIGS = ("centralized", "parallel-pbm", "sequential-pbm", "ripple-pbm", "dgs", "asapp")
GRAPHS = "graphs"
EDGE_TYPES = ("distance", "detection", "common_view")

#: (event, info): "plan" {total, cached}, "start" {label}, "phase" {label, **executor progress},
#: "done" {label, cached}.
EventFn = Callable[[str, dict], None]


class PaperError(ValueError):
    """Input the paper experiments cannot run on (one line)."""


@dataclass(frozen=True)
class RunSpec:
    size: int
    seed: int
    config: str
    scenario_yaml: str

    @property
    def key(self) -> str:
        return cache_key(self.scenario_yaml, self.config)

    @property
    def label(self) -> str:
        return f"paper-{self.size} seed {self.seed} {self.config}"


def scenario_path(scenario_dir: Path, size: int) -> Path:
    return Path(scenario_dir) / f"paper-{size}.yaml"


def load_scenarios(scenario_dir: Path, sizes: list[int], seeds: list[int],
                   overrides: list[str] = ()) -> dict[tuple[int, int], Scenario]:  # noqa: B006
    """Every (size, seed) scenario, loaded before any run starts (a typo costs no half a table).
    Raises :class:`PaperError` for a size without a scenario file, ScenarioError for a bad one."""
    have = sorted(int(p.stem.split("-", 1)[1]) for p in Path(scenario_dir).glob("paper-*.yaml")
                  if p.stem.split("-", 1)[1].isdigit())
    for n in sizes:
        if not scenario_path(scenario_dir, n).is_file():
            raise PaperError(f"--sizes {n}: no scenario file {scenario_path(scenario_dir, n)} "
                             f"(sizes with one: {', '.join(map(str, have)) or 'none'})")
    return {(n, sd): load_scenario(scenario_path(scenario_dir, n), [*overrides, f"seed={sd}"])
            for n in sizes for sd in seeds}


def plan(scenarios: dict[tuple[int, int], Scenario], configs: tuple[str, ...]) -> list[RunSpec]:
    return [RunSpec(n, sd, c, scenario_to_yaml(s)) for (n, sd), s in scenarios.items() for c in configs]


def local_graphs(s: Scenario, suite: SensorSuite, model: str, progress: Callable[[dict], None] | None = None) -> dict:
    """Table I for one model: LTI, then each node's local graph as the schemes build it.

    ``edges``: mean edges per UAV by type over the nodes that have a graph (what a run summary's
    ``edges`` holds). ``build_ms``: per UAV, the compute (the scenario's clock, ``time.compute``,
    times ``time.compute_scale``) of turning the measurements it has into local-graph edges: the
    common-view matching and verification of its own edges as its neighbours' Init_cmds arrive,
    and, at the end of LTI, the edges among its neighbours (PBM) and the edge selection.
    """
    clock = compute_clock(s.time.compute)
    scale = 1e3 * s.time.compute_scale
    ex = InProcessExecutor(s, suite, scheme="parallel", model=model, progress=progress)
    spent: dict[int, float] = dict.fromkeys(ex.nodes, 0.0)

    def timed(i: int, fn):
        def cv(*args, **kwargs):
            t0 = clock()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[i] += clock() - t0
        return cv

    for i, n in ex.nodes.items():
        n.neighbourhood.cv_fn = timed(i, n.neighbourhood.cv_fn)
    ex.run_lti()
    counts: list[dict[str, int]] = []
    build_ms: list[float] = []
    for i, n in ex.nodes.items():
        before = spent[i]
        t0 = clock()
        n.close_lti()
        dt = clock() - t0 - (spent[i] - before)        # the common-view calls in it are in spent[i]
        if n.graph is None:
            continue
        counts.append(n.graph.edge_counts())
        build_ms.append((spent[i] + dt) * scale)
    k = max(len(counts), 1)
    return {"model": model, "n_graphs": len(counts),
            "edges": {t: sum(c.get(t, 0) for c in counts) / k for t in EDGE_TYPES},
            "build_ms_mean": sum(build_ms) / k, "build_ms_max": max(build_ms, default=0.0),
            "compute_clock": s.time.compute}


def execute(specs: list[RunSpec], scenarios: dict[tuple[int, int], Scenario], cache: ResultCache,
            events: EventFn | None = None) -> dict[tuple[int, int, str], dict]:
    """Every spec's result, from the cache where its key is there, else run (and cached)."""
    def emit(event: str, info: dict) -> None:
        if events is not None:
            events(event, info)

    results: dict[tuple[int, int, str], dict] = {}
    todo: list[RunSpec] = []
    for sp in specs:
        hit = cache.get(sp.key)
        if hit is None:
            todo.append(sp)
        else:
            results[sp.size, sp.seed, sp.config] = hit
    emit("plan", {"total": len(specs), "cached": len(specs) - len(todo)})
    by_scenario: dict[tuple[int, int], list[RunSpec]] = {}
    for sp in todo:
        by_scenario.setdefault((sp.size, sp.seed), []).append(sp)
    for (n, sd), group in by_scenario.items():
        s = scenarios[n, sd]
        label = {"name": ""}

        def phase(name: str, d: dict) -> None:
            emit("phase", {**d, "label": label["name"], "config": name})

        exp = Experiment(s, progress=phase)
        for sp in group:
            label["name"] = sp.label
            emit("start", {"label": sp.label})
            if sp.config == GRAPHS:
                res = {m: local_graphs(s, exp.suite, m, lambda d, m=m: phase(m, d)) for m in ("nbm", "pbm")}
            else:
                scheme, _, model = sp.config.partition("-")
                _, res = exp.run(Config(scheme, model or "pbm"))
            cache.put(sp.key, {**key_inputs(sp.scenario_yaml, sp.config), "size": n, "seed": sd}, res)
            results[n, sd, sp.config] = res
            emit("done", {"label": sp.label})
    return results
