"""What every ``spo-des`` subcommand takes: the argument parser, with help in plain text.

Every argument, positional ones included, has a help line; ``--set`` reads the same
everywhere. A mistake in the arguments is one line (``spo-des run: error: …``) and
exit status 2, as every other bad input (docs/running.md).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, NoReturn

EXIT_BAD_INPUT = 2
#: spo-des serve's address: loopback, this machine only (docs/live.md, "Security").
DEFAULT_BIND = "tcp://127.0.0.1:5555"
DESCRIPTION = "Simulate cloud-robotic manipulation under network latency: SPO and its baselines."
EPILOG = "Run 'spo-des COMMAND --help' for a command's arguments; docs/running.md covers them all."
SET_HELP = "override a field of the scenario, e.g. network.rtt_ms=100 (repeatable)"


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``spo-des run: error: …`` and exit status 2, as
    every other bad input gets (argparse's own prints the usage first)."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _count(text: str) -> int:
    """A count of 1 or more (``--jobs``, ``--replicates``)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected 1 or more, got {value}")
    return value


def _add_set(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="PATH=VALUE", help=SET_HELP)  # fmt: skip


def _add_command(sub: Any, name: str, text: str, **options: Any) -> argparse.ArgumentParser:
    parser: argparse.ArgumentParser = sub.add_parser(name, help=text, description=text, **options)
    return parser


def parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="spo-des", description=DESCRIPTION, epilog=EPILOG)
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress details")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                title="commands")  # fmt: skip
    _add_run(sub)
    validate = _add_command(sub, "validate", "check scenario files without running them")
    validate.add_argument("scenarios", type=Path, nargs="+", metavar="SCENARIO",
                          help="scenario files (YAML; docs/scenarios.md)")  # fmt: skip
    _add_set(validate)
    _add_command(sub, "list", "list tasks, strategies and scenario files")
    report = _add_command(sub, "report", "write RESULTS_DIR/report/ from a results folder")
    report.add_argument("results", type=Path, metavar="RESULTS_DIR",
                        help="a results folder written by spo-des run")  # fmt: skip
    report.add_argument("--baseline", action="append", metavar="STRATEGY",
                        help="compare against this strategy (repeatable; default: the "
                        "scenario's report.baselines)")  # fmt: skip
    report.add_argument(
        "--replays",
        action="store_true",
        help="also replay replicate 0 of each strategy into report/replays/ (slow: reruns them)",
    )
    _add_snapshot(sub)
    _add_replay(sub)
    _add_collect(sub)
    _add_train(sub)
    _add_live(sub)
    _add_command(sub, "bench", "real-time factor and kernel overhead (make bench); "
                 "spo-des bench --help lists its options", add_help=False)  # fmt: skip
    return parser


def _add_run(sub: Any) -> None:
    run = _add_command(sub, "run", "run a scenario and write its results folder")
    run.add_argument("scenario", type=Path, metavar="SCENARIO",
                     help="scenario file (YAML; docs/scenarios.md)")  # fmt: skip
    _add_set(run)
    run.add_argument("--replicates", type=_count, metavar="N",
                     help="shorthand for --set replicates=N")  # fmt: skip
    run.add_argument("--jobs", type=_count, metavar="N",
                     help="worker processes, local or Dask (default: the core count)")  # fmt: skip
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
    run.add_argument("--out", type=Path, metavar="DIR",
                     help="results folder, exactly this path (default: "
                     "results/NAME/START_TIME)")  # fmt: skip
    run.add_argument(
        "--resume",
        action="store_true",
        help="finish the run in --out (or the latest run of this scenario) under its own "
        "scenario and --set overrides",
    )
    run.add_argument("--no-report", action="store_true", help="skip the summary and report")


def _add_snapshot(sub: Any) -> None:
    snapshot = _add_command(sub, "snapshot", "render a task's initial scene to a PNG")
    snapshot.add_argument("task", metavar="TASK", help="a task name (spo-des list)")
    snapshot.add_argument("--seed", type=int, default=0, help="the scene's seed (default 0)")
    snapshot.add_argument("--out", type=Path, required=True, metavar="FILE.png",
                          help="the image to write")  # fmt: skip
    snapshot.add_argument("--width", type=int, default=640, help="pixels (default 640)")
    snapshot.add_argument("--height", type=int, default=480, help="pixels (default 480)")


def _add_replay(sub: Any) -> None:
    replay = _add_command(
        sub, "replay", "run one episode of a results folder again and draw it (GIF, MP4, PNG)"
    )
    replay.add_argument("run_dir", type=Path, metavar="RUN_DIR",
                        help="a results folder written by spo-des run")  # fmt: skip
    replay.add_argument("--episode", required=True, metavar="KEY", help="e.g. p000-spo-r000")
    replay.add_argument(
        "--out", type=Path, required=True, metavar="FILE",
        help="FILE.gif, FILE.mp4, or FILE.png (key frames)",
    )  # fmt: skip
    replay.add_argument("--stride", type=_count, default=5, metavar="N",
                        help="draw every N-th tick (default 5)")  # fmt: skip
    replay.add_argument("--seconds", type=float, metavar="S",
                        help="only the first S simulated seconds")  # fmt: skip
    replay.add_argument("--width", type=int, default=320, help="pixels (default 320)")
    replay.add_argument("--height", type=int, default=240, help="pixels (default 240)")


