"""The ``spo-des`` command line: run, validate, list, report."""

from __future__ import annotations

import argparse
import contextlib
import logging
import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from spo_des.scenario.errors import ScenarioError

EXIT_BAD_INPUT = 2
EXIT_FAILURES = 1
EXIT_INTERRUPTED = 130  # the shell's code for a process ended by Ctrl-C
EXIT_TERMINATED = 143  # … and by SIGTERM
SCENARIO_DIR = Path("scenarios")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="spo-des", description=__doc__)
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress details")
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a scenario and write its results folder")
    run.add_argument("scenario", type=Path)
    run.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="PATH=VALUE",
        help="override a field (repeatable)",
    )
    run.add_argument("--replicates", type=int, help="shorthand for --set replicates=N")
    run.add_argument(
        "--jobs", type=int, help="worker processes, local or Dask (default: the core count)"
    )
    run.add_argument(
        "--executor",
        choices=("local", "dask"),
        default="local",
        help="where episodes run: local processes, or a Dask cluster (default: local)",
    )
    run.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="Dask scheduler address (default: a LocalCluster of --jobs workers)",
    )
    run.add_argument("--out", type=Path, help="results folder (exactly this path)")
    run.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in --out (or the latest run of this scenario)",
    )
    run.add_argument("--no-report", action="store_true", help="skip the summary")
    validate = sub.add_parser("validate", help="check scenario files without running them")
    validate.add_argument("scenarios", type=Path, nargs="+")
    validate.add_argument("--set", dest="overrides", action="append", default=[])
    sub.add_parser("list", help="list tasks, strategies and scenario files")
    report = sub.add_parser("report", help="write RESULTS_DIR/report/ from a results folder")
    report.add_argument("results", type=Path)
    report.add_argument("--baseline", action="append", help="baseline strategy (repeatable)")
    report.add_argument(
        "--replays",
        action="store_true",
        help="also replay replicate 0 of each strategy into report/replays/ (slow: reruns them)",
    )
    snapshot = sub.add_parser("snapshot", help="render a task's initial scene to a PNG")
    snapshot.add_argument("task")
    snapshot.add_argument("--seed", type=int, default=0)
    snapshot.add_argument("--out", type=Path, required=True)
    snapshot.add_argument("--width", type=int, default=640)
    snapshot.add_argument("--height", type=int, default=480)
    replay = sub.add_parser(
        "replay", help="run one episode of a results folder again and draw it (GIF, MP4, PNG)"
    )
    replay.add_argument("run_dir", type=Path, metavar="RUN_DIR")
    replay.add_argument("--episode", required=True, metavar="KEY", help="e.g. p000-spo-r000")
    replay.add_argument(
        "--out", type=Path, required=True, help="FILE.gif, FILE.mp4, or FILE.png (key frames)"
    )
    replay.add_argument("--stride", type=int, default=5, help="draw every N-th tick (default 5)")
    replay.add_argument("--seconds", type=float, help="only the first S simulated seconds")
    replay.add_argument("--width", type=int, default=320)
    replay.add_argument("--height", type=int, default=240)
    collect = sub.add_parser("collect", help="record expert demonstrations to Parquet")
    collect.add_argument("--task", required=True)
    collect.add_argument("--episodes", type=int, default=50)
    collect.add_argument("--out", type=Path, required=True)
    collect.add_argument("--seed", type=int, default=0)
    collect.add_argument("--jobs", type=int, help="worker processes (default: the core count)")
    train = sub.add_parser("train", help="train the learned policy and world model for a task")
    train.add_argument("--task", required=True)
    train.add_argument("--data", type=Path, help="demonstrations folder (default: collect now)")
    train.add_argument("--out", type=Path, help="checkpoint folder (default: checkpoints/TASK)")
    train.add_argument("--seed", type=int, default=0)
    train.add_argument(
        "--episodes", type=int, help="demonstrations to collect when --data is not given"
    )
    train.add_argument("--epochs", type=int, help="maximum epochs")
    train.add_argument(
        "--betas", help="DAgger's expert share per round, comma-separated ('' = BC only)"
    )
    train.add_argument("--round-episodes", type=int, help="learner-driven episodes per round")
    train.add_argument(
        "--policy-head",
        choices=("joint", "cartesian"),
        default="cartesian",
        help="what the policy network outputs: the joint action, or the gripper's twist "
        "that the expert's joint-space layer maps to it (default)",
    )
    train.add_argument(
        "--policy-view",
        choices=("state", "egocentric"),
        default="egocentric",
        help="what the policy network reads: the whole state and the task's features, or "
        "the features, heights, tilts and fingers only (default)",
    )
    train.add_argument(
        "--one-step", action="store_true", help="keep the one-step world model (no unrolled loss)"
    )
    train.add_argument(
        "--chunk-rounds",
        type=int,
        default=2,
        help="rounds of the policy on the world model's predicted chunk states (0 = none)",
    )
    serve = sub.add_parser(
        "serve", help="host a scenario's cloud (policy and world model) for live edges"
    )
    serve.add_argument("scenario", type=Path)
    serve.add_argument("--bind", default="tcp://*:5555", help="ZeroMQ address to bind")
    serve.add_argument(
        "--profile", type=Path, help="record every request's service time here (added to FILE)"
    )
    serve.add_argument("--set", dest="overrides", action="append", default=[])
    live = sub.add_parser("live", help="run a scenario live: a real-time edge, a real server")
    live.add_argument("scenario", type=Path)
    where = live.add_mutually_exclusive_group(required=True)
    where.add_argument("--server", metavar="ADDRESS", help="e.g. tcp://gpu-host:5555")
    where.add_argument(
        "--serve-local", action="store_true", help="start `spo-des serve` here, on loopback"
    )
    live.add_argument(
        "--shaper",
        choices=("scenario", "none"),
        default="scenario",
        help="apply the scenario's links in user space (default), or send as the network is",
    )
    live.add_argument("--set", dest="overrides", action="append", default=[])
    live.add_argument("--replicates", type=int, help="shorthand for --set replicates=N")
    live.add_argument("--out", type=Path, help="results folder (exactly this path)")
    live.add_argument("--resume", action="store_true", help="continue the live run in --out")
    live.add_argument("--no-report", action="store_true", help="skip the summary")
    sub.add_parser(
        "bench",
        help="real-time factor and kernel overhead (make bench); `spo-des bench --help`",
        add_help=False,
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    words = list(sys.argv[1:] if argv is None else argv)
    # `bench` hands every word after it to the bench's own parser, as written
    # (argparse's REMAINDER would refuse `spo-des bench --no-sweep`).
    bench_words: list[str] = []
    for i, word in enumerate(words):
        if word == "bench":
            words, bench_words = words[: i + 1], words[i + 1 :]
            break
        if word not in ("-v", "--verbose"):
            break
    args = _parser().parse_args(words)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        if args.command == "run":
            return _run(args)
        if args.command == "validate":
            return _validate(args)
        if args.command == "list":
            return _list()
        if args.command == "report":
            return _report(args)
        if args.command == "snapshot":
            from spo_des.tools.snapshot import snapshot_command

            return snapshot_command(args)
        if args.command == "replay":
            from spo_des.tools.replay import replay_command

            return replay_command(args)
        if args.command in ("collect", "train"):
            from spo_des.models.training import commands

            return commands.collect(args) if args.command == "collect" else commands.train(args)
        if args.command == "serve":
            return _serve(args)
        if args.command == "live":
            return _live(args)
        if args.command == "bench":
            from spo_des.tools.bench import main as bench_main

            return bench_main(bench_words)
    except ScenarioError as error:
        print(f"spo-des: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return EXIT_BAD_INPUT


def _run(args: argparse.Namespace) -> int:
    from spo_des.scenario import load_scenario
    from spo_des.study.executors import WorkersKeepDying
    from spo_des.study.launch import make_executor
    from spo_des.study.run import default_run_dir, latest_run_dir, run_scenario

    if args.scheduler and args.executor != "dask":
        print("spo-des: error: --scheduler needs --executor dask", file=sys.stderr)
        return EXIT_BAD_INPUT
    overrides = list(args.overrides)
    if args.replicates is not None:
        overrides.append(f"replicates={args.replicates}")
    scenario = load_scenario(args.scenario, overrides)
    out = args.out
    if out is None and args.resume:
        out = latest_run_dir(scenario)
        if out is None:
            print(f"spo-des: error: no earlier run of {scenario.name} to resume", file=sys.stderr)
            return EXIT_BAD_INPUT
    out = out or default_run_dir(scenario)
    if (out / "manifest.json").exists() and not args.resume:
        print(
            f"spo-des: error: {out} already holds a run; use --resume or another --out",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    executor = make_executor(args.executor, args.jobs, args.scheduler)
    bar = _Bar(scenario.name)
    # A batch system's time limit sends SIGTERM: end as Ctrl-C does (workers stopped,
    # committed episodes kept, the resume command printed), with SIGTERM's status.
    signal.signal(signal.SIGTERM, _terminated)
    stopped: tuple[str, int] | None = None  # (message, exit status), once the bar is closed
    try:
        summary = run_scenario(
            scenario,
            out,
            overrides=overrides,
            jobs=executor.workers,
            progress=bar.update,
            report=not args.no_report,
            executor=executor,
        )
    except WorkersKeepDying as error:
        stopped = f"spo-des: error: {error}", EXIT_FAILURES
    except (KeyboardInterrupt, Terminated) as stop:
        message = (
            f"spo-des: interrupted; the episodes committed so far are kept in {out}:"
            f" continue with `spo-des run {args.scenario} --out {out} --resume`"
        )
        stopped = message, EXIT_TERMINATED if isinstance(stop, Terminated) else EXIT_INTERRUPTED
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        bar.close()
    if stopped is not None:
        print(stopped[0], file=sys.stderr)
        return stopped[1]
    print(f"results: {summary.folder}")
    if not args.no_report:
        print(f"summary: {summary.folder / 'report' / 'summary.md'}")
        print(f"report:  {summary.folder / 'report' / 'report.html'}")
    if summary.failures:
        print(
            f"{len(summary.failures)} of {summary.total} episode(s) failed"
            f" (see {summary.folder / 'failures.parquet'}):",
            file=sys.stderr,
        )
        for name, last_line in summary.failures:
            print(f"  {name}: {last_line}", file=sys.stderr)
        return EXIT_FAILURES
    return 0


def _serve(args: argparse.Namespace) -> int:
    from spo_des.live.server import serve
    from spo_des.scenario import load_scenario
    from spo_des.study.run import prepare_scenario_models

    scenario = load_scenario(args.scenario, args.overrides)
    _check_sync(scenario)
    for point in scenario.points():
        prepare_scenario_models(point.scenario)
    serve(scenario, args.bind, args.profile)
    return 0


def _live(args: argparse.Namespace) -> int:
    from spo_des.live.study import PROFILE_FILE, local_server, run_live
    from spo_des.live.transport import ServerLost
    from spo_des.scenario import load_scenario
    from spo_des.study.run import default_run_dir, prepare_scenario_models

    overrides = list(args.overrides)
    if args.replicates is not None:
        overrides.append(f"replicates={args.replicates}")
    scenario = load_scenario(args.scenario, overrides)
    _check_live(scenario)
    out = args.out or default_run_dir(scenario, Path("results") / "live")
    if (out / "manifest.json").exists() and not args.resume:
        print(
            f"spo-des: error: {out} already holds a run; use --resume or another --out",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    for point in scenario.points():  # a missing checkpoint is trained once, here
        prepare_scenario_models(point.scenario)
    bar = _Bar(f"{scenario.name} (live)")
    try:
        with contextlib.ExitStack() as stack:
            address = args.server
            if args.serve_local:
                out.mkdir(parents=True, exist_ok=True)
                profile = out / PROFILE_FILE
                server = stack.enter_context(local_server(args.scenario, overrides, profile))
                address = server.address
            summary = run_live(
                scenario,
                out,
                address=address,
                shaper=args.shaper,
                overrides=overrides,
                progress=bar.update,
                report=not args.no_report,
            )
    except ServerLost as error:
        bar.close()
        print(f"spo-des: error: {error}", file=sys.stderr)
        return EXIT_FAILURES
    except KeyboardInterrupt:
        bar.close()
        print(
            f"spo-des: interrupted; the episodes committed so far are kept in {out}:"
            f" continue with `spo-des live {args.scenario} --out {out} --resume ...`",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    bar.close()
    print(f"results: {summary.folder}")
    if summary.late_ms:
        late = summary.late_ms
        print(f"tick lateness: p50 {late['p50']:.3f} ms, p99 {late['p99']:.3f} ms, "
              f"max {late['max']:.3f} ms")  # fmt: skip
    for name, reason in summary.failures:
        print(f"spo-des: error: episode {name}: {reason}", file=sys.stderr)
    return EXIT_FAILURES if summary.failures else 0


def _check_live(scenario: Any) -> None:
    """What live mode cannot run, refused before any episode starts."""
    from spo_des.scenario.errors import ScenarioError

    if scenario.cloud.robots != 1:
        raise ScenarioError(
            scenario.source, "cloud.robots", None, "live mode runs one robot per edge process"
        )
    for event in scenario.events:
        if event.kind == "cloud_speed":
            raise ScenarioError(
                scenario.source, "events", None, "a cloud_speed event cannot slow a live server"
            )
    _check_sync(scenario)


def _check_sync(scenario: Any) -> None:
    """Exact sync is the simulator's privileged channel (design.md §4.10): a real edge
    sends its observation, never its simulator, so live mode refuses it."""
    from spo_des.scenario.errors import ScenarioError

    for point in scenario.points():
        if point.scenario.model.sync == "exact":
            raise ScenarioError(
                scenario.source,
                "model.sync",
                None,
                "exact sync starts the replica from the edge's simulator state, which only "
                "the DES can hand over; live mode needs --set model.sync=observation",
            )


class Terminated(Exception):
    """The run received SIGTERM."""


def _terminated(signum: int, frame: object) -> None:
    raise Terminated


class _Bar:
    """One tqdm bar over the sweep's episodes, fed (done, failed, total).

    The first update sets the bar's start: episodes skipped on resume are shown as
    done but do not count toward the rate, so the ETA reflects this run's speed.
    Updates arrive one per episode.
    """

    def __init__(self, name: str) -> None:
        from tqdm import tqdm

        self._bar = tqdm(total=0, desc=name, unit="episode", file=sys.stderr, dynamic_ncols=True)
        self._started = False

    def update(self, done: int, failed: int, total: int) -> None:
        if not self._started:
            self._started = True
            self._bar.reset(total=total)
            self._bar.initial = done
        self._bar.total = total
        self._bar.n = done
        self._bar.set_postfix(failed=failed, refresh=False)
        self._bar.refresh()

    def close(self) -> None:
        self._bar.close()


def _validate(args: argparse.Namespace) -> int:
    from spo_des.scenario import load_scenario

    for path in args.scenarios:
        scenario = load_scenario(path, args.overrides)
        points = len(scenario.points())
        episodes = points * len(scenario.strategies) * scenario.replicates
        print(
            f"{path}: ok ({scenario.task}, {len(scenario.strategies)} strategies, "
            f"{points} point(s), {episodes} episodes)"
        )
    return 0


def _list() -> int:
    from spo_des.robot import TASKS
    from spo_des.strategies import STRATEGIES
    from spo_des.strategies.registry import listing

    print("tasks:      " + ", ".join(sorted(TASKS)))
    print("strategies: " + ", ".join(STRATEGIES))
    print(listing())
    files = sorted(SCENARIO_DIR.glob("*.yaml"))
    print(
        "scenarios:  "
        + (", ".join(p.stem for p in files) if files else f"(none in {SCENARIO_DIR}/)")
    )
    return 0


def _report(args: argparse.Namespace) -> int:
    from spo_des.analysis import write_report

    if not (args.results / "episodes.parquet").exists():
        print(
            f"spo-des: error: {args.results} is not a results folder (no episodes.parquet)",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    if args.replays:
        from spo_des.tools.replay import ReplayError, write_report_replays

        try:
            for replay in write_report_replays(args.results):
                print(f"replay: {replay}")
        except ReplayError as error:
            print(f"spo-des: error: {error}", file=sys.stderr)
            return EXIT_BAD_INPUT
    path = write_report(args.results, baselines=args.baseline)
    print(f"report: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
