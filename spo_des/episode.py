"""One episode: build the edge world, links, cloud and strategy from a scenario; run; measure."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pyarrow as pa

from spo_des.cache import EdgeCache
from spo_des.cloud import CloudServer, InferenceCost
from spo_des.drift import Drift, Push, random_pushes, sensor_std_vector
from spo_des.edge import EdgeLimits, EdgeNode, EdgeState
from spo_des.kernel import call_at, new_environment
from spo_des.messages import Chunk, Request
from spo_des.metrics import Accounting, episode_row
from spo_des.models.protocols import FloatArray
from spo_des.network import OutageSchedule, build_link
from spo_des.resources import EpisodeResources
from spo_des.safe_stop import make_safe_stop
from spo_des.seeding import episode_streams
from spo_des.strategies import Counters, EdgeView, make_strategy
from spo_des.trace import TickTrace
from spo_des.units import ms_to_us, s_to_us
from spo_des.verifier import Verifier


@dataclass(frozen=True)
class EpisodeKey:
    """Identifies an episode: (sweep point, strategy label, replicate)."""

    point: int
    point_label: str
    strategy: str
    kind: str
    replicate: int

    @property
    def name(self) -> str:
        return f"p{self.point:03d}-{self.strategy}-r{self.replicate:03d}"


@dataclass
class EpisodeResult:
    row: dict[str, Any]
    ticks: pa.Table
    physics_steps: int = 0  # stepSimulation calls, edge world and cloud replica together
    # executed arm joint velocities (rad/s), before the first tick then after each tick
    joint_vel: FloatArray | None = None


def run_episode(
    scenario: Any,
    key: EpisodeKey,
    weights: FloatArray,
    resources: EpisodeResources | None = None,
) -> EpisodeResult:
    """Run one episode of ``scenario`` (a sweep point's Scenario) to its end.

    ``resources`` lends worlds and models reused across episodes; without it the
    episode builds its own and releases them at the end.
    """
    if resources is None:
        with EpisodeResources() as own:
            return run_episode(scenario, key, weights, own)
    streams = episode_streams(scenario.seed, key.point, key.replicate)
    task = resources.task(scenario.task)
    world = resources.edge_world(scenario)
    policy, world_model = resources.models(scenario)
    steps_before = world.physics_steps + _physics_steps(world_model)
    world.reset(streams["task_init"])
    begin = getattr(world_model, "begin_episode", None)
    if begin is not None:
        begin()
    result = _simulate(
        scenario, key, weights, streams, task, world, policy, world_model,
        make_safe_stop(task, scenario.edge, 1.0 / scenario.control.rate_hz),
    )  # fmt: skip
    result.physics_steps = world.physics_steps + _physics_steps(world_model) - steps_before
    return result


def _simulate(scenario, key, weights, streams, task, world, policy, world_model, hold):
    env = new_environment()
    control, edge_cfg, drift_cfg = scenario.control, scenario.edge, scenario.drift
    horizon_us = s_to_us(control.time_limit_s)
    events = list(scenario.events)
    extra = [(s_to_us(e.at_s), ms_to_us(e.duration_ms)) for e in events if e.kind == "outage"]
    outages = OutageSchedule.generate(scenario.outages, streams["outages"], horizon_us, extra)
    mode = scenario.outages.mode
    links = {
        direction: build_link(
            getattr(scenario.network, direction),
            streams[direction],
            outages,
            direction=direction,
            outage_mode=mode,
        )
        for direction in ("uplink", "downlink")
    }
    epsilon = edge_cfg.epsilon_base if edge_cfg.epsilon_base is not None else task.epsilon_default
    verifier = Verifier(weights, epsilon, task.components())
    alignment = "pre" if key.kind == "blocking" else edge_cfg.verify_alignment
    cache = EdgeCache(alignment)
    counters = Counters()
    state = EdgeState()
    view = EdgeView(
        verifier=verifier,
        cache=cache,
        counters=counters,
        request_timeout_us=ms_to_us(edge_cfg.request_timeout_ms),
        is_outstanding=lambda: bool(state.outstanding),
        last_request_us=lambda: state.last_request_us,
        tick_us=control.tick_us,
        current_tick=lambda: state.ticks,
    )
    strategy = make_strategy(key.kind, _strategy_params(scenario, key), view)
    accounting = Accounting()
    edge_holder: list[EdgeNode] = []

    def send_down(chunk: Chunk) -> None:
        accounting.generated_chunks.append(chunk)
        accounting.bytes_down += chunk.size_bytes()
        delivery = links["downlink"].transmit(int(env.now), chunk.size_bytes())
        if delivery is None:
            accounting.lost += chunk.horizon
            chunk.discarded += chunk.horizon
        else:
            call_at(env, delivery, lambda: edge_holder[0].deliver(chunk), urgent=True)

    cloud_cfg = scenario.cloud
    cloud = CloudServer(
        env,
        servers=cloud_cfg.servers,
        cost=InferenceCost(cloud_cfg.base_ms, cloud_cfg.per_step_ms, cloud_cfg.spread),
        rng=streams["cloud"],
        policy=policy,
        world_model=world_model,
        hold_action=hold,
        predict_last=alignment == "post",
        reply=send_down,
    )

    def send_up(request: Request) -> None:
        delivery = links["uplink"].transmit(int(env.now), request.size_bytes())
        if delivery is not None:
            call_at(env, delivery, lambda: cloud.receive(request), urgent=True)

    pushes = _pushes(scenario, streams["drift"], events)
    for event in events:
        _apply_event(event, links, cloud)
    sensor_std = sensor_std_vector(
        task.components(),
        task.d_s,
        joint_pos_rad=drift_cfg.sensor_noise.joint_pos_rad,
        joint_vel_rad_s=drift_cfg.sensor_noise.joint_vel_rad_s,
        object_pos_m=drift_cfg.sensor_noise.object_pos_m,
    )
    drift = Drift(
        streams["drift"],
        actuation_noise_rad_s=drift_cfg.actuation_noise_rad_s,
        sensor_std=sensor_std,
    )
    trace = TickTrace()
    edge = EdgeNode(
        env,
        world=world,
        strategy=strategy,
        cache=cache,
        drift=drift,
        hold_action=hold,
        send=send_up,
        limits=EdgeLimits(control.rate_hz, control.max_steps, horizon_us),
        pushes=pushes,
        outage_active=outages.active,
        trace=trace,
        state=state,
    )
    edge_holder.append(edge)
    edge.start()
    env.run(until=edge.done)
    end_us = int(env.now)
    accounting.close(cache, counters)
    row = episode_row(
        scenario=scenario,
        key=key,
        task=task,
        edge=state,
        counters=counters,
        accounting=accounting,
        cloud=cloud,
        outage_us=outages.total_us(end_us + 1),
        rate_hz=control.rate_hz,
        epsilon=epsilon,
    )
    table = trace.to_table(point=key.point, strategy=key.strategy, replicate=key.replicate)
    return EpisodeResult(row, table, joint_vel=np.asarray(state.joint_vel))


def _physics_steps(model: Any) -> int:
    replica = getattr(model, "world", None)
    return int(getattr(replica, "physics_steps", 0))


def _strategy_params(scenario: Any, key: EpisodeKey) -> dict[str, Any]:
    for spec in scenario.strategies:
        if spec.label == key.strategy:
            return dict(spec.params)
    raise KeyError(f"strategy {key.strategy!r} is not in the scenario")


def _pushes(scenario: Any, rng: np.random.Generator, events: list[Any]) -> list[Push]:
    pushes = [
        Push(s_to_us(e.at_s), e.target, tuple(float(v) for v in e.impulse_ns))  # type: ignore[arg-type]
        for e in events
        if e.kind == "push"
    ]
    cfg = scenario.drift.pushes
    pushes += random_pushes(
        rng,
        rate_hz=cfg.rate_hz,
        impulse_ns=cfg.impulse_ns,
        targets=list(cfg.targets),
        horizon_s=scenario.control.time_limit_s,
    )
    return pushes


def _apply_event(event: Any, links: dict[str, Any], cloud: CloudServer) -> None:
    """Scripted step changes take effect for what is sent (or served) from ``at_s`` on."""
    at_us = s_to_us(event.at_s)
    targets = ("uplink", "downlink") if getattr(event, "link", "both") == "both" else (event.link,)
    if event.kind == "link_delay":
        for name in targets:
            links[name].set_delay(at_us, event.delay_ms, event.jitter_ms)
    elif event.kind == "link_bandwidth":
        for name in targets:
            links[name].set_bandwidth(at_us, event.bandwidth_mbps)
    elif event.kind == "cloud_speed":
        cloud.set_speed(at_us, event.factor)
