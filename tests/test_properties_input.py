"""Malformed and random scenario documents: accepted and run, or a ScenarioError.

Hypothesis mutates a small valid document (set a field to a random value, delete
it, add an unknown key) or writes random YAML text. Whatever comes out must either
be rejected with :class:`ScenarioError` or be accepted and run one short episode
(at most 5 executed steps, one strategy, one replicate) without raising.
"""

from __future__ import annotations

import copy
import dataclasses
import tempfile
from pathlib import Path
from typing import Any

import yaml
from helpers import unit_tube
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from spo_des.scenario import ScenarioError, load_scenario
from spo_des.study.episode import EpisodeKey, run_episode
from spo_des.study.resources import EpisodeResources

BASE: dict[str, Any] = {
    "task": "stack_blocks",
    "control": {"max_steps": 3},
    "network": {"rtt_ms": 40},
    "strategies": {"spo": {}},
    "replicates": 1,
}
#: Paths that mutations target: every section, some of their fields, and near misses.
PATHS = [
    "name", "description", "task", "control", "control.rate_hz", "physics.substeps",
    "control.max_steps", "control.time_limit_s", "network", "network.rtt_ms",
    "network.jitter_ms", "network.netem", "network.uplink", "network.downlink",
    "network.uplink.loss", "network.uplink.bandwidth_mbps", "network.uplink.ordering",
    "outages", "outages.mode", "outages.sources", "events", "cloud", "cloud.servers",
    "cloud.base_ms", "cloud.per_step_ms", "cloud.spread", "edge", "edge.epsilon_base",
    "edge.verify_alignment", "edge.request_timeout_ms", "edge.calibration", "drift",
    "drift.actuation_noise_rad_s", "drift.friction_scale", "drift.mass_scale",
    "drift.pushes", "strategies", "strategies.spo", "strategies.spo.k_min",
    "strategies.spo.k_max", "strategies.nftc", "seed", "replicates", "report",
    "report.baselines", "sweep", "sweep.network.rtt_ms", "netwrok", "control.rate",
]  # fmt: skip
WORDS = [
    "delay 30ms 3ms 25% distribution normal", "delay 10ms loss 1%", "delay -5ms",
    "loss gemodel 1% 10%", "rate 1mbit", "fifo", "none", "buffer", "drop", "poisson",
    "periodic", "markov", "uniform", "normal", "spo", "nftc", "blocking", "oracle", "pre",
    "post", "arm", "block", "1e400", "nan", "inf", "", "{", "- x", "~",
]  # fmt: skip
KEYS = st.sampled_from(["kind", "rate_hz", "duration_ms", "k", "delay", "mean_ms", "x", "at_s"])
SCALARS = (
    st.none()
    | st.booleans()
    | st.integers(-(10**6), 10**12)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.floats(min_value=0, max_value=500)
    | st.sampled_from(WORDS)
    | st.text(max_size=12)
)
VALUES = st.recursive(
    SCALARS,
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(KEYS, inner, max_size=3),
    max_leaves=6,
)


def _set(document: dict[str, Any], path: str, value: Any, *, delete: bool) -> None:
    *parents, last = path.split(".")
    node: Any = document
    for step in parents:
        if not isinstance(node, dict):
            return
        node = node.setdefault(step, {})
    if isinstance(node, dict):
        if delete:
            node.pop(last, None)
        else:
            node[last] = value


@st.composite
def documents(draw: st.DrawFn) -> Any:
    if draw(st.integers(0, 9)) == 0:
        return draw(VALUES)  # not a mapping at all, most of the time
    document = copy.deepcopy(BASE)
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(PATHS))
        _set(document, path, draw(VALUES), delete=draw(st.integers(0, 4)) == 0)
    return document


def _run_short(scenario: Any, resources: EpisodeResources) -> None:
    """One episode of the first point's first strategy, capped at 5 steps and 2 s."""
    point = scenario.points()[0].scenario
    control = dataclasses.replace(
        point.control,
        max_steps=min(point.control.max_steps, 5),
        time_limit_s=min(point.control.time_limit_s, 2.0),
    )
    short = dataclasses.replace(point, control=control)
    spec = short.strategies[0]
    result = run_episode(
        short, EpisodeKey(0, "", spec.label, spec.kind, 0), unit_tube(short), resources
    )
    assert result.row["exec_steps"] <= 5
    assert result.ticks.num_rows == result.row["ticks"]


