"""What a run writes to stderr: no PyBullet banner, a bar sized from its first draw, and
plain lines (no carriage returns, no cursor movements) where stderr is no terminal.

Real runs of the command line in a subprocess, with two spawned workers (each imports
PyBullet), stderr on a pipe and on a pseudo-terminal.
"""

from __future__ import annotations

import ast
import errno
import fcntl
import os
import pty
import re
import struct
import subprocess
import sys
import termios

import pytest
from helpers import ROOT

from spo_des.core.progress import EpisodeBar, PlainBar

SRC = ROOT / "src" / "spo_des"
TINY = ["--set", "replicates=1", "--set", "control.max_steps=10",
        "--set", "edge.calibration.episodes=1", "--jobs", "2", "--no-report"]  # fmt: skip
EPISODES = 5  # handover's five strategies, one replicate each


def _imports_pybullet(path) -> bool:
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
        if isinstance(node, ast.ImportFrom) and node.level == 0:
            names = [node.module or ""]
        if any(name == "pybullet" or name.startswith("pybullet.") for name in names):
            return True
    return False


def test_pybullet_is_imported_in_one_place():
    """Every import of pybullet goes through spo_des.robot.bullet, which silences it."""
    importers = sorted(str(p.relative_to(SRC)) for p in SRC.rglob("*.py") if _imports_pybullet(p))
    assert importers == []  # bullet.py itself imports it by name, through importlib
    assert 'importlib.import_module("pybullet")' in (SRC / "robot" / "bullet.py").read_text()


def _command(out) -> list[str]:
    return [sys.executable, "-m", "spo_des.cli", "run", "scenarios/handover.yaml",
            "--out", str(out), *TINY]  # fmt: skip


def test_a_run_on_a_pipe_writes_plain_bar_lines_and_nothing_else(tmp_path):
    run = subprocess.run(_command(tmp_path / "run"), capture_output=True, text=True, cwd=ROOT,
                         timeout=600)  # fmt: skip
    assert run.returncode == 0, run.stderr
    lines = run.stderr.splitlines()
    assert lines[0] == f"handover: 0/{EPISODES} episodes"  # sized from its first line
    assert lines[-1] == f"handover: {EPISODES}/{EPISODES} episodes"
    bar = re.compile(rf"^handover: \d+/{EPISODES} episodes( \(failed=\d+\))?$")
    assert [line for line in lines if not bar.match(line)] == []  # no banner, no warning
    assert "\r" not in run.stderr and "\x1b" not in run.stderr


def _read_all(fd: int) -> bytes:
    chunks = []
    while True:
        try:
            chunk = os.read(fd, 65536)
        except OSError as error:  # EIO: the other side is closed (Linux)
            if error.errno == errno.EIO:
                break
            raise
        if not chunk:
            break
        chunks.append(chunk)
    return b"".join(chunks)


@pytest.mark.skipif(sys.platform != "linux", reason="a pseudo-terminal as Linux has it")
def test_a_run_on_a_terminal_draws_a_sized_bar_from_the_first_frame(tmp_path):
    leader, follower = pty.openpty()
    fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))  # 100 columns
    process = subprocess.Popen(_command(tmp_path / "run"), stdout=subprocess.DEVNULL,
                               stderr=follower, cwd=ROOT)  # fmt: skip
    os.close(follower)
    try:
        text = _read_all(leader).decode("utf-8", "replace")
    finally:
        os.close(leader)
        process.wait(timeout=600)
    assert process.returncode == 0, text
    frames = [frame for frame in re.split(r"[\r\n]+", text) if frame.strip()]
    assert frames, text
    assert all(f"/{EPISODES} [" in frame for frame in frames), frames  # never unsized
    assert "pybullet build time" not in text


def test_the_episode_bar_closes_itself_when_the_last_episode_is_in(capsys):
    """Before the results are joined and the report is written (no later update draws)."""
    bar = EpisodeBar("x")
    for done, failed in ((0, 0), (1, 0), (3, 1)):
        bar.update(done, failed, 3)
    bar.update(3, 1, 3)
    bar.close()
    assert capsys.readouterr().err.splitlines() == [
        "x: 0/3 episodes", "x: 1/3 episodes", "x: 3/3 episodes (failed=1)",
    ]  # fmt: skip


def test_a_plain_bar_writes_a_line_per_tenth_and_its_last_count(capsys):
    bar = PlainBar("fit", 40, "epoch")
    for _ in range(15):  # early stopping at 15 of 40
        bar.update(1)
    bar.close()
    assert capsys.readouterr().err.splitlines() == [
        f"fit: {n}/40 epochs" for n in (0, 4, 8, 12, 15)
    ]


@pytest.mark.skipif(sys.platform != "linux", reason="a pseudo-terminal as Linux has it")
def test_a_terminal_without_a_width_gets_plain_lines():
    """A pseudo-terminal that reports 0 columns (``script`` in a pipeline) would show no
    tqdm bar at all: it is written plain lines, as a pipe is."""
    from spo_des.core.progress import is_terminal

    leader, follower = pty.openpty()
    try:
        with os.fdopen(os.dup(follower), "w") as stream:
            assert not is_terminal(stream)  # a new pty is 0 × 0
            fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 80, 0, 0))
            assert is_terminal(stream)
    finally:
        os.close(leader)
        os.close(follower)
