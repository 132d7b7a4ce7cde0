"""Leap-frog role schedule: which members stand still as radio anchors, which move.

Leap-frog navigation lets a team carry its own reference along: part of the
team stands still and serves as ranging references while the rest moves, then
the roles swap. Opshaug's dissertation (G. R. Opshaug, *A Leapfrog Navigation
System*, Stanford University, Dept. of Aeronautics and Astronautics, 2003)
develops it with radio transceivers; a CMU three-robot field test (two robots as
stationary measurement beacons, the third moving, roles switched after each
move; Field and Service Robotics 2009, repository.cmu.edu/robotics/754) reports
about 1.1 m of drift per robot over 140 m travelled, the error growth that
comes from each leg's anchors having been located in the previous leg.

This module holds only the timing: a pure, deterministic object.
The members are split into ``groups``; leg ``k`` moves group ``k mod G`` while
all other groups, and the ``fixed_anchors`` (surveyed beacons that never
move), stand still. A leg ends ``period_s`` after it began, or earlier, at the
moment the last mover of the leg reports ``goal_reached``. What the anchors use
as their own position (the estimate and covariance they had when they stopped)
is kept by `swarm_relnav.radio.system.RadioSystem`.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass

from swarm_relnav.errors import ConfigError, InputError
from swarm_relnav.wire import valid_id

__all__ = ["ANCHOR", "MOVER", "Leg", "LeapfrogSchedule"]

ANCHOR = "anchor"
MOVER = "mover"


@dataclass(frozen=True)
class Leg:
    """One leg of the schedule.

    Attributes
    ----------
    index : leg number, 0 at ``t0_s``.
    t_start_s : swarm time the leg begins, s.
    t_end_s : swarm time it ends, s: the next leg's start as far as known now
        (the periodic end unless ended early by goal reports; inf without a period).
    anchors : ids standing still in this leg (sorted).
    movers : ids moving in this leg (sorted).
    """

    index: int
    t_start_s: float
    t_end_s: float
    anchors: tuple[str, ...]
    movers: tuple[str, ...]


class LeapfrogSchedule:
    """Anchor/mover roles over time.

    Parameters
    ----------
    groups : G >= 1 disjoint groups of member ids; leg k moves ``groups[k % G]``.
    period_s : leg length, s; None = legs end only on goal reports.
    fixed_anchors : ids that are anchors in every leg (beacons).
    t0_s : swarm time leg 0 starts, s.

    Raises
    ------
    ConfigError
        On an invalid or repeated id, an empty group, or a bad period.
    """

    def __init__(self, groups: Sequence[Sequence[str]], period_s: float | None, *,
                 fixed_anchors: Sequence[str] = (), t0_s: float = 0.0) -> None:
        if len(groups) == 0:
            raise ConfigError("LeapfrogSchedule.groups: need at least one group")
        seen: set[str] = set()
        for name, ids in [(f"groups[{i}]", g) for i, g in enumerate(groups)] + [
                ("fixed_anchors", fixed_anchors)]:
            if name != "fixed_anchors" and len(ids) == 0:
                raise ConfigError(f"LeapfrogSchedule.{name}: empty group")
            for m in ids:
                if not valid_id(m):
                    raise ConfigError(f"LeapfrogSchedule.{name}: {m!r} is not a valid id")
                if m in seen:
                    raise ConfigError(f"LeapfrogSchedule.{name}: {m!r} appears twice")
                seen.add(m)
        if period_s is not None and not (math.isfinite(period_s) and period_s > 0.0):
            raise ConfigError(f"LeapfrogSchedule.period_s: must be > 0 or None, got {period_s}")
        if not math.isfinite(t0_s):
            raise ConfigError(f"LeapfrogSchedule.t0_s: must be finite, got {t0_s}")
        self._groups = tuple(tuple(sorted(g)) for g in groups)
        self._fixed = tuple(sorted(fixed_anchors))
        self.period_s = period_s
        self.members = tuple(sorted(seen))
        # Epochs: (first leg index, its start time). Legs run periodically from
        # each epoch until the next one, which a goal report created.
        self._epoch_t = [float(t0_s)]
        self._epoch_k = [0]
        self._reached: set[str] = set()
        self._reached_leg = 0
        self._last_event_t = -math.inf

    @property
    def t0_s(self) -> float:
        return self._epoch_t[0]

    def _roles(self, k: int) -> tuple[tuple[str, ...], tuple[str, ...]]:
        g = len(self._groups)
        movers = self._groups[k % g]
        anchors = tuple(sorted(self._fixed + tuple(
            m for j, grp in enumerate(self._groups) if j != k % g for m in grp)))
        return anchors, movers

    def anchor_sets(self) -> tuple[tuple[str, ...], ...]:
        """Every anchor set a leg can have, one per group (leg ``k`` has set ``k mod G``).

        Goal reports change when legs begin, never which groups move, so these are all
        the sets of a run, known before it starts. Each is sorted, as in `Leg.anchors`.
        """
        return tuple(dict.fromkeys(self._roles(k)[0] for k in range(len(self._groups))))

    def leg_at(self, t: float) -> Leg:
        """The leg in force at swarm time ``t`` (s); ``t`` before ``t0_s`` is an InputError."""
        if not t >= self._epoch_t[0]:
            raise InputError(f"LeapfrogSchedule.leg_at: t = {t} s is before t0_s = {self.t0_s} s")
        e = bisect.bisect_right(self._epoch_t, t) - 1
        t_e, k_e = self._epoch_t[e], self._epoch_k[e]
        last_epoch = e == len(self._epoch_t) - 1
        if self.period_s is None:
            k, t_start = k_e, t_e
        else:
            n = int((t - t_e) // self.period_s)
            if not last_epoch:
                n = min(n, self._epoch_k[e + 1] - 1 - k_e)
            k, t_start = k_e + n, t_e + n * self.period_s
        if not last_epoch and k == self._epoch_k[e + 1] - 1:
            t_end = self._epoch_t[e + 1]
        elif self.period_s is None:
            t_end = math.inf
        else:
            t_end = t_start + self.period_s
        anchors, movers = self._roles(k)
        return Leg(k, t_start, t_end, anchors, movers)

    def roles_at(self, t: float) -> dict[str, str]:
        """Member id -> ``"anchor"`` or ``"mover"`` at swarm time ``t`` (s)."""
        leg = self.leg_at(t)
        roles = dict.fromkeys(leg.anchors, ANCHOR)
        roles.update(dict.fromkeys(leg.movers, MOVER))
        return roles

    def boundaries(self, t_end_s: float) -> list[float]:
        """Start times (s) of all legs that begin in ``[t0_s, t_end_s]``."""
        out = []
        t = self.t0_s
        while t <= t_end_s:
            out.append(t)
            nxt = self.leg_at(t).t_end_s
            if not math.isfinite(nxt):
                break
            t = nxt
        return out

    def goal_reached(self, member_id: str, t: float) -> bool:
        """Record that mover ``member_id`` reached its goal at swarm time ``t`` (s).

        When every mover of the current leg has reported, the leg ends at ``t``
        and the next leg begins. Reports must come in time order. A report from
        a member that is an anchor at ``t`` changes nothing.

        Returns
        -------
        True if this report ended the leg.

        Raises
        ------
        InputError
            For an unknown member, or a report earlier than an earlier one.
        """
        if member_id not in self.members:
            raise InputError(f"LeapfrogSchedule.goal_reached: unknown member {member_id!r}")
        if t < self._last_event_t:
            raise InputError(f"LeapfrogSchedule.goal_reached: t = {t} s is before the previous "
                             f"report at {self._last_event_t} s")
        self._last_event_t = t
        leg = self.leg_at(t)
        if leg.index != self._reached_leg:
            self._reached_leg = leg.index
            self._reached = set()
        if member_id not in leg.movers:
            return False
        self._reached.add(member_id)
        if self._reached != set(leg.movers):
            return False
        if t == leg.t_start_s:
            return False
        self._epoch_t.append(float(t))
        self._epoch_k.append(leg.index + 1)
        self._reached = set()
        self._reached_leg = leg.index + 1
        return True
