"""The spo-des command line: one subcommand per task a user has (docs/running.md)."""

from __future__ import annotations

import argparse
import contextlib
import logging
import shlex
import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from spo_des.core.progress import EpisodeBar
from spo_des.scenario.errors import ScenarioError
from spo_des.study.resume import ResumeMismatch
from spo_des.tools.arguments import EXIT_BAD_INPUT, parser

if TYPE_CHECKING:
    from spo_des.scenario.scenario import Scenario

EXIT_FAILURES = 1
EXIT_INTERRUPTED = 130  # the shell's code for a process ended by Ctrl-C
EXIT_TERMINATED = 143  # … and by SIGTERM
SCENARIO_DIR = Path("scenarios")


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
    args = parser().parse_args(words)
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
            return _training_command(args)
        if args.command == "serve":
            return _serve(args)
        if args.command == "live":
            return _live(args)
        if args.command == "keys":
            return _keys(args)
        if args.command == "bench":
            from spo_des.tools.bench import main as bench_main

            return bench_main(bench_words, prog="spo-des bench")
    except (ScenarioError, ResumeMismatch, _BadInput) as error:
        print(f"spo-des: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return EXIT_BAD_INPUT


class _BadInput(Exception):
    """A command-line mistake found before any work: one line, exit status 2."""


def _run_target(args: argparse.Namespace) -> tuple[Any, Path, list[str]]:
    """(scenario, results folder, overrides) of ``spo-des run``, every check made before
    anything is written: the folder can be one, and a resume keeps the folder's run."""
    from spo_des.scenario import load_scenario
    from spo_des.study.resume import check_resume, resume_overrides
    from spo_des.study.run import default_run_dir, latest_run_dir
    from spo_des.study.run_folder import folder_problem

    if args.scheduler and args.executor != "dask":
        raise _BadInput("--scheduler needs --executor dask")
    overrides = list(args.overrides)
    if args.replicates is not None:
        overrides.append(f"replicates={args.replicates}")
    scenario = load_scenario(args.scenario, overrides)
    out = args.out
    if out is None and args.resume:
        out = latest_run_dir(scenario)
        if out is None:
            raise _BadInput(f"no earlier run of {scenario.name} to resume")
    out = out or default_run_dir(scenario)
    problem = folder_problem(out)
    if problem is not None:
        raise _BadInput(f"--out {problem}")
    if (out / "manifest.json").exists() and not args.resume:
        raise _BadInput(f"{out} already holds a run; use --resume or another --out")
    if args.resume:
        resumed = resume_overrides(out, overrides)
        if resumed != overrides:
            overrides = resumed
            scenario = load_scenario(args.scenario, overrides)
        check_resume(scenario, out)
    return scenario, out, overrides


def _resume_command(args: argparse.Namespace, out: Path) -> str:
    """The command that finishes this run exactly (its overrides are the folder's)."""
    return shlex.join(["spo-des", "run", str(args.scenario), "--out", str(out), "--resume"])


def _run(args: argparse.Namespace) -> int:
    from spo_des.study.executors import WorkersKeepDying
    from spo_des.study.launch import make_executor
    from spo_des.study.run import run_scenario

    scenario, out, overrides = _run_target(args)
    _announce_training(scenario)
    executor = make_executor(args.executor, args.jobs, args.scheduler)
    bar = EpisodeBar(scenario.name)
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
            f" continue with `{_resume_command(args, out)}`"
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


def _training_command(args: argparse.Namespace) -> int:
    """``collect`` or ``train``; Ctrl-C or SIGTERM ends it at once, leaving no folder half
    written (the checkpoint is assembled under a temporary name, removed on the way out)."""
    from spo_des.models.training import commands

    signal.signal(signal.SIGTERM, _terminated)
    try:
        return commands.collect(args) if args.command == "collect" else commands.train(args)
    except (KeyboardInterrupt, Terminated) as stop:
        print(f"spo-des: interrupted; {args.command} wrote nothing", file=sys.stderr)
        return EXIT_TERMINATED if isinstance(stop, Terminated) else EXIT_INTERRUPTED
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _serve(args: argparse.Namespace) -> int:
    from spo_des.live.auth import KeysError, is_local, load_server_keys
    from spo_des.live.server import serve
    from spo_des.scenario import load_scenario
    from spo_des.study.run import prepare_scenario_models

    if args.keys is None and not args.insecure and not is_local(args.bind):
        raise _BadInput(
            f"--bind {args.bind} would serve anyone who reaches it, without "
            "authentication: give --keys DIR (made by `spo-des keys DIR`), or --insecure "
            'to accept that (docs/live.md, "Security")'
        )
    try:
        keys = load_server_keys(args.keys) if args.keys is not None else None
    except KeysError as error:
        raise _BadInput(f"--keys: {error}") from None
    scenario = load_scenario(args.scenario, args.overrides)
    _check_sync(scenario)
    for point in scenario.points():
        prepare_scenario_models(point.scenario)

    def ready(endpoint: str) -> None:
        if keys is not None:
            print(f"CURVE: admitting the {len(keys.edges)} edge(s) of {args.keys / 'edges'}")
        print(f"serving {scenario.name} on {endpoint}", flush=True)

    stats = serve(scenario, args.bind, args.profile, keys, ready)
    print(f"stopped: {stats.line()}", flush=True)
    return 0


def _keys(args: argparse.Namespace) -> int:
    from spo_des.live.auth import KeysError, make_keys

    try:
        written = make_keys(args.dir, args.edges)
    except KeysError as error:
        raise _BadInput(str(error)) from None
    server = args.dir / "server"
    if server not in written:
        print(f"{server}: kept; restart `spo-des serve` so that it admits the new edge(s)")
    for folder in written:
        if folder == server:
            print(f"{folder}: for the cloud host: `spo-des serve SCENARIO --keys {folder}`")
        else:
            print(
                f"{folder}: for robot {folder.name}: "
                f"`spo-des live SCENARIO --server ADDRESS --keys {folder}`"
            )
    return 0


def _live(args: argparse.Namespace) -> int:
    from spo_des.live.auth import KeysError, load_edge_keys
    from spo_des.live.study import PROFILE_FILE, local_server, run_live
    from spo_des.live.transport import ServerLost
    from spo_des.scenario import load_scenario
    from spo_des.study.run import default_run_dir, prepare_scenario_models

    overrides = list(args.overrides)
    if args.replicates is not None:
        overrides.append(f"replicates={args.replicates}")
    if args.keys is not None and args.serve_local:
        raise _BadInput("--keys is for --server; --serve-local serves on loopback")
    try:
        keys = load_edge_keys(args.keys) if args.keys is not None else None
    except KeysError as error:
        raise _BadInput(f"--keys: {error}") from None
    scenario = load_scenario(args.scenario, overrides)
    _check_live(scenario)
    if args.server:  # a refused connection: one line before anything is written
        from spo_des.live.transport import check_server

        try:
            check_server(args.server, keys)
        except ServerLost as error:
            raise _BadInput(str(error)) from None
    out = args.out or default_run_dir(scenario, Path("results") / "live")
    if (out / "manifest.json").exists() and not args.resume:
        print(
            f"spo-des: error: {out} already holds a run; use --resume or another --out",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    for point in scenario.points():  # a missing checkpoint is trained once, here
        prepare_scenario_models(point.scenario)
    bar = EpisodeBar(f"{scenario.name} (live)")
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
                keys=keys,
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


def _check_live(scenario: Scenario) -> None:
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
    for spec in scenario.strategies:
        if spec.strategy.wants_spread:
            raise ScenarioError(
                scenario.source,
                f"strategies.{spec.label}",
                None,
                f"{spec.kind} needs the model's predicted spread in every reply, which the "
                "live wire does not carry yet (docs/live.md); run it in the simulator",
            )
    _check_sync(scenario)


def _check_sync(scenario: Scenario) -> None:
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


def _training_notes(scenario: Scenario) -> list[str]:
    """What the scenario will train first (none for most: torch is then not imported)."""
    if not any(p.scenario.model.train is not None for p in scenario.points()):
        return []
    from spo_des.models.training.commands import training_notes

    return training_notes(scenario)


def _announce_training(scenario: Scenario) -> None:
    """Say first that a missing checkpoint will be trained, and roughly how long it takes."""
    for note in _training_notes(scenario):
        print(f"spo-des: {note}", file=sys.stderr)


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
        for note in _training_notes(scenario):
            print(f"{path}: {note}")
    return 0


def _list() -> int:
    from spo_des.robot import TASKS
    from spo_des.scenario.fields_doc import fields_listing
    from spo_des.strategies import STRATEGIES
    from spo_des.strategies.registry import listing

    print("tasks:      " + ", ".join(sorted(TASKS)))
    print("strategies: " + ", ".join(STRATEGIES))
    print(listing())
    print("fields:     each section's fields and defaults (docs/scenarios.md)")
    print(fields_listing())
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
