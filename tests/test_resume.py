"""``--resume`` finishes the folder's own run: its scenario and its ``--set`` overrides.

A run with overrides is stopped by Ctrl-C mid-sweep (its next episodes hang through the
documented fault hook, so where it stands is set by the episodes named, never by
timing); the command it prints then finishes it to the bytes of an uninterrupted run.
A resume under other overrides or an edited file is one line, exit 2, nothing written.
"""

from __future__ import annotations

import contextlib
import os
import re
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import ROOT

from spo_des.cli import main
from spo_des.scenario import load_scenario
from spo_des.study.faults import FAIL_EPISODE_ENV, KILL_EPISODE_ENV, STALL_EPISODE_ENV
from spo_des.study.resume import first_difference
from spo_des.study.run import run_scenario

SCENARIO_YAML = """\
name: resume
task: stack_blocks
control: {max_steps: 30}
network: {rtt_ms: 60, jitter_ms: 5}
edge: {calibration: {episodes: 1}}
strategies: {blocking: {}, spo: {k_min: 2, k_max: 6, beta: 1}}
replicates: 1
"""
#: The run's overrides: 3 replicates of each strategy (6 episodes), shorter episodes.
OVERRIDES = ["control.max_steps=12", "replicates=3"]
SET_WORDS = [word for o in OVERRIDES for word in ("--set", o)]
KEY_ORDER = [f"p000-{s}-r{r:03d}" for s in ("blocking", "spo") for r in range(3)]
RESULTS = ("episodes.parquet", "ticks.parquet")
PATIENCE_S = 240.0  # a bound no healthy wait comes near: waits are for a condition


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("scenario") / "resume.yaml"
    path.write_text(SCENARIO_YAML)
    return path


@pytest.fixture(scope="module")
def reference(scenario_file, tmp_path_factory) -> dict[str, bytes]:
    """The run with the overrides, uninterrupted, in this process."""
    out = tmp_path_factory.mktemp("reference")
    summary = run_scenario(load_scenario(scenario_file, OVERRIDES), out, jobs=1, report=False)
    assert (summary.ran, summary.failures) == (len(KEY_ORDER), [])
    return {name: (out / name).read_bytes() for name in RESULTS}


def _environ(extra: dict[str, str] | None = None) -> dict[str, str]:
    hooks = (FAIL_EPISODE_ENV, KILL_EPISODE_ENV, STALL_EPISODE_ENV)
    return {k: v for k, v in os.environ.items() if k not in hooks} | (extra or {})


def _committed(out: Path) -> list[str]:
    return sorted(p.name.removesuffix(".ticks.parquet") for p in out.glob("parts/*.ticks.parquet"))


