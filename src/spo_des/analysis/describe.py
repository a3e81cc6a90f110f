"""The scenario of a run, in plain words, for the top of the report.

The resolved scenario.yaml is read as a plain mapping; any field may be absent (an
older run, a hand-written folder) and is then shown as "—" rather than guessed.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

DASH = "—"


def pick(doc: object, path: str) -> Any:
    """The value at a dotted path of nested mappings, or None when any part is absent."""
    node = doc
    for part in path.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def show(value: object, unit: str = "") -> str:
    """A scalar as text with its unit; absent values as a dash."""
    if value is None or value == "":
        return DASH
    if isinstance(value, float) and value.is_integer():
        value = int(value)
    if isinstance(value, dict):
        return "(" + ", ".join(f"{k} {show(v)}" for k, v in value.items()) + ")"
    if isinstance(value, list):
        return "[" + ", ".join(show(v) for v in value) + "]"
    text = " ".join(str(value).split())  # folded YAML text keeps newlines
    return f"{text} {unit}" if unit else text


def _delay(link: object) -> str:
    dist = pick(link, "delay.distribution")
    mean = show(pick(link, "delay.mean_ms"), "ms")
    jitter = show(pick(link, "delay.jitter_ms"), "ms")
    text = f"delay {mean} ± {jitter} jitter"
    corr = pick(link, "delay.correlation")
    if corr:
        text += f" (correlation {show(corr)})"
    if dist:
        text += f", {dist} distribution"
    if pick(link, "delay.samples_file"):
        text += f" from samples {pick(link, 'delay.samples_file')}"
    return text


def _loss(link: object) -> str:
    model = pick(link, "loss.model")
    p = pick(link, "loss.p")
    if model is None and p is None:
        return f"loss {DASH}"
    if model == "none":
        return "no loss"
    if model in ("gilbert_elliott", "gilbert-elliott", "ge"):
        parts = ", ".join(
            f"{k}={show(pick(link, 'loss.' + k))}" for k in ("p", "r", "one_minus_h", "one_minus_k")
        )
        return f"Gilbert–Elliott loss ({parts})"
    rate = f"{100 * float(p):g}%" if isinstance(p, (int, float)) else DASH
    return f"{show(model) if model else 'random'} loss {rate}"


def describe_link(name: str, link: object) -> str:
    """One line for one direction of the network."""
    if not isinstance(link, dict):
        return f"{name}: {DASH}"
    transport = show(pick(link, "transport"))
    rto = pick(link, "rto_ms")
    transport += f" (RTO {show(rto, 'ms')})" if rto is not None else ""
    bandwidth = show(pick(link, "bandwidth_mbps"), "Mbit/s")
    trace = pick(link, "trace_file")
    extra = f", delay trace {trace}" if trace else ""
    return (
        f"{name}: {_delay(link)}; {_loss(link)}; bandwidth {bandwidth}; "
        f"transport {transport}; ordering {show(pick(link, 'ordering'))}{extra}"
    )


def describe_outages(outages: object) -> str:
    """Outage (handover) process in one line."""
    mode = pick(outages, "mode")
    sources = pick(outages, "sources")
    if not sources:
        return f"outages: none (mode {show(mode)})" if mode else f"outages: {DASH}"
    parts = []
    for source in sources:
        parts.append(show(source)[1:-1] if isinstance(source, dict) else show(source))
    return f"outages ({show(mode)} packets during an outage): " + "; ".join(parts)


def describe_strategies(strategies: object) -> list[str]:
    """One line per strategy label: its kind and parameters."""
    if not isinstance(strategies, dict) or not strategies:
        return [f"strategies: {DASH}"]
    lines = []
    for label, spec in strategies.items():
        spec = spec if isinstance(spec, dict) else {}
        params = ", ".join(f"{k}={show(v)}" for k, v in spec.items() if k != "strategy")
        lines.append(
            f"`{label}`: {show(spec.get('strategy'))}" + (f" ({params})" if params else "")
        )
    return lines


def _epsilon(scenario: dict[str, Any], used: Sequence[float]) -> str:
    """ε_base as configured, the calibrated value(s) the episodes report, and, for an
    ``auto`` ε, what the number promises (design.md §3.4)."""
    configured = pick(scenario, "edge.epsilon_base")
    values = sorted({round(float(v), 6) for v in used if v == v})
    ran = ", ".join(f"{v:g}" for v in values)
    if configured == "auto":
        return f"auto = {ran or DASH} ({_auto_meaning(scenario)})"
    if configured is not None:
        if values and values != [round(float(configured), 6)]:
            return f"{show(configured)} in the file; the episodes ran at {ran}"
        return show(configured)
    return "calibrated: " + ran if values else DASH


def _auto_meaning(scenario: dict[str, Any]) -> str:
    """What an ``auto`` ε is: the rule it was read by and the miss chance it stands for."""
    alpha = pick(scenario, "edge.calibration.alpha")
    share = f"{float(alpha):.0%}" if alpha is not None else "α"
    if pick(scenario, "edge.calibration.epsilon_rule") != "conformal":  # chi2, the default
        return (
            f"the residual tube's sqrt(χ²) quantile at 1 − {share}: the radius a nominal "
            f"check would leave {share} of the time if its whitened error were Gaussian; "
            "it is heavier-tailed, so nominal checks miss more often"
        )
    return (
        f"the residual tube's conformal quantile at 1 − {share}: a nominal check, with "
        f"the scenario's own noise and no push, misses about {share} of the time"
    )


def _drift(drift: object) -> str:
    """Execution drift (noise, model mismatch, pushes), every field as given."""
    if not isinstance(drift, dict) or not drift:
        return f"Drift: {DASH}"
    return "Drift: " + "; ".join(f"{k} {show(v)}" for k, v in drift.items())


def _service(scenario: dict[str, Any]) -> str:
    """Where service times came from: a recorded profile (design.md §2.8) or the cost model."""
    profile = pick(scenario, "cloud.service.samples_file")
    if profile is not None:
        return f"service times drawn from the recorded profile {profile}"
    return (
        f"inference {show(pick(scenario, 'cloud.base_ms'), 'ms')} + "
        f"{show(pick(scenario, 'cloud.per_step_ms'), 'ms')} per predicted step "
        f"(spread {show(pick(scenario, 'cloud.spread'))})"
    )


def _compute_lines(scenario: dict[str, Any], epsilon_used: Sequence[float]) -> list[str]:
    """Cloud, model and edge verifier: who computes what, and how it is checked."""
    checkpoint = pick(scenario, "model.checkpoint")
    return [
        f"Cloud: {show(pick(scenario, 'cloud.servers'))} server(s), {_service(scenario)}",
        f"Model: {show(pick(scenario, 'model.kind'))}"
        + (f", checkpoint {checkpoint}" if checkpoint else ""),
        f"Edge: ε_base {_epsilon(scenario, epsilon_used)}, verify alignment "
        f"{show(pick(scenario, 'edge.verify_alignment'))}, SafeStop "
        f"{show(pick(scenario, 'edge.safe_stop'))}",
    ]


def describe_scenario(
    scenario: dict[str, Any], manifest: dict[str, Any], epsilon_used: Sequence[float] = ()
) -> list[str]:
    """Bullet lines that say what was simulated, in the order a reader asks."""
    rate = pick(scenario, "control.rate_hz")
    lines = [
        f"Scenario: {show(scenario.get('name') or manifest.get('scenario'))} — "
        f"{show(scenario.get('description'))}",
        f"Task: {show(scenario.get('task'))}",
        f"Control: {show(rate, 'Hz')}, {show(pick(scenario, 'physics.substeps'))} "
        f"physics substeps per tick, at most {show(pick(scenario, 'control.max_steps'))} "
        f"executed steps or {show(pick(scenario, 'control.time_limit_s'), 's')} simulated",
        "Network " + describe_link("uplink", pick(scenario, "network.uplink")),
        "Network " + describe_link("downlink", pick(scenario, "network.downlink")),
        "Network " + describe_outages(scenario.get("outages")),
        *_compute_lines(scenario, epsilon_used),
        *("Strategy " + line for line in describe_strategies(scenario.get("strategies"))),
        f"Seed {show(scenario.get('seed', manifest.get('seed')))}, "
        f"{show(scenario.get('replicates', manifest.get('replicates')))} replicate(s) "
        "per strategy and sweep point",
    ]
    lines.append(_drift(scenario.get("drift")))
    events = scenario.get("events")
    lines.append(f"Scripted events: {len(events) if isinstance(events, list) else DASH}")
    sweep = scenario.get("sweep")
    if isinstance(sweep, dict) and sweep:
        grid = "; ".join(f"{k} ∈ {v}" for k, v in sweep.items())
        lines.append(f"Sweep: {grid}; {describe_seeding(scenario.get('seeding'), sweep)}")
    return lines


#: Swept fields that change what a component draws even when the points share their
#: streams (design.md §6.3), and what the report says about them.
_DRAWN_PER_POINT = {
    "task": "each task draws its own scene from the shared task_init stream",
    "cloud.robots": "the robots a larger fleet adds draw streams no smaller point has",
}


def describe_seeding(seeding: Any, sweep: dict[str, Any]) -> str:
    """How the sweep's points draw (design.md §6.3): shared streams or their own."""
    if seeding == "per_point":
        return "each point draws its own streams (seeding: per_point)"
    if seeding is None:  # a run folder from before the field: its points drew their own
        return "each point drew its own streams (a run from before `seeding`)"
    text = (
        "every point replays replicate r's scene, link delays, outages and drift (seeding: shared)"
    )
    notes = [note for path, note in _DRAWN_PER_POINT.items() if path in _swept_paths(sweep)]
    return text + "".join(f"; but {note}" for note in notes)


def _swept_paths(sweep: dict[str, Any]) -> set[str]:
    """The dotted paths a sweep document sets, zip groups included."""
    paths = {key for key in sweep if key != "zip"}
    for group in sweep.get("zip") or []:
        if isinstance(group, dict):
            paths.update(group)
    return paths
