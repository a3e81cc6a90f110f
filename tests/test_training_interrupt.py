"""A scenario whose checkpoint will be trained says so first, and a training stopped by
Ctrl-C or SIGTERM ends at once and leaves no ``.ckpt.tmp-*`` folder behind.

Real trainings at tiny sizes in a subprocess. Where the run stands when it is signalled
is a condition, not a delay: the collection's two worker processes are up and ignore
Ctrl-C (read from /proc), so the signal lands in the middle of the collection, or, on a
machine fast enough to finish it first, later in the same training; either way the
outcome asserted is the same.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from spo_des.cli import main

TINY = """\
name: tiny_learned
task: stack_blocks
control: {max_steps: 20}
network: {rtt_ms: 60}
model:
  kind: learned
  checkpoint: ckpt
  train: {episodes: EPISODES, max_epochs: 1, betas: [0.5], round_episodes: 1,
          evaluation_episodes: 1, chunk_rounds: 1}
edge: {calibration: {episodes: 1}}
strategies: {blocking: {}, spo: {}}
replicates: 1
"""
PATIENCE_S = 300.0  # a bound no healthy wait comes near: waits are for a condition
needs_proc = pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="reads /proc")


def _scenario(folder: Path, episodes: int) -> Path:
    path = folder / "tiny.yaml"
    path.write_text(TINY.replace("EPISODES", str(episodes)))
    return path


def test_validate_and_run_say_first_that_the_checkpoint_will_be_trained(tmp_path, capsys):
    scenario = _scenario(tmp_path, 2)
    note = (
        f"the checkpoint {tmp_path / 'ckpt'} does not exist yet: it will be trained first,"
        " as model.train says (under a minute on 2 cores, 2-3 times that on a busy machine)"
    )
    assert main(["validate", str(scenario)]) == 0
    assert capsys.readouterr().out.splitlines()[1] == f"{scenario}: {note}"
    run = subprocess.run(
        [sys.executable, "-m", "spo_des.cli", "run", str(scenario), "--out", str(tmp_path / "o"),
         "--jobs", "1", "--no-report"],
        capture_output=True, text=True, timeout=PATIENCE_S,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    lines = run.stderr.splitlines()
    assert lines[0] == f"spo-des: {note}"
    # stderr is a pipe: every bar, the training's nested ones too, is plain lines
    assert "\x1b" not in run.stderr and "\r" not in run.stderr
    assert "collect: 0/2 episodes" in lines and "tiny_learned: 2/2 episodes" in lines
    assert (tmp_path / "ckpt" / "model_card.json").is_file()
    assert main(["validate", str(scenario)]) == 0  # trained: nothing more to say
    assert len(capsys.readouterr().out.splitlines()) == 1


def test_the_estimate_scales_the_measured_recipe():
    """The default ``train:`` section is the recipe measured at about 8 minutes."""
    from spo_des.models.training.commands import RECIPE_MINUTES, training_minutes
    from spo_des.models.training.pipeline import TrainRequest

    recipe = TrainRequest(task="insert_onto_square_peg", out=Path("x"))
    assert training_minutes(recipe) == pytest.approx(RECIPE_MINUTES)
    groceries = TrainRequest(task="put_groceries_in_cupboard", out=Path("x"), max_ticks=2000)
    assert training_minutes(groceries) > 2 * RECIPE_MINUTES  # five times the ticks


def _children(pid: int) -> list[int]:
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(child) for child in path.read_text().split()] if path.exists() else []


def _ignores_ctrl_c(pid: int) -> bool:
    """Whether the process ignores SIGINT (the SigIgn mask of /proc/PID/status)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return False
    mask = next(line.split()[1] for line in status.splitlines() if line.startswith("SigIgn:"))
    return bool(int(mask, 16) & (1 << (signal.SIGINT - 1)))


def _is_worker(pid: int) -> bool:
    """A spawned multiprocessing worker (not the resource tracker) that ignores Ctrl-C."""
    try:
        command = Path(f"/proc/{pid}/cmdline").read_bytes()
    except (FileNotFoundError, ProcessLookupError):
        return False
    return b"spawn_main" in command and _ignores_ctrl_c(pid)


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state != "Z"


def _sigint_default() -> None:
    """SIGINT's default action in the child, whatever the suite inherited (see test_faults)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _stop_mid_collection(tmp_path: Path, signum: int, *, group: bool) -> tuple[int, str, list]:
    """Start a run whose checkpoint is trained with two collection workers; once both
    are up, send ``signum`` (to the group, as Ctrl-C, or to the run alone); (status,
    stderr, the workers)."""
    scenario = _scenario(tmp_path, 16)  # 16 episodes: two collection workers
    command = [sys.executable, "-m", "spo_des.cli", "run", str(scenario), "--out",
               str(tmp_path / "o"), "--jobs", "1", "--no-report"]  # fmt: skip
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                               text=True, start_new_session=True,
                               preexec_fn=_sigint_default)  # fmt: skip
    try:
        deadline = time.monotonic() + PATIENCE_S
        while True:
            workers = [c for c in _children(process.pid) if _is_worker(c)]
            if len(workers) >= 2 and list(tmp_path.glob(".ckpt.tmp-*")):
                break
            assert process.poll() is None, f"the run ended ({process.returncode}) before"
            assert time.monotonic() < deadline, f"no collection workers in {PATIENCE_S} s"
            time.sleep(0.05)
        if group:
            os.killpg(process.pid, signum)
        else:
            process.send_signal(signum)
        _, stderr = process.communicate(timeout=PATIENCE_S)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
        process.wait()
    return process.returncode, stderr, workers


@needs_proc
@pytest.mark.parametrize(("signum", "group", "status"),
                         [(signal.SIGINT, True, 130), (signal.SIGTERM, False, 143)],
                         ids=["ctrl-c", "sigterm"])  # fmt: skip
def test_a_stopped_training_leaves_no_temporary_checkpoint(signum, group, status, tmp_path):
    returncode, stderr, workers = _stop_mid_collection(tmp_path, signum, group=group)
    assert returncode == status, stderr
    assert "spo-des: interrupted" in stderr and "Traceback" not in stderr
    assert list(tmp_path.glob(".ckpt.tmp-*")) == [] and not (tmp_path / "ckpt").exists()
    # The run stopped and reaped its workers (which ignore Ctrl-C) before it exited, not
    # left them to finish their batches.
    assert not any(_alive(pid) for pid in workers)
