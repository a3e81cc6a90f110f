"""An episode's assembly: the robots, their links and the cloud, wired and run to the end.

Per robot, the message path is wired in one place (``_wire``), as the README draws it::

    edge ─▶ uplink ─▶ cloud ─▶ (by robot) ─▶ downlink ─▶ edge

``cloud.robots`` robots share one ``CloudServer`` (its ``servers`` slots and optional
batching) and one SimPy environment; everything else is per robot: world, task seed,
links, strategy. One robot is the common case, built and run by the same code, so
robot 0 of a fleet draws from the very streams a lone robot would.
``cloud.shared_outages`` puts the robots in one cell: robot 0's outage schedule then
gates every robot's links.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import simpy

from spo_des.core.kernel import new_environment, tick_time_us
from spo_des.core.seeding import COMPONENTS, episode_streams, generator
from spo_des.core.service_profile import ServiceProfile, read_profile
from spo_des.core.trace import TickTrace
from spo_des.core.units import ms_to_us, s_to_us
from spo_des.models.protocols import FloatArray, SimSnapshot, Snapshotting, World
from spo_des.models.runtime.prediction_noise import PredictionNoise
from spo_des.network import OutageSchedule, build_link
from spo_des.network.link import Link
from spo_des.network.path import Demux, Wire
from spo_des.sim.cache import EdgeCache
from spo_des.sim.cloud import BatchCost, CloudServer, InferenceCost
from spo_des.sim.counters import Counters
from spo_des.sim.drift import Drift, Push, random_pushes, scenario_sensor_std
from spo_des.sim.edge import EdgeLimits, EdgeNode, EdgeState
from spo_des.sim.holds import HoldWatch, RestAnchor
from spo_des.sim.metrics import Accounting, episode_row
from spo_des.sim.pushes import PushReplayer, PushSchedule
from spo_des.sim.requests import RequestDesk
from spo_des.sim.verifier import Tube, TubeWeights, Verifier, nominal_weights
from spo_des.strategies import EdgeView, Strategy

if TYPE_CHECKING:
    from spo_des.robot.task import Task
    from spo_des.scenario.scenario import Scenario

Streams = dict[str, np.random.Generator]


def robot_streams(seed: int, point: int, replicate: int, robot: int) -> Streams:
    """Robot 0 gets the episode's streams; robot r > 0 its own, keyed by r as well."""
    if robot == 0:
        return episode_streams(seed, point, replicate)
    return {
        name: generator(seed, point, replicate, index, robot)
        for index, name in enumerate(COMPONENTS)
    }


@dataclass
class RobotRun:
    """One robot's parts, kept to measure it when the fleet's episode ends."""

    robot: int
    edge: EdgeNode
    desk: RequestDesk
    state: EdgeState
    cache: EdgeCache
    counters: Counters
    accounting: Accounting
    trace: TickTrace
    outages: OutageSchedule
    links: dict[str, Any]
    epsilon: float


@dataclass(frozen=True)
class EpisodeParts:
    """What every robot of one episode is built from; the fleet's robots share all of it.

    ``hold``: the SafeStop hold action (``sim.safe_stop``); ``alignment``: which state a
    cached entry is checked against; ``push_replay``: what each push moved, replayed
    (design.md §5.6), or None; ``clock``: live mode's wall clock, None in the DES.
    """

    env: simpy.Environment
    scenario: Scenario
    key: Any
    tube: Tube
    task: Task
    hold: Callable[[FloatArray], FloatArray]
    alignment: str
    push_replay: PushReplayer | None = None
    clock: Callable[[], int] | None = None


@dataclass
class EpisodeOutcome:
    """Per robot (robot 0 first): its episode row, its ticks, its joint velocities and
    what its edge recorded."""

    rows: list[dict[str, Any]]
    ticks: list[pa.Table]
    joint_vel: list[FloatArray]
    edges: list[EdgeState]


def make_cloud(
    env: simpy.Environment,
    scenario: Scenario,
    streams: Streams,
    models: Any,
    hold: Any,
    tube: Tube,
) -> CloudServer:
    """The scenario's cloud; ``models`` is (policy, world model, predict_last).

    Its service times draw from robot 0's ``cloud`` stream; a degraded oracle's errors
    (design.md §4.8) from its ``prediction_noise`` stream, in units of the tube's W.
    """
    cfg = scenario.cloud
    batching = None
    if cfg.batch_window_ms > 0:
        batching = BatchCost(
            cfg.batch_window_ms, cfg.batch_cost.base_ms, cfg.batch_cost.per_request_ms
        )
    policy, world_model, predict_last = models
    return CloudServer(
        env,
        servers=cfg.servers,
        cost=_service_cost(cfg),
        rng=streams["cloud"],
        policy=policy,
        world_model=world_model,
        hold_action=hold,
        predict_last=predict_last,
        batching=batching,
        prediction_noise=_prediction_noise(scenario, streams["prediction_noise"], tube.weights),
        spread_weights=tube.weights,
    )


