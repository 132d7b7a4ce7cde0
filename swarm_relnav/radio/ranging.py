"""Two-way ranging (TWR) between swarm members: the range measurement model.

One ranging round measures the distances from one mover to k anchors at once
(vectorised over the anchors). The measured range of a pair whose true
distance is ``d`` (m) is

    r = d + bias_m + sigma_m * n + o,        n ~ N(0, 1),

where ``o`` is an outlier term, nonzero with probability ``outlier_prob``:

- ``outlier_model = "nlos"``: ``o ~ Exponential(mean = outlier_scale_m)``, always
  positive, as the excess path of a reflected (non-line-of-sight) first path;
- ``outlier_model = "uniform"``: ``o ~ U(-outlier_scale_m, +outlier_scale_m)``.

No range is returned (NaN) when ``d > max_range_m``, with probability
``dropout_prob`` (a lost packet or a blocked first path), or when the straight
line between the two members passes through one of the clutter boxes given
as `OcclusionBox` (a simple geometric line-of-sight test; a box blocks
completely). Ranges are clipped at 0. Scheduled faults (`RadioFaults`) are
applied last. Four random numbers are drawn per pair and round whatever the
outcome, so the random stream, and with it a seeded run, does not depend on
which ranges drop out.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from swarm_relnav.errors import InputError
from swarm_relnav.radio.checks import check_choice, check_number
from swarm_relnav.radio.faults import RadioFaults

__all__ = ["OUTLIER_MODELS", "RangingConfig", "OcclusionBox", "RangingModel", "segments_blocked"]

OUTLIER_MODELS = ("nlos", "uniform")


@dataclass(frozen=True)
class RangingConfig:
    """Radio ranging parameters (SI units, named in the fields).

    Attributes
    ----------
    sigma_m : one-sigma white range noise, m (UWB TWR: about 0.05-0.15 m).
    bias_m : constant range bias of every pair, m.
    outlier_prob : probability that a range carries an outlier, 0..1.
    outlier_model : ``"nlos"`` (positive exponential excess) or ``"uniform"`` (symmetric).
    outlier_scale_m : mean (nlos) or half-width (uniform) of the outlier term, m.
    max_range_m : no range beyond this true distance, m.
    dropout_prob : probability that a range is lost regardless of geometry, 0..1.
    rate_hz : ranging rounds per mover per second, Hz.
    """

    sigma_m: float = 0.10
    bias_m: float = 0.0
    outlier_prob: float = 0.0
    outlier_model: str = "nlos"
    outlier_scale_m: float = 1.0
    max_range_m: float = 200.0
    dropout_prob: float = 0.0
    rate_hz: float = 10.0

    def __post_init__(self) -> None:
        check_number(self, "sigma_m", lo=0.0)
        check_number(self, "bias_m")
        check_number(self, "outlier_prob", lo=0.0, hi=1.0)
        check_choice(self, "outlier_model", OUTLIER_MODELS)
        check_number(self, "outlier_scale_m", lo=0.0)
        check_number(self, "max_range_m", lo=0.0, lo_open=True, allow_inf=True)
        check_number(self, "dropout_prob", lo=0.0, hi=1.0)
        check_number(self, "rate_hz", lo=0.0, lo_open=True)


@dataclass(frozen=True, eq=False)
class OcclusionBox:
    """A clutter box that blocks radio line of sight.

    Attributes
    ----------
    centre_n : (3,) box centre in n, m.
    half_size_m : (3,) half edge lengths along the box axes, m (> 0).
    C_nb : (3, 3) rotation taking box-axis vectors to n.
    """

    centre_n: np.ndarray
    half_size_m: np.ndarray
    C_nb: np.ndarray = field(default_factory=lambda: np.eye(3))

    def __post_init__(self) -> None:
        for name, shape in (("centre_n", (3,)), ("half_size_m", (3,)), ("C_nb", (3, 3))):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape != shape or not np.all(np.isfinite(a)):
                raise InputError(f"OcclusionBox.{name}: expected finite array of shape {shape}")
            object.__setattr__(self, name, a)
        if np.any(self.half_size_m <= 0.0):
            raise InputError(f"OcclusionBox.half_size_m: must be > 0, got {self.half_size_m}")


def segments_blocked(p_from_n: np.ndarray, p_to_n: np.ndarray, centres_n: np.ndarray,
                     half_sizes_m: np.ndarray, C_nb: np.ndarray) -> np.ndarray:
    """Which segments from one point to k points cross at least one of B boxes.

    Slab test (T. L. Kay and J. T. Kajiya, 1986) in
    each box's own axes: the segment p + s (q - p),
    s in [0, 1], meets the box iff the intervals of s inside the three slabs
    ``|x_i| <= h_i`` overlap inside [0, 1].

    Parameters
    ----------
    p_from_n : (3,) segment start in n, m.
    p_to_n : (k, 3) segment ends in n, m.
    centres_n : (B, 3) box centres in n, m.
    half_sizes_m : (B, 3) half edge lengths, m.
    C_nb : (B, 3, 3) box-to-n rotations.

    Returns
    -------
    (k,) bool, True where the segment crosses a box.
    """
    # Box frame: x_b = C_nb^T (x_n - c_n).
    p_b = np.einsum("bji,bj->bi", C_nb, p_from_n - centres_n)            # (B, 3)
    q_b = np.einsum("bji,kbj->kbi", C_nb, p_to_n[:, None, :] - centres_n)  # (k, B, 3)
    d_b = q_b - p_b
    with np.errstate(divide="ignore", invalid="ignore"):
        s1 = (-half_sizes_m - p_b) / d_b
        s2 = (half_sizes_m - p_b) / d_b
    # fmin/fmax skip the NaN of 0/0 (segment parallel to and on a slab face).
    s_in = np.fmax.reduce(np.fmin(s1, s2), axis=2)
    s_out = np.fmin.reduce(np.fmax(s1, s2), axis=2)
    hit = (s_in <= s_out) & (s_out >= 0.0) & (s_in <= 1.0)
    return hit.any(axis=1)


class RangingModel:
    """Simulates ranging rounds from a mover to its anchors.

    Parameters
    ----------
    config : the `RangingConfig`.
    rng : the seeded ``numpy.random.Generator`` every draw comes from.
    faults : scheduled faults, applied inside `measure`.
    boxes : clutter that blocks line of sight.

    Attributes
    ----------
    counters : dict[str, int] of ranges ``requested``, ``delivered``,
        ``out_of_range``, ``dropout``, ``occluded``, ``outlier``,
        ``fault_silent``, ``fault_stuck``, ``fault_biased``.
    """

    def __init__(self, config: RangingConfig, rng: np.random.Generator,
                 faults: RadioFaults | None = None, boxes: Sequence[OcclusionBox] = ()) -> None:
        if not isinstance(config, RangingConfig):
            raise InputError(
                f"RangingModel.config: expected RangingConfig, got {type(config).__name__}")
        if not isinstance(rng, np.random.Generator):
            raise InputError("RangingModel.rng: expected a numpy.random.Generator")
        self.config = config
        self.faults = faults if faults is not None else RadioFaults()
        self._rng = rng
        self._box_c = np.array([b.centre_n for b in boxes]).reshape(-1, 3)
        self._box_h = np.array([b.half_size_m for b in boxes]).reshape(-1, 3)
        self._box_C = np.array([b.C_nb for b in boxes]).reshape(-1, 3, 3)
        self._last_range_m: dict[tuple[str, str], float] = {}
        self.counters: dict[str, int] = dict.fromkeys(
            ("requested", "delivered", "out_of_range", "dropout", "occluded", "outlier",
             "fault_silent", "fault_stuck", "fault_biased"), 0)

    def measure(self, t: float, mover_id: str, p_mover_n: np.ndarray,
                anchor_ids: Sequence[str], p_anchors_n: np.ndarray) -> np.ndarray:
        """One ranging round from ``mover_id`` to each anchor at swarm time ``t``.

        Parameters
        ----------
        t : swarm time, s.
        mover_id : the mover's id.
        p_mover_n : (3,) true mover position in n, m.
        anchor_ids : k anchor ids.
        p_anchors_n : (k, 3) true anchor positions in n, m.

        Returns
        -------
        (k,) measured ranges, m; NaN where no range was obtained.
        """
        cfg = self.config
        p_mover_n = np.asarray(p_mover_n, dtype=float)
        p_anchors_n = np.asarray(p_anchors_n, dtype=float)
        k = len(anchor_ids)
        if p_mover_n.shape != (3,) or p_anchors_n.shape != (k, 3):
            raise InputError(
                f"RangingModel.measure: p_mover_n must be (3,) and p_anchors_n ({k}, 3), got "
                f"{p_mover_n.shape} and {p_anchors_n.shape}")
        true_m = np.sqrt(((p_anchors_n - p_mover_n) ** 2).sum(axis=1))
        noise = self._rng.standard_normal(k)
        u = self._rng.random((3, k))   # outlier?, outlier size, dropout?
        out = u[0] < cfg.outlier_prob
        if cfg.outlier_model == "nlos":
            size_m = -cfg.outlier_scale_m * np.log1p(-u[1])
        else:
            size_m = cfg.outlier_scale_m * (2.0 * u[1] - 1.0)
        r = true_m + cfg.bias_m + cfg.sigma_m * noise + np.where(out, size_m, 0.0)
        np.maximum(r, 0.0, out=r)
        far = true_m > cfg.max_range_m
        drop = u[2] < cfg.dropout_prob
        lost = far | drop
        if len(self._box_c):
            blocked = segments_blocked(p_mover_n, p_anchors_n,
                                       self._box_c, self._box_h, self._box_C)
            lost |= blocked
            self.counters["occluded"] += int(np.count_nonzero(blocked & ~far & ~drop))
        r[lost] = np.nan
        self.counters["requested"] += k
        self.counters["out_of_range"] += int(np.count_nonzero(far))
        self.counters["dropout"] += int(np.count_nonzero(drop & ~far))
        self.counters["outlier"] += int(np.count_nonzero(out & ~lost))
        if len(self.faults) and self.faults.any_active(t):
            self._apply_faults(t, mover_id, anchor_ids, r)
        last = self._last_range_m
        for aid, ri in zip(anchor_ids, r.tolist(), strict=True):
            if ri == ri:
                last[(mover_id, aid)] = ri
        self.counters["delivered"] += int(np.count_nonzero(np.isfinite(r)))
        return r

    def _apply_faults(self, t: float, mover_id: str, anchor_ids: Sequence[str],
                      r: np.ndarray) -> None:
        for i, aid in enumerate(anchor_ids):
            eff = self.faults.effect(t, mover_id, aid)
            if eff.silent:
                r[i] = np.nan
                self.counters["fault_silent"] += 1
            elif eff.stuck:
                # The stored range is the one delivered before the fault began:
                # re-storing the same value while stuck leaves it unchanged.
                r[i] = self._last_range_m.get((mover_id, aid), np.nan)
                self.counters["fault_stuck"] += 1
            elif eff.bias_m:
                r[i] += eff.bias_m
                self.counters["fault_biased"] += 1

    def reset_history(self) -> None:
        """Forget the stored last ranges (what a ``stuck`` radio repeats)."""
        self._last_range_m.clear()
