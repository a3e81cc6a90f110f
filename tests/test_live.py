"""Live mode with its real parts: a `spo-des serve` process, ZeroMQ over loopback, the
PyBullet world paced by the host clock, the scenario's links as the shaper.

Nothing here asserts a time: the live episode's facts that do not depend on the
machine's speed (every tick ran, the server answered, the schema, the end of the
episode) are checked, and lateness is reported by `make live-check`, not tested.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml

from spo_des.core.messages import Chunk, Pull, Request
from spo_des.core.results import EPISODE_SCHEMA, TICK_SCHEMA
from spo_des.live import protocol
from spo_des.live.edge import RemoteCloud, run_live_episode
from spo_des.live.study import local_server, run_live
from spo_des.live.transport import ServerLost
from spo_des.scenario import load_scenario
from spo_des.study.episode import EpisodeKey
from spo_des.study.resources import EpisodeResources
from spo_des.study.run import Calibrator

SECONDS = 2.0  # of real time per live episode
#: Episodes whose server is lost end when the loss is noticed (about 1 s after, for a
#: hung server); their time limit only has to be out of reach.
LOSS_TIME_LIMIT = ("control.time_limit_s=20",)

SCENARIO = {
    "name": "live_test",
    "task": "stack_blocks",
    "control": {"rate_hz": 50, "max_steps": 600, "time_limit_s": SECONDS},
    "network": {"uplink": "delay 20ms 5ms", "downlink": "delay 20ms 5ms"},
    "model": {"kind": "oracle"},
    "edge": {"epsilon_base": 20},
    "strategies": {"spo": {"k_min": 2, "k_max": 10, "beta": 1}},
    "seed": 0,
    "replicates": 1,
}


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("live") / "live_test.yaml"
    path.write_text(yaml.safe_dump(SCENARIO), encoding="utf-8")
    return path


def _job(path: Path, overrides: tuple[str, ...] = ()) -> tuple[Any, Any, Any]:
    scenario = load_scenario(path, list(overrides))
    point = scenario.points()[0].scenario
    spec = point.strategies[0]
    return point, EpisodeKey(0, "", spec.label, spec.kind, 0), Calibrator()(point)


def test_a_request_and_a_reply_cross_the_wire_in_the_sizes_the_des_charges() -> None:
    rng = np.random.default_rng(0)
    queued = rng.normal(size=(3, 8))
    obs = rng.normal(size=31)
    request = Request(7, 120_000, rng.normal(size=31), 6, True, queued_actions=queued,
                      start_tick=42, awaits_pull=True, must_go=True, label=9,
                      from_rest=True)  # fmt: skip
    frame = protocol.encode_request(request)
    assert len(frame) == request.size_bytes()
    back = protocol.decode_request(frame)
    assert (back.request_id, back.obs_time_us, back.horizon, back.start_tick, back.label) == (
        7, 120_000, 6, 42, 9,
    )  # fmt: skip
    assert back.from_hold and back.rollout and back.awaits_pull and back.must_go
    assert back.from_rest
    plain = protocol.decode_request(protocol.encode_request(Request(0, 0, obs, 1, True)))
    assert not (plain.from_rest or plain.awaits_pull or plain.must_go)
    pull = protocol.encode_pull(Pull(0, 123_456))
    assert len(pull) == Pull(0, 0).size_bytes()
    assert protocol.decode_pull(pull) == Pull(0, 123_456)
    np.testing.assert_array_equal(back.observation, request.observation.astype(np.float32))
    assert back.queued_actions is not None
    np.testing.assert_array_equal(back.queued_actions, request.queued_actions.astype(np.float32))
    states, actions = rng.normal(size=(6, 31)), rng.normal(size=(6, 8))
    reply = protocol.encode_reply(7, states, actions, service_us=1234, queue_us=5, batch=2)
    assert len(reply) == Chunk(7, 0, states, actions).size_bytes()
    got = protocol.decode_reply(reply)
    assert (got.request_id, got.service_us, got.queue_us, got.batch) == (7, 1234, 5, 2)
    np.testing.assert_array_equal(got.states, states.astype(np.float32))
    with pytest.raises(protocol.ProtocolError, match="version"):
        protocol.message_type(reply[:1] + bytes([99]) + reply[2:])
    with pytest.raises(protocol.ProtocolError, match="header says"):
        protocol.decode_reply(reply[:-4])


def test_a_live_study_runs_against_a_real_server_and_writes_the_des_schema(
    scenario_file: Path, tmp_path: Path
) -> None:
    scenario = load_scenario(scenario_file)
    out = tmp_path / "run"
    profile = tmp_path / "profile.parquet"
    with local_server(scenario_file, [], profile) as server:
        summary = run_live(scenario, out, address=server.address, report=True)
    assert summary.failures == [] and summary.ran == 1
    episodes = pq.read_table(out / "episodes.parquet")
    assert episodes.schema == EPISODE_SCHEMA
    row = episodes.to_pylist()[0]
    # every tick of the time limit ran, and the real server's chunks were executed
    assert row["ticks"] == round(SECONDS * 50) and row["end_reason"] == "time_limit"
    assert row["requests"] > 0 and row["pred_generated"] > 0 and row["exec_steps"] > 0
    assert row["cloud_busy_s"] > 0  # the server measured its compute and said so
    ticks = pq.read_table(out / "ticks.parquet")
    assert ticks.column_names == [*TICK_SCHEMA.names, "tick_late_ms", "tick_busy_ms"]
    assert ticks.num_rows == row["ticks"]
    late = np.asarray(ticks.column("tick_late_ms"))
    assert np.all(late >= 0)  # no tick ran before its time
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["mode"] == "live" and manifest["live"]["shaper"] == "scenario"
    assert set(manifest["live"]["tick_late_ms"]) == {"p50", "p99", "max"}
    assert (out / "report" / "summary.md").exists()  # `spo-des report` works unchanged
    # the live-vs-DES comparison reads live folders (here against itself: no gap)
    from spo_des.analysis.live_check import compare, markdown

    table = compare(out, out)
    assert set(table["metric"]) >= {"idle_s", "hit_rate", "staleness_p50_ms"}
    assert (table["gap"].fillna(0) == 0).all()
    assert table["met"].dropna().all()
    assert "live spo; DES spo: the same" in markdown(table)
    served = pq.read_table(profile).to_pylist()
    # what the server served, each with its real compute time (requests still on the
    # uplink when the episode ended were never sent)
    assert 1 <= len(served) <= row["requests"]
    assert all(r["service_us"] > 0 and 2 <= r["horizon"] <= 10 for r in served)


def _after_third_reply(monkeypatch: pytest.MonkeyPatch, action: Any) -> list[bytes]:
    """Run ``action`` once the edge has received its third reply (the server's fate is
    then decided mid-episode, at a point that does not depend on timing); returns the
    replies received."""
    receive = RemoteCloud.receive
    replies: list[bytes] = []

    def receive_then_act(self: RemoteCloud, frame: bytes) -> None:
        receive(self, frame)
        replies.append(frame)
        if len(replies) == 3:
            action()

    monkeypatch.setattr(RemoteCloud, "receive", receive_then_act)
    return replies


def test_a_server_that_dies_mid_episode_gives_a_clean_hold_and_a_clear_error(
    scenario_file: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    scenario, key, weights = _job(scenario_file, LOSS_TIME_LIMIT)
    with local_server(scenario_file, [], None) as server:
        replies = _after_third_reply(monkeypatch, server.process.kill)
        with EpisodeResources() as resources, pytest.raises(ServerLost) as lost:
            run_live_episode(scenario, key, weights, resources, server.address)
    message = str(lost.value)
    assert "closed" in message and "the robot was held" in message
    assert len(replies) == 3


def test_a_server_that_hangs_mid_episode_is_noticed_by_its_heartbeats(
    scenario_file: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A stopped server keeps its TCP connection open: only the heartbeats can tell."""
    import signal

    scenario, key, weights = _job(scenario_file, LOSS_TIME_LIMIT)
    with local_server(scenario_file, [], None) as server:
        _after_third_reply(monkeypatch, lambda: server.process.send_signal(signal.SIGSTOP))
        try:
            with EpisodeResources() as resources, pytest.raises(ServerLost) as lost:
                run_live_episode(scenario, key, weights, resources, server.address)
        finally:
            server.process.send_signal(signal.SIGCONT)
    assert "closed" in str(lost.value) and "the robot was held" in str(lost.value)