def _service_cost(cfg: Any) -> InferenceCost | ServiceProfile:
    """The cost model, or the recorded profile that replaces it (design.md §2.8)."""
    if cfg.service.samples_file is not None:
        return read_profile(cfg.service.samples_file)
    return InferenceCost(cfg.base_ms, cfg.per_step_ms, cfg.spread)


def _prediction_noise(
    scenario: Scenario, rng: np.random.Generator, weights: FloatArray | TubeWeights
) -> PredictionNoise | None:
    """The degraded oracle's error, or None (no noise, or a size of 0: the oracle itself)."""
    cfg = scenario.model.prediction_noise
    if cfg is None or cfg.size == 0:
        return None
    return PredictionNoise(rng, nominal_weights(weights), size=cfg.size, growth=cfg.growth)


def cache_alignment(scenario: Scenario, label: str) -> str:
    """Which state a strategy's entries are checked against: its own, or the scenario's."""
    return scenario.strategy(label).strategy.cache_alignment or scenario.edge.verify_alignment


def simulate(
    scenario: Scenario,
    key: Any,
    tube: Tube,
    streams: Sequence[Streams],
    task: Any,
    worlds: Sequence[Any],
    models: tuple[Any, Any],
    hold: Any,
    runtime: Any = None,
    push_replay: Any = None,
) -> EpisodeOutcome:
    """Run every robot to its own end on one environment and cloud; one row per robot.

    ``tube``: W, ε and the hold watch's radius, settled before planning (study.calibrate).
    ``runtime`` runs the episode live instead (``spo_des.live.edge.LiveRuntime``): it
    supplies the cloud (a remote one), paces the environment by the host clock, and says
    whether the scenario's links shape the messages. Everything else is this code.
    ``push_replay`` (``robot.counterfactual.PushReplay``) measures what each push moved
    (design.md §5.6); without it no push is counted as moved.
    """
    env = new_environment()
    alignment = cache_alignment(scenario, key.strategy)
    if runtime is None:
        cloud = make_cloud(env, scenario, streams[0], (*models, alignment == "post"), hold, tube)
    else:
        cloud = runtime.make_cloud(env)
    replies = Demux()
    cloud.out = replies
    runs: list[RobotRun] = []
    clock = None if runtime is None else runtime.clock.now_us
    parts = EpisodeParts(env, scenario, key, tube, task, hold, alignment, push_replay, clock)
    for robot, (robot_stream, world) in enumerate(zip(streams, worlds, strict=True)):
        shared = runs[0].outages if runs and scenario.cloud.shared_outages else None
        run = _build_robot(parts, robot, robot_stream, world, shared)
        _wire(env, run, cloud, replies, shaped=runtime is None or runtime.shaped)
        runs.append(run)
    for event in scenario.events:
        if event.kind == "cloud_speed":
            cloud.set_speed(s_to_us(event.at_s), event.factor)
        for run in runs:
            _apply_link_event(event, run.links)
    for run in runs:
        run.edge.start()
    done = runs[0].edge.done if len(runs) == 1 else simpy.AllOf(env, [r.edge.done for r in runs])
    if runtime is None:
        env.run(until=done)
    else:
        runtime.run(env, done, runs[0].state)
    span_us = int(env.now)
    rows = [_row(run, parts, cloud, span_us) for run in runs]
    ticks = [
        run.trace.to_table(point=key.point, strategy=key.strategy, replicate=key.replicate)
        for run in runs
    ]
    joint_vel = [np.asarray(run.state.joint_vel) for run in runs]
    return EpisodeOutcome(rows, ticks, joint_vel, [run.state for run in runs])


def _row(run: RobotRun, parts: EpisodeParts, cloud: Any, span_us: int) -> dict[str, Any]:
    """One robot's episode row, once the whole fleet has ended."""
    scenario = parts.scenario
    run.accounting.close(run.cache)
    end_us = tick_time_us(run.state.ticks - 1, scenario.control.rate_hz)
    return episode_row(
        scenario=scenario,
        key=parts.key,
        task=parts.task,
        edge=run.state,
        bytes_up=run.desk.bytes_up,
        counters=run.counters,
        accounting=run.accounting,
        cloud=cloud,
        outage_us=run.outages.total_us(end_us + 1),
        rate_hz=scenario.control.rate_hz,
        epsilon=run.epsilon,
        robot=run.robot,
        cloud_span_us=span_us,
    )


