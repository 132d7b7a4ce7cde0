"""The aiding manager of a UAV: which fixes reach the filter, and when it may reset.

Every fix passes, in this order: kind listed → liveliness of its sender →
sender table → per-sender rate limit → target → sequence sanity → sender
Health → a nonsingular covariance → the filter. The decisions themselves are the
pure functions of `swarm_relnav.aiding.policy` and the reset streaks of
`swarm_relnav.aiding.reset`.

Two kinds of fix reach the filter:

- A fix that declares the error it shares with its sender's other fixes
  (``bias_cov_n``, ``bias_tau_s``) is fused whatever the aiding mode, as long as its
  sender is usable: ``z = p + b_sender + v`` with ``cov(v) = cov_n - bias_cov_n``, the
  sender's bias a state of the filter (`InsEkf.start_bias`, one of
  ``AidingConfig.max_bias_sources``; a new sender takes the state of the longest-silent
  one when all are in use). Every sender's bias starts from its own declared prior, so
  when two disagree the one with the tighter prior pulls the estimate, and a source that
  joins or returns moves its own bias, not the estimate. After each such fusion every
  held bias ``b`` is tested against its declared ``B``: ``b^T B^-1 b`` above the
  chi-square(3) ``1 - bias_alpha`` quantile for ``bias_persist_s`` flags the sender (it
  disagrees with the others beyond what it declared; logged, and its kind reports
  "degraded"). The statistic is a cautious one: for a healthy sender the estimate's own
  covariance is ``B - P_bb``, smaller than ``B``, so its false-alarm rate per test is below
  ``bias_alpha`` and its power lower than that of ``b^T (B - P_bb)^-1 b``. With two or
  more other senders heard from within their ``stale_after_s``, the flagged sender with
  the largest test value is excluded for ``suspect_hold_s`` and until a fix of it agrees
  with the estimate within its declared ``cov_n`` (after the fault exclusion of receiver
  autonomous integrity monitoring, Brown, "A baseline GPS RAIM scheme", NAVIGATION
  39(3), 1992, though without its parity test: the excluded sender's earlier fixes stay in
  the state); with one other, it is only reported, as two sources cannot say which of
  them is wrong.
- A fix without those fields is independent of the others, as the wire's version 1
  always said: fixes of the active kind are fused (through the kind's
  `ResetOnRejection`), fixes of every other kind only tested (`InsEkf.check_position`)
  so their status stays current on standby.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from swarm_relnav.aiding.config import AidingConfig
from swarm_relnav.aiding.policy import NONE, may_reset, rejecting, select_mode, sender_fault
from swarm_relnav.aiding.reset import ResetConfig, ResetOnRejection
from swarm_relnav.aiding.status import SenderStatus, SourceStatus
from swarm_relnav.ekf import FusionResult, InsEkf, bias_slots
from swarm_relnav.errors import ConfigError, InputError
from swarm_relnav.wire import Health, RelativeFix

__all__ = ["AidingManager", "FixOutcome", "DROP_REASONS"]

_log = logging.getLogger(__name__)

#: Why a fix never reached the filter (`FixOutcome.reason` when action is "dropped").
DROP_REASONS = ("unknown_kind", "not_alive", "not_announced", "sender_table_full",
                "rate_limited", "unknown_target", "other_target", "duplicate", "seq_error",
                "health_failed", "singular_cov", "too_old", "future")
#: Liveliness entries remembered (agents that joined or left), oldest forgotten first.
MAX_ALIVE_ENTRIES = 4096
#: Sequence numbers below a sender's highest that are remembered for duplicate detection.
SEQ_WINDOW = 64
_WINDOW_MASK = (1 << SEQ_WINDOW) - 1
_MAX_KEYS_PER_SENDER = 8   # keys one sender may use towards one UAV: its own id, "unknown"
#: A fix covariance must keep every eigenvalue above this share of its largest entry.
COV_MIN_REL = 1e-12
_UNTARGETED = "unknown"
_HEALTH_RANK = {"ok": 0, "degraded": 1, "failed": 2}


def _nonsingular(cov_n: np.ndarray) -> bool:
    """Whether ``cov_n`` (3, 3, m^2) minus `COV_MIN_REL` of its largest entry on the diagonal
    is positive definite.

    The wire accepts any PSD covariance, the zero matrix too; a singular one claims a
    coordinate known exactly, and fused it would leave the filter's P singular.
    """
    (a, b, c), (_, d, e), (_, _, f) = cov_n.tolist()
    tol = COV_MIN_REL * max(abs(a), abs(b), abs(c), abs(d), abs(e), abs(f))
    # Cholesky pivots of the lowered matrix (Sylvester's criterion), on floats.
    p0 = a - tol
    if not p0 > 0.0:
        return False
    l10, l20 = b / p0, c / p0
    p1 = d - tol - b * l10
    if not p1 > 0.0:
        return False
    return f - tol - c * l20 - (e - b * l20) ** 2 / p1 > 0.0


@dataclass(frozen=True)
class FixOutcome:
    """What became of one fix.

    Attributes
    ----------
    action : "fused" (accepted into the filter), "rejected" (active kind, failed the gate;
        ``result.reset`` if it reset the filter), "checked" (standby kind, tested only;
        ``result.accepted`` says whether it passed) or "dropped".
    reason : for "dropped" one of `DROP_REASONS`, else the filter's reason.
    result : the filter's `FusionResult`, None when dropped before the filter.
    """

    action: str
    reason: str
    result: FusionResult | None = None


class AidingManager:
    """Source health, mode selection and the fusion policy of one UAV's filter.

    Parameters
    ----------
    ekf : the initialized `InsEkf` it feeds.
    config : `AidingConfig` (default: radio, then laser).
    clock : swarm time in s, for fixes passed without a `Received` and for Health
        messages; None uses the filter's newest IMU time ``ekf.t`` (a simulator).
    own_id : this UAV's id: fixes for another target are dropped, and this UAV's own Health
        message (its radio transceiver, say) applies to the whole kind it names.
    lever_arm_b : (3,) offset of the fixed point from the IMU in body axes, m (None: at the IMU).
    reset : `ResetConfig` of the reset on continuous rejection (one streak per kind).

    Attributes
    ----------
    mode, mode_reason : current kind or "none", and why.
    timeline : [(t_s, mode, reason)], one entry per mode change, the first at construction.
    fused : kind -> fixes fused; rejected : fixes the filter refused (active kind);
    rate_limited : fixes over a sender's rate; resets : filter resets caused by fixes;
    dropped : reason -> fixes dropped before the filter.
    sources : kind -> `SourceStatus`.
    bias_events : [(t_s, kind, src, event, bias_nis)], event "flagged", "cleared" or
        "excluded", one entry per change.
    jumps : [(t_s, event, kind, src, d2)]: at each sender's first fusion with a new bias
        state (event "join") and the first fusion after a mode change ("switch"), the
        squared Mahalanobis distance ``dp^T P^-1 dp`` of the position change it made,
        under the position covariance before it.
    """

    def __init__(self, ekf: InsEkf, config: AidingConfig | None = None,
                 clock: Callable[[], float] | None = None, *, own_id: str | None = None,
                 lever_arm_b=None, reset: ResetConfig | None = None) -> None:
        if not isinstance(ekf, InsEkf):
            raise InputError(f"ekf must be an InsEkf, got {type(ekf).__name__}")
        self.ekf = ekf
        self.config = config or AidingConfig()
        self.reset_config = reset or ResetConfig()
        if self.config.suspect_hold_s < self.reset_config.after_s:
            # A suspect mark must outlast any rejection streak that could end in a reset.
            raise ConfigError(f"AidingConfig.suspect_hold_s ({self.config.suspect_hold_s} s) "
                              f"must be >= ResetConfig.after_s ({self.reset_config.after_s} s)")
        self._resetters = {k: ResetOnRejection(ekf, self.reset_config) for k in self.config.kinds}
        self._clock = clock
        self.own_id = own_id
        self.lever_arm_b = None if lever_arm_b is None else np.asarray(lever_arm_b, float)
        self._cfg = self.config.sources
        self.sources = {k: SourceStatus(k) for k in self.config.kinds}
        self._faults = {k: "no_fix" for k in self.config.kinds}
        self._kind_health = {k: "ok" for k in self.config.kinds}
        self._alive: dict[str, bool] = {}
        self.fused = {k: 0 for k in self.config.kinds}
        self.rejected = 0
        self.rate_limited = 0
        self.resets = 0
        self.dropped = {r: 0 for r in DROP_REASONS}
        slots = bias_slots(ekf.layout)[:self.config.max_bias_sources]
        self._slot_owner: dict[str, tuple[SourceStatus, SenderStatus] | None] = dict.fromkeys(
            slots)
        self._slot_B_inv: dict[str, np.ndarray] = {}
        self._bias_limit = float(chi2.ppf(1.0 - self.config.bias_alpha, 3))
        self.bias_events: list[tuple[float, str, str, str, float]] = []
        self.jumps: list[tuple[float, str, str, str, float]] = []
        self._switched = False
        t0 = self._now()
        self.mode = NONE
        self.mode_reason = "start: no source yet"
        self.timeline: list[tuple[float, str, str]] = [(t0, NONE, self.mode_reason)]
        _log.info("aiding mode none at t=%.3f s: %s", t0, self.mode_reason)

    # ----------------------------------------------------------------- time
    def _now(self) -> float:
        if self._clock is not None:
            return float(self._clock())
        try:
            return self.ekf.t
        except AttributeError:
            raise InputError("AidingManager without a clock needs an initialized ekf") from None

    # ---------------------------------------------------------------- inputs
    def on_fix(self, fix: RelativeFix, received=None) -> FixOutcome:
        """Screen one fix and fuse it (active kind) or test it (standby kind).

        ``received`` is the bus's `Received` it came in (its ``t_rx`` and
        ``seq_status``/``lost`` are used), or None in-process (the manager then
        tracks sequence numbers itself and takes the time from its clock).
        """
        now = self._now() if received is None else float(received.t_rx)
        kind, src = fix.kind, fix.src
        st = self.sources.get(kind)
        if st is None:
            return self._drop(None, "unknown_kind")
        cfg = self._cfg[kind]
        alive = self._alive.get(src)
        if alive is False:
            return self._drop(st, "not_alive")
        if cfg.require_alive and alive is not True:
            return self._drop(st, "not_announced")
        s = st.senders.get(src) or self._admit(st, src)
        if s is None:
            return self._drop(st, "sender_table_full")
        if not self._take_token(s, cfg, now):
            s.rate_limited += 1
            st.rate_limited += 1
            self.rate_limited += 1
            self._suspect(s, now, "rate")
            s.flooding_until_s = s.suspect_until_s
            return self._drop(st, "rate_limited")
        if fix.target == _UNTARGETED:
            return self._drop(st, "unknown_target")
        if self.own_id is not None and fix.target != self.own_id:
            return self._drop(st, "other_target")
        if received is None:
            seq_status, lost = self._seq_status(s, fix.seq)
        else:
            seq_status, lost = received.seq_status, received.lost
        if seq_status == "error":
            return self._drop(st, "seq_error")
        key = received.key if received is not None else f"{fix.kind}/{fix.src}/{fix.target}"
        if self._replayed(s, key, fix.seq, seq_status):
            seq_status = "duplicate"
        if seq_status not in ("first", "ok") and (seq_status != "gap"
                                                  or lost > self.config.max_seq_gap):
            s.seq_anomalies += 1
            self._suspect(s, now, f"seq {seq_status}")
            if seq_status == "duplicate":
                return self._drop(st, "duplicate")
        if s.health == "failed" or self._kind_health[kind] == "failed":
            return self._drop(st, "health_failed")
        if not _nonsingular(fix.cov_n):
            return self._drop(st, "singular_cov")
        return self._filter(fix, st, s, cfg, alive, now)

    def _filter(self, fix, st: SourceStatus, s: SenderStatus, cfg, alive, now: float):
        kind = st.kind
        active = self.mode == kind
        biased = fix.bias_cov_n is not None and bool(self._slot_owner)
        if biased and -math.inf < s.excluded_until_s <= now:
            # Back only once its fix agrees with the estimate within its own covariance.
            probe = self.ekf.check_position(fix.t, fix.p_n, fix.cov_n, self.lever_arm_b)
            s.excluded_until_s = (now + self.config.suspect_hold_s
                                  if not probe.nis <= self._bias_limit else -math.inf)
        if biased:
            fuse = (now >= s.flooding_until_s and now >= s.excluded_until_s
                    and (not rejecting(s, cfg, now)
                         or (active and self._faults[kind] == "rejects")))
        else:
            fuse = (active and now >= s.flooding_until_s
                    and (not rejecting(s, cfg, now) or self._faults[kind] == "rejects"))
        joining = False
        if fuse and biased and (s.bias_slot is None
                                or self._slot_owner.get(s.bias_slot, (None, None))[1] is not s):
            p0, P0 = self.ekf.p_n, self.ekf.pos_cov_n     # before the new bias state
            joining = self._take_slot(st, s, fix) is not None
            fuse = joining            # no state to fuse it with: it is only tested
        if fuse:
            other_ok = any(self._faults[k] == "" for k in self._faults if k != kind)
            allow = may_reset(cfg, active, alive, now < s.suspect_until_s, other_ok)
            event = "join" if joining else "switch" if self._switched else ""
            if event and not joining:
                p0, P0 = self.ekf.p_n, self.ekf.pos_cov_n
            if biased:
                res = self._fuse_biased(fix, st, s, allow)
            else:
                res = self._resetters[kind].fuse(fix.t, fix.p_n, fix.cov_n, self.lever_arm_b,
                                                 allow_reset=allow)
        else:
            res = self.ekf.check_position(fix.t, fix.p_n, fix.cov_n, self.lever_arm_b)
        if res.reason in ("too_old", "future"):
            return self._drop(st, res.reason, res)
        if fuse and event and res.accepted:
            dp = self.ekf.p_n - p0
            self.jumps.append((now, event, kind, fix.src, float(dp @ np.linalg.solve(P0, dp))))
            self._switched = False
        s.last_rx_s = now
        st.last_fix_t_s = fix.t
        st.innovation_n = res.innovation
        st.innovation_var_m2 = np.diagonal(res.innovation_cov)
        st.test_ratio = res.test_ratio
        if res.accepted:
            s.passes += 1
            s.accepted += 1
            st.accepted += 1
            if fuse:
                self.fused[kind] += 1
        else:
            s.passes = 0
            s.reject_t_s.append(now)
            s.rejected += 1
            st.rejected += 1
            if fuse:
                self.rejected += 1
        if res.reset:
            self.resets += 1
            for other in st.senders.values():
                other.reject_t_s.clear()
            _log.warning("aiding: %s fix from %s reset the filter at t=%.3f s (NIS %.1f)",
                         kind, fix.src, fix.t, res.nis)
        if biased and fuse:
            self._test_biases(now)
        self._evaluate(st, now)
        self._select(now)
        if fuse:
            return FixOutcome("fused" if res.accepted else "rejected", res.reason, res)
        return FixOutcome("checked", res.reason, res)

    def _fuse_biased(self, fix, st: SourceStatus, s: SenderStatus, allow: bool) -> FusionResult:
        """Fuse a fix that declares its sender's shared error, with the sender's bias state
        (``s.bias_slot``, held). A reset puts the position on the fix with its whole
        ``cov_n`` and starts the bias again, uncorrelated: that counts the shared part twice
        (``p`` and ``b`` each carry it), the cautious side of the true ``P_pb = -B``."""
        slot = s.bias_slot
        own = fix.cov_n - fix.bias_cov_n
        res = self._resetters[st.kind].fuse(fix.t, fix.p_n, own, self.lever_arm_b,
                                            allow_reset=allow, bias=slot,
                                            reset_cov_n=fix.cov_n)
        if res.reset:
            self.ekf.start_bias(fix.t, slot, fix.bias_cov_n, fix.bias_tau_s)
        return res

    def _take_slot(self, st: SourceStatus, s: SenderStatus, fix) -> str | None:
        """Give ``s`` a source-bias state (a free one, else the longest-silent holder's)."""
        owners = self._slot_owner
        free = [k for k, o in owners.items() if o is None]
        slot = free[0] if free else min(owners, key=lambda k: owners[k][1].last_rx_s)
        if not self.ekf.start_bias(fix.t, slot, fix.bias_cov_n, fix.bias_tau_s):
            return None
        if not free:
            _, old = owners[slot]
            old.bias_slot = None
            _log.info("aiding: %s takes the bias state of %s (silent since %.3f s)",
                      s.src, old.src, old.last_rx_s)
        owners[slot] = (st, s)
        s.bias_slot = slot
        self._slot_B_inv[slot] = np.linalg.inv(fix.bias_cov_n)
        return slot

    def _test_biases(self, now: float) -> None:
        """Refresh every held bias, flag the senders that disagree, exclude an outvoted one."""
        held = [(slot, st, s) for slot, o in self._slot_owner.items() if o is not None
                for st, s in (o,)]
        for slot, st, s in held:
            b, cov = self.ekf.bias(slot)
            s.bias_n = b
            s.bias_std_n = np.sqrt(np.diag(cov))
            s.bias_nis = float(b @ self._slot_B_inv[slot] @ b)
            if s.bias_nis > self._bias_limit:
                s.over_since_s = min(s.over_since_s, now)
            else:
                s.over_since_s = math.inf
            flagged = now - s.over_since_s >= self.config.bias_persist_s
            if flagged != s.flagged:
                s.flagged = flagged
                event = "flagged" if flagged else "cleared"
                self.bias_events.append((now, st.kind, s.src, event, s.bias_nis))
                log = _log.warning if flagged else _log.info
                log("aiding: %s sender %s %s at t=%.3f s: bias %s m, b^T B^-1 b = %.1f "
                    "(limit %.1f)", st.kind, s.src, event, now, np.round(b, 3), s.bias_nis,
                    self._bias_limit)
        recent = [(slot, st, s) for slot, st, s in held
                  if now - s.last_rx_s <= self._cfg[st.kind].stale_after_s]
        flagged = [x for x in recent if x[2].flagged]
        if len(recent) < 3 or not flagged:
            return
        slot, st, s = max(flagged, key=lambda x: x[2].bias_nis)
        s.excluded_until_s = now + self.config.suspect_hold_s
        s.bias_slot = None
        self._slot_owner[slot] = None
        self.bias_events.append((now, st.kind, s.src, "excluded", s.bias_nis))
        _log.warning("aiding: %s sender %s excluded until t=%.3f s: outvoted by %d others "
                     "(b^T B^-1 b = %.1f)", st.kind, s.src, s.excluded_until_s,
                     len(recent) - 1, s.bias_nis)

    def on_health(self, health: Health) -> None:
        """Apply a Health message: each subsystem named like a listed kind.

        From ``own_id`` it sets the kind's own health; from another agent it
        sets that agent's health as a sender of the kind. "failed" makes it unusable.
        """
        now = self._now()
        for name, status in health.subsystems.items():
            st = self.sources.get(name)
            if st is None:
                continue
            if self.own_id is not None and health.src == self.own_id:
                self._kind_health[name] = status
            else:
                s = st.senders.get(health.src) or self._admit(st, health.src)
                if s is None:
                    continue
                s.health = status
            self._evaluate(st, now)
        self._select(now)

    def on_alive(self, event) -> None:
        """Apply a liveliness `AliveEvent` (``event`` "join" or "leave", ``agent_id``, ``t_rx``).

        A sender whose token goes is unusable at once; its kind is re-evaluated
        and the mode re-selected at ``event.t_rx``.
        """
        if event.event not in ("join", "leave"):
            raise InputError(f"AliveEvent.event must be 'join' or 'leave', got {event.event!r}")
        agent = event.agent_id
        self._alive.pop(agent, None)
        self._alive[agent] = event.event == "join"
        if len(self._alive) > MAX_ALIVE_ENTRIES:
            del self._alive[next(iter(self._alive))]
        now = float(event.t_rx)
        for st in self.sources.values():
            if agent in st.senders:
                self._evaluate(st, now)
        self._select(now)

    def update(self, t: float) -> None:
        """Re-evaluate every kind at swarm time ``t`` (staleness, windows) and select the mode."""
        t = float(t)
        if not math.isfinite(t):
            raise InputError(f"update: t must be finite, got {t}")
        for st in self.sources.values():
            self._evaluate(st, t)
        self._select(t)

    # --------------------------------------------------------------- outputs
    def biases(self) -> list[tuple[str, str, np.ndarray, np.ndarray, bool]]:
        """``[(kind, src, b_n (3,) m, cov (3, 3) m^2, flagged)]``: every bias state held now,
        with the filter's current estimate of it."""
        out = []
        for slot, owner in self._slot_owner.items():
            if owner is not None:
                st, s = owner
                b, cov = self.ekf.bias(slot)
                out.append((st.kind, s.src, b, cov, s.flagged))
        return out

    def health_summary(self) -> dict[str, str]:
        """Health subsystems: each kind "ok" (healthy), "degraded" (only its innovations
        fail) or "failed"; and "aiding": "ok" (a healthy kind is active), "degraded"
        (reacquiring) or "failed" (INS-only coasting)."""
        out = {k: "ok" if not f else "degraded" if f == "rejects" else "failed"
               for k, f in self._faults.items()}
        for k, st in self.sources.items():
            if out[k] == "ok" and any(x.flagged for x in st.senders.values()):
                out[k] = "degraded"
        if self.mode == NONE:
            out["aiding"] = "failed"
        else:
            out["aiding"] = "ok" if not self._faults[self.mode] else "degraded"
        return out

    # -------------------------------------------------------------- internals
    def _drop(self, st: SourceStatus | None, reason: str, res: FusionResult | None = None):
        self.dropped[reason] += 1
        if st is not None:
            st.dropped += 1
        return FixOutcome("dropped", reason, res)

    def _admit(self, st: SourceStatus, src: str) -> SenderStatus | None:
        senders = st.senders
        if len(senders) >= self.config.max_senders:
            # Forget the longest-silent sender without a token; token holders stay.
            evictable = [x for x in senders.values() if self._alive.get(x.src) is not True]
            if not evictable:
                return None
            del senders[min(evictable, key=lambda x: max(x.last_rx_s, x.tokens_t_s)).src]
        s = SenderStatus(src, self._cfg[st.kind].max_rejects)
        senders[src] = s
        return s

    @staticmethod
    def _take_token(s: SenderStatus, cfg, now: float) -> bool:
        dt = now - s.tokens_t_s
        if dt > 0.0:
            s.tokens = min(float(cfg.rate_burst), s.tokens + dt * cfg.max_rate_hz)
            s.tokens_t_s = now
        if s.tokens < 1.0:
            return False
        s.tokens -= 1.0
        return True

    @staticmethod
    def _seq_status(s: SenderStatus, seq: int) -> tuple[str, int]:
        last = s.last_seq
        if last is None or seq == last + 1:
            s.last_seq = seq
            return ("first" if last is None else "ok"), 0
        if seq > last + 1:
            s.last_seq = seq
            return "gap", seq - last - 1
        if seq == last:
            return "duplicate", 0
        if seq == 0:
            s.last_seq = seq
            return "restart", 0
        return "out_of_order", 0

    @staticmethod
    def _replayed(s: SenderStatus, key: str, seq: int, seq_status: str) -> bool:
        """Whether ``seq`` was already delivered from ``s`` on ``key`` (records it if not).

        A sliding window over the `SEQ_WINDOW` numbers up to the highest seen (the
        anti-replay window of RFC 4303 section 3.4.3): an "out_of_order" fix is a
        late original unless its number is in the window already. A restart (seq 0)
        or a jump beyond the window starts a new window.
        """
        w = s.windows.get(key)
        if w is None:
            if len(s.windows) >= _MAX_KEYS_PER_SENDER:
                s.windows.pop(next(iter(s.windows)))
            w = s.windows[key] = [None, 0]
        high, seen = w
        if high is None or seq > high or seq_status == "restart":
            shift = SEQ_WINDOW if high is None or seq <= high else seq - high
            w[1] = ((seen << shift) | 1) & _WINDOW_MASK if shift < SEQ_WINDOW else 1
            w[0] = seq
            return False
        back = high - seq
        if back >= SEQ_WINDOW:
            return False
        bit = 1 << back
        if seen & bit:
            return True
        w[1] = seen | bit
        return False

    def _suspect(self, s: SenderStatus, now: float, why: str) -> None:
        if now >= s.suspect_until_s:
            _log.warning("aiding: sender %s suspect (%s), no reset from it for %.1f s",
                         s.src, why, self.config.suspect_hold_s)
        s.suspect_until_s = now + self.config.suspect_hold_s
        s.suspect_reason = why

    def _evaluate(self, st: SourceStatus, now: float) -> None:
        """Refresh the kind's fault, aggregates and hysteresis state at ``now``."""
        cfg = self._cfg[st.kind]
        best, best_rx = "no_fix", -math.inf
        passes, in_window, alive_any = 0, 0, False
        worst_health = self._kind_health[st.kind]
        for s in st.senders.values():
            alive = self._alive.get(s.src)
            f = sender_fault(s, cfg, alive, now)
            in_window += sum(1 for r in s.reject_t_s if now - r <= cfg.reject_window_s)
            fresh = now - s.last_rx_s <= cfg.stale_after_s
            if fresh and f not in ("not_alive", "not_announced"):
                alive_any = True
                if _HEALTH_RANK[s.health] > _HEALTH_RANK[worst_health]:
                    worst_health = s.health
            if not f:
                passes = max(passes, s.passes)
                best = ""
            elif best and s.last_rx_s >= best_rx:
                best, best_rx = f, s.last_rx_s
        if self._kind_health[st.kind] == "failed":
            best = "health_failed"
        st.rejects_in_window = in_window
        st.alive = alive_any
        st.health = worst_health
        st.passes = passes
        st.healthy = not best
        st.reason = best
        if best:
            st.clean_since_s = None
        elif st.clean_since_s is None:
            st.clean_since_s = now
        self._faults[st.kind] = best

    def _reacquirable(self, kind: str, now: float) -> bool:
        cfg = self._cfg[kind]
        if not cfg.trusted or self._faults[kind] != "rejects":
            return False
        return any(self._alive.get(s.src) is True and now >= s.suspect_until_s
                   and sender_fault(s, cfg, True, now) == "rejects"
                   for s in self.sources[kind].senders.values())

    def _select(self, now: float) -> None:
        ready = {}
        for k, st in self.sources.items():
            cfg = self._cfg[k]
            ready[k] = (st.clean_since_s is not None and st.passes >= cfg.recover_accepts
                        and now - st.clean_since_s >= cfg.recover_hold_s)
        if any(not f for f in self._faults.values()):
            reacq = dict.fromkeys(self.sources, False)  # only consulted with nothing healthy
        else:
            reacq = {k: self._reacquirable(k, now) for k in self.sources}
        mode, reason = select_mode(self.config.kinds, self._faults, self.mode, ready, reacq)
        if mode == self.mode:
            return
        _log.info("aiding mode %s -> %s at t=%.3f s: %s", self.mode, mode, now, reason)
        self.mode, self.mode_reason = mode, reason
        self._switched = mode != NONE
        self.timeline.append((now, mode, reason))
