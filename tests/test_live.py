"""Live mode with its real parts: a `spo-des serve` process, ZeroMQ over loopback, the
PyBullet world paced by the host clock, the scenario's links as the shaper.

Nothing here asserts a time, and nothing waits for one: an episode that must be served
runs until the edge has executed ``SERVED_STEPS`` of the server's actions (its
``max_steps``), under a time limit that is only a cap, so it ends served however loaded
the machine is; an episode that runs to its time limit asks nothing of the server's
speed. What is checked is what was served and how the episode ended; lateness is
reported by `make live-check`, not tested.
"""

from __future__ import annotations

import dataclasses
import json
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml
from helpers import live_scenario

from spo_des.core.messages import Chunk, Pull, Request
from spo_des.core.results import EPISODE_SCHEMA, TICK_SCHEMA
from spo_des.live import protocol
from spo_des.live.edge import RemoteCloud, run_live_episode
from spo_des.live.study import local_server, run_live
from spo_des.live.transport import Connection, ServerLost
from spo_des.scenario import load_scenario
from spo_des.study.calibrate import Calibrator
from spo_des.study.episode import EpisodeKey
from spo_des.study.resources import EpisodeResources

SECONDS = 2.0  # of real time, for an episode that runs to its time limit
#: An episode that must be served ends once the edge has executed this many actions of
#: the server's chunks; its time limit (a cap no healthy run comes near, on any load) only
#: stops a broken one.
SERVED_STEPS = 10
CAP_S = 300
UNTIL_SERVED = (f"control.max_steps={SERVED_STEPS}", f"control.time_limit_s={CAP_S}")
#: Episodes whose server is lost end when the loss is noticed (about 1 s after, for a
#: hung server); their time limit only has to be out of reach.
LOSS_TIME_LIMIT = (f"control.time_limit_s={CAP_S}",)

SCENARIO = live_scenario("live_test", time_limit_s=SECONDS)


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("live") / "live_test.yaml"
    path.write_text(yaml.safe_dump(SCENARIO), encoding="utf-8")
    return path


def _point(path: Path, overrides: tuple[str, ...] = ()) -> Any:
    return load_scenario(path, list(overrides)).points()[0].scenario


def _job(path: Path, overrides: tuple[str, ...] = ()) -> tuple[Any, Any, Any]:
    point = _point(path, overrides)
    spec = point.strategies[0]
    return point, EpisodeKey(0, "", spec.label, spec.kind, 0), Calibrator()(point)


def _served(row: dict[str, Any]) -> None:
    """The episode ended because the server's chunks were executed, not at its cap."""
    assert (row["end_reason"], row["exec_steps"]) == ("max_steps", SERVED_STEPS)
    assert row["pred_generated"] >= SERVED_STEPS and row["ticks"] > SERVED_STEPS


def test_a_request_and_a_reply_cross_the_wire_in_the_sizes_the_des_charges() -> None:
    rng = np.random.default_rng(0)
    queued = rng.normal(size=(3, 8))
    obs = rng.normal(size=31)
    request = Request(7, 120_000, rng.normal(size=31), 6, True, queued_actions=queued,
                      start_tick=42, awaits_pull=True, must_go=True, label=9,
                      from_rest=True)  # fmt: skip
    frame = protocol.encode_request(request, 8)
    assert len(frame) == request.size_bytes()
    back = protocol.decode_request(frame)
    assert (back.request_id, back.obs_time_us, back.horizon, back.start_tick, back.label) == (
        7, 120_000, 6, 42, 9,
    )  # fmt: skip
    assert back.from_hold and back.rollout and back.awaits_pull and back.must_go
    assert back.from_rest
    plain = protocol.decode_request(protocol.encode_request(Request(0, 0, obs, 1, True), 8))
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
    scenario = load_scenario(scenario_file, list(UNTIL_SERVED))
    out = tmp_path / "run"
    profile = tmp_path / "profile.parquet"
    with local_server(scenario_file, [], profile) as server:
        summary = run_live(
            scenario, out, address=server.address, overrides=UNTIL_SERVED, report=True
        )
    assert summary.failures == [] and summary.ran == 1
    episodes = pq.read_table(out / "episodes.parquet")
    assert episodes.schema == EPISODE_SCHEMA
    row = episodes.to_pylist()[0]
    _served(row)  # the real server's chunks were executed
    assert row["requests"] > 0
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
    replies received (a reply already on its way may follow the third)."""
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
    scenario, key, tube = _job(scenario_file, LOSS_TIME_LIMIT)
    with local_server(scenario_file, [], None) as server:
        replies = _after_third_reply(monkeypatch, server.process.kill)
        with EpisodeResources() as resources, pytest.raises(ServerLost) as lost:
            run_live_episode(scenario, key, tube, resources, server.address)
    message = str(lost.value)
    assert "closed" in message and "the robot was held" in message
    assert len(replies) >= 3  # it died mid-episode, after serving three


def test_a_server_that_hangs_mid_episode_is_noticed_by_its_heartbeats(
    scenario_file: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A stopped server keeps its TCP connection open: only the heartbeats can tell."""
    import signal

    scenario, key, tube = _job(scenario_file, LOSS_TIME_LIMIT)
    with local_server(scenario_file, [], None) as server:
        _after_third_reply(monkeypatch, lambda: server.process.send_signal(signal.SIGSTOP))
        try:
            with EpisodeResources() as resources, pytest.raises(ServerLost) as lost:
                run_live_episode(scenario, key, tube, resources, server.address)
        finally:
            server.process.send_signal(signal.SIGCONT)
    assert "closed" in str(lost.value) and "the robot was held" in str(lost.value)


