"""Aiding-source health and selection on a UAV (radio primary, laser fallback, any kind).

The UAV's configuration lists fix kinds in priority order (DESIGN.md section
5.3). Each kind, and each sender of it, fills the same status record
(`SourceStatus`, `SenderStatus`: last fix, innovation, its variance, test
ratio, accepted/rejected, rejects in the window; PX4 EKF2 style). The
highest-priority healthy kind is fused; the others are only tested against
the filter; with none healthy the INS coasts (mode ``"none"``). A kind is
unhealthy when stale, when its senders' liveliness tokens go, when a Health
message says it failed, or when its innovations fail the gate repeatedly;
switching back to a higher-priority kind has hysteresis.

Anti-rogue rules: a per-sender rate limit (the sender's physical rate) and
sequence checks run before the filter; a filter reset on continuous rejection
is allowed only for the active, trusted kind, from a sender holding a
liveliness token, not suspect (no rate violation or sequence anomaly within
``suspect_hold_s``), and only when no other kind is healthy.

Modules: `config` (settings) → `status` (records) → `policy` (pure decisions)
→ `reset` (`ResetOnRejection`: the reset on continuous rejection, one source)
→ `manager` (`AidingManager`, which calls the filter). See docs/aiding.md.
"""

from swarm_relnav.aiding.config import DEFAULT_SOURCES, GENERIC_SOURCE, AidingConfig, SourceConfig
from swarm_relnav.aiding.manager import DROP_REASONS, AidingManager, FixOutcome
from swarm_relnav.aiding.policy import NONE, may_reset, select_mode, sender_fault
from swarm_relnav.aiding.reset import ResetConfig, ResetOnRejection
from swarm_relnav.aiding.status import SenderStatus, SourceStatus

__all__ = [
    "AidingConfig", "SourceConfig", "DEFAULT_SOURCES", "GENERIC_SOURCE",
    "AidingManager", "FixOutcome", "DROP_REASONS",
    "NONE", "may_reset", "select_mode", "sender_fault", "ResetConfig", "ResetOnRejection",
    "SenderStatus", "SourceStatus",
]
