"""The status records every aiding source fills in the same way (PX4 EKF2 style).

`SenderStatus` is kept per (kind, sender id); `SourceStatus` per kind is what the
selection logic and the agent's Health message read. Both are plain mutable
records updated once per fix (a frozen copy per fix would cost more than the
bookkeeping itself); only `swarm_relnav.aiding.manager` writes them.
All times are swarm time, s; innovations are in n (NED), m.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

__all__ = ["SenderStatus", "SourceStatus"]


@dataclass(slots=True)
class SenderStatus:
    """One sender (UGV, anchor set, camera node) of one kind.

    Attributes
    ----------
    src : sender id (the fix's ``src``).
    last_rx_s : receive time of its newest gated fix (gate passed or failed), s.
    tokens, tokens_t_s : rate-limit token bucket (fixes) and when it was last refilled, s.
    last_seq : newest sequence number seen on its stream to this UAV (None before the first).
    windows : the replay window per bus key (DESIGN 5.4 numbers messages per sender
        *and key*: a UGV's fixes to ``uav1`` and to ``unknown`` count separately),
        ``[seq_high, seq_seen]``: highest sequence number delivered and the window below it
        (bit ``i`` set when ``seq_high - i`` was delivered), so that a copy arriving after
        newer fixes is still known as a duplicate.
    suspect_until_s, suspect_reason : a rate violation or sequence anomaly bars this sender
        from resetting the filter until then ("" when never suspect).
    flooding_until_s : after a rate violation its fixes are only checked, never fused,
        until then (a flood's fixes never reach the state).
    reject_t_s : receive times of its latest gate failures (at most ``max_rejects``), s.
    passes : consecutive gate passes (fused or checked).
    accepted, rejected, rate_limited, seq_anomalies : counters.
    health : its own Health for this kind: "ok", "degraded", "failed".
    bias_slot : the filter's source-bias block its fixes use (None: its fixes declare no
        shared error, or it holds none now); bias_n, bias_std_n : (3,) that bias's estimate
        and standard deviation, m in n; bias_nis : ``b^T B^-1 b`` against its declared
        ``B``; over_since_s : since when bias_nis has been above the test's limit, s;
        flagged : above it for ``bias_persist_s`` (it disagrees with the others);
        excluded_until_s : a flagged sender outvoted by two or more others is not fused
        before this time, s.
    """

    src: str
    max_rejects: int
    last_rx_s: float = -math.inf
    tokens: float = 0.0
    tokens_t_s: float = -math.inf
    last_seq: int | None = None
    windows: dict = field(default_factory=dict)   # key -> [seq_high, seq_seen]
    suspect_until_s: float = -math.inf
    suspect_reason: str = ""
    flooding_until_s: float = -math.inf
    reject_t_s: deque = field(init=False)
    passes: int = 0
    accepted: int = 0
    rejected: int = 0
    rate_limited: int = 0
    seq_anomalies: int = 0
    health: str = "ok"
    bias_slot: str | None = None
    bias_n: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    bias_std_n: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    bias_nis: float = math.nan
    over_since_s: float = math.inf
    flagged: bool = False
    excluded_until_s: float = -math.inf

    def __post_init__(self) -> None:
        self.reject_t_s = deque(maxlen=self.max_rejects)


@dataclass(slots=True)
class SourceStatus:
    """One fix kind, as the selection logic and the Health message see it.

    Attributes
    ----------
    kind : the fix kind.
    last_fix_t_s : ``t`` of its newest gated fix, s (-inf before the first).
    innovation_n : (3,) its innovation ``z - h(x)``, m; innovation_var_m2 : (3,) diagonal
        of the innovation covariance, m^2; test_ratio : NIS / gate (> 1 failed).
    accepted, rejected, rate_limited, dropped : counters over all its senders
        (accepted = fused, or passed the check while on standby).
    rejects_in_window : gate failures of its senders within their reject windows.
    health : worst Health of the kind ("ok", "degraded", "failed"), from Health messages.
    alive : a sender heard within ``stale_after_s`` has not left the liveliness set.
    healthy : usable now; reason : why not ("" when healthy; e.g. "stale", "rejects").
    passes, clean_since_s : consecutive gate passes and start of the current fault-free
        stretch (None while faulted), for the switch-back hysteresis.
    senders : sender id -> `SenderStatus`.
    """

    kind: str
    last_fix_t_s: float = -math.inf
    innovation_n: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    innovation_var_m2: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    test_ratio: float = math.nan
    accepted: int = 0
    rejected: int = 0
    rate_limited: int = 0
    dropped: int = 0
    rejects_in_window: int = 0
    health: str = "ok"
    alive: bool = False
    healthy: bool = False
    reason: str = "no_fix"
    passes: int = 0
    clean_since_s: float | None = None
    senders: dict[str, SenderStatus] = field(default_factory=dict)
