"""Every scenario default is written once: in its section's dataclass (``schema.settings``).

An empty scenario parses to every section's dataclass defaults; no parser call passes a
default of its own; the docs' field tables and ``spo-des list`` are written from the same
declarations.
"""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import pytest

import spo_des
from spo_des.network.config import NetworkConfig
from spo_des.network.outage_config import OutagesConfig, OutageSourceConfig
from spo_des.scenario import parse_scenario
from spo_des.scenario.fields_doc import FIELD_TABLES, field_tables, fields_listing
from spo_des.scenario.scenario import TopLevel
from spo_des.scenario.sections import (
    CloudConfig,
    ControlConfig,
    DriftConfig,
    EdgeConfig,
    ModelConfig,
    PredictionNoiseConfig,
    ReportConfig,
    TrainSpec,
)
from spo_des.scenario.strategies import DEFAULT_STRATEGIES
from spo_des.schema.settings import SETTING, default_of
from spo_des.strategies.registry import resolve_strategy

ROOT = Path(spo_des.__file__).parent
DOCS = Path(__file__).resolve().parents[1] / "docs"


def parse(document: dict[str, object], tmp_path: Path) -> object:
    return parse_scenario(document, source="x/empty.yaml", base_dir=tmp_path)


def test_an_empty_scenario_is_every_section_s_dataclass_defaults(tmp_path: Path) -> None:
    scenario = parse({"task": "stack_blocks"}, tmp_path)
    sections = {
        "control": ControlConfig,
        "network": NetworkConfig,
        "outages": OutagesConfig,
        "cloud": CloudConfig,
        "model": ModelConfig,
        "edge": EdgeConfig,
        "drift": DriftConfig,
        "report": ReportConfig,
    }
    for name, cls in sections.items():
        assert getattr(scenario, name) == cls(), name
    assert scenario.events == ()
    for name in ("description", "seed", "seeding", "replicates"):
        assert getattr(scenario, name) == default_of(TopLevel, name), name
    assert scenario.name == "empty"  # TopLevel.name's default: the file's stem
    assert [(s.label, s.params) for s in scenario.strategies] == [
        (kind, resolve_strategy(kind).Params()) for kind in DEFAULT_STRATEGIES
    ]


def test_empty_optional_sections_are_their_dataclass_defaults(tmp_path: Path) -> None:
    """Sections that are absent by default, and kinds whose fields have defaults, read as
    their dataclass when written empty (what is required is written, nothing else)."""
    learned = {"kind": "learned", "checkpoint": "nowhere", "train": {}}
    scenario = parse({"task": "stack_blocks", "model": learned}, tmp_path)
    assert scenario.model.train == TrainSpec()
    noisy = {"prediction_noise": {"size": 0.5}}
    scenario = parse({"task": "stack_blocks", "model": noisy}, tmp_path)
    assert scenario.model.prediction_noise == PredictionNoiseConfig(size=0.5)
    periodic = {"kind": "periodic", "period_s": 1.0, "duration_ms": 5.0}
    scenario = parse({"task": "stack_blocks", "outages": {"sources": [periodic]}}, tmp_path)
    assert scenario.outages.sources == (
        OutageSourceConfig("periodic", period_s=1.0, duration_ms=5.0),
    )


#: The methods of ``schema.fields.Fields`` that take a default.
READERS = {"value", "number", "integer", "boolean", "string", "sequence"}
#: The reader by declaration, and the readers themselves: they pass on what they are given.
EXEMPT = {"schema/settings.py", "schema/fields.py"}


def restated_defaults(source: str) -> list[str]:
    """Reader calls in ``source`` that pass a default of their own: anything but None or
    a parameter of the enclosing function (a default handed in from a declaration);
    and ``dict.get`` with a literal default (a layered section's settings)."""
    found: list[str] = []

    def visit(node: ast.AST, params: set[str]) -> None:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            args = node.args
            params = {a.arg for a in [*args.posonlyargs, *args.args, *args.kwonlyargs]}
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
            default = _default_argument(node)
            method = node.func.attr
            if default is not None and method in READERS and not _handed_in(default, params):
                found.append(f"line {node.lineno}: {ast.unparse(node)}")
            if default is not None and method == "get" and _literal(default):
                found.append(f"line {node.lineno}: {ast.unparse(node)}")
        for child in ast.iter_child_nodes(node):
            visit(child, params)

    visit(ast.parse(source), set())
    return found


def _default_argument(call: ast.Call) -> ast.expr | None:
    for keyword in call.keywords:
        if keyword.arg == "default":
            return keyword.value
    return call.args[1] if len(call.args) > 1 else None