def test_without_the_shaper_messages_skip_the_scenarios_links(scenario_file: Path) -> None:
    """Links of 2 s each way would answer nothing within a 2 s episode; unshaped, the
    loopback answers."""
    slow = {"uplink": "delay 2000ms", "downlink": "delay 2000ms"}
    document = {**SCENARIO, "network": slow}
    path = scenario_file.parent / "slow.yaml"
    path.write_text(yaml.safe_dump(document), encoding="utf-8")
    scenario, key, weights = _job(path)
    rows = {}
    with local_server(path, [], None) as server, EpisodeResources() as resources:
        for shaper in ("scenario", "none"):
            rows[shaper] = run_live_episode(
                scenario, key, weights, resources, server.address, shaper=shaper
            ).row
    assert rows["scenario"]["pred_generated"] == 0 and rows["scenario"]["exec_steps"] == 0
    assert rows["none"]["pred_generated"] > 0 and rows["none"]["exec_steps"] > 0


def test_an_edge_with_no_server_fails_with_the_address_not_a_hang(scenario_file: Path) -> None:
    scenario, key, weights = _job(scenario_file)
    with EpisodeResources() as resources, pytest.raises(ServerLost, match="no cloud server"):
        run_live_episode(
            scenario, key, weights, resources, "tcp://127.0.0.1:9", connect_timeout_s=0.5
        )


