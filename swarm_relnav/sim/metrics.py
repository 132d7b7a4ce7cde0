"""Online run metrics and the ``metrics.json`` document (DESIGN.md section 5.2).

Every accumulator keeps O(1) state per UAV/UGV (running sums, maxima, last
values); only a UAV's ``aiding_timeline`` grows, by one entry per mode change,
and its series (NEES and 3D error on a `SERIES_PERIOD_S` grid, ``series.json``),
by one entry per second of flight.
Errors are against simulated truth, positions in the n frame (NED), m.

The document is built in schema order with agent ids and extra keys sorted,
and `write_metrics` serialises it with Python's shortest-repr floats, so equal
inputs give equal bytes. A float that is not defined (no samples, no fix with
a known target, an empty latency histogram, ``wall_s == 0``) is written as
JSON ``null``; NaN and infinities never reach the file.

Reproducibility: ``wall_s``, ``realtime_factor`` and the bus latencies are
measured on the wall clock, so they differ between two runs of one seed;
`reproducible_view` drops them before runs are compared.
"""

from __future__ import annotations

import json
import math
import os
from array import array
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from swarm_relnav.errors import InputError
from swarm_relnav.wire import valid_id, valid_kind

__all__ = [
    "SCHEMA",
    "CHI2_3DOF_95",
    "CHI2_3DOF_99",
    "ALWAYS_KINDS",
    "NO_AIDING",
    "WALL_CLOCK_KEYS",
    "MetricsSchemaError",
    "UavMetrics",
    "UgvMetrics",
    "LatencyStats",
    "build_metrics",
    "write_metrics",
    "validate_metrics",
    "reproducible_view",
    "SERIES_SCHEMA",
    "SERIES_PERIOD_S",
    "build_series",
    "write_series",
]

SCHEMA = "swarm-relnav/metrics/1"
#: chi-square 95 % quantile with 3 degrees of freedom (scipy.stats.chi2.ppf(0.95, 3)).
CHI2_3DOF_95 = 7.814727903251178
#: chi-square 99 % quantile with 3 degrees of freedom (scipy.stats.chi2.ppf(0.99, 3)).
CHI2_3DOF_99 = 11.344866730144373
#: Kinds present in ``fixes_fused`` whatever the configuration says.
ALWAYS_KINDS = ("laser", "radio")
#: Aiding mode when no source is fused.
NO_AIDING = "none"
#: Top-level and ``bus`` keys measured on the wall clock (vary between runs of one seed).
WALL_CLOCK_KEYS = ("wall_s", "realtime_factor", "setup_s", "bus.latency_p50_ms",
                   "bus.latency_p99_ms")
SERIES_SCHEMA = "swarm-relnav/series/1"
#: Grid of the per-UAV series (`UavMetrics.series`), s.
SERIES_PERIOD_S = 1.0


class MetricsSchemaError(InputError):
    """A metrics document violates schema ``swarm-relnav/metrics/1``; the message names the key."""


def _vec3(name: str, v) -> list[float]:
    a = np.asarray(v, dtype=float)
    xs = a.tolist()
    if a.shape != (3,) or not all(map(math.isfinite, xs)):
        raise InputError(f"{name}: expected 3 finite values, got {v!r}")
    return xs


def _nees3(e: list[float], P_pos, t_s: float) -> float:
    """``e^T P^-1 e`` through the Cholesky factor of P (lower triangle used), plain floats."""
    P = np.asarray(P_pos, dtype=float)
    if P.shape != (3, 3):
        raise InputError(f"P_pos: expected shape (3, 3) at t={t_s}, got {P.shape}")
    (p00, _, _), (p10, p11, _), (p20, p21, p22) = P.tolist()
    try:
        l00 = math.sqrt(p00)
        l10, l20 = p10 / l00, p20 / l00
        l11 = math.sqrt(p11 - l10 * l10)
        l21 = (p21 - l20 * l10) / l11
        l22 = math.sqrt(p22 - l20 * l20 - l21 * l21)
        y0 = e[0] / l00
        y1 = (e[1] - l10 * y0) / l11
        y2 = (e[2] - l20 * y0 - l21 * y1) / l22
    except (ValueError, ZeroDivisionError) as exc:
        raise InputError(f"P_pos: not positive definite at t={t_s}") from exc
    nees = y0 * y0 + y1 * y1 + y2 * y2
    if not math.isfinite(nees):
        raise InputError(f"P_pos: not finite at t={t_s}")
    return nees


