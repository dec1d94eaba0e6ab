"""Round-trip times of a link and the retransmission timeouts that follow from them.

:class:`RoundTrip` keeps a smoothed round-trip time and its variation the way TCP does
(RFC 6298: ``srtt``, ``rttvar``, ``rto = srtt + 4 rttvar``, the variation term never below
:data:`MIN_TIMEOUT` nor ``srtt / 4``) from samples of exchanges that were answered at the
first try (Karn's rule: the answer to a resent request could be to either copy, so the
caller does not sample it). A protocol asks it how long to wait:
:meth:`RoundTrip.timeout` gives the spec's default until a sample exists, then the RTO,
never less than :data:`MIN_TIMEOUT`, doubled for each resend of the same request after the
first (backoff), and never more than the larger of the default and the RTO.

One instance lives on each :class:`~dcs_gcs.link.connection.MavConnection`, so every mission
transfer on a link starts from what the previous ones measured.
"""

from __future__ import annotations

import math
import threading

#: Shortest wait before resending (s): below it, a busy machine's scheduling stalls pass for
#: loss more often (20 ms gave resends on a clean loopback link with both cores busy here).
MIN_TIMEOUT = 0.03
_ALPHA, _BETA, _K = 1 / 8, 1 / 4, 4.0


class RoundTrip:
    """Smoothed round-trip time of one link (seconds; thread-safe).

    ``srtt`` and ``rttvar`` are NaN until the first sample; ``samples`` counts them.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.srtt = math.nan
        self.rttvar = math.nan
        self.samples = 0

    def add(self, seconds: float) -> None:
        """One round trip of an exchange answered at its first try."""
        if not (math.isfinite(seconds) and seconds >= 0):
            return
        with self._lock:
            if self.samples == 0:
                self.srtt, self.rttvar = seconds, seconds / 2
            else:
                self.rttvar = (1 - _BETA) * self.rttvar + _BETA * abs(self.srtt - seconds)
                self.srtt = (1 - _ALPHA) * self.srtt + _ALPHA * seconds
            self.samples += 1

    @property
    def rto(self) -> float:
        """``srtt + 4 rttvar`` (NaN before the first sample), the variation term at least
        :data:`MIN_TIMEOUT` and a quarter of ``srtt``: a link that has been steady for a
        while still jitters (a radio, a busy machine), and a wait only just longer than the
        mean would resend whenever it does."""
        with self._lock:
            return self.srtt + max(_K * self.rttvar, MIN_TIMEOUT, self.srtt / 4)

    def timeout(self, default: float, resends: int = 0) -> float:
        """Seconds to wait for an answer: ``default`` (the protocol's) while nothing is
        measured, else the RTO (at least :data:`MIN_TIMEOUT`), the same after the first
        resend and doubled for each further one, capped at ``max(default, rto)``."""
        rto = self.rto
        if math.isnan(rto):
            return default
        rto = max(rto, MIN_TIMEOUT)
        return min(rto * 2.0 ** min(max(resends - 1, 0), 30), max(default, rto))
