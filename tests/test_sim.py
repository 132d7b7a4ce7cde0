"""The in-process swarm simulator: reproducible runs, outputs, the command line."""

import json

import pytest

from agents.cli import main
from agents.runner import SwarmRunner
from agents.scenario import load_scenario
from swarm_relnav.sim.metrics import reproducible_view, validate_metrics


def _run(tmp_path, name="paper_circle", duration=14.0, seed=3, trace=False):
    sc = load_scenario(name).with_duration(duration)
    return SwarmRunner(sc, seed, tmp_path, trace=trace).run().metrics


def test_same_scenario_and_seed_give_identical_metrics(tmp_path):
    a = _run(tmp_path / "a")
    b = _run(tmp_path / "b")
    validate_metrics(a)
    assert json.dumps(reproducible_view(a), sort_keys=True) == \
        json.dumps(reproducible_view(b), sort_keys=True)
    c = _run(tmp_path / "c", seed=4)
    assert reproducible_view(c) != reproducible_view(a)
    assert a["bus"]["dropped"] == 0


def test_sixteen_sessions_give_identical_metrics(tmp_path):
    # swarm_large: 16 sessions on one barrier, batched puts and pulled subscriptions.
    a = _run(tmp_path / "a", name="swarm_large", duration=12.0, seed=2)
    b = _run(tmp_path / "b", name="swarm_large", duration=12.0, seed=2)
    assert a["bus"]["delivered"] > 5000 and a["bus"]["dropped"] == 0
    assert json.dumps(reproducible_view(a), sort_keys=True) == \
        json.dumps(reproducible_view(b), sort_keys=True)


def test_sim_command_writes_metrics_trace_and_plots(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["sim", "paper_circle", "--duration", "14", "--seed", "2", "--out", str(out)]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    validate_metrics(doc)
    assert doc["scenario"] == "paper_circle" and doc["seed"] == 2
    u = doc["uavs"]["uav1"]
    assert u["fixes_fused"]["laser"] > 0 and "radio" in u["fixes_fused"]
    assert doc["ugvs"]["ugv1"]["scans"] == 14 * 40
    for f in ("trace_uav.csv", "trace_fixes.csv", "flight_paths_uav1.png", "errors_uav1.png",
              "laser_plane_ugv1.png"):
        assert (out / f).stat().st_size > 0, f
    printed = capsys.readouterr().out
    assert "paper" in printed and "uav1" in printed


def test_sim_command_user_errors_are_one_line(tmp_path, capsys):
    assert main(["sim", str(tmp_path / "missing.toml"), "--no-plots"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no scenario named" in err[0]
    assert main(["sim", "paper_circle", "--duration", "-3", "--out", str(tmp_path)]) == 2


@pytest.mark.slow
def test_paper_circle_accuracy_over_ten_seeds(tmp_path):
    """DESIGN.md section 6: 3D RMS <= 0.5 m, max <= 1.5 m, NEES in95 >= 0.85 (10 seeds).

    Seed 1 draws a large horizontal turn-on bias (47 mg): after the yaw turn the
    filter's second-order levelling (`swarm_relnav.ekf`) must keep the vertical bias
    error it leaves consistent with the filter's belief.
    """
    from agents.campaign import run_seeds

    rows = []
    for seed, doc in zip(range(1, 11), run_seeds("paper_circle", range(1, 11), tmp_path,
                                                 duration_s=60.0), strict=True):
        u = doc["uavs"]["uav1"]
        rows.append((u["pos_err_rms_m"], u["pos_err_max_m"], u["nees_pos_in95_frac"]))
        print(seed, rows[-1], u["ins_only_pos_err_final_m"])
        assert u["ins_only_pos_err_final_m"] > 20.0          # pure INS drifts tens of metres
        assert u["pos_err_final_m"] < 1.0
        assert doc["ugvs"]["ugv1"]["false_detections"] == 0
        assert doc["bus"]["dropped"] == 0
    assert all(r <= 0.5 and m <= 1.5 and n >= 0.85 for r, m, n in rows), rows


@pytest.mark.slow
def test_turret_tracking_gives_steady_fixes_and_beats_the_fixed_plane(tmp_path):
    """Fixes at >= 5 Hz and 3D RMS <= 0.2 m with the tracking turret."""
    from agents.campaign import run_seeds

    for seed, doc in zip((1, 2), run_seeds("turret_tracking", (1, 2), tmp_path, duration_s=60.0),
                         strict=True):
        u = doc["uavs"]["uav1"]
        rate_hz = doc["ugvs"]["ugv1"]["fixes_published"] / 60.0
        print(seed, u["pos_err_rms_m"], u["pos_err_max_m"], rate_hz)
        assert rate_hz >= 5.0 and u["fixes_fused"]["laser"] / 60.0 >= 5.0
        assert u["fixes_fused"]["laser"] >= 0.9 * doc["ugvs"]["ugv1"]["fixes_published"]
        assert u["pos_err_rms_m"] <= 0.2
