"""The 2023 paper's section VI experiments on its scenarios: Tables I-III, Figs. 9, 12, 13 and 14.

:func:`run_paper` loads ``scenarios/paper-<N>.yaml`` for every size and seed, runs the
configurations the experiment needs (or reads them from the result cache,
:mod:`uavrel.paper.cache`), and returns a markdown section with our figures (mean ± std over the
seeds) beside the paper's; :func:`write_outputs` writes it (and a figure's PNG) to a folder and
:func:`update_docs` puts it into docs/RESULTS.md, replacing that experiment's section only.
"""

from __future__ import annotations

import json
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import uavrel
from uavrel.paper import sweep_tables, tables
from uavrel.paper.cache import PACKAGE_DIR, ResultCache, source_hash
from uavrel.paper.runs import GRAPHS, TABLE2_CONFIGS, EventFn, PaperError, execute, load_scenarios, plan
from uavrel.paper.sweeps import FIG13_CONFIGS, SWEEP_CONFIGS, configs_for, execute_rows, load_row_scenarios, plan_rows

__all__ = ["EXPERIMENTS", "PaperError", "PaperResult", "command_line", "run_paper", "update_docs", "write_outputs"]

REPO_DIR = PACKAGE_DIR.parent
SCENARIO_DIR = REPO_DIR / "scenarios"
DEFAULT_SEEDS = (1, 2, 3, 4)


@dataclass(frozen=True)
class PaperExperiment:
    name: str
    title: str
    configs: tuple[str, ...]
    default_sizes: tuple[int, ...]
    figure: bool


EXPERIMENTS: dict[str, PaperExperiment] = {e.name: e for e in (
    PaperExperiment("table1", "Table I: local graphs (edges per UAV by type, build time)", (GRAPHS,),
                    (10, 20, 100), False),
    PaperExperiment("table2", "Table II: accuracy and iteration time", TABLE2_CONFIGS, (5, 10, 20, 100), False),
    PaperExperiment("fig9", "Fig. 9: error against time per scheme", TABLE2_CONFIGS, (20,), True),
    PaperExperiment("fig12", "Fig. 12: iteration packets per UAV against swarm size", TABLE2_CONFIGS,
                    (5, 10, 20, 100), True),
    PaperExperiment("table3", "Table III: robustness, one measurement type absent (PBM + RIPPLE)", SWEEP_CONFIGS,
                    (10,), True),
    PaperExperiment("fig13", "Fig. 13: edges and error as a Brownian swarm thins over time (NBM and PBM + RIPPLE)",
                    FIG13_CONFIGS, (20,), True),
    PaperExperiment("fig14", "Fig. 14: error and convergence against the number of GNSS-initialised UAVs",
                    SWEEP_CONFIGS, (20,), True),
)}
#: Experiments whose rows are scenario variants (uavrel/paper/sweeps.py).
SWEEPS = ("table3", "fig13", "fig14")
# The 2018 paper's experiments (uavrel.paper.jsac18, their own runner): listed here for the
# results document's section order; run_paper refuses them.
from uavrel.paper import jsac18 as _jsac18  # noqa: E402

EXPERIMENTS.update({n: PaperExperiment(n, t, (), (), png) for n, (t, _k, png) in _jsac18.EXPERIMENTS.items()})


@dataclass
class PaperResult:
    experiment: str
    sizes: list[int]
    seeds: list[int]
    overrides: list[str]
    markdown: str                  # the section: heading, command, table(s), notes
    runs: int                      # runs the experiment needed
    cached: int                    # of them read from the cache
    results: dict = field(repr=False, default_factory=dict)
    figure: Path | None = None     # where the PNG goes (fig9, fig12)

    @property
    def command(self) -> str:
        return command_line(self.experiment, self.sizes, self.seeds, self.overrides)


def command_line(experiment: str, sizes: list[int], seeds: list[int], overrides: list[str] = ()) -> str:  # noqa: B006
    sets = "".join(f" --set {o}" for o in overrides)
    return (f"uavrel paper {experiment} --sizes {' '.join(map(str, sizes))} "
            f"--seeds {' '.join(map(str, seeds))}{sets}")


def check_inputs(experiment: str, sizes: list[int] | None, seeds: list[int] | None) -> tuple[PaperExperiment, list[int], list[int]]:
    if experiment not in EXPERIMENTS or experiment in _jsac18.EXPERIMENTS:
        raise PaperError(f"unknown experiment {experiment!r}; choose from "
                         f"{', '.join(e for e in EXPERIMENTS if e not in _jsac18.EXPERIMENTS)} "
                         "(the 2018 paper's jsac18-* run through uavrel.paper.jsac18.run)")
    exp = EXPERIMENTS[experiment]
    sizes = list(exp.default_sizes if not sizes else sizes)
    seeds = list(DEFAULT_SEEDS if not seeds else seeds)
    for what, vals in (("--sizes", sizes), ("--seeds", seeds)):
        dup = sorted({v for v in vals if vals.count(v) > 1})
        if dup:
            raise PaperError(f"{what}: {' '.join(map(str, dup))} given more than once")
    bad = [n for n in sizes if n < 2]
    if bad:
        raise PaperError(f"--sizes {bad[0]}: a swarm has at least 2 UAVs")
    bad = [s for s in seeds if s < 0]
    if bad:
        raise PaperError(f"--seeds {bad[0]}: seeds are whole numbers >= 0")
    return exp, sizes, seeds