def _rms(sum_sq: float, n: int) -> float:
    return math.sqrt(sum_sq / n) if n else math.nan


class UavMetrics:
    """Accumulate one UAV's error and fusion statistics over a run.

    Parameters
    ----------
    kinds : the fix kinds the UAV is configured to fuse (priority order);
        ``"laser"`` and ``"radio"`` are added if missing.
    mode0 : aiding mode at t = 0 (first ``aiding_timeline`` entry).
    """

    def __init__(self, kinds: Iterable[str] = (), mode0: str = NO_AIDING) -> None:
        self._fused: dict[str, int] = {}
        for k in (*kinds, *ALWAYS_KINDS):
            if not valid_kind(k):
                raise InputError(f"kinds: {k!r} is not a valid fix kind")
            self._fused.setdefault(k, 0)
        self._check_mode(mode0)
        self._timeline: list[list] = [[0.0, mode0]]
        self._n = 0
        self._sum_sq_pos = 0.0
        self._sum_sq_alt = 0.0
        self._max_pos = 0.0
        self._final_pos = math.nan
        self._n_in95 = 0
        self._ins_final_pos = math.nan
        self._ins_final_alt = math.nan
        self._rejected = 0
        self._resets = 0
        # The series as packed arrays (20 bytes per grid point): grid index, NEES, 3D error (m).
        self._series_k = array("i")
        self._series_nees = array("d")
        self._series_err = array("d")
        self._next_grid_k = 0
        self._sum_nees = 0.0
        self._jumps: list[float] = []
        self._sources: dict[str, _SourceBias] = {}

    @staticmethod
    def _check_mode(mode: str) -> None:
        if mode != NO_AIDING and not valid_kind(mode):
            raise InputError(f"mode: {mode!r} is neither a fix kind nor {NO_AIDING!r}")

    def add_sample(self, t_s: float, p_true_n, p_est_n, P_pos, p_ins_n=None) -> float:
        """Add one epoch and return its 3-dof position NEES.

        Parameters
        ----------
        t_s : swarm time, s (not stored; samples must come in time order).
        p_true_n, p_est_n : (3,) true and estimated position in n, m.
        P_pos : (3, 3) position error covariance of the estimate, m².
        p_ins_n : (3,) pure-INS position in n, m, or None if no INS-only run.

        Returns
        -------
        float
            NEES ``e^T P_pos^-1 e`` with ``e = p_est_n - p_true_n`` (Bar-Shalom,
            Estimation with Applications to Tracking and Navigation, section 5.4).
        """
        p_true = _vec3("p_true_n", p_true_n)
        e = [a - b for a, b in zip(_vec3("p_est_n", p_est_n), p_true, strict=True)]
        nees = _nees3(e, P_pos, t_s)
        err = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
        self._n += 1
        self._sum_sq_pos += err * err
        self._sum_sq_alt += e[2] * e[2]
        self._max_pos = max(self._max_pos, err)
        self._final_pos = err
        self._n_in95 += nees <= CHI2_3DOF_95
        self._sum_nees += nees
        k = math.floor(t_s / SERIES_PERIOD_S + 1e-6)
        if k >= self._next_grid_k:
            self._series_k.append(k)
            self._series_nees.append(nees)
            self._series_err.append(err)
            self._next_grid_k = k + 1
        if p_ins_n is not None:
            e_ins = [a - b for a, b in zip(_vec3("p_ins_n", p_ins_n), p_true, strict=True)]
            self._ins_final_pos = math.hypot(*e_ins)
            self._ins_final_alt = abs(e_ins[2])
        return nees

    def add_source_sample(self, t_s: float, source: str, bias_n, bias_cov_n, bias_true_n,
                          flagged: bool) -> None:
        """Add one epoch of a source's estimated bias against the truth.

        ``source`` is ``"KIND/SRC"``; ``bias_n`` (3,) m and ``bias_cov_n`` (3, 3) m^2 the
        filter's estimate of the error that source's fixes share, ``bias_true_n`` (3,) m the
        simulated truth of it; ``flagged``: the aiding manager's bias test fails.
        """
        src = self._sources.get(source)
        if src is None:
            src = self._sources[source] = _SourceBias()
        src.add(t_s, _vec3("bias_n", bias_n), bias_cov_n, _vec3("bias_true_n", bias_true_n),
                flagged)

    def add_jump(self, mahalanobis2: float) -> None:
        """Count one jump of the estimate at a source's join or an aiding switch, as the
        squared Mahalanobis distance ``dp^T P^-1 dp`` under the covariance before it."""
        self._jumps.append(float(mahalanobis2))

    def count_fused(self, kind: str) -> None:
        """Count one fused fix of ``kind`` (an unconfigured kind is added to ``fixes_fused``)."""
        if kind not in self._fused:
            if not valid_kind(kind):
                raise InputError(f"kind: {kind!r} is not a valid fix kind")
            self._fused[kind] = 0
        self._fused[kind] += 1

    def count_rejected(self) -> None:
        """Count one fix the filter's gate rejected."""
        self._rejected += 1

    def count_reset(self) -> None:
        """Count one filter reset (re-initialisation)."""
        self._resets += 1

    def set_mode(self, t_s: float, mode: str) -> None:
        """Record the aiding mode at ``t_s`` (s); a timeline entry is added only on change."""
        self._check_mode(mode)
        if mode != self._timeline[-1][1]:
            self._timeline.append([float(t_s), mode])

    def series(self) -> dict:
        """NEES and 3D error on the `SERIES_PERIOD_S` grid: for each grid time ``k P`` the
        first sample at or after it (within 1 µs), tagged with ``k P``.

        Returns ``{"t_s": [...], "nees_pos": [...], "pos_err_m": [...]}`` (s, -, m).
        """
        out = {"t_s": [k * SERIES_PERIOD_S for k in self._series_k],
               "nees_pos": self._series_nees.tolist(), "pos_err_m": self._series_err.tolist()}
        if self._sources:
            out["sources"] = {k: self._sources[k].series() for k in sorted(self._sources)}
        return out

    def to_dict(self) -> dict:
        """The UAV block of metrics.json, in schema order."""
        return {
            "pos_err_rms_m": _rms(self._sum_sq_pos, self._n),
            "pos_err_max_m": self._max_pos if self._n else math.nan,
            "pos_err_final_m": self._final_pos,
            "alt_err_rms_m": _rms(self._sum_sq_alt, self._n),
            "ins_only_pos_err_final_m": self._ins_final_pos,
            "ins_only_alt_err_final_m": self._ins_final_alt,
            "nees_pos_in95_frac": self._n_in95 / self._n if self._n else math.nan,
            "fixes_fused": dict(self._fused),
            "fixes_rejected": self._rejected,
            "resets": self._resets,
            "aiding_timeline": [list(e) for e in self._timeline],
            "samples": self._n,
            "anees_pos": self._sum_nees / self._n if self._n else math.nan,
            "source_jumps": {
                "count": len(self._jumps),
                "max_mahalanobis2": max(self._jumps) if self._jumps else math.nan,
                "over_chi2_99": sum(1 for d in self._jumps if d > CHI2_3DOF_99),
            },
            "sources": {k: self._sources[k].to_dict() for k in sorted(self._sources)},
        }


