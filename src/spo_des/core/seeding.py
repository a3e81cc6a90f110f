"""One seeding helper: a scenario seed → one independent stream per component.

Streams are keyed by (sweep point, replicate, component) through SeedSequence's
``spawn_key``, so a stream never depends on how many others were drawn before it.
The strategy is deliberately not part of the key: every strategy of one replicate
sees the same scene, outages and disturbances (common random numbers). Nor, by
default, is the sweep point (``seeding: shared``, design.md §6.3): every point of a
sweep replays replicate r's streams, so only the swept field differs between points;
``seeding: per_point`` keys each point's streams by its index instead.
"""

from __future__ import annotations

import numpy as np

#: The components that draw random numbers, in a fixed order (the order is part of the key;
#: a new component goes at the end, so every earlier stream stays what it was).
COMPONENTS: tuple[str, ...] = (
    "uplink", "downlink", "outages", "drift", "cloud", "task_init", "prediction_noise",
)  # fmt: skip

#: How a sweep's points draw: ``shared`` (the default), every point the same streams
#: (common random numbers along the sweep axis); ``per_point``, each point its own.
SEEDINGS: tuple[str, ...] = ("shared", "per_point")


def stream_point(seeding: str, point: int) -> int:
    """The sweep point's part of a stream key: ``point`` per point, else 0 for every point.

    Point 0 has the same key either way, so a scenario without a sweep (and a sweep's
    first point) draws the same streams under both.
    """
    if seeding not in SEEDINGS:
        raise ValueError(f"seeding must be one of {SEEDINGS}, got {seeding!r}")
    return point if seeding == "per_point" else 0


def episode_streams(seed: int, point: int, replicate: int) -> dict[str, np.random.Generator]:
    """Independent PCG64 generators for every component of one (point, replicate).

    ``point`` is the stream key's point (:func:`stream_point`), not necessarily the
    sweep point's index.
    """
    streams = {}
    for index, name in enumerate(COMPONENTS):
        sequence = np.random.SeedSequence(entropy=seed, spawn_key=(point, replicate, index))
        streams[name] = np.random.Generator(np.random.PCG64(sequence))
    return streams


def generator(seed: int, *key: int) -> np.random.Generator:
    """A generator for auxiliary seeded work (calibration, bootstrap) keyed by integers."""
    sequence = np.random.SeedSequence(entropy=seed, spawn_key=tuple(key))
    return np.random.Generator(np.random.PCG64(sequence))
