"""A scenario: one experiment, read from a YAML file and validated before any work starts.

``load_scenario`` reads the file (keeping each field's line), applies ``--set``
overrides to the raw document, and hands it to ``parse_scenario``, which validates
every section and every sweep point. Any problem is one :class:`ScenarioError`
naming the file, the line and the dotted path of the offending field.
"""

from __future__ import annotations

import copy
import dataclasses
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from spo_des.core.seeding import SEEDINGS
from spo_des.network.config import NetworkConfig, OutagesConfig, parse_network, parse_outages
from spo_des.scenario import resolve
from spo_des.scenario.document import TOP, read_document
from spo_des.scenario.errors import Origins, ScenarioError
from spo_des.scenario.events import Event, parse_events
from spo_des.scenario.overrides import apply_overrides
from spo_des.scenario.sections import (
    CloudConfig,
    ControlConfig,
    DriftConfig,
    EdgeConfig,
    ModelConfig,
    PhysicsConfig,
    ReportConfig,
    moved_substeps,
    parse_cloud,
    parse_control,
    parse_drift,
    parse_edge,
    parse_model,
    parse_physics,
    parse_report,
)
from spo_des.scenario.strategies import StrategySpec, parse_strategies
from spo_des.scenario.sweep import Sweep, SweepPoint, blame, expand, parse_sweep
from spo_des.schema.fields import FieldError, Fields, describe
from spo_des.schema.settings import read_field, setting

TOP_LEVEL_FIELDS = (
    "name", "description", "task", "control", "physics", "network", "outages", "events", "cloud",
    "model", "edge", "drift", "strategies", "seed", "seeding", "replicates", "report", "sweep",
)  # fmt: skip
#: Most replicates of each strategy and point (each is a whole simulated episode).
MAX_REPLICATES = 100_000
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.\-]*$")  # it names the results folder


@dataclass(frozen=True, kw_only=True)
class TopLevel:
    """The fields a scenario has beside its sections, declared once (``schema.settings``);
    they are read into :class:`Scenario`'s own fields."""

    name: str | None = setting(
        None,
        "names the results folder `results/<name>/`; letters, digits, `_ - .`",
        default_doc="the file's stem",
    )
    description: str = setting("", "free text for reports")
    task: str = setting(doc="a key of `spo_des.robot.TASKS` (`stack_blocks`, …)")
    seed: int = setting(0, "root of every random stream (`SeedSequence(seed)`), integer ≥ 0", min=0)
    seeding: str = setting(
        "shared",
        "`shared`: every sweep point replays replicate r's streams (the same scenes, link "
        "delays, outages and drift; design.md §6.3); `per_point`: each point draws its own",
        choices=SEEDINGS,
    )
    replicates: int = setting(
        10, "episodes per strategy and sweep point, ≥ 1", min=1, max=MAX_REPLICATES
    )


@dataclass(frozen=True)
class Scenario:
    """Everything one experiment needs, defaults filled in.

    Two scenarios are equal when they describe the same experiment: where they were
    read from (``source``, ``base_dir``) and their serialised forms do not count.
    """

    name: str
    description: str
    source: str = field(compare=False)
    base_dir: Path = field(compare=False)
    task: str
    control: ControlConfig
    physics: PhysicsConfig
    network: NetworkConfig
    outages: OutagesConfig
    events: tuple[Event, ...]
    cloud: CloudConfig
    model: ModelConfig
    edge: EdgeConfig
    drift: DriftConfig
    strategies: tuple[StrategySpec, ...]
    seed: int
    #: Whether the sweep's points share their streams (design.md §6.3).
    seeding: str
    replicates: int
    report: ReportConfig
    sweep: Sweep
    resolved: dict[str, Any] = field(compare=False, repr=False)
    #: The validated document before defaults (with any overrides); sweeps start from it.
    document: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)

    def points(self) -> list[SweepPoint]:
        """The sweep's points in product order; a scenario without a sweep is one point."""
        if not self.sweep.axes:
            return [SweepPoint(0, "", {}, self)]
        base = {key: value for key, value in self.document.items() if key != "sweep"}
        points = []
        for index, label, values, document in expand(self.sweep, base):
            try:
                scenario = _validate(document, self.source, self.base_dir, Origins(self.source))
            except ScenarioError as error:
                raise blame(self.sweep, error, index, label) from None
            points.append(SweepPoint(index, label, values, scenario))
        self._check_distinct(points)
        return points

    def _check_distinct(self, points: list[SweepPoint]) -> None:
        """Two points that describe the same experiment mean a swept value had no effect
        (e.g. ``network.rtt_ms`` swept while both links set their own delay)."""
        seen: dict[str, SweepPoint] = {}
        for point in points:
            key = repr(point.scenario)
            if key in seen:
                first = seen[key]
                raise ScenarioError(
                    self.source,
                    "sweep",
                    None,
                    f"points {first.index} ({first.label}) and {point.index} ({point.label}) "
                    "describe the same experiment: a swept value has no effect (is the field "
                    "overridden elsewhere, e.g. network.rtt_ms by a link's own delay?)",
                )
            seen[key] = point

    def strategy(self, label: str) -> StrategySpec:
        """The strategy with this label (KeyError if there is none)."""
        for spec in self.strategies:
            if spec.label == label:
                return spec
        raise KeyError(label)


