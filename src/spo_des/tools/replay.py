"""``spo-des replay``: one episode of a run, simulated again and drawn.

An episode is a pure function of its scenario, sweep point, strategy and replicate
(design.md §7.1), so a run stores no frames. The replay plans the run's episodes from
the run folder's resolved ``scenario.yaml`` as the run did (same calibration, same
key), runs the one asked for with an edge world that loads its visual shapes and keeps
its true state after every tick, and checks that the episode's row and ticks are the
run's, byte for byte in value. Only then are the kept states drawn: the world is set to
each (the state vector holds every pose, design.md §4.1) and rendered by PyBullet's CPU
renderer (ER_TINY_RENDERER: no display, no OpenGL), with an overlay of the tick's
trace: simulated time, executed or held, cache depth, K, outage, and a miss marker.

``.gif`` (and ``.mp4`` with the optional ``imageio-ffmpeg``) is written with imageio;
``.png`` is a strip of key frames (evenly spaced, misses first), for a page where a GIF
would be too large.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from numpy.typing import NDArray

from spo_des.core.results import EPISODE_SCHEMA
from spo_des.models.protocols import FloatArray
from spo_des.robot import World
from spo_des.robot.camera import Camera, colour_objects, render_world
from spo_des.study.episode import EpisodeResult, run_episode
from spo_des.study.resources import EpisodeResources

if TYPE_CHECKING:
    from spo_des.scenario.scenario import Scenario

LOG = logging.getLogger(__name__)
Image = NDArray[np.uint8]
FORMATS = (".gif", ".mp4", ".png")
#: Key frames in a ``.png`` strip.
STRIP_FRAMES = 6
#: A side view of the cell (the snapshot's views look past the arm's base): the whole
#: arm and the table in front of it, for every task.
REPLAY_CAMERA = Camera((0.4, 0.0, 0.3), 1.45, 0.0, -20.0)


class ReplayError(Exception):
    """The replay cannot be made: a missing folder or episode, or a result it does not
    reproduce. The message names the file."""


class RecordingWorld(World):
    """A World drawn later: visual shapes loaded, the true state kept after every step.

    Reading the state right after a step is what the edge does next anyway (it
    evaluates the task on it), and the copy is kept until the world changes again, so
    the recording adds no PyBullet call and changes nothing the episode computes.
    """

    def __init__(self, task: Any, **kwargs: Any) -> None:
        self.states: list[FloatArray] = []
        super().__init__(task, visual=True, **kwargs)

    def reset(self, rng: np.random.Generator) -> None:
        super().reset(rng)
        self.states = [self.state()]  # before the first tick

    def step(self) -> None:
        super().step()
        self.states.append(self.state())

    def hold_at_rest(self, action: FloatArray, rest: Any) -> bool:
        """A quiescent hold's tick is recorded too: its state is the one carried over."""
        skipped = super().hold_at_rest(action, rest)
        if skipped:
            self.states.append(self.state())
        return skipped


@dataclass
class Replay:
    """An episode run again: its result, the states after each tick, and its world."""

    key: Any
    scenario: Scenario
    result: EpisodeResult
    states: list[FloatArray]  # [0]: before tick 0; [i + 1]: after tick i
    world: RecordingWorld
    resources: EpisodeResources

    def close(self) -> None:
        self.resources.close()


def plan_run(run_dir: Path) -> dict[str, Any]:
    """The run's episodes by name, planned from its resolved ``scenario.yaml`` as the run
    planned them (calibration included)."""
    from spo_des.scenario import load_scenario
    from spo_des.study.calibrate import Calibrator
    from spo_des.study.runner import plan_jobs

    scenario_file = run_dir / "scenario.yaml"
    if not scenario_file.is_file():
        raise ReplayError(f"{scenario_file}: not found (is {run_dir} a run folder?)")
    scenario = load_scenario(scenario_file)
    return {job.key.name: job for job in plan_jobs(scenario, Calibrator())}


def replay_episode(run_dir: Path, episode: str, jobs: dict[str, Any] | None = None) -> Replay:
    """Run episode ``episode`` (``p000-spo-r000``) of the run in ``run_dir`` again and
    check it against the run's rows; the caller closes the returned replay. ``jobs``:
    the run's plan, when several episodes are replayed."""
    from spo_des.models.runtime.factory import prepare_models

    jobs = plan_run(run_dir) if jobs is None else jobs
    if episode not in jobs:
        names = ", ".join(list(jobs)[:6]) + (", …" if len(jobs) > 6 else "")
        raise ReplayError(
            f"{run_dir / 'scenario.yaml'}: no episode {episode!r} (the run has {names})"
        )
    job = jobs[episode]
    prepare_models(job.scenario)
    resources = EpisodeResources(edge_world_type=RecordingWorld)
    try:
        result = run_episode(job.scenario, job.key, job.tube, resources)
        world = resources.edge_world(job.scenario)
        _check_against_run(run_dir, job.key, result)
    except BaseException:
        resources.close()
        raise
    return Replay(job.key, job.scenario, result, list(world.states), world, resources)


