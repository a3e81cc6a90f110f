"""The ``edge:`` section: the ε-tube and its calibration, SafeStop, the hold watch and the
rest anchor (design.md §3.3-§3.11, §5.7).

Each field is declared once, with its default, bounds and meaning (``schema.settings``);
``parse_edge`` reads them by those declarations, and the docs' table is written from them.
"""

from __future__ import annotations

from dataclasses import dataclass

from spo_des.core.constants import N_ARM_JOINTS
from spo_des.schema.fields import FieldError, Fields, check_number, join
from spo_des.schema.settings import read_section, setting

VERIFY_ALIGNMENTS = ("pre", "post")
SAFE_STOPS = ("zero_velocity", "jerk_limited")
CALIBRATION_KINDS = ("state", "residual")
#: How ``epsilon_base: auto`` reads the residual tube's nominal errors (design.md §3.4).
EPSILON_RULES = ("chi2", "conformal")
#: residual tube: share of calibration chunks that start from a hold (design.md §3.10),
#: at most ``HOLD_SHARE_MAX`` so that nominal chunks remain, and the ticks held before
#: such a chunk's first check, drawn uniformly in this range.
HOLD_SHARE = 0.5
HOLD_SHARE_MAX = 0.9
HOLD_TICKS = (1, 12)
# Franka Emika Panda joint limits, from the Franka Control Interface documentation
# ("Robot and interface specifications", joint-space limits q̈_max and q⃛_max).
PANDA_ACCEL_RAD_S2 = (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)
PANDA_JERK_RAD_S3 = (7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0)
#: What ``epsilon_base`` may say besides a number: the calibrated ε (residual tube only).
AUTO = "auto"


@dataclass(frozen=True)
class CalibrationConfig:
    """Offline episodes that estimate the ε-tube weights W (design.md §3.4)."""

    episodes: int = setting(
        4, "offline episodes that estimate the tube weights W", min=1, max=100_000
    )
    seed: int = setting(1234, "their seed", min=0)
    variance_floor: float | None = setting(
        None, "lower bound on each component's variance; `null` → the task's", min=0
    )
    kind: str = setting(
        "state",
        "`state`: W from the expert's visited states (the paper's); `residual`: W from the "
        "cloud models' own prediction residuals (the oracle's, or a learned checkpoint's on "
        "its own policy's actions)",
        choices=CALIBRATION_KINDS,
    )
    alpha: float = setting(
        0.01,
        "with `residual` and `epsilon_base: auto`: the nominal miss chance per check, in (0, 0.5]",
        min=0,
        max=0.5,
        min_exclusive=True,
    )
    horizon: int = setting(
        10, "with `residual`: steps per calibration chunk (≥ 2)", min=2, max=1000
    )
    epsilon_rule: str = setting(
        "chi2",
        "with `residual` and `epsilon_base: auto`: `chi2`, ε = sqrt(χ²_{d, 1−α}) with "
        "d = Σ var·W; `conformal`, the ⌈(n+1)(1−α)⌉-th smallest of the n calibration "
        "errors e (holds its α whatever their distribution, but is wider and lets "
        "groceries' drag through; docs/strategies.md measures both)",
        choices=EPSILON_RULES,
    )
    hold_share: float = setting(
        HOLD_SHARE,
        "with `residual`: the share of calibration chunks that start from a hold, in "
        "[0, 0.9]; their checks get their own W per position in the chunk (design.md "
        "§3.10); `0` calibrates none",
        min=0,
        max=HOLD_SHARE_MAX,
    )
    hold_ticks_min: int = setting(
        HOLD_TICKS[0],
        "with `residual`: the fewest ticks the edge holds before such a chunk's first "
        "check (≥ 1; the round trip in ticks)",
        min=1,
        max=10_000,
    )
    hold_ticks_max: int = setting(
        HOLD_TICKS[1],
        "… and the most; each chunk's count is drawn uniformly in this range (≥ `hold_ticks_min`)",
        min=1,
        max=10_000,
    )


def _per_joint(fields: Fields, name: str, default: tuple[float, ...]) -> tuple[float, ...]:
    """A positive limit per arm joint: one number for all seven, or a list of seven."""
    value = fields.value(name, default)
    path = fields.child(name)
    if not isinstance(value, (list, tuple)):
        return (check_number(value, path, min=0, min_exclusive=True),) * N_ARM_JOINTS
    if len(value) != N_ARM_JOINTS:
        raise FieldError(path, f"expected a number or a list of {N_ARM_JOINTS}, got {len(value)}")
    return tuple(
        check_number(item, join(path, i), min=0, min_exclusive=True) for i, item in enumerate(value)
    )


