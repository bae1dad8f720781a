"""The zygote launch path of a swarm (``uavrel swarm up --spawn fork``): agents forked from one
process that imported and built what they all need, instead of one fresh interpreter each.

Why: an exec'd agent spends seconds importing numpy, scipy, OpenCV and Zenoh and building its own
copy of the scene, and then holds private copies of all of it (docs/RUNTIME.md "Spawn modes").
Forked from a process that did it once, an agent starts in milliseconds and shares those pages
copy-on-write with its siblings.

The zygote is the launcher itself, once it has measured every UAV for ``measurements.json``: it
then holds the scenario, the world and the front end, whose read-only parts every agent would
otherwise compute identically (the rendered scene's vector description, facade atlas, terrain and
the ground tiles every UAV's view reaches, painted while measuring; or the synthetic front end's
landmark field and descriptor vocabulary; and the common-view edges, each of which both its UAVs
and their PBM neighbours would match from the same two feature sets, as ``uavrel sim``'s nodes
share them in one process); and each UAV's own measurements of the first period (its ranges,
detections and the features of the view it renders), which the launcher made for
``measurements.json`` and which are a function of the seeded world and that UAV alone, so an agent
reading its own gets exactly what it would measure (``uavrel sim``'s agents read them the same way).
:meth:`Zygote.prepare` imports the agent's entry point
(``agents.uav``, by name: ``uavrel`` never imports ``agents``), :meth:`Zygote.frozen` moves every
object into the permanent generation (``gc.freeze``) so the children's collector never writes to
the shared pages, and :meth:`Zygote.agent` is what a child runs: ``agents.uav.main`` with its own
command line and a :meth:`~uavrel.sensors.suite.SensorSuite.shared` suite. Each agent reads only
its own measurements (a later period's it makes itself), builds its own node and opens its own
Zenoh session, and gets an edge only for feature sets it holds (its own and those it received);
the states and packets equal those of exec'd agents, which measure for themselves, and of
``uavrel sim`` (tests/test_swarm_equivalence.py runs both modes).

The launcher never opens a Zenoh session (ZENOH.md section 3: a child forked after ``zenoh.open``
hangs in its own open); :func:`uavrel.runtime.procs.fork_child` refuses to fork one that has.
"""

from __future__ import annotations

import gc
import importlib
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import yaml

from uavrel.scenario import Scenario, load_scenario, parse_scenario, scenario_to_yaml
from uavrel.sensors.suite import SensorSuite

#: What :meth:`uavrel.runtime.agent.UavAgent.join` may take instead of building it: the scheduler's
#: scenario as YAML (it is used only when the scheduler sends exactly this text), the scenario, and
#: a sensor suite for its world and sensors.
Known = tuple[str, Scenario, SensorSuite]

#: The module and function a forked agent runs (the program ``python -m agents.uav`` runs).
AGENT_ENTRY = ("agents.uav", "main")

#: The spawn modes of ``uavrel swarm up --spawn``.
SPAWN_MODES = ("exec", "fork")


@dataclass(frozen=True)
class Zygote:
    """The launcher's state that its forked agents start from."""

    entry: Callable[..., int]
    scenario_yaml: str
    scenario: Scenario
    suite: SensorSuite

    @classmethod
    def prepare(cls, run_dir: Path, scenario: Scenario, suite: SensorSuite) -> "Zygote":
        """From the run's ``scenario.yaml`` (the scheduler's scenario, as it will send it) and the
        launcher's sensor suite; imports the agent's entry point and builds the front end here."""
        mod = importlib.import_module(AGENT_ENTRY[0])
        text = scenario_to_yaml(load_scenario(run_dir / "scenario.yaml"))
        # what an exec'd agent makes of the scheduler's reply (UavAgent.join), exactly
        parsed = parse_scenario(yaml.safe_load(text), "scenario from the scheduler")
        if parsed != scenario:
            suite = SensorSuite(parsed)     # not the launcher's world: the children share this one's
        suite.front_end                     # noqa: B018  (built here, before any fork)
        return cls(getattr(mod, AGENT_ENTRY[1]), text, parsed, suite)

    def agent(self, argv: list[str]) -> Callable[[], int]:
        """What a forked agent runs: the agent program with ``argv`` (its command-line arguments)."""

        def run() -> int:
            known: Known = (self.scenario_yaml, self.scenario, self.suite.shared(edges=True, own=True))
            return self.entry(argv, known=known)

        return run

    @contextmanager
    def frozen(self) -> Iterator[None]:
        """Fork inside this: every object lives in the permanent generation, which the children's
        collector never scans, so it never writes to (and so copies) the pages they share."""
        gc.collect()
        gc.freeze()
        try:
            yield
        finally:
            gc.unfreeze()
