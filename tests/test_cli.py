"""The command line: clear errors with exit status 2, runs that write their folder."""

import subprocess
import sys

import pytest
from helpers import ROOT

BAD = sorted((ROOT / "tests" / "data" / "bad_scenarios").glob("*.yaml"))


def _cli(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "spo_des.cli", *args], capture_output=True,
                          text=True, cwd=cwd)  # fmt: skip


@pytest.mark.parametrize("path", BAD, ids=lambda p: p.stem)
def test_broken_scenario_is_rejected_with_a_one_line_error_and_status_2(path):
    result = _cli("validate", str(path))
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    (line,) = [x for x in result.stderr.splitlines() if x.startswith("spo-des: error:")]
    assert str(path) in line


def test_run_rejects_a_broken_file_before_any_work(tmp_path):
    out = tmp_path / "never"
    result = _cli("run", str(BAD[0]), "--out", str(out))
    assert result.returncode == 2
    assert not out.exists()


def test_bad_override_names_set(tmp_path):
    result = _cli("validate", "scenarios/handover.yaml", "--set", "strategies.spo.k_min=-2")
    assert result.returncode == 2
    assert "--set" in result.stderr and "strategies.spo.k_min" in result.stderr


def test_run_writes_the_results_folder_exactly_at_out(tmp_path):
    out = tmp_path / "run"
    result = _cli("run", "scenarios/handover.yaml", "--out", str(out), "--jobs", "1",
                  "--set", "control.max_steps=5", "--set", "replicates=1",
                  "--set", "strategies={nftc: {}, spo: {}}", "--set", "report.baselines=[nftc]",
                  "--set", "edge.calibration.episodes=1")  # fmt: skip
    assert result.returncode == 0, result.stderr
    for name in ("scenario.yaml", "manifest.json", "episodes.parquet", "ticks.parquet",
                 "report/summary.md"):  # fmt: skip
        assert (out / name).is_file(), name
    assert f"results: {out}" in result.stdout
    again = _cli("run", "scenarios/handover.yaml", "--out", str(out))
    assert again.returncode == 2 and "--resume" in again.stderr


def test_bench_options_reach_the_bench(capsys):
    """`spo-des bench --no-sweep` and friends: every word after `bench` is the bench's."""
    from spo_des.cli import main

    with pytest.raises(SystemExit) as stop:
        main(["-v", "bench", "--no-sweep", "--help"])
    assert stop.value.code == 0
    assert "--only-network" in capsys.readouterr().out
    with pytest.raises(SystemExit) as stop:
        main(["list", "--no-sweep"])  # other commands still refuse what they do not know
    assert stop.value.code == 2