def run_paper(experiment: str, sizes: list[int] | None = None, seeds: list[int] | None = None,
              overrides: list[str] = (), out: Path = Path("runs/paper"),  # noqa: B006
              scenario_dir: Path = SCENARIO_DIR, events: EventFn | None = None) -> PaperResult:
    """Run (or read from ``out/cache``) what ``experiment`` needs and build its markdown section.
    Raises :class:`PaperError` / ScenarioError for bad input before any run starts."""
    exp, sizes, seeds = check_inputs(experiment, sizes, seeds)
    overrides = list(overrides)
    cache = ResultCache(out)
    if experiment in SWEEPS:
        rows = load_row_scenarios(experiment, scenario_dir, sizes, seeds, overrides)
        specs = plan_rows(rows, configs_for(experiment))
        results = execute_rows(specs, rows, cache, events)
        scenarios = {(n, sd): s for (n, sd, _), s in rows.items()}
    else:
        scenarios = load_scenarios(scenario_dir, sizes, seeds, overrides)
        specs = plan(scenarios, exp.configs)
        results = execute(specs, scenarios, cache, events)
    png = Path(out) / f"{experiment}.png" if exp.figure else None
    if png is not None:
        png.parent.mkdir(parents=True, exist_ok=True)
    if experiment == "table1":
        body = tables.table1(results, sizes, seeds)
    elif experiment == "table2":
        body = tables.table2(results, sizes, seeds)
    elif experiment == "fig9":
        body = tables.fig9(results, sizes, seeds, png)
    elif experiment == "table3":
        body = sweep_tables.table3(results, sizes, seeds, png)
    elif experiment == "fig13":
        body = sweep_tables.fig13(results, sizes, seeds, png)
    elif experiment == "fig14":
        body = sweep_tables.fig14(results, sizes, seeds, png)
    else:
        body = tables.fig12(results, sizes, seeds, png)
    clock = sorted({s.time.compute for s in scenarios.values()})
    pm = "mean ± sample std over the seeds" if len(seeds) > 1 else "one seed, no spread"
    meta = (f"Ours: {pm}; virtual times on the {'/'.join(clock)} compute clock; scenarios "
            f"`scenarios/paper-{{{','.join(map(str, sizes))}}}.yaml`; uavrel {uavrel.__version__}, "
            f"source {source_hash()[:12]}.")
    md = (f"## {exp.title}\n\n```\n{command_line(experiment, sizes, seeds, overrides)}\n```\n\n{meta}\n\n"
          f"{body}\n")
    return PaperResult(experiment, sizes, seeds, overrides, md, len(specs), cache.hits, results, png)


def write_outputs(res: PaperResult, out: Path) -> list[Path]:
    """``out/<experiment>.md`` and ``out/<experiment>.json`` (the per-run figures the table used;
    the PNG of a figure is already written by :func:`run_paper`)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    md = out / f"{res.experiment}.md"
    md.write_text(res.markdown)
    data = out / f"{res.experiment}.json"
    data.write_text(json.dumps({"command": res.command, "sizes": res.sizes, "seeds": res.seeds,
                                "overrides": res.overrides,
                                "runs": [{"size": n, "seed": sd, "config": c, "result": _slim(r)}
                                         for (n, sd, c), r in sorted(res.results.items())]}, indent=1))
    return [md, data] + ([res.figure] if res.figure is not None and res.figure.exists() else [])


def _slim(r: dict) -> dict:
    """A run's result without the per-UAV states and sync decisions (kept in the cache)."""
    out = {k: v for k, v in r.items() if k not in ("states", "sync", "init_methods", "stop_reasons", "layers")}
    return out


def _markers(experiment: str) -> tuple[str, str]:
    return f"<!-- uavrel paper {experiment}: begin -->", f"<!-- uavrel paper {experiment}: end -->"


DOCS_HEADER = ("# Results\n\nThe 2023 paper's section VI experiments as `uavrel paper` computes them on "
               "`scenarios/paper-*.yaml`, beside the paper's published figures. Each section is written by "
               "`uavrel paper ... --write-docs` with the command shown in it; rerunning that command "
               "replaces that section only.\n")


def update_docs(res: PaperResult, path: Path) -> Path:
    """Write or replace this experiment's section of the results document (sections in the order
    the order of EXPERIMENTS when new)."""
    path = Path(path)
    text = path.read_text() if path.exists() else DOCS_HEADER
    begin, end = _markers(res.experiment)
    body = res.markdown.rstrip()
    if res.figure is not None and Path(res.figure).exists():
        # the document shows the figure it describes: a copy beside it, committed with it
        dest = path.parent / Path(res.figure).name
        dest.parent.mkdir(parents=True, exist_ok=True)
        if Path(res.figure).resolve() != dest.resolve():
            shutil.copyfile(res.figure, dest)
        body += f"\n\n![{res.experiment}]({dest.name})"
    section = f"{begin}\n{body}\n{end}"
    pat = re.compile(re.escape(begin) + r".*?" + re.escape(end), re.S)
    if pat.search(text):
        text = pat.sub(lambda _m: section, text)
    else:
        order = list(EXPERIMENTS)
        later = [e for e in order[order.index(res.experiment) + 1:] if _markers(e)[0] in text]
        if later:
            at = text.index(_markers(later[0])[0])
            text = text[:at] + section + "\n\n" + text[at:]
        else:
            text = text.rstrip() + "\n\n" + section + "\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path
