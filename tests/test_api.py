"""``spo_des.run`` and ``spo_des.load_scenario``: the command line's bytes, from Python."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import yaml

import spo_des
from spo_des.scenario import ScenarioError

ROOT = Path(__file__).resolve().parents[1]
HANDOVER = ROOT / "scenarios" / "handover.yaml"
SMALL = [
    "strategies={nftc: {k: 5}, spo_pipelined: {}}",
    "report.baselines=[nftc]",
    "control.time_limit_s=2",
]


def _digests(folder: Path) -> dict[str, str]:
    return {
        name: hashlib.md5((folder / name).read_bytes()).hexdigest()
        for name in ("episodes.parquet", "ticks.parquet")
    }


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cli") / "run"
    command = [sys.executable, "-m", "spo_des.cli", "run", str(HANDOVER), "--replicates", "2"]
    for item in SMALL:
        command += ["--set", item]
    command += ["--jobs", "1", "--out", str(out), "--no-report"]
    subprocess.run(command, check=True, capture_output=True, cwd=ROOT)
    return out


def test_run_from_a_file_writes_the_command_lines_bytes(cli_run: Path, tmp_path: Path):
    results = spo_des.run(HANDOVER, SMALL, replicates=2, jobs=1, out=tmp_path / "api")
    assert results.folder == tmp_path / "api"
    assert _digests(results.folder) == _digests(cli_run)
    assert (results.folder / "overrides.txt").read_text() == (cli_run / "overrides.txt").read_text()
    episodes = results.episodes
    assert isinstance(episodes, pd.DataFrame)
    assert sorted(zip(episodes["strategy"], episodes["replicate"], strict=True)) == [
        ("nftc", 0), ("nftc", 1), ("spo_pipelined", 0), ("spo_pipelined", 1),
    ]  # fmt: skip
    ticks = results.ticks
    assert len(ticks) == int(episodes["ticks"].sum())
    report = results.report()
    assert (report / "summary.md").is_file()


def test_run_from_a_dict_built_in_python_writes_the_same_bytes(cli_run: Path, tmp_path: Path):
    document = yaml.safe_load(HANDOVER.read_text())
    scenario = spo_des.load_scenario(document, SMALL, replicates=2, base_dir=HANDOVER.parent)
    assert scenario.replicates == 2 and scenario.source == "<python>"
    results = spo_des.run(document, SMALL, replicates=2, jobs=1, out=tmp_path / "dict",
                          base_dir=HANDOVER.parent)  # fmt: skip
    assert _digests(results.folder) == _digests(cli_run)


def test_an_existing_run_is_not_overwritten(cli_run: Path):
    with pytest.raises(FileExistsError, match="already holds a run"):
        spo_des.run(HANDOVER, SMALL, replicates=2, jobs=1, out=cli_run)


def test_a_bad_dict_names_the_field():
    with pytest.raises(ScenarioError) as caught:
        spo_des.load_scenario({"task": "stack_blocks", "replicates": 0})
    assert (caught.value.file, caught.value.path) == ("<python>", "replicates")
    with pytest.raises(ScenarioError) as caught:
        spo_des.load_scenario({"task": "stack_blocks"}, ["network.rtt_ms=-1"])
    assert (caught.value.file, caught.value.path) == ("--set", "network.rtt_ms")