def _add_collect(sub: Any) -> None:
    collect = _add_command(sub, "collect", "record expert demonstrations to Parquet")
    collect.add_argument("--task", required=True, help="a task name (spo-des list)")
    collect.add_argument("--episodes", type=_count, default=50, metavar="N",
                         help="noisy expert episodes to record (default 50)")  # fmt: skip
    collect.add_argument("--out", type=Path, required=True, metavar="DIR",
                         help="folder of the demonstrations file")  # fmt: skip
    collect.add_argument("--seed", type=int, default=0, help="the scenes' and noise's seed")
    collect.add_argument("--jobs", type=_count, metavar="N",
                         help="worker processes (default: the core count)")  # fmt: skip


def _add_train(sub: Any) -> None:
    train = _add_command(sub, "train", "train the learned policy and world model for a task")
    train.add_argument("--task", required=True, help="a task name (spo-des list)")
    train.add_argument("--data", type=Path, metavar="DIR",
                       help="demonstrations folder (default: collect now)")  # fmt: skip
    train.add_argument("--out", type=Path, metavar="DIR",
                       help="checkpoint folder (default: checkpoints/TASK)")  # fmt: skip
    train.add_argument("--seed", type=int, default=0, help="collection, split and weights")
    train.add_argument("--episodes", type=_count, metavar="N",
                       help="demonstrations to collect when --data is not given")  # fmt: skip
    train.add_argument("--epochs", type=_count, metavar="N", help="maximum epochs")
    train.add_argument(
        "--betas", help="DAgger's expert share per round, comma-separated ('' = BC only)"
    )
    train.add_argument("--round-episodes", type=_count, metavar="N",
                       help="learner-driven episodes per round")  # fmt: skip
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
        metavar="N",
        help="rounds of the policy on the world model's predicted chunk states (0 = none)",
    )
    train.add_argument(
        "--ensemble",
        type=int,
        default=1,
        metavar="M",
        help="world models to train: 1 (default) the recipe's own; M > 1 adds M - 1 members "
        "whose mean predicts and whose disagreement is the spread spo_uncertain reads",
    )


def _add_live(sub: Any) -> None:
    serve = _add_command(
        sub, "serve", "host a scenario's cloud (policy and world model) for live edges"
    )
    serve.add_argument("scenario", type=Path, metavar="SCENARIO",
                       help="scenario file whose model: section is served")  # fmt: skip
    serve.add_argument("--bind", default=DEFAULT_BIND, metavar="ADDRESS",
                       help=f"ZeroMQ address to bind (default {DEFAULT_BIND}, this machine "
                       "only)")  # fmt: skip
    serve.add_argument("--keys", type=Path, metavar="DIR",
                       help="admit only the edges whose keys DIR/edges/ lists, over CURVE "
                       "(spo-des keys)")  # fmt: skip
    serve.add_argument("--insecure", action="store_true",
                       help="bind beyond loopback without --keys: anyone who reaches the "
                       "port is served")  # fmt: skip
    serve.add_argument(
        "--profile", type=Path, metavar="FILE",
        help="record every request's service time here (added to FILE)",
    )  # fmt: skip
    _add_set(serve)
    live = _add_command(sub, "live", "run a scenario live: a real-time edge, a real server")
    live.add_argument("scenario", type=Path, metavar="SCENARIO",
                      help="scenario file (YAML; docs/scenarios.md)")  # fmt: skip
    where = live.add_mutually_exclusive_group(required=True)
    where.add_argument("--server", metavar="ADDRESS", help="e.g. tcp://gpu-host:5555")
    where.add_argument(
        "--serve-local", action="store_true", help="start spo-des serve here, on loopback"
    )
    live.add_argument(
        "--shaper",
        choices=("scenario", "none"),
        default="scenario",
        help="apply the scenario's links in user space (default), or send as the network is",
    )
    live.add_argument("--keys", type=Path, metavar="DIR",
                      help="connect over CURVE with DIR/edge.key_secret to the server of "
                      "DIR/server.key")  # fmt: skip
    _add_set(live)
    live.add_argument("--replicates", type=_count, metavar="N",
                      help="shorthand for --set replicates=N")  # fmt: skip
    live.add_argument("--out", type=Path, metavar="DIR",
                      help="results folder, exactly this path")  # fmt: skip
    live.add_argument("--resume", action="store_true", help="continue the live run in --out")
    live.add_argument("--no-report", action="store_true", help="skip the summary and report")
    keys = _add_command(sub, "keys", "make CURVE keys: DIR/server for serve --keys, DIR/NAME "
                        "for live --keys")  # fmt: skip
    keys.add_argument("dir", type=Path, metavar="DIR", help="the keys' folder")
    keys.add_argument("--edges", nargs="+", default=["edge"], metavar="NAME",
                      help="one key pair per edge (default: one named edge); the server's is "
                      "made once")  # fmt: skip
