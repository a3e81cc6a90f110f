"""Strategies and models named by import path or entry point; parameters from Params classes.

Errors name the file and line of the field, as every scenario error does. User code is
real code written to a temporary package; entry points are real distribution metadata
on ``sys.path``.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import spo_des
from spo_des.scenario import ScenarioError, load_scenario
from spo_des.strategies import NotAStrategy, resolve_strategy
from spo_des.strategies.frozen_prefix import FrozenPrefixParams
from spo_des.strategies.registry import parameter_table

DOCS = Path(__file__).resolve().parents[1] / "docs"

PACKAGE = {
    "ext_pkg/__init__.py": "",
    "ext_pkg/strategies.py": """
        from dataclasses import dataclass

        from spo_des import Decision, RequestSpec, Strategy, param
        from spo_des.strategies.cached import FixedChunk


        @dataclass(frozen=True)
        class GainParams:
            k: int = param(4, "actions per request", min=1, max=100)


        class Fixed(FixedChunk):
            kind = "ext_fixed"
            Params = GainParams


        class Unfinished(Strategy):
            kind = "unfinished"

            def horizon(self):
                return 1


        class NotOne:
            pass
    """,
    "ext_pkg/models.py": """
        class Still:
            def act(self, states):
                return states[:, :8] * 0.0


        def wrong_types(task, scenario):
            return Still(), "not a world model"


        def not_a_pair(task, scenario):
            return Still()
    """,
}


@pytest.fixture
def package(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    for path, text in PACKAGE.items():
        (tmp_path / path).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / path).write_text(textwrap.dedent(text))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.chdir(tmp_path)
    yield tmp_path
    for name in [m for m in sys.modules if m.split(".")[0] in ("ext_pkg",)]:
        del sys.modules[name]


def _scenario_file(folder: Path, body: str) -> Path:
    path = folder / "ext.yaml"
    path.write_text(textwrap.dedent(body).lstrip())
    return path


def _error(path: Path) -> ScenarioError:
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path)
    return caught.value


@pytest.mark.parametrize(
    ("written", "message"),
    [
        (
            "no_such_pkg.mod:Thing",
            "'no_such_pkg.mod:Thing': module 'no_such_pkg' was not found"
            " (is it installed or on sys.path?)",
        ),
        ("ext_pkg.strategies:Missing", "'ext_pkg.strategies:Missing': module"
         " 'ext_pkg.strategies' has no 'Missing'"),
        (
            "ext_pkg.strategies:NotOne",
            "'ext_pkg.strategies:NotOne' is the class ext_pkg.strategies.NotOne,"
            " not a subclass of spo_des.Strategy",
        ),
        (
            "ext_pkg.strategies:Unfinished",
            "'ext_pkg.strategies:Unfinished' does not implement decide",
        ),
    ],
)  # fmt: skip
def test_a_bad_strategy_path_names_the_file_and_line(package: Path, written: str, message: str):
    path = _scenario_file(
        package,
        f"""
        task: stack_blocks
        strategies:
          nftc: {{}}
          mine:
            strategy: "{written}"
        """,
    )
    error = _error(path)
    assert (error.file, error.line, error.path) == (str(path), 5, "strategies.mine.strategy")
    assert error.message == message


def test_a_strategy_by_import_path_reads_its_params_class(package: Path):
    path = _scenario_file(
        package,
        """
        task: stack_blocks
        strategies:
          mine: {strategy: "ext_pkg.strategies:Fixed", k: 7}
        """,
    )
    assert load_scenario(path).strategy("mine").values() == {"k": 7}
    bad = _scenario_file(package, path.read_text().replace("k: 7", "k: 700"))
    error = _error(bad)
    assert (error.line, error.path) == (3, "strategies.mine.k")
    assert error.message == "expected an integer ≤ 100, got 700"


def test_a_model_factory_that_is_not_found_names_its_line(package: Path):
    path = _scenario_file(
        package,
        """
        task: stack_blocks
        model:
          kind: python
          factory: "ext_pkg.models:nowhere"
        """,
    )
    error = _error(path)
    assert (error.line, error.path) == (4, "model.factory")
    assert error.message == "'ext_pkg.models:nowhere': module 'ext_pkg.models' has no 'nowhere'"


@pytest.mark.parametrize(
    ("factory", "message"),
    [
        (
            "ext_pkg.models:wrong_types",
            "'ext_pkg.models:wrong_types' returned str 'not a world model' as its"
            " WorldModel: it has no step() method",
        ),
        (
            "ext_pkg.models:not_a_pair",
            "'ext_pkg.models:not_a_pair' returned an instance of ext_pkg.models.Still;"
            " expected a (policy, world_model) tuple",
        ),
    ],
)
def test_a_model_factory_returning_the_wrong_types_fails_the_run_at_its_line(
    package: Path, factory: str, message: str
):
    path = _scenario_file(
        package,
        f"""
        task: stack_blocks
        model:
          kind: python
          factory: "{factory}"
        strategies:
          nftc: {{}}
        replicates: 1
        """,
    )
    with pytest.raises(ScenarioError) as caught:
        spo_des.run(path, jobs=1, out=package / "out")
    error = caught.value
    assert (error.file, error.line, error.path) == (str(path), 4, "model.factory")
    assert error.message == message
    assert not (package / "out" / "episodes.parquet").exists()


def test_only_a_python_model_has_a_factory(package: Path):
    path = _scenario_file(
        package,
        """
        task: stack_blocks
        model:
          factory: "ext_pkg.models:wrong_types"
        """,
    )
    error = _error(path)
    assert (error.line, error.path) == (3, "model.factory")
    assert error.message == "only a model of kind python has a factory"


def test_entry_points_register_strategies_by_name(package: Path):
    info = package / "ext_pkg-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: ext-pkg\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        "[spo_des.strategies]\next_fixed = ext_pkg.strategies:Fixed\n"
        "[spo_des.models]\next_wrong = ext_pkg.models:wrong_types\n"
    )
    from ext_pkg.strategies import Fixed

    assert resolve_strategy("ext_fixed") is Fixed
    path = _scenario_file(
        package,
        """
        task: stack_blocks
        model: {kind: python, factory: ext_wrong}
        strategies:
          short: {strategy: ext_fixed, k: 2}
        """,
    )
    scenario = load_scenario(path)
    assert (scenario.strategy("short").kind, scenario.model.factory) == ("ext_fixed", "ext_wrong")
    with pytest.raises(NotAStrategy, match=r"registered under the 'spo_des\.strategies'"):
        resolve_strategy("ext_missing")


def test_frozen_prefix_s_defaults_to_half_of_k_in_the_class_and_the_reader(tmp_path: Path):
    assert FrozenPrefixParams().s == 15
    assert FrozenPrefixParams(k=3).s == 1
    path = tmp_path / "fp.yaml"
    path.write_text("task: stack_blocks\nstrategies:\n  frozen_prefix_blend: {k: 7}\n")
    assert load_scenario(path).strategy("frozen_prefix_blend").values() == {
        "k": 7,
        "s": 3,
        "d": "auto",
        "delay_window": 10,
    }


def test_the_docs_parameter_table_is_generated_from_the_params_classes():
    text = (DOCS / "strategies.md").read_text()
    start, end = "<!-- parameter-table:start -->\n", "\n<!-- parameter-table:end -->"
    assert text[text.index(start) + len(start) : text.index(end)] == parameter_table()


def test_spo_des_list_shows_every_kind_with_its_parameters():
    out = subprocess.run(
        [sys.executable, "-m", "spo_des.cli", "list"], capture_output=True, text=True, check=True
    ).stdout
    assert "  spo                 k_min=2, k_max=10, beta=1, first_horizon=k_min_plus_beta\n" in out
    assert "  frozen_prefix_blend k=30, s=k // 2, d=auto, delay_window=10\n" in out
