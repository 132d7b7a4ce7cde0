"""Monte-Carlo pictures over the runs of a campaign (matplotlib Agg, no pyplot).

Consistency test of the filter over N runs (Bar-Shalom, Li, Kirubarajan,
*Estimation with Applications to Tracking and Navigation*, 2001, section 5.4):
the average over the runs of the 3-dof position NEES at each epoch, times N,
is chi-square with 3N degrees of freedom if the filter is consistent, so the
average lies in the two-sided 95 % band ``chi2inv([0.025, 0.975], 3N) / N``
at about 95 % of the epochs.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import LogLocator, NullFormatter, ScalarFormatter
from scipy.stats import chi2

__all__ = ["nees_band", "consistency_figure", "sweep_figure"]

_DOF = 3


def nees_band(n_runs, dof: int = _DOF, p: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
    """Two-sided ``p`` band of the average NEES over ``n_runs`` runs (BLK 2001, section 5.4).

    Parameters
    ----------
    n_runs : int or array of int >= 1, the runs averaged at each epoch.
    dof : degrees of freedom of one NEES (3 for a position).
    p : probability inside the band.

    Returns
    -------
    (lo, hi) : arrays shaped like ``n_runs``, ``chi2.ppf((1 -+ p) / 2, dof N) / N``.
    """
    n = np.asarray(n_runs, dtype=float)
    a = (1.0 - p) / 2.0
    return chi2.ppf(a, dof * n) / n, chi2.ppf(1.0 - a, dof * n) / n


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=100)
    return path


def consistency_figure(path: str | Path, title: str, err_m: np.ndarray, in95: np.ndarray,
                       t_s: np.ndarray, nees_mean: np.ndarray, n_runs: np.ndarray) -> Path:
    """One UAV at one sweep point: CDF of the 3D error over every epoch of every run;
    histogram of the runs' NEES in95 share; average NEES over the runs against time
    with its 95 % chi-square band (`nees_band`).

    Parameters
    ----------
    err_m : (k,) 3D position errors, m, the 1 s series of all runs together.
    in95 : (r,) each run's ``nees_pos_in95_frac``.
    t_s : (m,) grid times, s; ``nees_mean``: (m,) average NEES over the ``n_runs`` (m,)
        runs that have that epoch.
    """
    fig = Figure(figsize=(15, 4.2))
    ax_cdf, ax_hist, ax_nees = fig.subplots(1, 3, gridspec_kw={"width_ratios": [1, 1, 1.6]})
    e = np.sort(np.asarray(err_m, dtype=float))
    if e.size:
        ax_cdf.step(e, np.arange(1, e.size + 1) / e.size, where="post", color="C0",
                    label=f"{e.size} epochs")
        for q, ls in ((50, "--"), (95, ":")):
            v = float(np.percentile(e, q))
            ax_cdf.axvline(v, color="k", ls=ls, lw=0.8, label=f"p{q} = {v:.3f} m")
    ax_cdf.set_xlabel("3D position error [m]")
    ax_cdf.set_ylabel("share of epochs [-]")
    ax_cdf.set_ylim(0.0, 1.0)
    ax_cdf.set_title("CDF of the 3D error (1 s grid, all runs)")
    ax_cdf.grid(alpha=0.3)
    ax_cdf.legend(loc="lower right", fontsize=8)

    f = np.asarray(in95, dtype=float)
    f = f[np.isfinite(f)]
    ax_hist.hist(f, bins=np.linspace(0.0, 1.0, 21), color="C2", edgecolor="k",
                 label=f"{f.size} runs")
    ax_hist.axvline(0.95, color="k", ls="--", lw=0.8, label="0.95 (consistent)")
    ax_hist.set_xlabel("NEES in95 share of a run [-]")
    ax_hist.set_ylabel("runs [count]")
    ax_hist.set_title("NEES within chi2(3) 95 %, per run")
    ax_hist.grid(alpha=0.3)
    ax_hist.legend(loc="best", fontsize=8)

    t = np.asarray(t_s, dtype=float)
    if t.size:
        lo, hi = nees_band(n_runs)
        inside = float(np.mean((nees_mean >= lo) & (nees_mean <= hi)))
        ax_nees.fill_between(t, lo, hi, color="0.85", step="mid",
                             label=f"95 % band, N = {int(np.max(n_runs))}")
        ax_nees.plot(t, nees_mean, color="C3", lw=1.0,
                     label=f"average NEES ({100 * inside:.0f} % of epochs inside)")
        ax_nees.axhline(_DOF, color="k", lw=0.6, ls="--", label="expected (3)")
        ax_nees.set_yscale("log")
        ax_nees.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
        ax_nees.yaxis.set_major_formatter(ScalarFormatter())
        ax_nees.yaxis.set_minor_formatter(NullFormatter())
    ax_nees.set_xlabel("swarm time [s]")
    ax_nees.set_ylabel("average 3-dof position NEES [-]")
    ax_nees.set_title("Average NEES over the runs (Bar-Shalom 2001, 5.4)")
    ax_nees.grid(alpha=0.3, which="both")
    ax_nees.legend(loc="best", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, Path(path))


_SWEEP_METRICS = (("pos_err_rms_m", "3D RMS error [m]"), ("pos_err_max_m", "3D max error [m]"),
                  ("nees_pos_in95_frac", "NEES in95 share [-]"))


def sweep_figure(path: str | Path, title: str, key: str, labels: Sequence[str],
                 x: Sequence[float] | None, values: dict[str, list[np.ndarray]],
                 x_unit: str) -> Path:
    """Metrics of one UAV against one swept value: median with 5th-95th percentile bars.

    Parameters
    ----------
    labels : one label per swept value; ``x``: their numeric values, or None to place
        them evenly (non-numeric values).
    values : per metric name (``pos_err_rms_m``, ``pos_err_max_m``, ``nees_pos_in95_frac``)
        one array per swept value, the runs' figures.
    x_unit : unit of the swept key for the axis label (``-`` if none).
    """
    fig = Figure(figsize=(5 * len(_SWEEP_METRICS), 4))
    axes = fig.subplots(1, len(_SWEEP_METRICS))
    pos = np.arange(len(labels), dtype=float) if x is None else np.asarray(x, dtype=float)
    for ax, (name, ylabel) in zip(axes, _SWEEP_METRICS, strict=True):
        med, lo, hi = [], [], []
        for v in values[name]:
            v = np.asarray(v, dtype=float)
            v = v[np.isfinite(v)]
            q = np.percentile(v, [50, 5, 95]) if v.size else [np.nan] * 3
            med.append(q[0])
            lo.append(q[0] - q[1])
            hi.append(q[2] - q[0])
        ax.errorbar(pos, med, yerr=[lo, hi], fmt="o-", capsize=4, color="C0",
                    label="median, 5th-95th percentile")
        if name == "nees_pos_in95_frac":
            ax.axhline(0.95, color="k", ls="--", lw=0.8, label="0.95 (consistent)")
        if x is None:
            ax.set_xticks(pos, labels, rotation=20)
        ax.set_xlabel(f"{key} [{x_unit}]")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, Path(path))
