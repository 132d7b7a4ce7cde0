"""Plots from synthetic traces shaped like the paper's flight: file names and valid PNGs."""

import math

import numpy as np
import pytest

from swarm_relnav.sim.plots import make_plots
from swarm_relnav.sim.trace import TraceWriter, read_trace
from swarm_relnav.wire import RelativeFix

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
RADIUS_M, PERIOD_S, DURATION_S, RATE_HZ = 8.0, 10.0, 50.0, 10.0


def _truth(t: float, phase: float = 0.0) -> np.ndarray:
    """Circle of 8 m (+ phase m) around the UGV, one circuit in 10 s, climbing from 2 m to 12 m."""
    a = 2 * math.pi * t / PERIOD_S + phase
    r = RADIUS_M + phase
    return np.array([r * math.cos(a), r * math.sin(a), -(2.0 + 10.0 * t / DURATION_S)])


def _write_uav(w: TraceWriter, rng, uav: str, phase: float, modes) -> None:
    """Samples at 10 Hz; fixes when the UAV crosses the vertical N-D plane (twice a circuit)."""
    t_fix = [k * PERIOD_S / 2 - phase / (2 * math.pi) * PERIOD_S for k in range(1, 11)]
    t_fix = [t for t in t_fix if 0 < t < DURATION_S]
    seq = 0
    last_fix = 0.0
    for i in range(int(DURATION_S * RATE_HZ) + 1):
        t = i / RATE_HZ
        p = _truth(t, phase)
        mode = next(m for t0, m in reversed(modes) if t >= t0)
        if t_fix and t >= t_fix[0]:
            tf = t_fix.pop(0)
            fix_p = _truth(tf, phase) + rng.normal(0, 0.05, 3)
            fix = RelativeFix(src="ugv1", seq=seq, t=tf, kind="laser", target=uav, p_n=fix_p,
                              cov_n=np.eye(3) * 0.0025, rel_g=fix_p, obs_p_n=np.zeros(3),
                              n_rays=12, n_scans=5, quality=0.9, method="centroid")
            w.fix(fix, _truth(tf, phase))
            w.fusion(uav, tf, "laser", "ugv1", seq != 3, 0.8 if seq != 3 else 25.0,
                     None if seq != 3 else "gate", mode)
            seq += 1
            last_fix = tf
        std = 0.05 + 0.01 * (t - last_fix) ** 1.5 * np.array([1.0, 1.0, 1.5])
        est = p + rng.normal(0, 1, 3) * std
        ins = p + np.array([0.04, 0.03, 0.0216]) * t * t
        v = np.array([0.0, 5.0, -0.2])
        w.uav_sample(uav, t, p, est, v, std, ins, mode, float(np.sum(((est - p) / std) ** 2)))


def _write_detections(w: TraceWriter, rng) -> None:
    """Lift-off at 2 m range, then two crossings per circuit at 8 m, ~5 scans each."""
    events = [(0.5 + 0.3 * k, 2.0, 0.3 + 0.4 * k) for k in range(4)]
    events += [(k * 5.0, (-1) ** k * RADIUS_M, 2.0 + k) for k in range(1, 10)]
    for t, x, h in events:
        for scan in range(5):
            ts = t + scan * 0.025
            face = x - math.copysign(0.3, x)
            y = h + rng.uniform(-0.12, 0.12, 10)
            pts = np.stack([face + rng.normal(0, 0.02, 10), y], axis=1)
            w.detection_points("ugv1", ts, pts, [x, h])


@pytest.fixture(scope="module")
def traces(tmp_path_factory):
    rng = np.random.default_rng(11)
    one = tmp_path_factory.mktemp("one")
    with TraceWriter(one) as w:
        _write_uav(w, rng, "uav1", 0.0, [(0.0, "none"), (3.0, "laser")])
        _write_detections(w, rng)
    two = tmp_path_factory.mktemp("two")
    with TraceWriter(two) as w:
        _write_uav(w, rng, "uav1", 0.0, [(0.0, "radio"), (20.0, "laser"), (35.0, "radio")])
        _write_uav(w, rng, "uav2", 3.0, [(0.0, "radio")])
    return read_trace(one), read_trace(two)


