"""One agent in its own process: the swarm clock, the swarm epoch, the wall-clock step loop.

Swarm time is ``t = (time.time() - epoch_unix_s) * speed`` (s): every process
of a run shares ``epoch_unix_s`` (the UNIX time of swarm t = 0) and the speed
factor, so ``t`` in every message means the same instant everywhere.

Epoch agreement (key ``relnav/SWARM/epoch``, a Zenoh queryable, JSON reply
``{"epoch_unix_s": float, "src": id, "scenario_sha256": hex}``):

1. ``--epoch`` given: use it.
2. Otherwise query the key (all replies, no consolidation), again every
   0.25 s for ``wait_s``; on any reply adopt the earliest epoch offered.
3. Nobody answered: this agent opens the run. It offers ``now + start_in_s``,
   waits ``settle_s`` and queries once more; if another agent started at the
   same moment, both see both offers and adopt the earlier.

An agent that joins compares the ``scenario_sha256`` of every reply (the
digest of the resolved scenario, `agents.scenario.scenario_digest`) with its
own and refuses to run (`ScenarioMismatchError`) if one differs: the agents of
one run load the same file with the same ``--set`` overrides. (With
``--epoch`` given nobody is asked, so nothing is compared.)

Every agent then answers queries with the epoch it adopted, so a late
starter finds it even after the first agent has gone. There is no ``put``:
a sample under ``relnav/**`` that is not a wire message would show up as a
decode error in every ``relnav/**`` subscriber (``swarm-relnav echo``).

The loop steps the agent at multiples of the scenario's ``step_s``. When
it is behind (a late start, an overloaded machine) it steps straight to
the current swarm time, at most ``catchup_chunk_s`` of swarm time per
``step`` call so a stop request is honoured between chunks. Given an input
wait (a UAV's fix inbox), it also acts at once, off the grid, when input
arrives between two steps: it calls the agent's input handler (a UAV's
``on_input``, else ``step``) with the current swarm time. It returns at
``duration_s`` or when the stop event is set.
"""

from __future__ import annotations

import json
import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import zenoh

from swarm_relnav.bus import epoch_key
from swarm_relnav.errors import ConfigError

__all__ = ["SwarmClock", "EpochService", "Agreement", "query_epochs", "agree_epoch",
           "RealtimeLoop", "LoopStats", "ScenarioMismatchError"]

log = logging.getLogger(__name__)

_QUERY_PERIOD_S = 0.25


class ScenarioMismatchError(ConfigError):
    """Another agent of the run answered with a different resolved scenario."""


class SwarmClock:
    """Swarm time from the wall clock: ``t = (time.time() - epoch_unix_s) * speed``, s.

    Parameters
    ----------
    epoch_unix_s : UNIX time of swarm t = 0, s.
    speed : swarm seconds per wall second (> 0; 5 = five times faster than real time).
    """

    def __init__(self, epoch_unix_s: float, speed: float = 1.0) -> None:
        if not (isinstance(speed, (int, float)) and math.isfinite(speed) and speed > 0):
            raise ConfigError(f"--speed must be a finite number > 0, got {speed!r}")
        if not (isinstance(epoch_unix_s, (int, float)) and math.isfinite(epoch_unix_s)):
            raise ConfigError(f"--epoch must be a finite UNIX time in s, got {epoch_unix_s!r}")
        self.epoch_unix_s = float(epoch_unix_s)
        self.speed = float(speed)

    def now(self) -> float:
        """Swarm time now, s (negative before the epoch)."""
        return (time.time() - self.epoch_unix_s) * self.speed

    def unix_of(self, t_s: float) -> float:
        """UNIX time at which swarm time reaches ``t_s``, s."""
        return self.epoch_unix_s + t_s / self.speed


class EpochService:
    """Answers queries on ``relnav/SWARM/epoch`` with this agent's epoch until `close`.

    The queryable has a channel handler polled by a thread (never Zenoh
    calls from inside a Zenoh callback); `epoch_unix_s` may be changed while
    it runs (the settle step of `agree_epoch`).
    """

    def __init__(self, session: zenoh.Session, swarm: str, agent_id: str,
                 epoch_unix_s: float, scenario_sha256: str | None = None) -> None:
        self.key = epoch_key(swarm)
        self.agent_id = agent_id
        self.epoch_unix_s = epoch_unix_s
        self.scenario_sha256 = scenario_sha256
        self.answered = 0
        self._queryable = session.declare_queryable(self.key)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="epoch-queryable", daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        while True:
            query = self._queryable.try_recv()
            if query is None:
                if self._stop.wait(0.02):
                    return
                continue
            payload = json.dumps({"epoch_unix_s": self.epoch_unix_s, "src": self.agent_id,
                                  "scenario_sha256": self.scenario_sha256})
            try:
                query.reply(self.key, payload)
                self.answered += 1
            except zenoh.ZError as exc:   # the querier went away; keep serving the others
                log.debug("epoch reply failed: %s", exc)
            finally:
                query.drop()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._queryable.undeclare()


