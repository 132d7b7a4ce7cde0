"""The radio subsystem of a swarm: schedule, ranging and multilateration put together.

`RadioSystem.step` is called once per simulation step with the true positions
of all members (to simulate the ranges) and the members' own navigation
estimates (what the anchors believe their positions are). For every mover that
is due (``RangingConfig.rate_hz``, on the grid ``t0_s + j / rate_hz``) it runs
one ranging round to all anchors of the current leg and, when the fix passes
the tests of `multilaterate`, returns a `RelativeFix` of kind ``"radio"``.

Anchor positions come from the previous leg: the first time a member serves
as an anchor in a leg (``Leg.index`` changes), its estimate and covariance
from ``anchor_estimates`` are frozen and used, unchanged, for the rest of the
leg (it stands still; its later filter outputs only coast). A member that
stays an anchor from one leg to the next, and every fixed beacon, keeps its
frozen value. So each leg's movers inherit the errors of the anchors, which
inherited them from the leg before: the error growth of leap-frogging.

Published fix (DESIGN.md section 5.4): ``src`` = `anchor_set_id` of the leg's
anchors (all of them, so the key ``relnav/SWARM/fix/radio/<src>/<target>``
stays the same through a leg; `swarm_relnav.bus` builds the key from ``src``),
``p_n`` = fix, ``cov_n`` = eq. (2) of
`swarm_relnav.radio.multilat`, ``obs_p_n`` = centroid of the anchors used
(estimates), ``rel_g`` = ``p_n - obs_p_n`` (NED axes), ``n_rays`` = ranges
used, ``n_scans`` = 1, ``method`` = ``"multilateration"``; ``seq`` counts per
(anchor set, target), i.e. per sender and key. ``bias_cov_n`` = the anchors' part of
``cov_n``, eq. (2a): every fix of the leg shares the anchors' errors, so their part is
the sender's shared error; ``bias_tau_s`` = `RadioSystem.bias_tau_s` (the anchors stand
for the whole leg; the shared error of a mover changes only as its geometry to them does).

`RadioSystem.shared_error_n` keeps, for a simulation's scoring, the true shared error of
the newest fix of each mover: the fix the exact ranges would give from the anchors'
believed positions, minus the truth, to first order.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Iterable, Mapping

import numpy as np

from swarm_relnav.errors import InputError
from swarm_relnav.radio.multilat import NO_FIX_REASONS, MultilatConfig, multilaterate
from swarm_relnav.radio.ranging import RangingModel
from swarm_relnav.radio.schedule import LeapfrogSchedule
from swarm_relnav.wire import RelativeFix, valid_id

__all__ = ["RADIO_KIND", "RadioSystem", "anchor_set_id"]

RADIO_KIND = "radio"
_METHOD = "multilateration"


def anchor_set_id(anchor_ids: Iterable[str]) -> str:
    """A short, stable id for a set of anchors, usable as a Zenoh key chunk.

    ``"as<k>-<h>"``: ``k`` = number of distinct anchors, ``h`` = the first
    12 hex digits of BLAKE2b over the sorted ids joined by NUL. The same set
    gives the same id in every process and run (order and repeats do not
    matter); the result matches ``[A-Za-z0-9_-]{1,32}``.

    Raises
    ------
    InputError
        If the set is empty or an id is invalid.
    """
    ids = sorted(set(anchor_ids))
    if not ids:
        raise InputError("anchor_set_id: no anchors")
    for a in ids:
        if not valid_id(a):
            raise InputError(f"anchor_set_id: {a!r} is not a valid id")
    digest = hashlib.blake2b("\0".join(ids).encode(), digest_size=6).hexdigest()
    return f"as{len(ids)}-{digest}"


def _checked_estimate(member: str, estimate) -> tuple[np.ndarray, np.ndarray]:
    """(p_n (3,), cov_n (3, 3)) as float copies; InputError naming the member otherwise."""
    try:
        p, cov = estimate
        p = np.array(p, dtype=float)
        cov = np.array(cov, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"RadioSystem.step: estimate of {member!r} is not (p_n, cov_n)") from None
    if p.shape != (3,) or cov.shape != (3, 3):
        raise InputError(f"RadioSystem.step: estimate of {member!r} must be ((3,), (3, 3)), "
                         f"got {p.shape} and {cov.shape}")
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(cov))):
        raise InputError(f"RadioSystem.step: estimate of {member!r} is not finite")
    return p, cov


def _shared_error(est_a: np.ndarray, true_a: np.ndarray, x: np.ndarray, cov: np.ndarray,
                  sigma_m: float, est_cov: np.ndarray) -> np.ndarray:
    """The fix error (3,) m the anchors' errors cause at the true position ``x``: the
    weighted least-squares response ``A (r_true - r_believed)`` with ``A = cov H^T W``
    (`swarm_relnav.radio.multilat`, eq. (2a)), ranges free of noise."""
    d = x - est_a
    rho = np.sqrt((d * d).sum(axis=1))
    U = d / rho[:, None]
    var = sigma_m * sigma_m + np.einsum("ki,kij,kj->k", U, est_cov, U)
    A = cov @ (U / var[:, None]).T
    return A @ (np.linalg.norm(x - true_a, axis=1) - rho)


class RadioSystem:
    """Leap-frog radio positioning of all movers.

    Parameters
    ----------
    schedule : the roles over time.
    ranging : the range model (with its faults and seeded Generator).
    multilat : acceptance limits of a fix.
    bias_tau_s : correlation time declared for the anchors' shared error, s. The anchors
        stand still, but the error their offsets cause in a fix, ``A D A^T`` of eq. (2a),
        turns with the mover's geometry to them: at a few tens of metres from the anchors
        and 1-3 m/s that takes tens of seconds, hence 30 s.

    Attributes
    ----------
    reasons : dict[str, int], no-fix reasons (`NO_FIX_REASONS`, plus
        ``"no_anchor_estimate"`` for an anchor the caller gave no estimate of).
    counters : dict[str, int]: ``attempts`` (ranging rounds), ``fixes``.
    shared_error_n : mover id -> (t, (3,) m): the true error of its newest fix that the
        anchors' errors cause (simulation truth, for scoring the filter's bias estimate).
    due : dict[str, int], per mover id: the ranging rounds it was due (its fixes due).
    """

    def __init__(self, schedule: LeapfrogSchedule, ranging: RangingModel,
                 multilat: MultilatConfig | None = None, bias_tau_s: float = 30.0) -> None:
        if not (math.isfinite(bias_tau_s) and bias_tau_s > 0.0):
            raise InputError(f"RadioSystem: bias_tau_s must be finite and > 0, got {bias_tau_s}")
        self.bias_tau_s = float(bias_tau_s)
        self.shared_error_n: dict[str, tuple[float, np.ndarray]] = {}
        self.schedule = schedule
        self.ranging = ranging
        self.multilat = multilat if multilat is not None else MultilatConfig()
        self._period_s = 1.0 / ranging.config.rate_hz
        self._leg_index = -1
        self._anchor_set = ""
        self._frozen: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self._last_tick: dict[str, int] = {}
        self._seq: dict[tuple[str, str], int] = {}
        self.reasons: dict[str, int] = dict.fromkeys(NO_FIX_REASONS + ("no_anchor_estimate",), 0)
        self.counters: dict[str, int] = {"attempts": 0, "fixes": 0}
        self.due: dict[str, int] = {}

    @property
    def anchor_set(self) -> str:
        """`anchor_set_id` of the current leg's anchors, the ``src`` of its fixes
        ("" before the first step)."""
        return self._anchor_set

    def sender_ids(self) -> tuple[str, ...]:
        """Every ``src`` its fixes can carry: the `anchor_set_id` of each anchor set of the
        schedule (`LeapfrogSchedule.anchor_sets`; an empty one gives no fixes), known
        before the first step.

        The host declares a liveliness token for each (role ``radio``), which is how a
        UAV tells these anchor sets from a sender id nobody announced.
        """
        return tuple(anchor_set_id(a) for a in self.schedule.anchor_sets() if a)

    def anchor_positions(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """The frozen (p_n (3,), cov_n (3, 3)) of each anchor of the current leg."""
        return dict(self._frozen)

    def _enter_leg(self, anchors: tuple[str, ...]) -> None:
        self._frozen = {a: pc for a, pc in self._frozen.items() if a in anchors}
        self._anchor_set = anchor_set_id(anchors)

    def step(self, t: float, truth_p_n: Mapping[str, np.ndarray],
             anchor_estimates: Mapping[str, tuple[np.ndarray, np.ndarray]]) -> list[RelativeFix]:
        """All radio fixes due at swarm time ``t``.

        Parameters
        ----------
        t : swarm time, s (non-decreasing from call to call).
        truth_p_n : id -> (3,) true position in n, m, of every member.
        anchor_estimates : id -> ((3,) p_n, (3, 3) cov_n), each member's own
            estimate in n (m, m^2); read for members that have just become
            anchors (and a mover's own entry, if present, as the prior that
            picks the side of a plane of coplanar anchors).

        Returns
        -------
        The accepted fixes, one per due mover at most, in mover id order.
        """
        leg = self.schedule.leg_at(t)
        if leg.index != self._leg_index:
            self._leg_index = leg.index
            self._enter_leg(leg.anchors)
        for a in leg.anchors:
            if a not in self._frozen and a in anchor_estimates:
                self._frozen[a] = _checked_estimate(a, anchor_estimates[a])
        tick = math.floor((t - self.schedule.t0_s) / self._period_s + 1e-9)
        due = [m for m in leg.movers if self._last_tick.get(m, -1) < tick]
        if not due:
            return []
        ids = [a for a in leg.anchors if a in self._frozen]
        if len(ids) < len(leg.anchors):
            self.reasons["no_anchor_estimate"] += len(due)
        if ids:
            est_p = np.array([self._frozen[a][0] for a in ids])
            est_cov = np.array([self._frozen[a][1] for a in ids])
            try:
                true_a = np.array([truth_p_n[a] for a in ids], dtype=float)
            except KeyError as exc:
                raise InputError(
                    f"RadioSystem.step: no truth position for {exc.args[0]!r}") from None
        fixes = []
        for m in due:
            self._last_tick[m] = tick
            self.counters["attempts"] += 1
            self.due[m] = self.due.get(m, 0) + 1
            if m not in truth_p_n:
                raise InputError(f"RadioSystem.step: no truth position for mover {m!r}")
            if not ids:
                self.reasons["too_few_anchors"] += 1
                continue
            ranges = self.ranging.measure(t, m, truth_p_n[m], ids, true_a)
            prior = anchor_estimates.get(m)
            res = multilaterate(est_p, ranges, self.ranging.config.sigma_m, est_cov,
                                self.multilat, None if prior is None else prior[0])
            if not res.ok:
                self.reasons[res.reason] += 1
                continue
            obs = est_p[res.used].mean(axis=0)
            self.shared_error_n[m] = (float(t), _shared_error(
                est_p[res.used], true_a[res.used], np.asarray(truth_p_n[m], float),
                res.cov_n, self.ranging.config.sigma_m, est_cov[res.used]))
            key = (self._anchor_set, m)
            seq = self._seq.get(key, 0)
            self._seq[key] = seq + 1
            fixes.append(RelativeFix(
                src=self._anchor_set, seq=seq, t=float(t), kind=RADIO_KIND, target=m,
                p_n=res.p_n, cov_n=res.cov_n, rel_g=res.p_n - obs, obs_p_n=obs,
                n_rays=res.n_used, n_scans=1, quality=min(max(res.quality, 0.0), 1.0),
                method=_METHOD, bias_cov_n=res.anchor_cov_n, bias_tau_s=self.bias_tau_s))
            self.counters["fixes"] += 1
        return fixes