@dataclass(frozen=True)
class SafeStopLimits:
    """Per-joint limits of the ``jerk_limited`` SafeStop (arm joints 1-7)."""

    accel_rad_s2: tuple[float, ...] = setting(
        PANDA_ACCEL_RAD_S2,
        "`jerk_limited`: per-joint acceleration limit; one number (all seven joints) or a "
        "list of seven, each > 0",
        default_doc="Panda: `[15, 7.5, 10, 12.5, 15, 20, 20]`",
        read=_per_joint,
    )
    jerk_rad_s3: tuple[float, ...] = setting(
        PANDA_JERK_RAD_S3,
        "`jerk_limited`: per-joint jerk limit, same form",
        default_doc="Panda: `[7500, 3750, 5000, 6250, 7500, 10000, 10000]`",
        read=_per_joint,
    )


def _positive_or_none(fields: Fields, name: str, default: None) -> float | None:
    value = fields.optional_number(name, min=0)
    if value == 0:
        raise FieldError(fields.child(name), "expected a number > 0, got 0")
    return value


@dataclass(frozen=True)
class EdgeConfig:
    epsilon_base: float | str | None = setting(
        None,
        "ε-tube radius (whitened units), > 0; `null` → the task's default; `auto` (only "
        "with `calibration.kind: residual`, any other kind is a field error): ε by "
        "`calibration.epsilon_rule`, settled before any episode runs",
    )
    verify_alignment: str = setting(
        "pre",
        "`pre`: check the state at which the action is applied; `post`: Algorithm 1 as "
        "printed (design.md §3.3)",
        choices=VERIFY_ALIGNMENTS,
    )
    safe_stop: str = setting(
        "zero_velocity",
        "the hold applied when no verified action is available: `zero_velocity` (the "
        "paper's) or `jerk_limited` (docs/strategies.md, SafeStop)",
        choices=SAFE_STOPS,
    )
    request_timeout_ms: float = setting(
        1000.0, "re-send a request that got no reply after this long", min=0, min_exclusive=True
    )
    calibration: CalibrationConfig = CalibrationConfig()
    safe_stop_limits: SafeStopLimits = SafeStopLimits()
    hold_watch: bool = setting(
        False,
        'check a world held at rest against "nothing moves" (design.md §5.7): an alarm '
        "abandons the awaited replies and asks again",
    )
    hold_watch_epsilon: float | None = setting(
        None,
        "the hold watch's radius, in the tube's W units over the movable objects' components; > 0",
        default_doc="the tube's ε (with `epsilon_base: auto`, its χ² ε under either rule)",
        read=_positive_or_none,
    )
    rest_anchor_after: int | None = setting(
        None,
        "the rest anchor (design.md §3.11): after this many chunks in a row whose first "
        "entry missed while the robot rested in a hold, the request sent on the miss starts "
        "its chunk at the observation itself, with no SafeStop rolled out before it; `0` "
        "never; an integer ≥ 0",
        min=0,
        default_doc="`2` with `calibration.kind: residual`, else `0`",
    )

    @property
    def epsilon_auto(self) -> bool:
        """``epsilon_base: auto``: ε is the calibrated one (``study.calibrate``)."""
        return self.epsilon_base == AUTO

    @property
    def anchor_after(self) -> int:
        """``rest_anchor_after`` as set, or the tube kind's default (``rest_anchor_default``)."""
        if self.rest_anchor_after is not None:
            return self.rest_anchor_after
        return rest_anchor_default(self.calibration.kind)


def rest_anchor_default(kind: str) -> int:
    """``rest_anchor_after`` when a scenario does not set it (design.md §3.11): 2 under the
    residual tube, tight enough to refute a rest for ever without it; 0 (off) under the
    paper's state tube, whose results keep the paper's reading."""
    return 2 if kind == "residual" else 0


def _parse_calibration(fields: Fields) -> CalibrationConfig:
    config = read_section(CalibrationConfig, fields)
    if config.hold_ticks_max < config.hold_ticks_min:
        raise FieldError(
            fields.child("hold_ticks_max"),
            f"expected at least hold_ticks_min ({config.hold_ticks_min}), "
            f"got {config.hold_ticks_max}",
        )
    return config


def _parse_epsilon(fields: Fields, kind: str) -> float | str | None:
    """``epsilon_base``: a number > 0, absent (the task's default), or ``auto`` (residual)."""
    if fields.value("epsilon_base", None) == AUTO:
        if kind != "residual":
            raise FieldError(
                fields.child("epsilon_base"),
                f"'auto' needs calibration.kind: residual, got {kind!r}",
            )
        return AUTO
    epsilon = fields.optional_number("epsilon_base", min=0)
    if epsilon == 0:
        raise FieldError(fields.child("epsilon_base"), "expected a number > 0, got 0")
    return epsilon


def parse_edge(fields: Fields) -> EdgeConfig:
    calibration = _parse_calibration(fields.mapping("calibration"))
    epsilon = _parse_epsilon(fields, calibration.kind)
    return read_section(EdgeConfig, fields, calibration=calibration, epsilon_base=epsilon)