class _SourceBias:
    """One source's estimated bias against the truth: running sums and a 1 Hz series."""

    __slots__ = ("n", "sum_sq", "n_in95", "flagged", "next_k", "t", "est", "std", "true")

    def __init__(self) -> None:
        self.n = 0
        self.sum_sq = 0.0
        self.n_in95 = 0
        self.flagged = 0
        self.next_k = 0
        self.t, self.est, self.std, self.true = array("d"), array("d"), array("d"), array("d")

    def add(self, t_s: float, b: list, cov, b_true: list, flagged: bool) -> None:
        e = [x - y for x, y in zip(b, b_true, strict=True)]
        self.n += 1
        self.sum_sq += e[0] * e[0] + e[1] * e[1] + e[2] * e[2]
        self.n_in95 += _nees3(e, cov, t_s) <= CHI2_3DOF_95
        self.flagged += bool(flagged)
        k = math.floor(t_s / SERIES_PERIOD_S + 1e-6)
        if k >= self.next_k:
            self.next_k = k + 1
            self.t.append(k * SERIES_PERIOD_S)
            self.est.extend(b)
            self.std.extend(np.sqrt(np.diag(np.asarray(cov, float))).tolist())
            self.true.extend(b_true)

    def to_dict(self) -> dict:
        return {"samples": self.n, "bias_err_rms_m": _rms(self.sum_sq, self.n),
                "bias_nees_in95_frac": self.n_in95 / self.n if self.n else math.nan,
                "flagged_frac": self.flagged / self.n if self.n else math.nan}

    def series(self) -> dict:
        def rows(a):
            return [a[i:i + 3].tolist() for i in range(0, len(a), 3)]
        return {"t_s": self.t.tolist(), "bias_n": rows(self.est), "bias_std_n": rows(self.std),
                "bias_true_n": rows(self.true)}


