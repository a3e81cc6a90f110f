"""Reads a `tc netem` argument string into link settings, with netem's meaning.

Only what a link models is accepted: ``delay TIME [JITTER [CORR]] [distribution D]``,
``loss [random] PCT`` and ``loss gemodel P [R [1-H [1-K]]]``, ``rate RATE``. Any other
netem option (reorder, duplicate, corrupt, limit, slot, a loss correlation…) is an
error naming the token, because silently ignoring it would simulate a different link
than the one the user wrote down.

The result is a partial mapping of setting names (see :mod:`spo_des.network.config`)
holding only what the string mentions, so that it can be layered over a shorthand and
under explicit fields.
"""

from __future__ import annotations

import re
from typing import Any

from spo_des.schema.fields import MAX_MAGNITUDE, FieldError

# tc's get_time(): a bare number is microseconds.
_TIME_UNITS_US = {
    "": 1.0,
    "ns": 1e-3,
    "nsec": 1e-3,
    "nsecs": 1e-3,
    "us": 1.0,
    "usec": 1.0,
    "usecs": 1.0,
    "ms": 1e3,
    "msec": 1e3,
    "msecs": 1e3,
    "s": 1e6,
    "sec": 1e6,
    "secs": 1e6,
}

# tc's get_rate(), matched case-insensitively as tc does: "bps" is BYTES per second and
# a bare number is bytes per second too.
_RATE_UNITS_BIT_S = {
    "": 8.0,
    "bit": 1.0,
    "kibit": 1024.0,
    "kbit": 1e3,
    "mibit": 1024.0**2,
    "mbit": 1e6,
    "gibit": 1024.0**3,
    "gbit": 1e9,
    "tibit": 1024.0**4,
    "tbit": 1e12,
    "bps": 8.0,
    "kibps": 8.0 * 1024,
    "kbps": 8e3,
    "mibps": 8.0 * 1024**2,
    "mbps": 8e6,
    "gibps": 8.0 * 1024**3,
    "gbps": 8e9,
    "tibps": 8.0 * 1024**4,
    "tbps": 8e12,
}

NETEM_DISTRIBUTIONS = ("uniform", "normal", "pareto", "paretonormal", "lognormal")

_NUMBER = re.compile(r"^([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)([A-Za-z%]*)$")


def _split_number(token: str, path: str, what: str) -> tuple[float, str]:
    match = _NUMBER.match(token)
    if match is None:
        raise FieldError(path, f"bad token {token!r}: expected {what}")
    value = float(match.group(1))
    if not value <= MAX_MAGNITUDE:  # 1e999 reads as inf
        raise FieldError(path, f"bad token {token!r}: numbers must be ≤ {MAX_MAGNITUDE:g}")
    return value, match.group(2)


def parse_time_ms(token: str, path: str) -> float:
    """A tc time (``75ms``, ``1.5s``, ``300us``; bare = µs) in milliseconds."""
    value, unit = _split_number(token, path, "a time such as 75ms")
    scale = _TIME_UNITS_US.get(unit.lower())
    if scale is None:
        raise FieldError(path, f"bad token {token!r}: unknown time unit {unit!r}")
    return value * scale / 1e3


def parse_rate_mbps(token: str, path: str) -> float:
    """A tc rate (``20mbit``, ``500kbit``, ``1gbit``; ``bps`` and bare = bytes/s) in Mbit/s."""
    value, unit = _split_number(token, path, "a rate such as 20mbit")
    scale = _RATE_UNITS_BIT_S.get(unit.lower())
    if scale is None:
        raise FieldError(path, f"bad token {token!r}: unknown rate unit {unit!r}")
    if value <= 0:
        raise FieldError(path, f"bad token {token!r}: a rate must be > 0")
    return value * scale / 1e6


def parse_percent(token: str, path: str) -> float:
    """A tc percentage (``0.5%``; tc reads a bare number as percent too) as a fraction."""
    value, unit = _split_number(token, path, "a percentage such as 0.5%")
    if unit not in ("", "%"):
        raise FieldError(path, f"bad token {token!r}: expected a percentage")
    if value > 100:
        raise FieldError(path, f"bad token {token!r}: a percentage must be ≤ 100%")
    return value / 100.0


def _is_number(tokens: list[str], i: int) -> bool:
    """tc's NEXT_IS_NUMBER: does the token at i start like a number?"""
    return i < len(tokens) and bool(re.match(r"^[0-9.]", tokens[i]))


#: The options a netem string may hold.
_KEYWORDS = ("delay", "distribution", "loss", "rate")
_BARE_NUMBER = re.compile(r"^[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?$")


