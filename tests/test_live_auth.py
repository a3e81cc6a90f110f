"""Who may use `spo-des serve`: loopback by default, CURVE keys for edges elsewhere.

Real parts: keys made by `spo-des keys`, ZeroMQ's authenticator, a server in a thread
or a `spo-des serve` process, the live edge's own connection. Nothing asserts a time;
every wait has a generous cap (docs/live.md, "Security").
"""

from __future__ import annotations

import logging
import stat
import threading
from pathlib import Path
from typing import Any

import pytest
import yaml
from helpers import live_scenario

from spo_des.cli import main
from spo_des.live import protocol
from spo_des.live.auth import EdgeKeys, is_local, load_edge_keys, load_server_keys, make_keys
from spo_des.live.server import Server
from spo_des.live.transport import Connection, ServerLost, check_server
from spo_des.scenario import load_scenario
from spo_des.tools.arguments import DEFAULT_BIND, parser

WAIT_S = 30.0  # the longest an answer may take on a loaded machine, never a measure
#: The live episode runs until it has executed this many of the server's actions; its
#: time limit is a cap no healthy run comes near, so it ends served on any load.
SERVED = ("control.max_steps=10", "control.time_limit_s=300")
SCENARIO = live_scenario("auth_test")
HELLO = {
    "scenario": "auth_test",
    "point": 0,
    "replicate": 0,
    "strategy": "spo",
    "predict_last": False,
    "weights": [1.0] * 46,
}


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("auth") / "auth_test.yaml"
    path.write_text(yaml.safe_dump(SCENARIO), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def keys(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two listed edges; ``stranger`` is a pair from another keys folder (unlisted)."""
    root = tmp_path_factory.mktemp("keys")
    make_keys(root / "ours", ["robot1", "robot2"])
    make_keys(root / "theirs", ["stranger"])
    return root


def _stranger(keys: Path) -> EdgeKeys:
    """An unlisted pair that knows our server's public key (a public key is public)."""
    pair = load_edge_keys(keys / "theirs" / "stranger")
    return EdgeKeys(pair.public, pair.secret, load_server_keys(keys / "ours" / "server").public)


def test_serve_binds_loopback_by_default_and_refuses_the_open_network_without_keys(
    capsys: pytest.CaptureFixture[str], scenario_file: Path
) -> None:
    args = parser().parse_args(["serve", str(scenario_file)])
    assert args.bind == DEFAULT_BIND == "tcp://127.0.0.1:5555" and is_local(args.bind)
    assert main(["serve", str(scenario_file), "--bind", "tcp://*:5555"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == [
        "spo-des: error: --bind tcp://*:5555 would serve anyone who reaches it, without "
        "authentication: give --keys DIR (made by `spo-des keys DIR`), or --insecure to "
        'accept that (docs/live.md, "Security")'
    ]


@pytest.mark.parametrize(
    ("address", "local"),
    [
        ("tcp://127.0.0.1:5555", True), ("tcp://127.0.0.9:*", True), ("tcp://[::1]:5555", True),
        ("tcp://localhost:5555", True), ("tcp://lo:5555", True), ("ipc:///tmp/spo", True),
        ("inproc://x", True), ("tcp://*:5555", False), ("tcp://0.0.0.0:5555", False),
        ("tcp://10.0.0.2:5555", False), ("tcp://eth0:5555", False), ("udp://127.0.0.1:5", False),
    ],
)  # fmt: skip
def test_only_loopback_ipc_and_inproc_count_as_this_machine_only(address: str, local: bool) -> None:
    assert is_local(address) is local


def test_keys_makes_one_folder_per_machine_and_never_overwrites_one(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    root = tmp_path / "keys"
    assert main(["keys", str(root), "--edges", "arm1"]) == 0
    server_key = (root / "server" / "server.key_secret").read_bytes()
    for secret in (root / "server" / "server.key_secret", root / "arm1" / "edge.key_secret"):
        assert stat.S_IMODE(secret.stat().st_mode) == 0o600
    assert stat.S_IMODE((root / "arm1").stat().st_mode) == 0o700
    assert main(["keys", str(root), "--edges", "arm2"]) == 0  # the server's pair is kept
    assert (root / "server" / "server.key_secret").read_bytes() == server_key
    capsys.readouterr()
    assert main(["keys", str(root), "--edges", "arm1"]) == 2
    refused = f"spo-des: error: {root / 'arm1'}: edge 'arm1' has keys already\n"
    assert capsys.readouterr().err == refused
    server = load_server_keys(root / "server")
    assert sorted(server.edges.values()) == ["arm1", "arm2"]
    edge = load_edge_keys(root / "arm2")
    assert edge.server == server.public and edge.public in server.edges


def test_bad_keys_folders_get_one_line_and_status_2(
    tmp_path: Path, scenario_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["serve", str(scenario_file), "--keys", str(tmp_path)]) == 2
    assert capsys.readouterr().err == (
        f"spo-des: error: --keys: {tmp_path / 'server.key_secret'}: no such file "
        "(make keys with `spo-des keys DIR`)\n"
    )
    assert main(["live", str(scenario_file), "--serve-local", "--keys", str(tmp_path)]) == 2
    assert capsys.readouterr().err.count("\n") == 1


class Running:
    def __init__(self, scenario: Any, keys: Any) -> None:
        self.server = Server(scenario, "tcp://127.0.0.1:*", keys=keys)
        self.server.start()
        self.thread = threading.Thread(target=self.server.run)
        self.thread.start()

    def stop(self) -> None:
        self.server.stopping.set()
        self.thread.join()


def _hello(address: str, keys: Any) -> str:
    """What a live edge's connection makes of its hello: ``ready`` or why it was lost."""
    connection = Connection(address, keys=keys)
    try:
        frame = connection.request_reply(protocol.HELLO, HELLO, WAIT_S)
        return "ready" if protocol.message_type(frame) == protocol.READY else "other"
    except ServerLost as lost:
        return str(lost)
    finally:
        connection.close()


def test_a_server_with_keys_serves_listed_edges_and_refuses_the_rest_at_the_handshake(
    scenario_file: Path, keys: Path, caplog: pytest.LogCaptureFixture
) -> None:
    scenario = load_scenario(scenario_file)
    running = Running(scenario, load_server_keys(keys / "ours" / "server"))
    address = running.server.endpoint
    stranger = _stranger(keys)
    robot1 = load_edge_keys(keys / "ours" / "robot1")
    other_server = EdgeKeys(robot1.public, robot1.secret, stranger.public)  # not our server
    try:
        with caplog.at_level(logging.WARNING, logger="spo_des.live.auth"):
            assert _hello(address, load_edge_keys(keys / "ours" / "robot1")) == "ready"
            assert _hello(address, load_edge_keys(keys / "ours" / "robot2")) == "ready"
            for _ in range(2):
                assert "refused this edge's key" in _hello(address, stranger)
            assert "uses CURVE keys and this edge has none" in _hello(address, None)
            assert "failed: is it started with `--keys`" in _hello(address, other_server)
            # `spo-des live --server --keys` checks the server as its edge will connect
            check_server(address, load_edge_keys(keys / "ours" / "robot1"))
    finally:
        running.stop()
    logged = [r.getMessage() for r in caplog.records if "is not listed" in r.getMessage()]
    assert len(logged) == 1 and stranger.public.decode() in logged[0]  # once per key
    assert running.server.edge_list is not None and running.server.edge_list.refused >= 2
    assert running.server.stats.served == 0 and running.server.refusals.messages == 0


def test_an_edge_with_keys_is_told_when_the_server_has_none(
    scenario_file: Path, keys: Path
) -> None:
    running = Running(load_scenario(scenario_file), None)
    try:
        robot = load_edge_keys(keys / "ours" / "robot1")
        assert "failed: is it started with `--keys`" in _hello(running.server.endpoint, robot)
    finally:
        running.stop()


def test_across_two_processes_a_listed_edge_runs_its_episode_and_an_unlisted_one_is_refused(
    scenario_file: Path, keys: Path, tmp_path: Path
) -> None:
    """`spo-des serve --keys` as its own process; the live edge here, over loopback."""
    from spo_des.live.edge import run_live_episode
    from spo_des.live.study import local_server
    from spo_des.study.calibrate import Calibrator
    from spo_des.study.episode import EpisodeKey
    from spo_des.study.resources import EpisodeResources

    scenario = load_scenario(scenario_file, list(SERVED)).points()[0].scenario
    key, tube = EpisodeKey(0, "", "spo", "spo", 0), Calibrator()(scenario)
    log = tmp_path / "serve.err"
    with log.open("w") as err, EpisodeResources() as resources:
        server_keys = keys / "ours" / "server"
        with local_server(scenario_file, [], None, keys=server_keys, stderr=err) as server:
            row = run_live_episode(
                scenario, key, tube, resources, server.address,
                keys=load_edge_keys(keys / "ours" / "robot2"),
            ).row  # fmt: skip
            with pytest.raises(ServerLost, match="refused this edge's key"):
                run_live_episode(
                    scenario, key, tube, resources, server.address,
                    keys=_stranger(keys),
                )  # fmt: skip
            server.process.terminate()
            out, _ = server.process.communicate(timeout=WAIT_S)
    # served over CURVE: it ended because it executed the server's chunks
    assert (row["end_reason"], row["exec_steps"]) == ("max_steps", 10)
    assert row["pred_generated"] >= 10
    assert server.process.returncode == 0
    stopped = [line for line in out.splitlines() if line.startswith("stopped: ")]
    assert len(stopped) == 1 and "refused 0 messages" in stopped[0]
    assert log.read_text().count("is not listed") == 1