def _check_against_run(run_dir: Path, key: Any, result: EpisodeResult) -> None:
    """The replayed robot 0's row and ticks must be the run's (NaN equal to NaN)."""
    where = [("point", "=", key.point), ("strategy", "=", key.strategy)]
    where += [("replicate", "=", key.replicate), ("robot", "=", 0)]
    episodes_file = run_dir / "episodes.parquet"
    if not episodes_file.is_file():
        raise ReplayError(f"{episodes_file}: not found")
    ran = pq.read_table(episodes_file, filters=where).to_pandas()
    if len(ran) != 1:
        raise ReplayError(f"{episodes_file}: {len(ran)} rows for episode {key.name}, expected 1")
    again = pa.Table.from_pylist([result.row], schema=EPISODE_SCHEMA).to_pandas()
    differ = [c for c in again.columns if not _same(ran[c], again[c])]
    if differ:
        raise ReplayError(
            f"{episodes_file}: episode {key.name} replayed differently in "
            f"{', '.join(differ)} (a different spo-des version, or a lost determinism)"
        )
    ticks_file = run_dir / "ticks.parquet"
    ran_ticks = pq.read_table(ticks_file, filters=where).to_pandas()
    again_ticks = result.ticks.to_pandas()
    if len(ran_ticks) != len(again_ticks) or not all(
        _same(ran_ticks[c], again_ticks[c]) for c in again_ticks.columns
    ):
        raise ReplayError(f"{ticks_file}: the ticks of episode {key.name} replayed differently")


def _same(a: pd.Series, b: pd.Series) -> bool:
    left, right = a.reset_index(drop=True), b.reset_index(drop=True)
    return bool(((left == right) | (left.isna() & right.isna())).all())


@dataclass(frozen=True)
class Look:
    """How frames are drawn: size in pixels, and every ``stride``-th tick."""

    width: int = 320
    height: int = 240
    stride: int = 5


def frame_ticks(ticks: int, stride: int, seconds: float | None, rate_hz: float) -> list[int]:
    """The ticks drawn: every ``stride``-th from 0, the last tick always, within ``seconds``."""
    last = ticks - 1 if seconds is None else min(ticks - 1, math.ceil(seconds * rate_hz) - 1)
    chosen = list(range(0, last + 1, stride))
    if chosen[-1] != last:
        chosen.append(last)
    return chosen


def render_frames(replay: Replay, ticks: Sequence[int], look: Look) -> list[Image]:
    """The world after each of ``ticks``, with its overlay; misses since the previous
    drawn tick are marked, so a stride does not hide one."""
    world = replay.world
    colour_objects(world)  # visual only: the episode is over
    camera = REPLAY_CAMERA
    trace = replay.result.ticks.to_pandas()
    frames, previous = [], -1
    for tick in ticks:
        world.set_state(replay.states[tick + 1])
        image = render_world(world, camera, look.width, look.height)
        span = trace.iloc[previous + 1 : tick + 1]
        frames.append(overlay(image, trace.iloc[tick], bool(span["miss"].any())))
        previous = tick
    return frames