def test_without_the_shaper_messages_skip_the_scenarios_links(scenario_file: Path) -> None:
    """Links of 2 s each way answer nothing within a 2 s episode (a request reaches the
    server's side of the uplink at 2 s at the earliest, after the last tick); unshaped,
    the loopback answers, and that episode runs until it has been served."""
    slow = {"uplink": "delay 2000ms", "downlink": "delay 2000ms"}
    document = {**SCENARIO, "network": slow}
    path = scenario_file.parent / "slow.yaml"
    path.write_text(yaml.safe_dump(document), encoding="utf-8")
    shaped, key, tube = _job(path)
    unshaped = _point(path, UNTIL_SERVED)
    with local_server(path, [], None) as server, EpisodeResources() as resources:
        rows = {
            shaper: run_live_episode(
                scenario, key, tube, resources, server.address, shaper=shaper
            ).row
            for shaper, scenario in (("scenario", shaped), ("none", unshaped))
        }
    assert (rows["scenario"]["end_reason"], rows["scenario"]["ticks"]) == (
        "time_limit", round(SECONDS * 50),
    )  # fmt: skip
    assert rows["scenario"]["pred_generated"] == 0 and rows["scenario"]["exec_steps"] == 0
    _served(rows["none"])


def test_an_edge_with_no_server_fails_with_the_address_not_a_hang(scenario_file: Path) -> None:
    scenario, key, tube = _job(scenario_file)
    # Nothing listens on port 9: the connection is refused, and said so at once.
    refused = r"the cloud server at tcp://127\.0\.0\.1:9 refused the connection"
    with EpisodeResources() as resources, pytest.raises(ServerLost, match=refused):
        run_live_episode(scenario, key, tube, resources, "tcp://127.0.0.1:9", connect_timeout_s=30)


def test_one_server_serves_two_edges_at_once(
    scenario_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Two live edges (threads, each with its own world) on one server, at the same time.

    Each edge waits for the other after its hello and again after its first reply, so
    both episodes are open on the server when each is served, whatever the load (a server
    that served one session at a time would never get past the second wait). Each then
    runs on until it has executed ``SERVED_STEPS`` of the server's actions.
    """
    scenario, key, tube = _job(scenario_file, UNTIL_SERVED)
    opened, answered = threading.Barrier(2, timeout=CAP_S), threading.Barrier(2, timeout=CAP_S)
    request_reply, receive = Connection.request_reply, RemoteCloud.receive

    def hello_then_wait(self: Connection, kind: int, document: Any, timeout_s: float) -> bytes:
        frame = request_reply(self, kind, document, timeout_s)
        opened.wait()  # both sessions are open before either episode starts
        return frame

    def receive_then_wait(self: RemoteCloud, frame: bytes) -> None:
        first = not self.hops
        receive(self, frame)
        if first and self.hops:
            answered.wait()  # neither goes on (or ends) before both have been served

    monkeypatch.setattr(Connection, "request_reply", hello_then_wait)
    monkeypatch.setattr(RemoteCloud, "receive", receive_then_wait)
    episodes: dict[int, Any] = {}
    errors: list[BaseException] = []

    def edge(replicate: int, address: str) -> None:
        try:
            with EpisodeResources() as resources:
                episode_key = EpisodeKey(0, "", key.strategy, key.kind, replicate)
                episodes[replicate] = run_live_episode(
                    scenario, episode_key, tube, resources, address
                )
        except BaseException as error:  # reported below, in the test's thread
            errors.append(error)
            opened.abort()  # the other edge stops waiting for this one
            answered.abort()

    profile = tmp_path / "profile.parquet"
    with local_server(scenario_file, [], profile) as server:
        edges = [threading.Thread(target=edge, args=(r, server.address)) for r in (0, 1)]
        for thread in edges:
            thread.start()
        for thread in edges:
            thread.join()
    assert errors == []
    for replicate in (0, 1):
        assert episodes[replicate].row["replicate"] == replicate
        _served(episodes[replicate].row)
    # the server recorded every request it served, before its reply left: at least the
    # replies the edges got, at most the requests they sent
    served = pq.read_table(profile).num_rows
    got = sum(len(episode.hops) for episode in episodes.values())
    assert 2 <= got <= served <= sum(episode.sent for episode in episodes.values())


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

    scenario, key, settled = _job(scenario_file)
    nominal = np.asarray(settled.weights)
    weights = TubeWeights(nominal * 2.0, np.ones((3, len(nominal))))
    document = hello(scenario, key, dataclasses.replace(settled, weights=weights))
    assert document["weights"] == [float(w) for w in weights.nominal]
    assert document["predict_last"] is (scenario.edge.verify_alignment == "post")