def test_one_server_serves_two_edges_at_once(scenario_file: Path, tmp_path: Path) -> None:
    """Two live edges (threads, each with its own world) on one server, at the same time."""
    import threading

    scenario, key, weights = _job(scenario_file)
    rows: dict[int, dict[str, Any]] = {}
    errors: list[BaseException] = []

    def edge(replicate: int, address: str) -> None:
        try:
            with EpisodeResources() as resources:
                episode_key = EpisodeKey(0, "", key.strategy, key.kind, replicate)
                rows[replicate] = run_live_episode(
                    scenario, episode_key, weights, resources, address
                ).row
        except BaseException as error:  # reported below, in the test's thread
            errors.append(error)

    with local_server(scenario_file, [], tmp_path / "profile.parquet") as server:
        edges = [threading.Thread(target=edge, args=(r, server.address)) for r in (0, 1)]
        for thread in edges:
            thread.start()
        for thread in edges:
            thread.join()
    assert errors == []
    for replicate in (0, 1):
        assert rows[replicate]["replicate"] == replicate
        assert rows[replicate]["ticks"] == round(SECONDS * 50)
        assert rows[replicate]["pred_generated"] > 0
    # both edges were served: more requests than either sent (at most one each was
    # still on its uplink when its episode ended)
    served = pq.read_table(tmp_path / "profile.parquet").num_rows
    assert max(rows[0]["requests"], rows[1]["requests"]) < served
    assert served <= rows[0]["requests"] + rows[1]["requests"]


def _hello(scenario: Any, key: Any, weights: Any) -> bytes:
    from spo_des.live.edge import hello

    return protocol.encode_control(protocol.HELLO, hello(scenario, key, weights))