def _handed_in(node: ast.expr, params: set[str]) -> bool:
    if isinstance(node, ast.Constant) and node.value is None:
        return True
    if isinstance(node, ast.Starred):
        node = node.value
    while isinstance(node, ast.Attribute):  # spec.default: a declaration handed in
        node = node.value
    return isinstance(node, ast.Name) and node.id in params


def _literal(node: ast.expr) -> bool:
    if isinstance(node, ast.UnaryOp):
        node = node.operand
    if isinstance(node, (ast.Tuple, ast.List)):
        return all(_literal(item) for item in node.elts)
    return isinstance(node, ast.Constant) and node.value is not None


def _parser_modules() -> list[Path]:
    """Every module that reads a scenario section."""
    network = [ROOT / "network" / f"{name}.py" for name in ("config", "outage_config", "netem")]
    folders = [p for folder in ("scenario", "schema") for p in (ROOT / folder).rglob("*.py")]
    return sorted([*folders, *network])


def test_no_parser_call_restates_a_default() -> None:
    offenders = {}
    for path in _parser_modules():
        if str(path.relative_to(ROOT)) in EXEMPT:
            continue
        found = restated_defaults(path.read_text(encoding="utf-8"))
        if found:
            offenders[str(path.relative_to(ROOT))] = found
    assert offenders == {}


@pytest.mark.parametrize(
    "line",
    [
        'fields.integer("max_steps", 600, min=1)',
        'fields.number("rate_hz", CONTROL_RATE_HZ)',
        'fields.string(name="kind", default="oracle")',
        'section.sequence("betas", TrainSpec.betas)',
        'fields.string("kind", self.kind)',
        'fields.value("targets", ["arm"])',
        'settings.get("rto_ms", 200.0)',
        'settings.get("loss_model", "none")',
    ],
)
def test_the_check_finds_a_restated_default(line: str) -> None:
    assert restated_defaults(f"def parse(fields, section, settings):\n    {line}\n") != []


@pytest.mark.parametrize(
    "line",
    [
        'fields.integer("episodes", min=1)',
        'fields.value("epsilon_base", None)',
        "fields.value(name, default)",
        "fields.integer(name, *given, min=1)",
        "fields.number(spec.name, spec.default)",
        'settings.get("jitter_ms", DelayConfig.jitter_ms)',
        'settings.get("samples_file")',
    ],
)
def test_the_check_lets_through_what_restates_nothing(line: str) -> None:
    source = f"def read(fields, name, default, given, settings, spec):\n    {line}\n"
    assert restated_defaults(source) == []


def _section_classes() -> set[type]:
    """Every dataclass a scenario section is made of, nested ones included."""
    found: set[type] = set()
    todo: list[type] = [cls for _, cls in FIELD_TABLES]
    while todo:
        cls = todo.pop()
        if cls in found:
            continue
        found.add(cls)
        for field in dataclasses.fields(cls):
            for candidate in (field.default, *_annotation_types(cls, field.name)):
                kind = candidate if isinstance(candidate, type) else type(candidate)
                if dataclasses.is_dataclass(kind):
                    todo.append(kind)
    return found


def _annotation_types(cls: type, name: str) -> tuple[object, ...]:
    import typing

    hint = typing.get_type_hints(cls)[name]
    return (hint, *typing.get_args(hint))


def test_every_field_of_a_documented_section_is_declared_with_its_meaning() -> None:
    undeclared = []
    for cls in _section_classes():
        for field in dataclasses.fields(cls):
            nested = dataclasses.is_dataclass(field.default)
            spec = field.metadata.get(SETTING, "missing")
            if field.init and not nested and spec is not None and not getattr(spec, "doc", ""):
                undeclared.append(f"{cls.__name__}.{field.name}")
    assert sorted(undeclared) == []


def test_the_docs_field_tables_are_written_from_the_declarations() -> None:
    text = (DOCS / "scenarios.md").read_text(encoding="utf-8")
    for name, table in field_tables().items():
        start, end = f"<!-- fields:{name}:start -->\n", f"\n<!-- fields:{name}:end -->"
        assert start in text, name
        assert text[text.index(start) + len(start) : text.index(end)] == table, name


def test_spo_des_list_shows_every_section_s_fields_with_their_defaults() -> None:
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, "-m", "spo_des.cli", "list"], capture_output=True, text=True, check=True
    ).stdout
    assert fields_listing() in out
    listed = " ".join(out.split())  # the paragraphs are wrapped
    for item in ("max_steps=600", "calibration.epsilon_rule=chi2", "task=(required)"):
        assert item in listed