def query_epochs(session: zenoh.Session, swarm: str, timeout_s: float = 1.0
                 ) -> list[tuple[float, str]]:
    """Every (epoch_unix_s, src) offered on ``relnav/SWARM/epoch``; malformed replies skipped."""
    return [(epoch, src) for epoch, src, _ in _offers(session, swarm, timeout_s)]


def _offers(session: zenoh.Session, swarm: str, timeout_s: float
            ) -> list[tuple[float, str, str | None]]:
    """(epoch_unix_s, src, scenario_sha256 or None) of every well-formed reply."""
    out = []
    replies = session.get(epoch_key(swarm), timeout=timeout_s,
                          consolidation=zenoh.ConsolidationMode.NONE)
    for reply in replies:
        if reply.ok is None:
            continue
        try:
            doc = json.loads(reply.ok.payload.to_string())
            epoch, src = float(doc["epoch_unix_s"]), str(doc["src"])
            digest = doc.get("scenario_sha256")
        except (ValueError, KeyError, TypeError, AttributeError) as exc:
            log.warning("ignoring malformed epoch reply on %s: %s", reply.ok.key_expr, exc)
            continue
        if math.isfinite(epoch):
            out.append((epoch, src, digest if isinstance(digest, str) else None))
    return out


def _checked(offers: list[tuple[float, str, str | None]], agent_id: str,
             scenario_sha256: str | None) -> list[tuple[float, str]]:
    """The (epoch, src) offers, after refusing any with another scenario digest."""
    if scenario_sha256 is not None:
        for _, src, digest in offers:
            if digest != scenario_sha256:
                theirs = "none" if digest is None else digest[:12]
                raise ScenarioMismatchError(
                    f"{agent_id}: agent {src} runs another resolved scenario (digest {theirs}, "
                    f"this agent {scenario_sha256[:12]}): every process of a run needs the "
                    "same scenario file and --set overrides")
    return [(epoch, src) for epoch, src, _ in offers]


@dataclass(frozen=True)
class Agreement:
    """The swarm epoch (UNIX s) and how this agent came by it."""

    epoch_unix_s: float
    source: str          # "given", "adopted from ID" or "opened the run"


def agree_epoch(session: zenoh.Session, swarm: str, agent_id: str, *,
                given: float | None = None, wait_s: float = 1.0, start_in_s: float = 0.0,
                settle_s: float = 0.5, stop: threading.Event | None = None,
                scenario_sha256: str | None = None) -> tuple[Agreement, EpochService] | None:
    """Agree on the swarm epoch (module docstring); None if ``stop`` was set meanwhile.

    Returns the agreement and the started `EpochService` (close it on exit). With
    ``scenario_sha256``, a reply carrying another digest raises `ScenarioMismatchError`.
    """
    stop = stop or threading.Event()
    if given is not None:
        return Agreement(float(given), "given"), EpochService(session, swarm, agent_id, given,
                                                              scenario_sha256)
    deadline = time.monotonic() + wait_s
    log.info("%s: asking for the swarm epoch on %s", agent_id, epoch_key(swarm))
    while True:
        offers = _checked(_offers(session, swarm, max(0.1, wait_s)), agent_id, scenario_sha256)
        if offers:
            epoch, src = min(offers)
            return (Agreement(epoch, f"adopted from {src}"),
                    EpochService(session, swarm, agent_id, epoch, scenario_sha256))
        if time.monotonic() >= deadline:
            break
        if stop.wait(_QUERY_PERIOD_S):
            return None
    mine = time.time() + start_in_s
    log.info("%s: no answer in %.1f s; offering epoch %.3f", agent_id, wait_s, mine)
    service = EpochService(session, swarm, agent_id, mine, scenario_sha256)
    if stop.wait(settle_s):
        service.close()
        return None
    try:
        offers = _checked(_offers(session, swarm, max(0.1, wait_s)), agent_id, scenario_sha256)
    except ScenarioMismatchError:
        service.close()
        raise
    offers = [o for o in offers if o[0] < mine]
    if not offers:
        return Agreement(mine, "opened the run"), service
    epoch, src = min(offers)
    service.epoch_unix_s = epoch
    return Agreement(epoch, f"adopted from {src}"), service


@dataclass
class LoopStats:
    """What the loop did, swarm s: steps, steps covering more than one ``step_s``, how late
    it started, the largest lag once it had caught up."""

    t_end_s: float = 0.0
    steps: int = 0
    catchups: int = 0
    late_start_s: float = 0.0
    max_lag_s: float = 0.0
    input_steps: int = 0          # off-grid steps on input
    stopped: bool = False
    wall_s: float = 0.0