def overlay(image: Image, tick: Any, missed: bool) -> Image:
    """Draw the tick's trace on the frame: time, EXEC or HOLD, cache depth, K, outage,
    and a red frame with MISS when the verifier rejected an entry."""
    from PIL import Image as PILImage
    from PIL import ImageDraw

    picture = PILImage.fromarray(image)
    draw = ImageDraw.Draw(picture)
    font = _font(max(10, image.shape[0] // 20))
    band = max(14, image.shape[0] // 9)
    draw.rectangle((0, 0, image.shape[1], band), fill=(20, 20, 20))
    executed = bool(tick["executed"])
    text = (
        f"t {tick['t_s']:6.2f} s   cache {int(tick['cache_depth']):2d}   K {int(tick['horizon_k'])}"
    )
    draw.text((4, 2), text, fill=(235, 235, 235), font=font)
    state, colour = ("EXEC", (90, 200, 90)) if executed else ("HOLD", (240, 170, 40))
    right = image.shape[1] - 4
    draw.text((right, 2), state, fill=colour, font=font, anchor="ra")
    if bool(tick["outage"]):
        draw.text((right, band + 2), "outage", fill=(240, 170, 40), font=font, anchor="ra")
    if missed:
        width = max(2, image.shape[0] // 60)
        draw.rectangle(
            (0, band, image.shape[1] - 1, image.shape[0] - 1), outline=(220, 40, 40), width=width
        )
        draw.text((6, band + 4), "MISS", fill=(220, 40, 40), font=font)
    return np.asarray(picture)


def _font(size: int) -> Any:
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except (TypeError, OSError):  # a Pillow without FreeType: the fixed bitmap font
        return ImageFont.load_default()


def strip_ticks(trace: pd.DataFrame, ticks: Sequence[int], count: int = STRIP_FRAMES) -> list[int]:
    """Key frames: up to half the strip at misses (spread over the episode's misses),
    the rest evenly spaced over ``ticks``; in time order."""
    misses = [int(t) for t in trace.index[trace["miss"].to_numpy()]]
    if misses:
        picks = np.linspace(0, len(misses) - 1, min(count // 2, len(misses)))
        misses = [misses[round(i)] for i in picks]
    spaced = [ticks[round(i)] for i in np.linspace(0, len(ticks) - 1, count - len(misses))]
    return sorted(set(misses + spaced))


def write_frames(frames: Sequence[Image], out: Path, fps: float) -> None:
    """``.gif`` or ``.mp4`` with imageio, ``.png`` as a strip; temporary name, then rename."""
    import imageio.v3 as iio

    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp{out.suffix}")
    suffix = out.suffix.lower()
    if suffix == ".gif":
        iio.imwrite(tmp, np.stack(frames), duration=round(1000 / fps), loop=0)
    elif suffix == ".mp4":
        try:
            iio.imwrite(tmp, np.stack(frames), fps=fps, codec="libx264", plugin="FFMPEG")
        except (ImportError, ValueError, RuntimeError) as error:
            raise ReplayError(
                f"{out}: writing MP4 needs the imageio-ffmpeg package ({error})"
            ) from error
    else:
        iio.imwrite(tmp, np.concatenate(frames, axis=1), extension=".png")
    tmp.replace(out)


def replay_to_file(
    run_dir: Path,
    episode: str,
    out: Path,
    look: Look | None = None,
    seconds: float | None = None,
    jobs: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Replay ``episode`` of ``run_dir`` into ``out``; returns the episode's row."""
    look = look or Look()
    if out.suffix.lower() not in FORMATS:
        raise ReplayError(f"{out}: expected a file ending in {', '.join(FORMATS)}")
    replay = replay_episode(run_dir, episode, jobs)
    try:
        rate_hz = replay.scenario.control.rate_hz
        ticks = frame_ticks(replay.result.row["ticks"], look.stride, seconds, rate_hz)
        if out.suffix.lower() == ".png":
            ticks = strip_ticks(replay.result.ticks.to_pandas(), ticks)
        frames = render_frames(replay, ticks, look)
        write_frames(frames, out, fps=rate_hz / look.stride)
        return replay.result.row
    finally:
        replay.close()


#: The report's replays: small frames, every 10th tick; an episode that would need more
#: frames than this is shown as a strip of key frames instead of a GIF.
REPORT_LOOK = Look(width=200, height=150, stride=10)
REPORT_MAX_GIF_FRAMES = 60


def write_report_replays(run_dir: Path) -> list[Path]:
    """``report/replays/``: replicate 0 of every strategy at the first sweep point, as
    a GIF (short episodes) or a strip of key frames; the report embeds what it finds."""
    folder = run_dir / "report" / "replays"
    folder.mkdir(parents=True, exist_ok=True)
    for stale in sorted(folder.glob("*.*")):
        stale.unlink()
    jobs = plan_run(run_dir)
    first = min(job.key.point for job in jobs.values())
    written = []
    for name, job in jobs.items():
        if job.key.point != first or job.key.replicate != 0:
            continue
        ticks = _row_ticks(run_dir, job.key)
        frames = len(frame_ticks(ticks, REPORT_LOOK.stride, None, job.scenario.control.rate_hz))
        suffix = ".gif" if frames <= REPORT_MAX_GIF_FRAMES else ".png"
        out = folder / f"{name}{suffix}"
        replay_to_file(run_dir, name, out, REPORT_LOOK, jobs=jobs)
        written.append(out)
    return written


def _row_ticks(run_dir: Path, key: Any) -> int:
    where = [("point", "=", key.point), ("strategy", "=", key.strategy)]
    where += [("replicate", "=", key.replicate), ("robot", "=", 0)]
    table = pq.read_table(run_dir / "episodes.parquet", columns=["ticks"], filters=where)
    if table.num_rows != 1:
        raise ReplayError(f"{run_dir / 'episodes.parquet'}: no row for episode {key.name}")
    return int(table.column("ticks")[0].as_py())


def replay_command(args: argparse.Namespace) -> int:
    """CLI entry: ``spo-des replay RUN_DIR --episode KEY --out FILE``; 2 on bad input."""
    if args.width <= 0 or args.height <= 0 or args.stride <= 0:
        LOG.error("--width, --height and --stride must be positive")
        return 2
    look = Look(args.width, args.height, args.stride)
    try:
        row = replay_to_file(Path(args.run_dir), args.episode, Path(args.out), look, args.seconds)
    except ReplayError as error:
        print(f"spo-des: error: {error}", file=sys.stderr)
        return 2
    print(
        f"{args.out}: {args.episode}, {row['ticks']} ticks, success {row['success']},"
        f" idle {row['idle_s']:.2f} s, misses {row['misses']} (the run's row, reproduced)"
    )
    return 0
