"""Scenario files: loading, validation, overrides, sweeps (see docs/scenarios.md)."""

from spo_des.scenario.errors import OVERRIDE_SOURCE, ScenarioError
from spo_des.scenario.events import (
    CloudSpeedEvent,
    Event,
    LinkBandwidthEvent,
    LinkDelayEvent,
    OutageEvent,
    PushEvent,
)
from spo_des.scenario.resolve import dump_scenario
from spo_des.scenario.scenario import Scenario, load_scenario, parse_scenario
from spo_des.scenario.sections import (
    CalibrationConfig,
    CloudConfig,
    CloudServiceConfig,
    ControlConfig,
    DriftConfig,
    EdgeConfig,
    ModelConfig,
    PhysicsConfig,
    PredictionNoiseConfig,
    PushesConfig,
    QuiescenceConfig,
    ReportConfig,
    SensorNoiseConfig,
)
from spo_des.scenario.strategies import STRATEGY_PARAMS, StrategySpec
from spo_des.scenario.sweep import Sweep, SweepAxis, SweepPoint
from spo_des.schema.fields import FieldError, Fields

__all__ = [
    "OVERRIDE_SOURCE",
    "STRATEGY_PARAMS",
    "CalibrationConfig",
    "CloudConfig",
    "CloudServiceConfig",
    "CloudSpeedEvent",
    "ControlConfig",
    "DriftConfig",
    "EdgeConfig",
    "Event",
    "FieldError",
    "Fields",
    "LinkBandwidthEvent",
    "LinkDelayEvent",
    "ModelConfig",
    "OutageEvent",
    "PhysicsConfig",
    "PredictionNoiseConfig",
    "PushEvent",
    "PushesConfig",
    "QuiescenceConfig",
    "ReportConfig",
    "Scenario",
    "ScenarioError",
    "SensorNoiseConfig",
    "StrategySpec",
    "Sweep",
    "SweepAxis",
    "SweepPoint",
    "dump_scenario",
    "load_scenario",
    "parse_scenario",
]
