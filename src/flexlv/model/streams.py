"""Seeded random streams of a flight (issue 15): turbulence and sensor noise.

Each stream is ``numpy.random.default_rng(SeedSequence(seed, spawn_key=(member, stream)))``:
a pure function of the run's seed, its campaign member index and the stream's number, so a
flight is reproducible in any process, campaign members never share a stream, and
switching one model on (sensor noise, say) leaves the others' draws unchanged.
"""

from __future__ import annotations

import numpy as np

#: Stream numbers (the last element of the spawn key).
STREAM_TURBULENCE = 1
STREAM_SENSORS = 2


def stream_rng(seed: int, member: int, stream: int) -> np.random.Generator:
    """The generator of stream ``stream`` of campaign member ``member`` under ``seed``.

    Parameters
    ----------
    seed : int
        Seed of the run or campaign (>= 0).
    member : int
        Campaign member index (0 for a single flight).
    stream : int
        Stream number (``STREAM_*``).
    """
    ss = np.random.SeedSequence(int(seed), spawn_key=(int(member), int(stream)))
    return np.random.default_rng(ss)