def _assert_pngs(paths, names) -> None:
    assert [p.name for p in paths] == names
    for p in paths:
        data = p.read_bytes()
        assert data[:8] == PNG_MAGIC and len(data) > 10_000, p


def test_single_uav_paper_plots(traces, tmp_path):
    paths = make_plots(traces[0], tmp_path, "paper_circle", {"ugvs": {"ugv1": [0.0, 0.0, 0.0]}})
    _assert_pngs(paths, ["flight_paths_uav1.png", "errors_uav1.png", "aiding_uav1.png",
                         "laser_plane_ugv1.png"])


def test_multi_uav_plots_with_overview(traces, tmp_path):
    extras = {"ugvs": {"ugv1": [[0.0, 0.0, 0.0], [5.0, 2.0, 0.0]]},
              "beacons": {"beacon1": [20.0, 20.0, 0.0], "beacon2": [-20.0, 20.0, 0.0]}}
    paths = make_plots(traces[1], tmp_path / "out", "leapfrog_fallback", extras)
    _assert_pngs(paths, ["flight_paths_uav1.png", "errors_uav1.png", "aiding_uav1.png",
                         "flight_paths_uav2.png", "errors_uav2.png", "overview.png"])


def test_plots_without_ins_or_fixes(tmp_path):
    with TraceWriter(tmp_path) as w:
        for i in range(100):
            p = _truth(i * 0.1)
            w.uav_sample("uav1", i * 0.1, p, p + 0.1, np.zeros(3), np.full(3, 0.1), None,
                         "none", None)
    paths = make_plots(read_trace(tmp_path), tmp_path / "png", "hover")
    _assert_pngs(paths, ["flight_paths_uav1.png", "errors_uav1.png"])


def test_laser_plane_when_the_uav_flies_along_the_plane(tmp_path):
    """One 30-scan detection (lift-off inside the plane) is zoomed on its first scans."""
    rng = np.random.default_rng(5)
    with TraceWriter(tmp_path) as w:
        for k in range(30):
            h = 0.1 * k
            pts = np.stack([2.0 + rng.normal(0, 0.02, 8), h + rng.uniform(-0.1, 0.1, 8)], axis=1)
            w.detection_points("ugv1", 10.0 + 0.025 * k, pts, [2.3, h])
    paths = make_plots(read_trace(tmp_path), tmp_path / "png", "paper_circle")
    _assert_pngs(paths, ["laser_plane_ugv1.png"])


def test_every_axis_is_labelled_with_units_and_the_papers_curves_are_there(traces, tmp_path,
                                                                            monkeypatch):
    """Axes with data carry labels with units and a legend; Fig. 8's three paths, Fig. 9's band."""
    import re
    from pathlib import Path

    from matplotlib.figure import Figure

    figs = {}
    real_savefig = Figure.savefig

    def keep(fig, path, *args, **kwargs):
        figs[Path(path).name] = fig
        return real_savefig(fig, path, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", keep)
    make_plots(traces[0], tmp_path, "paper_circle", {"ugvs": {"ugv1": [0.0, 0.0, 0.0]}})
    unit = re.compile(r"\(.+\)")
    for name, fig in figs.items():
        for ax in fig.axes:
            if not (ax.lines or ax.collections or ax.patches) or ax.get_label() == "<colorbar>":
                continue
            # x: its own label with a unit, or that of the axis it shares x with (stacked panels)
            xs = [ax, *ax.get_shared_x_axes().get_siblings(ax)]
            assert any(unit.search(a.get_xlabel()) for a in xs), (name, ax.get_title())
            assert ax.get_ylabel(), (name, ax.get_title())
            if ax.get_ylabel() not in ("aiding", "aiding mode / fix kind"):   # categorical
                assert unit.search(ax.get_ylabel()), (name, ax.get_ylabel())
        assert any(ax.get_legend() is not None for ax in fig.axes) or fig.legends, name
    labels = {ln.get_label() for ax in figs["flight_paths_uav1.png"].axes for ln in ax.lines}
    assert {"truth", "integrated"} <= labels and any("pure INS" in lb for lb in labels)
    band = [c.get_label() for ax in figs["errors_uav1.png"].axes for c in ax.collections]
    assert any("3σ" in lb for lb in band), band