def _accepted(document: Any) -> Any:
    """The document as a user would hand it over: a YAML file, loaded and validated."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "fuzz.yaml"
        path.write_text(yaml.safe_dump(document))
        try:
            return load_scenario(path)
        except ScenarioError as error:
            assert str(error).startswith(str(path))
            return None


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(document=documents())
def test_a_random_document_is_run_or_rejected_with_a_scenario_error(document):
    scenario = _accepted(document)
    event("accepted" if scenario is not None else "rejected")
    if scenario is not None:
        with EpisodeResources() as resources:
            _run_short(scenario, resources)


@settings(max_examples=40, deadline=None)
@given(
    text=st.text(
        alphabet=st.sampled_from(list("task: stack_blocks{}[],-#'\"\n !&*|>0.5")), max_size=60
    )
)
def test_random_yaml_text_is_loaded_or_rejected_with_a_scenario_error(text):
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "fuzz.yaml"
        path.write_text(text)
        try:
            load_scenario(path)
        except ScenarioError as error:
            assert str(error).startswith(str(path))


def test_the_base_document_is_accepted_and_runs():
    scenario = _accepted(copy.deepcopy(BASE))
    assert scenario is not None
    with EpisodeResources() as resources:
        _run_short(scenario, resources)


def test_a_mutation_that_breaks_a_field_is_rejected():
    document = copy.deepcopy(BASE)
    _set(document, "control.rate_hz", "fast", delete=False)
    assert _accepted(document) is None


# Hostile classes: aliases and anchors (recursive, multiplying, merged), nesting far
# past the limit, huge documents, numbers in exponent form, bytes that are not UTF-8.
NUMBER_PATHS = [
    ("network", "rtt_ms"), ("network", "jitter_ms"), ("control", "rate_hz"),
    ("control", "max_steps"), ("control", "time_limit_s"), ("cloud", "base_ms"),
    ("cloud", "servers"), ("edge", "request_timeout_ms"), ("", "replicates"), ("", "seed"),
]  # fmt: skip
EXPONENTS = st.builds(
    lambda sign, whole, dot, exp_sign, exponent: f"{sign}{whole}{dot}e{exp_sign}{exponent}",
    st.sampled_from(["", "-", "+"]),
    st.sampled_from(["0", "1", "2", "5", "10", "1_0"]),
    st.sampled_from(["", ".", ".5", ".25"]),
    st.sampled_from(["", "-", "+"]),
    st.sampled_from(["0", "1", "2", "3", "9", "308", "999"]),
) | st.sampled_from(["1E3", "-2.5E3", ".5e1", "1e", "e3", "1e9", "1e-9"])


def _with_number(section: str, name: str, number: str) -> str:
    lines = ["task: stack_blocks", "strategies: {spo: {}}", "replicates: 1"]
    sections = {"control": "max_steps: 3", "network": "rtt_ms: 40"}
    if section:
        sections[section] = f"{name}: {number}"
    else:
        lines = [line for line in lines if not line.startswith(f"{name}:")]
        lines.append(f"{name}: {number}")
    lines += [f"{key}: {{{value}}}" for key, value in sections.items()]
    return "\n".join(lines) + "\n"


def _aliases(levels: int, fan_out: int, recursive: bool, merge: bool) -> str:
    lines = ["base: &l0 {k: 1}" if merge else 'base: &l0 ["x"]']
    for level in range(1, levels + 1):
        if merge:
            lines.append(f"l{level}: &l{level} {{<<: [*l{level - 1}], k{level}: 2}}")
        else:
            lines.append(f"l{level}: &l{level} [{', '.join([f'*l{level - 1}'] * fan_out)}]")
    if recursive:
        lines.append("loop: &loop {a: [*loop]}" if not merge else "loop: &loop {<<: *loop}")
    return "task: stack_blocks\n" + "\n".join(lines) + "\n"


def _huge(size: int, as_list: bool) -> str:
    """A document with ``size`` values, or a string of ``size`` · 60 characters."""
    if as_list:
        return "task: stack_blocks\ndescription: [" + "1, " * size + "1]\n"
    return "task: stack_blocks\ndescription: " + "x" * (size * 60) + "\n"


HOSTILE_TEXTS = st.one_of(
    st.builds(
        lambda place, number: _with_number(*place, number), st.sampled_from(NUMBER_PATHS), EXPONENTS
    ),
    st.builds(_aliases, st.integers(1, 9), st.integers(1, 12), st.booleans(), st.booleans()),
    st.builds(
        lambda depth, flow: (
            "x: " + "[" * depth + "]" * depth
            if flow
            else "".join(f"{'  ' * i}k{i}:\n" for i in range(depth))
        ),
        st.integers(1, 300) | st.just(3_000),
        st.booleans(),
    ),
    st.builds(_huge, st.sampled_from([10, 1_000, 19_990, 30_000]), st.booleans()),
)
RAW_BYTES = st.builds(
    lambda text, junk, at: text.encode()[:at] + junk + text.encode()[at:],
    st.just("task: stack_blocks\nnetwork: {rtt_ms: 40}\n"),
    st.sampled_from([b"\xff", b"\xe9", b"\xc3", b"\x00", b"\xed\xa0\x80", b"\xef\xbb\xbf"]),
    st.integers(0, 40),
)


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=HOSTILE_TEXTS.map(str.encode) | RAW_BYTES)
def test_hostile_text_runs_or_gets_a_one_line_scenario_error(data: bytes) -> None:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "fuzz.yaml"
        path.write_bytes(data)
        try:
            scenario = load_scenario(path)
        except ScenarioError as error:
            event("rejected")
            assert str(error).startswith(str(path))
            assert "\n" not in str(error)
            return
    event("accepted")
    with EpisodeResources() as resources:
        _run_short(scenario, resources)
