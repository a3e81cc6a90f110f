"""A fuzzed `spo-des serve` keeps serving: a hostile peer beside a well-behaved edge.

Three processes, as in deployment: `spo-des serve --keys` (a real server), the fuzzer
(`python -m spo_des.tools.live_fuzz`, with a listed but misbehaving edge's key and an
unlisted one) and this test's live edge, running its episode to success. The fuzzer
sends its seeded frames in lock step, so what it sent is a function of the seed, and
every count checked below is exact; nothing asserts a time. `docs/live.md`
("Security") gives the 10 s form beside live_check and what it measured.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import yaml
from helpers import live_scenario

from spo_des.live.auth import load_edge_keys, make_keys
from spo_des.live.edge import run_live_episode
from spo_des.live.study import local_server
from spo_des.scenario import load_scenario
from spo_des.study.calibrate import Calibrator
from spo_des.study.episode import EpisodeKey
from spo_des.study.resources import EpisodeResources

FRAMES = 1500  # the fuzzer's, of the kinds its weights draw
WAIT_S = 600.0  # a cap on the fuzzer's run on a loaded machine, never a measure
# run to success (about 11 s beside the fuzzer); the time limit is only a cap
SCENARIO = live_scenario("fuzz_test", time_limit_s=600)
ANSWERED = ("random_bytes", "extreme_request", "request_before_hello", "foreign_hello",
            "multipart", "wrong_type")  # fmt: skip


def _keys(root: Path) -> tuple[Path, Path]:
    """Our keys (edges ``good`` and ``buggy``) and an unlisted pair aimed at our server."""
    make_keys(root / "ours", ["good", "buggy"])
    make_keys(root / "theirs", ["stranger"])
    stranger = root / "theirs" / "stranger"
    shutil.copyfile(root / "ours" / "server" / "server.key", stranger / "server.key")
    return root / "ours", stranger


def _fuzzer(scenario: Path, address: str, ours: Path, stranger: Path) -> subprocess.Popen[str]:
    command = [sys.executable, "-m", "spo_des.tools.live_fuzz", str(scenario), address,
               "--frames", str(FRAMES), "--seconds", str(WAIT_S), "--seed", "0",
               "--keys", str(ours / "buggy"), "--unlisted-keys", str(stranger)]  # fmt: skip
    child = subprocess.Popen(command, stdout=subprocess.PIPE, text=True)
    assert child.stdout is not None
    assert child.stdout.readline().startswith("fuzzing ")  # its sockets are up
    return child


def test_a_fuzzed_server_keeps_serving_and_computes_nothing_out_of_bounds(
    tmp_path: Path,
) -> None:
    path = tmp_path / "fuzz_test.yaml"
    path.write_text(yaml.safe_dump(SCENARIO), encoding="utf-8")
    ours, stranger = _keys(tmp_path / "keys")
    point = load_scenario(path).points()[0].scenario
    profile, log = tmp_path / "profile.parquet", tmp_path / "serve.err"
    with (
        log.open("w") as err,
        EpisodeResources() as resources,
        local_server(path, [], profile, keys=ours / "server", stderr=err) as server,
    ):
        fuzzer = _fuzzer(path, server.address, ours, stranger)
        try:
            episode = run_live_episode(
                point, EpisodeKey(0, "", "spo", "spo", 0), Calibrator()(point), resources,
                server.address, keys=load_edge_keys(ours / "good"),
            )  # fmt: skip
            out, _ = fuzzer.communicate(timeout=WAIT_S)
        finally:
            if fuzzer.poll() is None:
                fuzzer.kill()
        assert server.process.poll() is None  # the server lived through all of it
        server.process.terminate()
        stopped, _ = server.process.communicate(timeout=60)
    tally: dict[str, dict[str, int]] = json.loads(out.splitlines()[-1])["tally"]
    _check_the_fuzzers_tally(tally)
    row = episode.row
    assert row["end_reason"] == "success"  # the good edge's episode, beside the fuzzer

    assert server.process.returncode == 0
    counts = _stopped_line(stopped)
    served = pq.read_table(profile).to_pylist()
    # every computed request is the good edge's, within the scenario's bounds
    assert counts["served"] == len(served) >= len(episode.hops) > 0
    assert counts["served"] <= episode.sent
    assert all(1 <= r["horizon"] <= 10 and r["steps"] <= 10 for r in served)
    # every refusal was answered, one error each; each refusing edge logged once
    assert counts["refused"] == sum(kind.get("error", 0) for kind in tally.values())
    stderr = log.read_text()
    assert "Traceback" not in stderr
    assert stderr.count("refused edge ") == counts["edges"] >= 1
    assert stderr.count("is not listed") == 1  # the same unlisted key, many handshakes
    assert counts["handshakes"] >= tally["unlisted_key"]["sent"]


def _check_the_fuzzers_tally(tally: dict[str, dict[str, int]]) -> None:
    assert set(tally) == {*ANSWERED, "oversized", "unlisted_key"}  # every kind was sent
    assert sum(kind["sent"] for kind in tally.values()) == FRAMES
    for kind in ANSWERED:  # each answered with an error: never a reply, never silence
        assert tally[kind] == {"sent": tally[kind]["sent"], "error": tally[kind]["sent"]}
    assert tally["oversized"] == {"sent": tally["oversized"]["sent"],
                                  "dropped": tally["oversized"]["sent"]}  # fmt: skip
    assert tally["unlisted_key"] == {"sent": tally["unlisted_key"]["sent"],
                                     "refused": tally["unlisted_key"]["sent"]}  # fmt: skip


def _stopped_line(stdout: str) -> dict[str, int]:
    """The counts of the server's last line."""
    pattern = (
        r"stopped: served (?P<served>\d+) requests \((?P<replaced>\d+) replaced while "
        r"waiting\); refused (?P<refused>\d+) messages from (?P<edges>\d+) edge\(s\) and "
        r"(?P<handshakes>\d+) handshakes"
    )
    found = re.search(pattern, stdout)
    assert found is not None, stdout
    return {name: int(value) for name, value in found.groupdict().items()}


def test_the_fuzzers_frames_are_a_function_of_its_seed() -> None:
    """What the fuzz test checks is exact only because the frames are seeded."""
    import numpy as np

    from spo_des.live.session import largest_frame, scenario_bounds
    from spo_des.tools.fuzz_frames import FrameMaker

    scenario = load_scenario(Path(__file__).parents[1] / "scenarios" / "live_check.yaml")
    bounds = scenario_bounds(scenario)

    def frames() -> list[bytes]:
        rng = np.random.default_rng(1)
        maker = FrameMaker("live_check", bounds, largest_frame(bounds), rng)
        return [f for _ in range(50) for f in (maker.random_bytes(), maker.extreme_request(),
                                                maker.foreign_hello())]  # fmt: skip

    assert frames() == frames()