class RealtimeLoop:
    """Step ``step(t_end_s)`` at multiples of ``step_s`` of swarm time until ``duration_s``.

    Parameters
    ----------
    step : the agent's ``step``.
    clock : the `SwarmClock`.
    step_s, duration_s : the scenario's step and duration, swarm s.
    stop : set it (signal handler) to end the loop after the current step.
    catchup_chunk_s : at most this much swarm time per step while behind, s.
    log_every_s : INFO progress line every this much swarm time, s.
    wait_for_input : ``wait(timeout_s) -> bool`` returning True when input arrived (a
        UAV's fix inbox); between steps the loop then calls ``on_input`` at once with the
        current swarm time, off the ``step_s`` grid, so a fix is fused and sent on without
        waiting up to one step.
    on_input : what to call on input (default ``step``).
    """

    def __init__(self, step: Callable[[float], None], clock: SwarmClock, step_s: float,
                 duration_s: float, stop: threading.Event, *, catchup_chunk_s: float = 1.0,
                 log_every_s: float | None = None, name: str = "agent",
                 wait_for_input: Callable[[float], bool] | None = None,
                 on_input: Callable[[float], None] | None = None) -> None:
        self.step = step
        self.on_input = on_input or step
        self.clock = clock
        self.step_s = step_s
        self.n_steps = int(round(duration_s / step_s))
        self.stop = stop
        self.chunk = max(1, int(catchup_chunk_s / step_s))
        self.log_every_s = log_every_s or max(1.0, duration_s / 10.0)
        self.name = name
        self.wait_for_input = wait_for_input
        self.warn_behind_s = 0.2
        self._next_warn = -math.inf

    def _warn_if_behind(self, t_s: float) -> None:
        """WARNING (at most every 10 s) when the agent is over 0.2 s of wall time behind."""
        behind_s = (self.clock.now() - t_s) / self.clock.speed
        if behind_s > self.warn_behind_s and time.monotonic() >= self._next_warn:
            self._next_warn = time.monotonic() + 10.0
            log.warning("%s: %.2f s of wall time behind the swarm clock at t = %.1f s: this "
                        "machine does not keep up with --speed %g", self.name, behind_s, t_s,
                        self.clock.speed)

    def run(self) -> LoopStats:
        st = LoopStats()
        k = 0
        wall0 = None
        next_log_t = self.log_every_s
        caught_up = False
        t0 = self.clock.now()
        if t0 < 0:
            log.info("%s: swarm starts in %.2f s of wall time", self.name, -t0 / self.clock.speed)
        elif t0 > 0:
            st.late_start_s = t0
            log.info("%s: late start, catching up %.2f s of swarm time", self.name, t0)
        while k < self.n_steps:
            now = self.clock.now()
            due = min(self.n_steps, math.floor(now / self.step_s + 1e-9))
            if due <= k:
                wait_s = min(max(self.clock.unix_of((k + 1) * self.step_s) - time.time(), 0.0),
                             0.5)
                if self.wait_for_input is None:
                    if self.stop.wait(wait_s):
                        st.stopped = True
                        break
                    continue
                # Short waits: a signal handler's stop request is seen within 50 ms.
                if self.wait_for_input(min(wait_s, 0.05)) and not self.stop.is_set():
                    t_now = self.clock.now()
                    if st.t_end_s < t_now < self.n_steps * self.step_s:
                        wall0 = time.monotonic() if wall0 is None else wall0
                        self.on_input(t_now)
                        st.t_end_s = t_now
                        st.input_steps += 1
                if self.stop.is_set():
                    st.stopped = True
                    break
                continue
            if self.stop.is_set():
                st.stopped = True
                break
            target = min(due, k + self.chunk)
            if target - k > 1:
                st.catchups += 1
            if caught_up:
                st.max_lag_s = max(st.max_lag_s, now - (k + 1) * self.step_s)
            wall0 = time.monotonic() if wall0 is None else wall0
            self.step(target * self.step_s)
            k = target
            st.steps += 1
            st.t_end_s = k * self.step_s
            if caught_up:       # a late start's catch-up is expected to be behind
                self._warn_if_behind(st.t_end_s)
            caught_up = caught_up or target == due
            if st.t_end_s + 1e-9 >= next_log_t:
                next_log_t += self.log_every_s
                log.info("%s: t = %.1f of %.1f s (lag %.3f s, %d catch-up steps)", self.name,
                         st.t_end_s, self.n_steps * self.step_s,
                         self.clock.now() - st.t_end_s, st.catchups)
        st.wall_s = 0.0 if wall0 is None else time.monotonic() - wall0
        return st