class UgvMetrics:
    """Accumulate one UGV's scan, detection and fix statistics over a run."""

    def __init__(self) -> None:
        self._scans = 0
        self._candidates = 0
        self._detections = 0
        self._false = 0
        self._fixes = 0
        self._n_true = 0
        self._sum_err = np.zeros(3)
        self._sum_sq = 0.0

    def add_scan(self) -> None:
        """Count one processed scan."""
        self._scans += 1

    def add_detection(self, confirmed: bool, false: bool) -> None:
        """Count one detection candidate.

        ``confirmed``: it passed confirmation (counted in ``detections``);
        ``false``: it matches no true UAV (a confirmed one is counted in ``false_detections``).
        """
        self._candidates += 1
        if confirmed:
            self._detections += 1
            self._false += bool(false)

    def add_fix(self, p_fix_n, p_true_n=None) -> None:
        """Count one published fix at ``p_fix_n`` (3,) in n, m; truth ``p_true_n`` (3,) or None."""
        p = np.array(_vec3("p_fix_n", p_fix_n))
        self._fixes += 1
        if p_true_n is not None:
            e = p - _vec3("p_true_n", p_true_n)
            self._n_true += 1
            self._sum_err += e
            self._sum_sq += float(e @ e)

    def to_dict(self) -> dict:
        """The UGV block of metrics.json, in schema order."""
        n = self._n_true
        return {
            "scans": self._scans,
            "detections": self._detections,
            "false_detections": self._false,
            "fixes_published": self._fixes,
            "fix_err_rms_m": _rms(self._sum_sq, n),
            "fix_bias_m": float(np.linalg.norm(self._sum_err / n)) if n else math.nan,
            "detection_candidates": self._candidates,
            "fixes_with_truth": n,
        }


class LatencyStats:
    """Streaming latency percentiles from a fixed log-binned histogram (O(1) memory, deterministic).

    Bins are geometric with ratio ``1 + REL_RESOLUTION`` from `MIN_S` to `MAX_S`;
    a percentile is the geometric centre of the bin that holds the
    inverted-CDF order statistic, so it is within ``REL_RESOLUTION / 2``
    (relative) of that sample. Values below `MIN_S` (including negative ones
    from clock skew) count in the first bin, values above `MAX_S` in the last.
    """

    MIN_S = 1e-6
    MAX_S = 100.0
    REL_RESOLUTION = 0.01

    def __init__(self) -> None:
        self._log_ratio = math.log1p(self.REL_RESOLUTION)
        self._nbins = math.ceil(math.log(self.MAX_S / self.MIN_S) / self._log_ratio)
        self._counts = np.zeros(self._nbins, dtype=np.int64)
        self.count = 0

    def _bin(self, latency_s: float) -> int:
        if not latency_s > self.MIN_S:
            return 0
        return min(int(math.log(latency_s / self.MIN_S) / self._log_ratio), self._nbins - 1)

    def add(self, latency_s: float) -> None:
        """Add one latency, s (must not be NaN)."""
        if math.isnan(latency_s):
            raise InputError("latency_s: NaN")
        self._counts[self._bin(latency_s)] += 1
        self.count += 1

    def merge(self, other: LatencyStats) -> None:
        """Add every sample of ``other`` (same bins) to this histogram."""
        self._counts += other._counts
        self.count += other.count

    def percentile_s(self, q: float) -> float:
        """The q-th percentile (0 < q <= 100), s; NaN if empty."""
        if not 0.0 < q <= 100.0:
            raise InputError(f"q: {q} is outside (0, 100]")
        if self.count == 0:
            return math.nan
        rank = math.ceil(q / 100.0 * self.count)
        i = int(np.searchsorted(np.cumsum(self._counts), rank))
        return self.MIN_S * math.exp((i + 0.5) * self._log_ratio)

    def p50_ms(self) -> float:
        """Median, ms (NaN if empty)."""
        return 1e3 * self.percentile_s(50.0)

    def p99_ms(self) -> float:
        """99th percentile, ms (NaN if empty)."""
        return 1e3 * self.percentile_s(99.0)