def _build_robot(
    parts: EpisodeParts,
    robot: int,
    streams: Streams,
    world: World,
    shared: OutageSchedule | None,
) -> RobotRun:
    """Links, strategy, drift and edge node of one robot (wired to the cloud by ``_wire``).

    ``shared``: the fleet's one outage schedule (``cloud.shared_outages``), or None for
    the robot's own.
    """
    scenario, task, tube = parts.scenario, parts.task, parts.tube
    control, edge_cfg = scenario.control, scenario.edge
    horizon_us = s_to_us(control.time_limit_s)
    outages = shared if shared is not None else _outages(scenario, streams, horizon_us)
    links = _links(scenario, streams, outages)
    counters, state, accounting = Counters(), EdgeState(), Accounting()
    cache = EdgeCache(parts.alignment, counters)
    desk = RequestDesk(counters, robot)
    strategy = _strategy(scenario, parts.key, EdgeView(
        verifier=Verifier(tube.weights, tube.epsilon, task.components()),
        cache=cache,
        request_timeout_us=ms_to_us(edge_cfg.request_timeout_ms),
        is_outstanding=desk.is_outstanding,
        last_request_us=desk.last_sent_us,
        tick_us=control.tick_us,
        current_tick=lambda: state.ticks,
    ))  # fmt: skip
    pushes = _pushes(scenario, streams["drift"], list(scenario.events))
    trace = TickTrace()
    edge = EdgeNode(
        parts.env,
        world=world,
        strategy=strategy,
        desk=desk,
        drift=_drift(scenario, task, streams["drift"]),
        hold_action=parts.hold,
        limits=EdgeLimits(control.rate_hz, control.max_steps, horizon_us),
        pushes=PushSchedule(pushes, state.detection, parts.push_replay),
        outage_active=outages.active,
        trace=trace,
        state=state,
        robot=robot,
        rest=control.quiescence if control.quiescence.skip_holds else None,
        watch=_hold_watch(edge_cfg, tube, task),
        anchor=RestAnchor(edge_cfg.anchor_after, cache) if edge_cfg.anchor_after > 0 else None,
        clock=parts.clock,
        snapshot=_snapshot(scenario, world),
    )
    return RobotRun(
        robot, edge, desk, state, cache, counters, accounting, trace, outages, links, tube.epsilon
    )


def _links(scenario: Scenario, streams: Streams, outages: OutageSchedule) -> dict[str, Link]:
    """The robot's uplink and downlink, each drawing from its own stream, gated by ``outages``."""
    return {
        direction: build_link(
            getattr(scenario.network, direction),
            streams[direction],
            outages,
            direction=direction,
            outage_mode=scenario.outages.mode,
        )
        for direction in ("uplink", "downlink")
    }


def _snapshot(scenario: Scenario, world: World) -> Callable[[], SimSnapshot] | None:
    """``model.sync: exact``: what the edge sends the replica with each rollout's request
    (design.md §4.10); None under observation sync."""
    if scenario.model.sync != "exact":
        return None
    if not isinstance(world, Snapshotting):
        raise TypeError(f"model.sync exact needs a world with snapshot(); got {type(world)}")
    return world.snapshot


def _hold_watch(edge_cfg: Any, tube: Tube, task: Task) -> HoldWatch | None:
    """The hold watch (design.md §5.7) in the tube's nominal W, of the watch's radius, or
    None when off."""
    if not edge_cfg.hold_watch:
        return None
    return HoldWatch.on_objects(
        nominal_weights(tube.weights), tube.watch_epsilon, task.components()
    )


def _outages(scenario: Scenario, streams: Streams, horizon_us: int) -> OutageSchedule:
    events = scenario.events
    extra = [(s_to_us(e.at_s), ms_to_us(e.duration_ms)) for e in events if e.kind == "outage"]
    return OutageSchedule.generate(scenario.outages, streams["outages"], horizon_us, extra)


def _wire(
    env: simpy.Environment, run: RobotRun, cloud: Any, replies: Demux, *, shaped: bool = True
) -> None:
    """edge ─▶ uplink ─▶ cloud ─▶ (by robot) ─▶ meter ─▶ downlink ─▶ edge.

    Unshaped (live mode over a real network), the links are left out: the edge sends
    straight to the cloud and the meter hands replies straight to the edge.
    """
    accounting = run.accounting
    meter = accounting.meter()
    replies.outs[run.robot] = meter
    if not shaped:
        run.edge.out = cloud
        meter.out = run.edge
        return
    uplink = Wire(env, run.links["uplink"], name=f"robot {run.robot} uplink")
    downlink = Wire(env, run.links["downlink"], name=f"robot {run.robot} downlink")
    downlink.on_loss = accounting.lost_chunk
    run.edge.out = uplink
    uplink.out = cloud
    meter.out = downlink
    downlink.out = run.edge


def _drift(scenario: Scenario, task: Any, rng: np.random.Generator) -> Drift:
    sensor_std = scenario_sensor_std(scenario.drift, task)
    actuation = scenario.drift.actuation_noise_rad_s
    return Drift(rng, actuation_noise_rad_s=actuation, sensor_std=sensor_std)


def _strategy(scenario: Scenario, key: Any, view: EdgeView) -> Strategy:
    """The episode's strategy, with its parameters from the scenario."""
    return scenario.strategy(key.strategy).make(view)


def _pushes(scenario: Scenario, rng: np.random.Generator, events: list[Any]) -> list[Push]:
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


def _apply_link_event(event: Any, links: dict[str, Any]) -> None:
    """Scripted link changes take effect for what is sent from ``at_s`` on."""
    at_us = s_to_us(event.at_s)
    targets = ("uplink", "downlink") if getattr(event, "link", "both") == "both" else (event.link,)
    if event.kind == "link_delay":
        for name in targets:
            links[name].set_delay(at_us, event.delay_ms, event.jitter_ms)
    elif event.kind == "link_bandwidth":
        for name in targets:
            links[name].set_bandwidth(at_us, event.bandwidth_mbps)