def _sigint_default() -> None:
    """SIGINT's default action in the child, whatever the suite inherited (a background
    shell's children ignore it; a terminal's Ctrl-C, which the test stands for, does not)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _interrupt(scenario_file: Path, out: Path) -> str:
    """Start the run with its overrides, two workers; once its first episode is committed
    (the next two hang, one per worker) send Ctrl-C to its group; its stderr."""
    command = [sys.executable, "-m", "spo_des.cli", "run", str(scenario_file), "--out", str(out),
               "--jobs", "2", "--no-report", *SET_WORDS]  # fmt: skip
    stall = _environ({STALL_EPISODE_ENV: ",".join(KEY_ORDER[1:3])})
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                               text=True, env=stall, start_new_session=True,
                               preexec_fn=_sigint_default)  # fmt: skip
    try:
        deadline = time.monotonic() + PATIENCE_S
        while not _committed(out):
            assert process.poll() is None, f"the run ended ({process.returncode}) mid-sweep"
            assert time.monotonic() < deadline, f"no episode committed in {PATIENCE_S} s"
            time.sleep(0.05)
        assert _committed(out) == KEY_ORDER[:1]  # and no more can come: the rest hang
        os.killpg(process.pid, signal.SIGINT)
        _, stderr = process.communicate(timeout=PATIENCE_S)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
        process.wait()
    assert process.returncode == 130, stderr
    return stderr


def test_the_printed_command_resumes_an_interrupted_run_to_the_uninterrupted_bytes(
    scenario_file, reference, tmp_path
):
    out = tmp_path / "run"
    stderr = _interrupt(scenario_file, out)
    printed = re.search(r"continue with `([^`]*)`", stderr)
    assert printed is not None, stderr
    words = shlex.split(printed.group(1))
    assert words[:2] == ["spo-des", "run"] and "--resume" in words
    recorded = {name: (out / name).read_text() for name in ("overrides.txt", "scenario.yaml")}
    assert recorded["overrides.txt"] == "".join(f"{o}\n" for o in OVERRIDES)
    resumed = subprocess.run([sys.executable, "-m", "spo_des.cli", *words[1:]],
                             capture_output=True, text=True, env=_environ(),
                             timeout=PATIENCE_S)  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr
    assert {name: (out / name).read_bytes() for name in RESULTS} == reference
    # The folder still describes one experiment: the run's overrides and scenario.
    assert {name: (out / name).read_text() for name in recorded} == recorded


@pytest.fixture(scope="module")
def finished(scenario_file, tmp_path_factory) -> Path:
    """A finished run folder with the overrides (no report)."""
    out = tmp_path_factory.mktemp("finished") / "run"
    assert main(["run", str(scenario_file), "--out", str(out), "--jobs", "1", "--no-report",
                 *SET_WORDS]) == 0  # fmt: skip
    return out


def _snapshot(folder: Path) -> dict[str, tuple[int, bytes]]:
    return {
        str(p.relative_to(folder)): (p.stat().st_mtime_ns, p.read_bytes())
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def _refused(argv: list[str], capsys) -> str:
    """``main(argv)`` exits 2 with one line on stderr, which is returned."""
    capsys.readouterr()
    assert main(argv) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1, lines
    return lines[0]


def test_a_resume_under_other_overrides_is_refused_and_writes_nothing(
    scenario_file, finished, capsys
):
    before = _snapshot(finished)
    line = _refused(["run", str(scenario_file), "--out", str(finished), "--resume",
                     "--set", "replicates=3"], capsys)  # fmt: skip
    assert line == (
        f"spo-des: error: cannot resume {finished}: its run was started with"
        " --set control.max_steps=12 --set replicates=3, not --set replicates=3"
        " (leave --set out to resume with the run's own)"
    )
    assert _snapshot(finished) == before


def test_a_resume_of_an_edited_file_names_the_field_and_writes_nothing(
    scenario_file, finished, tmp_path, capsys
):
    edited = tmp_path / "resume.yaml"
    edited.write_text(SCENARIO_YAML.replace("rtt_ms: 60", "rtt_ms: 80"))
    before = _snapshot(finished)
    line = _refused(["run", str(edited), "--out", str(finished), "--resume"], capsys)
    assert line.startswith(f"spo-des: error: cannot resume {finished}: {edited} gives network.")
    assert "where the run's scenario.yaml has" in line
    assert _snapshot(finished) == before
    handover = str(ROOT / "scenarios" / "handover.yaml")
    other = _refused(["run", handover, "--out", str(finished), "--resume", *SET_WORDS], capsys)
    assert "gives name = handover, where the run's scenario.yaml has resume" in other
    assert _snapshot(finished) == before


def test_a_resume_without_set_runs_under_the_folders_overrides(scenario_file, finished, capsys):
    """Nothing is left to run; the folder keeps its overrides and resolved scenario."""
    recorded = {name: (finished / name).read_text() for name in ("overrides.txt", "scenario.yaml")}
    assert main(["run", str(scenario_file), "--out", str(finished), "--resume", "--no-report",
                 "--jobs", "1"]) == 0  # fmt: skip
    assert {name: (finished / name).read_text() for name in recorded} == recorded
    capsys.readouterr()


def test_first_difference_names_the_first_field_that_differs():
    assert first_difference({"a": {"b": [1, 2]}}, {"a": {"b": [1, 2]}}) is None
    assert first_difference({"a": {"b": [1, 2]}}, {"a": {"b": [1, 3]}}) == ("a.b[1]", "2", "3")
    assert first_difference({"a": 1}, {"a": 1, "c": {"d": 2}}) == ("c", "absent", "{d: 2}")
    assert first_difference({"a": [1]}, {"a": [1, 2]}) == ("a", "[1]", "[1, 2]")
    assert first_difference({"a": 1}, {"a": 1.0}) == ("a", "1", "1.0")