def _no_detached_unit(tokens: list[str], i: int, path: str, kind: str, example: str) -> None:
    """``tokens[i]``, a bare number read as a time (µs) or a rate (bytes/s) as tc reads
    it, must not be followed by a word that is no option: that is a unit written apart
    (``delay 75 ms``) or an unknown one (``delay 75 parsecs``), and reading the number
    alone would simulate another link than the one written down."""
    if i + 1 >= len(tokens) or not _BARE_NUMBER.match(tokens[i]):
        return
    word = tokens[i + 1]
    if word in _KEYWORDS or _is_number(tokens, i + 1):
        return
    units = _TIME_UNITS_US if kind == "time" else _RATE_UNITS_BIT_S
    if word.lower() in units:
        reason = f"a unit is written with its number, as in {tokens[i]}{word}"
    else:
        reason = f"unknown {kind} unit after {tokens[i]} (a {kind} is one token, as in {example})"
    raise FieldError(path, f"bad token {word!r}: {reason}")


def _parse_delay(tokens: list[str], i: int, path: str, out: dict[str, Any]) -> int:
    out["mean_ms"] = parse_time_ms(tokens[i], path)
    _no_detached_unit(tokens, i, path, "time", "75ms")
    out["jitter_ms"] = 0.0
    out["correlation"] = 0.0
    out.setdefault("distribution", None)
    i += 1
    if _is_number(tokens, i):
        out["jitter_ms"] = parse_time_ms(tokens[i], path)
        _no_detached_unit(tokens, i, path, "time", "15ms")
        i += 1
        if _is_number(tokens, i):
            out["correlation"] = parse_percent(tokens[i], path)
            i += 1
    return i


def _parse_loss(tokens: list[str], i: int, path: str, out: dict[str, Any]) -> int:
    if tokens[i] == "gemodel":
        if not _is_number(tokens, i + 1):
            raise FieldError(path, "bad token 'gemodel': expects P [R [1-H [1-K]]]")
        p = parse_percent(tokens[i + 1], path)
        # iproute2's defaults: r = 1 - p, 1-h = 100% (every packet in Bad is lost), 1-k = 0.
        values = [p, 1.0 - p, 1.0, 0.0]
        i += 2
        for slot in (1, 2, 3):
            if not _is_number(tokens, i):
                break
            values[slot] = parse_percent(tokens[i], path)
            i += 1
        out.update(
            loss_model="gemodel",
            p=values[0],
            r=values[1],
            one_minus_h=values[2],
            one_minus_k=values[3],
        )
        return i
    if tokens[i] == "random":
        i += 1
        if i >= len(tokens):
            raise FieldError(path, "bad token 'random': expects a percentage")
    elif tokens[i] == "state":
        raise FieldError(path, "bad token 'state': the 4-state loss model is not supported")
    out.update(loss_model="random", p=parse_percent(tokens[i], path))
    out.update(r=0.0, one_minus_h=0.0, one_minus_k=0.0)
    i += 1
    if _is_number(tokens, i):
        raise FieldError(
            path, f"bad token {tokens[i]!r}: loss correlation is not supported (use gemodel)"
        )
    return i


def parse_netem(text: str, path: str) -> dict[str, Any]:
    """Settings named by a netem string; raises FieldError naming the offending token."""
    tokens = text.split()
    if not tokens:
        raise FieldError(path, "empty netem string")
    out: dict[str, Any] = {}
    i = 0
    while i < len(tokens):
        keyword = tokens[i]
        if keyword not in _KEYWORDS:
            raise FieldError(path, f"bad token {keyword!r}: not a supported netem option")
        if i + 1 >= len(tokens):
            raise FieldError(path, f"bad token {keyword!r}: expects a value after it")
        if keyword == "delay":
            i = _parse_delay(tokens, i + 1, path, out)
        elif keyword == "distribution":
            name = tokens[i + 1]
            if name not in NETEM_DISTRIBUTIONS:
                choices = ", ".join(NETEM_DISTRIBUTIONS)
                raise FieldError(path, f"bad token {name!r}: distribution must be one of {choices}")
            out["distribution"] = name
            i += 2
        elif keyword == "loss":
            i = _parse_loss(tokens, i + 1, path, out)
        else:  # rate
            out["bandwidth_mbps"] = parse_rate_mbps(tokens[i + 1], path)
            _no_detached_unit(tokens, i + 1, path, "rate", "20mbit")
            i += 2
            if _is_number(tokens, i):
                raise FieldError(
                    path, f"bad token {tokens[i]!r}: rate overhead/cell size is not supported"
                )
    if "distribution" in out and out["distribution"] is not None and "mean_ms" not in out:
        raise FieldError(path, "bad token 'distribution': needs a delay with jitter")
    return out