_FLOAT = "float"
_INT = "int"
_STR = "str"
_TOP = (("schema", _STR), ("scenario", _STR), ("seed", _INT),
        ("sim_duration_s", _FLOAT), ("wall_s", _FLOAT), ("realtime_factor", _FLOAT))
_UAV = (("pos_err_rms_m", _FLOAT), ("pos_err_max_m", _FLOAT), ("pos_err_final_m", _FLOAT),
        ("alt_err_rms_m", _FLOAT), ("ins_only_pos_err_final_m", _FLOAT),
        ("ins_only_alt_err_final_m", _FLOAT), ("nees_pos_in95_frac", _FLOAT),
        ("fixes_fused", "kinds"), ("fixes_rejected", _INT), ("resets", _INT),
        ("aiding_timeline", "timeline"))
_UGV = (("scans", _INT), ("detections", _INT), ("false_detections", _INT),
        ("fixes_published", _INT), ("fix_err_rms_m", _FLOAT), ("fix_bias_m", _FLOAT))
_BUS = (("published", _INT), ("delivered", _INT), ("dropped", _INT), ("decode_errors", _INT),
        ("latency_p50_ms", _FLOAT), ("latency_p99_ms", _FLOAT))


def _ordered(block: Mapping, spec) -> dict:
    """Schema keys in schema order, then extra keys sorted."""
    names = [k for k, _ in spec]
    return {**{k: block[k] for k in names if k in block},
            **{k: block[k] for k in sorted(block) if k not in names}}


def build_metrics(scenario: str, seed: int, sim_duration_s: float, wall_s: float,
                  uavs: Mapping[str, UavMetrics], ugvs: Mapping[str, UgvMetrics],
                  bus: Mapping) -> dict:
    """Assemble the metrics.json document (schema ``swarm-relnav/metrics/1``), validated.

    ``bus`` holds ``published``, ``delivered``, ``dropped``, ``decode_errors`` (int)
    and ``latency_p50_ms``, ``latency_p99_ms`` (ms, None if nothing was measured);
    extra keys are kept. ``realtime_factor = sim_duration_s / wall_s``. Agent ids are sorted.

    Raises
    ------
    MetricsSchemaError
        A key is missing or has the wrong type; the message names it.
    """
    wall = float(wall_s)
    doc = {
        "schema": SCHEMA,
        "scenario": scenario,
        "seed": seed,
        "sim_duration_s": float(sim_duration_s),
        "wall_s": wall,
        "realtime_factor": float(sim_duration_s) / wall if wall > 0.0 else math.nan,
        "uavs": {k: uavs[k].to_dict() for k in sorted(uavs)},
        "ugvs": {k: ugvs[k].to_dict() for k in sorted(ugvs)},
        "bus": _ordered(bus, _BUS),
    }
    doc = _finite(doc)
    validate_metrics(doc)
    return doc


