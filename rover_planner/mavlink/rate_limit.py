"""Per-peer message rate limits: a flood from one peer must not starve a control loop.

A token bucket per peer: `rate` messages a second on average, bursts up to `burst`.
What is over the limit is dropped before it is parsed or handled, which is what makes
the limit cheap enough to hold against a flood; each flooding peer is reported once.
The stub applies it to every peer of its socket, `serve` to every ground-station link.

Example:
    >>> limit = RateLimit(rate=2.0, burst=2)
    >>> [limit.allow("gcs", now=0.0) for _ in range(3)], limit.allow("gcs", now=0.5)
    ([True, True, False], True)
    >>> limit.new_offenders, limit.dropped
    (['gcs'], {'gcs': 1})
"""

from __future__ import annotations

import time
from collections.abc import Hashable

# Above what an honest peer sends (a 1000-item upload on localhost runs at ~4000 frames/s,
# and fits in one burst), below what Python can parse from one socket while a flooder holds
# the other core (8,150/s measured on a 2-core machine): a limit above that never triggers, the
# parsing starves the loop instead. One process floods a socket with ~100,000/s.
PEER_RATE = 5_000.0
PEER_BURST = 5_000


class RateLimit:
    """Token buckets keyed by peer; `allow(peer)` says whether one more message may pass."""

    def __init__(self, rate: float = PEER_RATE, burst: int = PEER_BURST) -> None:
        self.rate = rate
        self.burst = burst
        self._buckets: dict[Hashable, tuple[float, float]] = {}  # peer -> (tokens, when counted)
        self.dropped: dict[Hashable, int] = {}
        self.new_offenders: list[Hashable] = []  # peers over the limit for the first time, to report

    def allow(self, peer: Hashable, now: float | None = None) -> bool:
        now = time.monotonic() if now is None else now
        tokens, then = self._buckets.get(peer, (float(self.burst), now))
        tokens = min(float(self.burst), tokens + (now - then) * self.rate)
        if tokens >= 1.0:
            self._buckets[peer] = (tokens - 1.0, now)
            return True
        self._buckets[peer] = (tokens, now)
        if peer not in self.dropped:
            self.new_offenders.append(peer)
        self.dropped[peer] = self.dropped.get(peer, 0) + 1
        return False