def load_scenario(path: Path, overrides: Sequence[str] = ()) -> Scenario:
    """Read, override and validate a scenario file (every sweep point included)."""
    path = Path(path)
    source = str(path)
    document, lines = read_document(path, source)
    origins = Origins(source, lines)
    if document is None:
        document = {}
    if not isinstance(document, dict):
        raise ScenarioError(
            source, TOP, lines.get(TOP), f"expected a mapping, got {describe(document)}"
        )
    apply_overrides(document, overrides, origins)
    scenario = _validate(document, source, path.resolve().parent, origins)
    scenario.points()
    return scenario


def parse_scenario(
    document: Mapping[str, Any],
    *,
    source: str,
    base_dir: Path,
    overrides: Sequence[str] = (),
) -> Scenario:
    """Validate a scenario document already in memory (errors carry no line numbers).

    ``overrides`` are applied as ``load_scenario`` applies them (errors name ``--set``).
    """
    written = copy.deepcopy(dict(document))
    origins = Origins(source)
    apply_overrides(written, overrides, origins)
    scenario = _validate(written, source, Path(base_dir), origins)
    scenario.points()
    return scenario


def _validate(document: dict[str, Any], source: str, base_dir: Path, origins: Origins) -> Scenario:
    try:
        return _build(document, source, base_dir, origins)
    except FieldError as error:
        raise origins.error(error) from None


def task_registry() -> Mapping[str, type]:
    """The known tasks, imported only when a scenario is validated (PyBullet is heavy)."""
    from spo_des.robot import TASKS

    return TASKS


def _parse_task(fields: Fields) -> tuple[str, tuple[str, ...]]:
    """The task's name and the targets a push may hit: the arm and the task's movable objects."""
    tasks = task_registry()
    task = fields.string("task", choices=tuple(tasks))
    objects = getattr(tasks[task], "objects", ())
    return task, ("arm", *(obj.name for obj in objects if obj.movable))


def _check_top_level(fields: Fields) -> None:
    """Unknown top-level keys first: a misspelt `task` should not read as a missing one."""
    for key in fields.raw:
        if key not in TOP_LEVEL_FIELDS:
            raise FieldError(key, f"unknown field (known fields: {', '.join(TOP_LEVEL_FIELDS)})")


def _header(fields: Fields, source: str) -> tuple[str, str]:
    written = fields.optional_string("name")
    name = Path(source).stem if written is None else written
    if fields.has("name") and not _NAME.match(name):
        raise FieldError("name", "expected letters, digits, '_', '-' or '.' (it names a folder)")
    return name, read_field(TopLevel, fields, "description")


def _build(document: dict[str, Any], source: str, base_dir: Path, origins: Origins) -> Scenario:
    document = moved_substeps(document)
    top = Fields(document, "")
    _check_top_level(top)
    name, description = _header(top, source)
    task, push_targets = _parse_task(top)
    control = parse_control(top.mapping("control"))
    physics = parse_physics(top.mapping("physics"))
    network = parse_network(top.mapping("network"), base_dir=base_dir)
    outages = parse_outages(top.mapping("outages"), base_dir=base_dir)
    events = parse_events(top, push_targets)
    cloud = parse_cloud(top.mapping("cloud"), base_dir)
    model = parse_model(top.mapping("model"), base_dir)
    if model.factory is not None:
        at = origins.find("model.factory")
        model = dataclasses.replace(model, factory_at=(at.file, at.line))
    edge = parse_edge(top.mapping("edge"))
    drift = parse_drift(top.mapping("drift"), push_targets)
    strategies = parse_strategies(top)
    seed = read_field(TopLevel, top, "seed")
    seeding = read_field(TopLevel, top, "seeding")
    replicates = read_field(TopLevel, top, "replicates")
    report = parse_report(top.mapping("report"), tuple(spec.label for spec in strategies))
    sweep = parse_sweep(top.mapping("sweep"), origins)
    top.finish()
    scenario = Scenario(
        name, description, source, base_dir, task, control, physics, network, outages, events,
        cloud, model, edge, drift, strategies, seed, seeding, replicates, report, sweep, {},
        document,
    )  # fmt: skip
    return dataclasses.replace(scenario, resolved=resolve.resolved_document(scenario))