def _finite(x):
    """Copy of a JSON-like value with every non-finite float replaced by None."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, np.floating):
        return _finite(float(x))
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, Mapping):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    return x


def write_metrics(path: str | Path, doc: Mapping) -> Path:
    """Validate ``doc`` and write it as JSON (2-space indent, key order kept, trailing newline).

    Non-finite floats become ``null``. The file is written to a temporary name
    and renamed, so a reader never sees half a document.
    """
    doc = _finite(doc)
    validate_metrics(doc)
    path = Path(path)
    text = json.dumps(doc, indent=2, allow_nan=False, ensure_ascii=True) + "\n"
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="ascii")
    os.replace(tmp, path)
    return path


def build_series(uavs: Mapping[str, UavMetrics]) -> dict:
    """The ``series.json`` document (schema ``swarm-relnav/series/1``): each UAV's `series`."""
    return {"schema": SERIES_SCHEMA, "period_s": SERIES_PERIOD_S,
            "uavs": {k: uavs[k].series() for k in sorted(uavs)}}


def write_series(path: str | Path, doc: Mapping) -> Path:
    """Write a `build_series` document as compact JSON (temporary name, then renamed)."""
    path = Path(path)
    text = json.dumps(_finite(doc), separators=(",", ":"), allow_nan=False) + "\n"
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="ascii")
    os.replace(tmp, path)
    return path


def _check(value, kind: str, key: str) -> None:
    if kind == _INT:
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif kind == _FLOAT:
        ok = value is None or (isinstance(value, (int, float)) and not isinstance(value, bool)
                               and math.isfinite(value))
    elif kind == _STR:
        ok = isinstance(value, str)
    elif kind == "kinds":
        ok = isinstance(value, Mapping)
        if ok:
            for k in ALWAYS_KINDS:
                if k not in value:
                    raise MetricsSchemaError(f"{key}.{k}: missing")
            for k, n in value.items():
                _check(n, _INT, f"{key}.{k}")
    else:
        ok = isinstance(value, list) and len(value) >= 1
        if ok:
            for i, entry in enumerate(value):
                if not (isinstance(entry, list) and len(entry) == 2 and isinstance(entry[1], str)):
                    raise MetricsSchemaError(f"{key}[{i}]: expected [t_s, KIND|'none']")
                _check(entry[0], _FLOAT, f"{key}[{i}]")
            ok = value[0][0] == 0
    if not ok:
        raise MetricsSchemaError(f"{key}: {value!r} is not a valid {kind}")


def _check_block(block, spec, where: str) -> None:
    if not isinstance(block, Mapping):
        raise MetricsSchemaError(f"{where}: expected an object")
    for key, kind in spec:
        name = f"{where}.{key}" if where else key
        if key not in block:
            raise MetricsSchemaError(f"{name}: missing")
        _check(block[key], kind, name)


def validate_metrics(doc: Mapping) -> None:
    """Check ``doc`` against schema ``swarm-relnav/metrics/1``.

    Every schema key must be present with its type: int (not bool), str, or
    float (a finite number, or None where undefined); ``fixes_fused`` holds
    ``"laser"`` and ``"radio"``; ``aiding_timeline`` is a non-empty list of
    ``[t_s, mode]`` starting at t = 0. Extra keys are allowed.

    Raises
    ------
    MetricsSchemaError
        Naming the first bad key as a dotted path, e.g. ``uavs.uav1.pos_err_rms_m``.
    """
    _check_block(doc, _TOP, "")
    if doc["schema"] != SCHEMA:
        raise MetricsSchemaError(f"schema: {doc['schema']!r} is not {SCHEMA!r}")
    for group, spec in (("uavs", _UAV), ("ugvs", _UGV)):
        agents = doc.get(group)
        if not isinstance(agents, Mapping):
            raise MetricsSchemaError(f"{group}: missing or not an object")
        for agent_id, block in agents.items():
            if not valid_id(agent_id):
                raise MetricsSchemaError(f"{group}.{agent_id}: not a valid agent id")
            _check_block(block, spec, f"{group}.{agent_id}")
    if "bus" not in doc:
        raise MetricsSchemaError("bus: missing")
    _check_block(doc["bus"], _BUS, "bus")


def reproducible_view(doc: Mapping) -> dict:
    """Copy of ``doc`` without the wall-clock keys (`WALL_CLOCK_KEYS`), for comparing runs."""
    out = json.loads(json.dumps(_finite(doc)))
    for dotted in WALL_CLOCK_KEYS:
        *parents, leaf = dotted.split(".")
        block = out
        for p in parents:
            block = block.get(p, {})
        block.pop(leaf, None)
    return out
