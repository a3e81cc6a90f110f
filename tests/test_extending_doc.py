"""docs/extending.md, run as written: its files are written out and its scenarios run.

Every fenced block whose first line is ``# file: <path>`` is written to a fresh folder
exactly as printed; the folder goes on ``sys.path`` and the doc's scenarios run through
the real simulator (small: one replicate, a few seconds of simulated time).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest

import spo_des
from spo_des.scenario import ScenarioError

DOC = Path(__file__).resolve().parents[1] / "docs" / "extending.md"
_BLOCK = re.compile(r"```(\w+)\n# file: (\S+)\n(.*?)```", re.DOTALL)
SMALL = ["replicates=1", "control.time_limit_s=3", "control.max_steps=60"]


def doc_files() -> dict[str, str]:
    """``path → text`` of every file the doc prints (the ``# file:`` line included)."""
    return {path: f"# file: {path}\n{body}" for _, path, body in _BLOCK.findall(DOC.read_text())}


@pytest.fixture
def written(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    for path, text in doc_files().items():
        target = tmp_path / path
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(text)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.chdir(tmp_path)
    yield tmp_path
    for name in [m for m in sys.modules if m == "my_strategies" or m.startswith("my_strategies.")]:
        del sys.modules[name]


def test_the_doc_prints_a_strategy_a_model_and_their_scenarios():
    files = doc_files()
    assert set(files) == {
        "my_strategies/__init__.py",
        "my_strategies/age_limit.py",
        "my_strategies/models.py",
        "age_limit.yaml",
        "kinematic.yaml",
    }
    strategy_lines = len(files["my_strategies/age_limit.py"].splitlines())
    assert 40 <= strategy_lines <= 70  # "about 60 lines"


def test_the_docs_strategy_runs_from_its_scenario_file(written: Path):
    results = spo_des.run("age_limit.yaml", SMALL, jobs=1, out=written / "out")
    episodes = results.episodes
    assert list(episodes["strategy"]) == ["nftc", "aged"]
    aged = episodes[episodes["strategy"] == "aged"].iloc[0]
    assert aged["strategy_kind"] == "my_strategies.age_limit:AgeLimitedChunks"
    assert aged["requests"] > 0 and aged["exec_steps"] > 0
    assert aged["pred_generated"] == aged["pred_executed"] + aged["pred_discarded"]
    assert results.failures == []
    assert set(results.ticks["strategy"]) == {"nftc", "aged"}


def test_the_docs_strategy_gives_the_same_bytes_in_worker_processes(written: Path):
    """Spawned workers import the strategy by its path too; the bytes do not depend on jobs."""
    alone = spo_des.run("age_limit.yaml", SMALL, jobs=1, out=written / "one")
    spread = spo_des.run("age_limit.yaml", SMALL, jobs=2, out=written / "two")
    assert spread.failures == []
    for name in ("episodes.parquet", "ticks.parquet"):
        assert (alone.folder / name).read_bytes() == (spread.folder / name).read_bytes()


def test_the_docs_model_runs_from_its_scenario_file(written: Path):
    results = spo_des.run("kinematic.yaml", SMALL, jobs=1, out=written / "out")
    episodes = results.episodes
    assert list(episodes["strategy"]) == ["nftc", "aged"]
    assert (episodes["requests"] > 0).all()
    assert results.failures == []


def test_the_docs_error_example_is_what_the_loader_says(written: Path):
    text = (written / "age_limit.yaml").read_text().replace("max_age_ms: 120", "max_age_ms: -5")
    (written / "age_limit.yaml").write_text(text)
    with pytest.raises(ScenarioError) as caught:
        spo_des.load_scenario("age_limit.yaml")
    message = "age_limit.yaml:11: strategies.aged.max_age_ms: expected a number ≥ 0, got -5"
    assert str(caught.value) == message
    assert f"(`{message}`)" in " ".join(DOC.read_text().split())