def _answers(sockets: list[Any], count: int) -> list[tuple[int, bytes]]:
    """The next ``count`` frames from any of ``sockets``, as (socket index, frame)."""
    import zmq

    poller = zmq.Poller()
    for socket in sockets:
        poller.register(socket, zmq.POLLIN)
    got: list[tuple[int, bytes]] = []
    while len(got) < count:
        events = dict(poller.poll(30_000))
        assert events, "the server did not answer within 30 s"
        for index, socket in enumerate(sockets):
            if socket in events:
                got.append((index, socket.recv()))
    return got


def test_the_server_batches_requests_of_two_edges_and_evicts_a_waiting_observation(
    scenario_file: Path,
) -> None:
    """The real server in a thread, two edge sockets; a batch window of 2 s holds every
    request sent here in one batch, so what is batched and evicted does not depend on
    timing."""
    import threading

    import zmq

    from spo_des.live.server import Server

    scenario = load_scenario(scenario_file, ["cloud.batch_window_ms=2000"])
    point, key, weights = _job(scenario_file)
    server = Server(scenario, "tcp://127.0.0.1:*")
    server.start()
    thread = threading.Thread(target=server.run)
    thread.start()
    context = zmq.Context()
    edges = [context.socket(zmq.DEALER) for _ in range(2)]
    try:
        for socket in edges:
            socket.connect(server.endpoint)
            socket.send(_hello(point, key, weights))
        ready = _answers(edges, 2)
        assert sorted(i for i, _ in ready) == [0, 1]
        assert all(protocol.message_type(f) == protocol.READY for _, f in ready)
        with EpisodeResources() as resources:
            world = resources.edge_world(point)
            world.make_fresh()
            world.reset(np.random.default_rng(0))
            observation = world.state()

        def request(request_id: int, awaits_pull: bool, must_go: bool = False) -> bytes:
            message = Request(
                request_id, 0, observation, 4, False, awaits_pull=awaits_pull, must_go=must_go
            )
            return protocol.encode_request(message)

        edges[0].send(request(0, awaits_pull=False))
        edges[1].send(request(0, awaits_pull=True, must_go=True))
        edges[1].send(request(1, awaits_pull=True))  # evicts the waiting must-go 0
        edges[1].send(protocol.encode_pull(Pull(0, 0)))  # LeRobot's GetActions: serves 1
        replies = _answers(edges, 2)
    finally:
        server.stopping.set()
        thread.join()
        for socket in edges:
            socket.close(0)
        context.term()
    decoded = {index: protocol.decode_reply(frame) for index, frame in replies}
    assert sorted(decoded) == [0, 1]
    assert decoded[0].request_id == 0 and decoded[1].request_id == 1  # 0 was evicted
    assert decoded[0].batch == decoded[1].batch == 2
    for reply in decoded.values():  # a 4-step chunk rolled out from the observation sent
        assert reply.actions.shape[0] == 4
        np.testing.assert_array_equal(reply.states[0], observation.astype(np.float32))


def test_the_pacing_ceiling_ticks_every_tick_never_early() -> None:
    from spo_des.live.pacing import pacing_lateness

    result = pacing_lateness(0.2, rate_hz=50)
    assert result["ticks"] == 10
    assert 0 <= result["p50"] <= result["p99"] <= result["max"]


def test_the_hello_carries_the_tubes_nominal_weights(scenario_file: Path) -> None:
    """A residual tube with rows for hold-start chunks (design.md §3.10) is no plain
    array: the server draws a degraded oracle's noise in its nominal W."""
    from spo_des.live.edge import hello
    from spo_des.sim.verifier import TubeWeights

    scenario, key, weights = _job(scenario_file)
    tube = TubeWeights(np.asarray(weights) * 2.0, np.ones((3, len(weights))))
    document = hello(scenario, key, tube)
    assert document["weights"] == [float(w) for w in tube.nominal]
    assert document["predict_last"] is (scenario.edge.verify_alignment == "post")
