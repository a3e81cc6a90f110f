"""The resolved document: a scenario with every default filled in, as plain YAML data.

It is written as ``scenario.yaml`` into each results folder, so a run describes
itself and can be repeated from that file alone: loading it gives a Scenario equal
to the one that ran. File paths in it are absolute for the same reason.
"""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING, Any

from spo_des.scenario.loader import dump_yaml
from spo_des.scenario.overrides import split_path
from spo_des.scenario.strategies import StrategySpec, strategy_document
from spo_des.scenario.sweep import ZIP_KEY, Sweep

if TYPE_CHECKING:
    from spo_des.network.config import NetworkConfig, OutagesConfig
    from spo_des.scenario.events import Event
    from spo_des.scenario.scenario import Scenario
    from spo_des.scenario.sections import CloudConfig, ModelConfig

# An outage source or duration reads only its own kind's fields, so only those are written.
_OUTAGE_SOURCE_FIELDS = {
    "list": ("intervals",),
    "periodic": ("period_s", "duration_ms", "offset_s"),
    "poisson": ("rate_hz", "duration"),
    "markov": ("mean_good_s", "mean_bad_ms"),
    "trace": (),
}
_DURATION_FIELDS = {
    "constant": ("value_ms",),
    "uniform": ("low_ms", "high_ms"),
    "lognormal": ("median_ms", "sigma"),
    "exponential": ("mean_ms",),
}


def plain(value: Any) -> Any:
    """Dataclasses, tuples and paths as the dicts, lists and strings YAML writes."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {key: plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(item) for item in value]
    if isinstance(value, Path):
        return str(value)
    return value


def _without_nulls(value: Any) -> Any:
    """The network parser reads a written null as a missing required value."""
    if isinstance(value, dict):
        return {key: _without_nulls(item) for key, item in value.items() if item is not None}
    return value


def network_document(network: NetworkConfig) -> dict[str, Any]:
    """Both links in full, in the explicit-field form that ``parse_network`` reads."""
    document: dict[str, Any] = _without_nulls(plain(network))
    return document


def outages_document(outages: OutagesConfig) -> dict[str, Any]:
    sources = []
    for source in outages.sources:
        entry: dict[str, Any] = {"kind": source.kind}
        for name in _OUTAGE_SOURCE_FIELDS[source.kind]:
            entry[name] = plain(getattr(source, name))
        if source.kind == "poisson":
            duration = source.duration
            entry["duration"] = {"distribution": duration.distribution} | {
                name: getattr(duration, name) for name in _DURATION_FIELDS[duration.distribution]
            }
        if source.kind == "trace":
            entry["file"] = source.trace_file
        sources.append(entry)
    return {"mode": outages.mode, "sources": sources}


def strategies_document(strategies: tuple[StrategySpec, ...]) -> dict[str, Any]:
    return {spec.label: strategy_document(spec) for spec in strategies}


def sweep_document(sweep: Sweep) -> dict[str, Any]:
    """Grid entries and zip groups in their original order (``zip:`` where the first group was)."""
    document: dict[str, Any] = {}
    for axis in sweep.axes:
        if axis.zipped:
            group = {
                path: [plain(setting[i]) for setting in axis.settings]
                for i, path in enumerate(axis.paths)
            }
            document.setdefault(ZIP_KEY, []).append(group)
        else:
            document[axis.paths[0]] = [plain(setting[0]) for setting in axis.settings]
    return document


def events_document(events: tuple[Event, ...]) -> list[dict[str, Any]]:
    """Each event with its ``kind`` first, as people write them."""
    documents = []
    for event in events:
        fields = plain(event)
        documents.append({"kind": fields.pop("kind"), **fields})
    return documents


def _absolute_files(value: Any, base_dir: Path) -> Any:
    """Make relative ``file`` / ``*_file`` paths absolute, so the section reads from anywhere."""
    if isinstance(value, dict):
        result = {}
        for key, item in value.items():
            is_file = isinstance(key, str) and (key == "file" or key.endswith("_file"))
            if is_file and isinstance(item, str) and not Path(item).expanduser().is_absolute():
                result[key] = str(base_dir / item)
            else:
                result[key] = _absolute_files(item, base_dir)
        return result
    if isinstance(value, list):
        return [_absolute_files(item, base_dir) for item in value]
    return value


def keep_swept_as_written(
    resolved: dict[str, Any], document: dict[str, Any], sweep: Sweep, base_dir: Path
) -> dict[str, Any]:
    """Write the sections a sweep varies as given, not resolved.

    A resolved section can hide what the sweep varies — the full link form outranks the
    ``network.rtt_ms`` shorthand, and the default report baselines depend on which
    strategies exist — so loading the resolved document again would sweep nothing.
    """
    swept = {str(split_path(path)[0]) for axis in sweep.axes for path in axis.paths}
    if "strategies" in swept:
        swept.add("report")
    for section in swept & {"network", "outages", "report"}:
        written = copy.deepcopy(document.get(section))
        resolved[section] = _absolute_files(written, base_dir) if written is not None else {}
    return resolved


def model_document(model: ModelConfig) -> dict[str, Any]:
    """The model section: ``factory`` and ``prediction_noise`` only when set, never where
    the factory was written."""
    document = plain(model)
    document.pop("factory_at", None)
    for optional in ("factory", "prediction_noise"):
        if document.get(optional) is None:
            document.pop(optional, None)
    return document


def cloud_document(cloud: CloudConfig) -> dict[str, Any]:
    """The cloud section with only the service-time source that is used (design.md §2.8):
    no ``service`` without a profile, no cost-model fields with one."""
    document = plain(cloud)
    if cloud.service.samples_file is None:
        del document["service"]
    else:
        for unused in ("base_ms", "per_step_ms", "spread", "batch_cost"):
            del document[unused]
    return document


def resolved_document(scenario: Scenario) -> dict[str, Any]:
    """Every field of the scenario, in the file's order and vocabulary."""
    resolved = {
        "name": scenario.name,
        "description": scenario.description,
        "task": scenario.task,
        "control": plain(scenario.control),
        "physics": plain(scenario.physics),
        "network": network_document(scenario.network),
        "outages": outages_document(scenario.outages),
        "events": events_document(scenario.events),
        "cloud": cloud_document(scenario.cloud),
        "model": model_document(scenario.model),
        "edge": plain(scenario.edge),
        "drift": plain(scenario.drift),
        "strategies": strategies_document(scenario.strategies),
        "seed": scenario.seed,
        "seeding": scenario.seeding,
        "replicates": scenario.replicates,
        "report": plain(scenario.report),
        "sweep": sweep_document(scenario.sweep),
    }
    return keep_swept_as_written(resolved, scenario.document, scenario.sweep, scenario.base_dir)


def dump_scenario(scenario: Scenario) -> str:
    """The resolved document as YAML text, ready to be written beside the results."""
    header = f"# Scenario {scenario.name!r} from {scenario.source}, every default filled in\n"
    return header + dump_yaml(scenario.resolved, sort_keys=False, allow_unicode=True)
