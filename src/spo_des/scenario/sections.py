"""The smaller sections of a scenario: control loop, cloud, drift, report.

The edge and model sections have modules of their own (``edge_section.py``,
``model_section.py``); their names are importable from here too, where they lived first.

Defaults live in the dataclass fields and nowhere else: each field is declared once with
``schema.settings.setting`` (default, bounds, meaning), the parsers read by those
declarations, and the docs' tables are written from them. A scenario file holds only
what differs, and the resolved document written beside the results is these dataclasses
with every field filled in. Field names are the file's keys.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from spo_des.core.constants import (
    CONTROL_RATE_HZ,
    REST_ANGULAR_RAD_S,
    REST_FINGER_VEL_M_S,
    REST_JOINT_VEL_RAD_S,
    REST_LINEAR_M_S,
)
from spo_des.core.service_profile import read_profile
from spo_des.core.units import s_to_us
from spo_des.robot.physics import PhysicsConfig
from spo_des.scenario.edge_section import (
    CALIBRATION_KINDS,
    EPSILON_RULES,
    PANDA_ACCEL_RAD_S2,
    PANDA_JERK_RAD_S3,
    SAFE_STOPS,
    VERIFY_ALIGNMENTS,
    CalibrationConfig,
    EdgeConfig,
    SafeStopLimits,
    parse_edge,
    rest_anchor_default,
)
from spo_des.scenario.model_section import (
    MODEL_KINDS,
    ModelConfig,
    PredictionNoiseConfig,
    TrainSpec,
    parse_model,
)
from spo_des.schema.fields import FieldError, Fields, check_string, join
from spo_des.schema.files import resolve_file
from spo_des.schema.settings import default_of, read_section, setting

__all__ = [  # with the edge and model sections' names, which lived here first
    "CALIBRATION_KINDS",
    "EPSILON_RULES",
    "MODEL_KINDS",
    "PANDA_ACCEL_RAD_S2",
    "PANDA_JERK_RAD_S3",
    "SAFE_STOPS",
    "VERIFY_ALIGNMENTS",
    "BatchCostConfig",
    "CalibrationConfig",
    "CloudConfig",
    "CloudServiceConfig",
    "ControlConfig",
    "DriftConfig",
    "EdgeConfig",
    "ModelConfig",
    "PhysicsConfig",
    "PredictionNoiseConfig",
    "PushesConfig",
    "QuiescenceConfig",
    "ReportConfig",
    "SafeStopLimits",
    "SensorNoiseConfig",
    "TrainSpec",
    "parse_cloud",
    "parse_control",
    "parse_drift",
    "parse_edge",
    "parse_model",
    "parse_physics",
    "parse_report",
    "rest_anchor_default",
]  # fmt: skip


def _speed(default: float, doc: str) -> float:
    """A speed below which the world counts as at rest: > 0 (at 0 none would ever be)."""
    result: float = setting(default, doc, min=0, min_exclusive=True, max=1.0)
    return result


@dataclass(frozen=True)
class QuiescenceConfig:
    """Held ticks of a world at rest carry its state over unstepped (design.md §4.9).

    On by default (docs/performance.md, "Rest and contact": the paired study). The speeds
    are those below which the world counts as at rest.
    """

    skip_holds: bool = setting(
        True,
        "a held tick of a world at rest is not stepped (design.md §4.9; `false` steps "
        "every held tick, the same results within the paired study's intervals)",
    )
    joint_vel_rad_s: float = _speed(
        REST_JOINT_VEL_RAD_S, "at rest: every arm joint slower than this (rad/s)"
    )
    finger_vel_m_s: float = _speed(REST_FINGER_VEL_M_S, "… every finger slower than this (m/s)")
    linear_m_s: float = _speed(REST_LINEAR_M_S, "… every movable object slower than this (m/s)")
    angular_rad_s: float = _speed(
        REST_ANGULAR_RAD_S, "… and turning slower than this (rad/s); each speed in (0, 1]"
    )


@dataclass(frozen=True)
class ControlConfig:
    """The edge control loop (design.md §2.3) and the episode caps (design.md §5.1)."""

    rate_hz: float = setting(
        CONTROL_RATE_HZ,
        "control ticks per second (Δt = 1/rate_hz; 50 Hz → 20 000 µs)",
        min=0,
        min_exclusive=True,
        max=10_000,
    )
    max_steps: int = setting(
        600,
        "the episode ends when this many policy actions have executed",
        min=1,
        max=10_000_000,
    )
    time_limit_s: float = setting(
        120.0, "… or when simulated time reaches this", min=0, min_exclusive=True, max=86_400
    )
    quiescence: QuiescenceConfig = QuiescenceConfig()

    @property
    def tick_us(self) -> int:
        """Δt in simulated microseconds."""
        return s_to_us(1.0 / self.rate_hz)


@dataclass(frozen=True)
class BatchCostConfig:
    """A batch of n requests: (base_ms + per_request_ms·n + per_step_ms·K_max)·LogNormal."""

    base_ms: float = setting(
        10.0,
        "a batch of n requests takes `(base_ms + per_request_ms·n + per_step_ms·K_max)·"
        "LogNormal(0, spread)`, K_max its longest rollout",
        min=0,
    )
    per_request_ms: float = setting(1.0, "the per-request term of that cost", min=0)


@dataclass(frozen=True)
class CloudServiceConfig:
    """Where service times come from: the cost model, or a recorded profile (design.md §2.8)."""

    samples_file: str | None = setting(
        None,
        "a service profile recorded on a real server (Parquet, as `spo-des serve "
        "--profile` writes it), resolved against the scenario's folder; service times are "
        "then drawn from it instead of the cost above",
        default_doc="none",
    )


@dataclass(frozen=True)
class CloudConfig:
    """Inference cost model: service = (base_ms + per_step_ms·K)·LogNormal(0, spread),
    unless ``service.samples_file`` names a recorded profile to draw from (design.md §2.8)."""

    servers: int = setting(1, "requests served at once (GPUs); others queue", min=1, max=1_000)
    base_ms: float = setting(10.0, "fixed cost per request", min=0)
    per_step_ms: float = setting(2.0, "cost per predicted step", min=0)
    spread: float = setting(0.0, "σ of the log-normal factor; 0 → exact", min=0)
    # A fleet served by this cloud (src/spo_des/sim/assembly.py): robots, each with its own
    # world, task seed and links; shared_outages puts them in one cell (one outage schedule).
    robots: int = setting(
        1,
        "robots served by this cloud (a fleet, `src/spo_des/sim/assembly.py`): each has its "
        "own world, task seed, links and strategy; ≥ 1",
        min=1,
        max=1_000,
    )
    shared_outages: bool = setting(
        False,
        "`true`: the robots are in one cell and share robot 0's outage schedule; `false`: "
        "each robot draws its own",
    )
    batch_window_ms: float = setting(
        0.0,
        "`0`: each request is served alone; > 0: requests arriving within this long of a "
        "batch's first are served together",
        min=0,
    )
    batch_cost: BatchCostConfig = BatchCostConfig()
    service: CloudServiceConfig = CloudServiceConfig()


@dataclass(frozen=True)
class SensorNoiseConfig:
    """Standard deviations of Gaussian noise on what the edge observes."""

    joint_pos_rad: float = setting(0.0, "sd of noise on observed joint positions", min=0)
    joint_vel_rad_s: float = setting(0.0, "… joint velocities", min=0)
    object_pos_m: float = setting(0.0, "… object positions", min=0)


@dataclass(frozen=True)
class PushesConfig:
    """Random pushes: Poisson arrivals, fixed magnitude, random horizontal direction."""

    rate_hz: float = setting(0.0, "random pushes, Poisson arrivals", min=0)
    impulse_ns: float = setting(0.0, "their magnitude; direction random, horizontal", min=0)
    #: Read with the task's movable objects as choices (``parse_drift``).
    targets: tuple[str, ...] = setting(
        ("arm",), "each push picks one of these (arm or movable task objects)"
    )


@dataclass(frozen=True)
class DriftConfig:
    """How the edge's world departs from the cloud's model of it (design.md §4.4)."""

    actuation_noise_rad_s: float = setting(
        0.0, "sd of Gaussian noise on each executed joint velocity", min=0
    )
    sensor_noise: SensorNoiseConfig = SensorNoiseConfig()
    friction_scale: float = setting(1.0, "edge friction ÷ the model's", min=0, min_exclusive=True)
    mass_scale: float = setting(1.0, "edge object mass ÷ the model's", min=0, min_exclusive=True)
    pushes: PushesConfig = PushesConfig()


@dataclass(frozen=True)
class ReportConfig:
    #: Read with the strategies' labels as choices (``parse_report``).
    baselines: tuple[str, ...] = setting(
        ("blocking", "nftc"),
        "the strategies that paired tests compare against; labels written here must exist "
        "among the strategies, and the default keeps only those that do",
    )


def parse_control(fields: Fields) -> ControlConfig:
    return read_section(ControlConfig, fields)


def moved_substeps(document: dict[str, Any]) -> dict[str, Any]:
    """A file written before the `physics:` section gave the substeps as
    ``control.physics_substeps``: read it as ``physics.substeps`` (so old scenario files
    and results folders still load); a file that gives both is refused."""
    control = document.get("control")
    if not isinstance(control, dict) or "physics_substeps" not in control:
        return document
    physics = document.get("physics")
    if physics is None:
        physics = {}
    if not isinstance(physics, dict):
        return document  # the physics section's own reader says what is wrong
    if "substeps" in physics:
        raise FieldError(
            "control.physics_substeps",
            "moved to `physics.substeps`, which this file also gives: keep only that one",
        )
    moved = {key: value for key, value in control.items() if key != "physics_substeps"}
    return {**document, "control": moved,
            "physics": {**physics, "substeps": control["physics_substeps"]}}  # fmt: skip


def parse_physics(fields: Fields) -> PhysicsConfig:
    return read_section(PhysicsConfig, fields)


def parse_cloud(fields: Fields, base_dir: Path) -> CloudConfig:
    """A profile takes precedence over the cost model (design.md §2.8): the cost fields
    are still checked but set back to their defaults, so that a sweep over them is
    refused as sweeping nothing (§6.2)."""
    service = _parse_service(fields.mapping("service"), base_dir)
    config = read_section(CloudConfig, fields, service=service)
    if config.service.samples_file is None:
        return config
    default = CloudConfig()
    return dataclasses.replace(
        config,
        base_ms=default.base_ms,
        per_step_ms=default.per_step_ms,
        spread=default.spread,
        batch_cost=default.batch_cost,
    )


def _parse_service(fields: Fields, base_dir: Path) -> CloudServiceConfig:
    """The profile is read and checked now, so a broken one is refused before any work."""
    samples_file = None
    if fields.value("samples_file", None) is not None:
        samples_file = resolve_file(fields, "samples_file", base_dir, read_profile)
    return read_section(CloudServiceConfig, fields, samples_file=samples_file)


def _labels(fields: Fields, name: str, choices: tuple[str, ...]) -> tuple[str, ...]:
    """A list of names, each one of ``choices``."""
    raw = fields.sequence(name)
    path = fields.child(name)
    return tuple(check_string(item, join(path, i), choices=choices) for i, item in enumerate(raw))


def _parse_pushes(fields: Fields, push_targets: tuple[str, ...]) -> PushesConfig:
    if fields.value("targets", None) is None:
        targets = default_of(PushesConfig, "targets")
    else:
        targets = _labels(fields, "targets", push_targets)
        if not targets:
            raise FieldError(fields.child("targets"), "expected at least one target")
    return read_section(PushesConfig, fields, targets=targets)


def parse_drift(fields: Fields, push_targets: tuple[str, ...]) -> DriftConfig:
    pushes = _parse_pushes(fields.mapping("pushes"), push_targets)
    return read_section(DriftConfig, fields, pushes=pushes)


def parse_report(fields: Fields, labels: tuple[str, ...]) -> ReportConfig:
    """Baselines written in the file must be strategy labels; the default keeps those present."""
    if fields.value("baselines", None) is None:
        fields.finish()
        return ReportConfig(tuple(b for b in ReportConfig.baselines if b in labels))
    baselines = _labels(fields, "baselines", labels)
    fields.finish()
    return ReportConfig(baselines)
