"""Monte-Carlo campaigns: plan, engines, folder and resume, reports, the chi-square band."""

from __future__ import annotations

import csv
import io
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.special import gammainc

from agents.campaign import (
    DaskEngine,
    LocalEngine,
    build_plan,
    parse_seeds,
    run_campaign,
)
from agents.campaign.progress import CampaignProgress
from agents.campaign.report import summary_table, write_runs_csv
from agents.cli import main
from agents.overrides import parse_set, parse_sweep
from swarm_relnav.config import dumps
from swarm_relnav.errors import ConfigError
from swarm_relnav.sim.campaign_plots import nees_band
from swarm_relnav.sim.metrics import UavMetrics, reproducible_view
from tests.campaign_runs import fake_run, flaky_real_run
from tests.conftest import wait_until

REPO = Path(__file__).resolve().parents[1]


def _metrics(result, task) -> dict:
    return json.loads((result.folder.run_dir(task) / "metrics.json").read_text())


# ------------------------------------------------------------------ plan
def test_seeds_ranges_and_lists():
    assert parse_seeds("1-5") == (1, 2, 3, 4, 5)
    assert parse_seeds("1,4,9") == (1, 4, 9)
    assert parse_seeds("1-3,10") == (1, 2, 3, 10)
    for bad in ("5-1", "1,1", "a", "1-"):
        with pytest.raises(ConfigError):
            parse_seeds(bad)


def test_sweep_grid_is_the_cross_product_resolved_up_front():
    sweeps = [parse_sweep("radio.ranging.sigma_m=0.02,0.05"),
              parse_sweep("uav.uav1.takeoff_s=[8.0, 9.0, 10.0]")]
    plan = build_plan("leapfrog_fallback", (parse_set("world.clutter=[]"),), sweeps, (1, 2), 5.0)
    assert len(plan.points) == 6 and len(plan.tasks) == 12
    assert len({p.digest for p in plan.points}) == 6
    assert plan.points[5].values == (("radio.ranging.sigma_m", 0.05), ("uav.uav1.takeoff_s", 10.0))
    assert plan.tasks[-1].name == "p05-seed0002"
    assert plan.points[0].resolved["world"]["clutter"] == []
    same = build_plan("leapfrog_fallback", (parse_set("world.clutter=[]"),), sweeps, (1, 2), 5.0)
    assert same.campaign_id == plan.campaign_id
    # The id is of the resolved scenarios: leapfrog_fallback has no clutter, so setting
    # none changes nothing, while a value that does resolve differently is another campaign.
    assert build_plan("leapfrog_fallback", (), sweeps, (1, 2), 5.0).campaign_id == plan.campaign_id
    other = build_plan("leapfrog_fallback", (parse_set("uav.uav2.init_pos_std_m=0.2"),), sweeps,
                       (1, 2), 5.0)
    assert other.campaign_id != plan.campaign_id
    with pytest.raises(ConfigError, match=r"uav\[0\]\.takeoff_s: expected a number, got .soon."):
        build_plan("leapfrog_fallback", (), [parse_sweep("uav.uav1.takeoff_s=8.0,soon")],
                   (1,), 5.0)


def test_resolved_scenario_written_as_toml_reads_back_equal():
    import tomllib

    plan = build_plan("leapfrog_fallback", (parse_set("uav.uav2.aiding.laser.stale_after_s=8.0"),),
                      (), (1,), None)
    resolved = plan.points[0].resolved
    assert tomllib.loads(dumps(resolved)) == resolved
    assert resolved["uav"][1]["aiding"]["laser"]["stale_after_s"] == 8.0


# ------------------------------------------------------------------ series and the band
def test_series_takes_the_sample_at_each_whole_second():
    m = UavMetrics()
    P = np.eye(3) * 0.04
    for k in range(100, 131):
        m.add_sample(k * 0.1, np.zeros(3), np.array([0.001 * k, 0.0, 0.0]), P)
    s = m.series()
    assert s["t_s"] == [10.0, 11.0, 12.0, 13.0]
    assert s["pos_err_m"] == pytest.approx([0.1, 0.11, 0.12, 0.13])
    assert s["nees_pos"] == pytest.approx([e * e / 0.04 for e in (0.1, 0.11, 0.12, 0.13)])
    assert UavMetrics().series() == {"t_s": [], "nees_pos": [], "pos_err_m": []}


@pytest.mark.parametrize("n_runs", [1, 2, 5, 20, 50, 500])
def test_nees_band_is_the_chi_square_quantile_over_n(n_runs):
    lo, hi = nees_band(n_runs)
    # chi2 CDF with k dof at x: regularised lower incomplete gamma P(k/2, x/2).
    assert gammainc(1.5 * n_runs, lo * n_runs / 2) == pytest.approx(0.025, abs=1e-10)
    assert gammainc(1.5 * n_runs, hi * n_runs / 2) == pytest.approx(0.975, abs=1e-10)
    assert lo < 3.0 < hi


def test_nees_band_holds_95_percent_of_averages_of_consistent_nees():
    rng = np.random.default_rng(5)
    for n_runs in (3, 30):
        means = rng.chisquare(3, size=(40_000, n_runs)).mean(axis=1)
        lo, hi = nees_band(n_runs)
        assert np.mean((means >= lo) & (means <= hi)) == pytest.approx(0.95, abs=0.005)
    lo, hi = nees_band(np.array([1, 10, 100]))
    assert lo.shape == hi.shape == (3,) and np.all(np.diff(hi) < 0)


# ------------------------------------------------------------------ folder, resume, failures
def test_fake_campaign_resumes_only_complete_matching_runs(tmp_path, monkeypatch):
    plan = build_plan("paper_circle", (), (), (1, 2, 3, 4), 15.0)
    out = tmp_path / "c"
    first = run_campaign(plan, out, LocalEngine(2, run_fn=fake_run), progress=False)
    assert first.ok == 4 and not first.interrupted
    doc = json.loads((out / "campaign.json").read_text())
    assert doc["schema"] == "swarm-relnav/campaign/1" and doc["status"] == "complete"
    assert doc["runs_ok"] == 4 and doc["points"][0]["scenario_sha256"] == plan.tasks[0].digest
    run2 = out / "runs" / "seed0002"
    rec = json.loads((run2 / "run.json").read_text())
    assert rec["sim_command"][:4] == ["swarm-relnav", "sim", "paper_circle", "--seed"]
    # seed 2 stopped halfway (partial metrics), seed 3 never wrote its run.json
    m2 = json.loads((run2 / "metrics.json").read_text())
    (run2 / "metrics.json").write_text(json.dumps({**m2, "partial": True}))
    (out / "runs" / "seed0003" / "run.json").unlink()
    again = run_campaign(plan, out, LocalEngine(2, run_fn=fake_run), progress=False)
    assert {n for n, r in again.status.items() if r["reused"]} == {"seed0001", "seed0004"}
    assert again.ok == 4
    # another source commit: nothing is reused
    monkeypatch.setattr("agents.campaign.coordinator.source_identity",
                        lambda: ("0.1.0", "0" * 40))
    third = run_campaign(plan, out, LocalEngine(2, run_fn=fake_run), progress=False)
    assert not any(r["reused"] for r in third.status.values())


def test_another_campaign_or_a_foreign_folder_is_refused(tmp_path):
    plan = build_plan("paper_circle", (), (), (1, 2), 15.0)
    run_campaign(plan, tmp_path / "c", LocalEngine(1, run_fn=fake_run), progress=False)
    other = build_plan("paper_circle", (), (), (1, 2, 3), 15.0)
    with pytest.raises(ConfigError, match="holds another campaign"):
        run_campaign(other, tmp_path / "c", LocalEngine(1, run_fn=fake_run), progress=False)
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "notes.txt").write_text("mine")
    with pytest.raises(ConfigError, match="not empty and holds no campaign"):
        run_campaign(plan, tmp_path / "d", LocalEngine(1, run_fn=fake_run), progress=False)


def test_failed_and_dead_runs_are_recorded_and_the_exit_code_says_so(tmp_path, monkeypatch,
                                                                     capsys):
    monkeypatch.setattr("agents.commands.campaign.LocalEngine",
                        lambda jobs: LocalEngine(jobs, run_fn=fake_run))
    out = tmp_path / "c"
    assert main(["campaign", "paper_circle", "--seeds", "11-15", "--duration", "15",
                 "--jobs", "2", "--out", str(out)]) == 1
    cap = capsys.readouterr()
    doc = json.loads((out / "campaign.json").read_text())
    runs = {r["seed"]: r for r in doc["runs"]}
    assert [runs[s]["status"] for s in (11, 12, 13, 14, 15)] == ["ok", "ok", "failed", "failed",
                                                                 "ok"]
    assert runs[13]["error"] == "RuntimeError: seed 13 is unlucky"
    assert runs[14]["error"] == "worker process died (SIGKILL)"
    assert "seed 13 is unlucky" in (out / "runs" / "seed0013" / "error.txt").read_text()
    assert not (out / "runs" / "seed0014" / "metrics.json").exists()
    assert "failed: seed0014 (seed 14): worker process died (SIGKILL)" in cap.err
    rows = list(csv.DictReader((out / "runs.csv").open()))
    assert [(r["seed"], r["status"], r["uav"]) for r in rows] == [
        ("11", "ok", "uav1"), ("12", "ok", "uav1"), ("13", "failed", ""), ("14", "failed", ""),
        ("15", "ok", "uav1")]
    assert float(rows[0]["pos_err_rms_m"]) == pytest.approx(0.11 * 3 ** 0.5)
    assert rows[0]["fixes_fused.laser"] == "0" and "aiding_timeline" in rows[0]
    table = cap.out[cap.out.index("\npoint"):]
    # 3D RMS of seeds 11, 12, 15: 0.01 s sqrt(3) m; linear-interpolated percentiles
    assert "uav1  3     2" in table and "0.208 [0.192, 0.255]" in table, table
    assert (out / "consistency_uav1.png").stat().st_size > 10_000


def test_runs_csv_and_summary_carry_the_sweep_values(tmp_path):
    plan = build_plan("paper_circle", (), [parse_sweep("uav.uav1.init_pos_std_m=[0.05, 0.1]")],
                      (1, 2), 15.0)
    res = run_campaign(plan, tmp_path / "c", LocalEngine(2, run_fn=fake_run), progress=False)
    path = write_runs_csv(tmp_path / "runs.csv", plan, res.folder.run_dir, res.status)
    rows = list(csv.DictReader(path.open()))
    assert [(r["point"], r["uav.uav1.init_pos_std_m"], r["seed"]) for r in rows] == [
        ("0", "0.05", "1"), ("0", "0.05", "2"), ("1", "0.1", "1"), ("1", "0.1", "2")]
    table = summary_table(plan, res.folder.run_dir, res.status)
    assert "uav.uav1.init_pos_std_m=0.05" in table and "uav.uav1.init_pos_std_m=0.1" in table


def test_progress_prints_plain_lines_off_a_terminal():
    buf = io.StringIO()
    bar = CampaignProgress(3, stream=buf)
    for ok in (True, False, True):
        bar.update(ok)
    bar.close()
    lines = buf.getvalue().splitlines()
    assert lines[0].startswith("campaign: [") and "1/3 runs, 0 failed" in lines[0]
    assert lines[-1].endswith("ETA 0:00:00") and "3/3 runs, 1 failed" in lines[-1]
    assert "\r" not in buf.getvalue()


# ------------------------------------------------------------------ real runs
@pytest.mark.slow
@pytest.mark.processes
def test_same_seed_same_metrics_on_every_engine_and_buses_stay_apart(tmp_path):
    """--jobs 1, --jobs 2 (two runs at once on one machine, each with its own Zenoh mesh on
    loopback), a real Dask LocalCluster of 2 worker processes and ``sim --seed`` agree."""
    from distributed import LocalCluster

    setting = "uav.uav1.init_pos_std_m=0.06"
    plan = build_plan("paper_circle", (parse_set(setting),), (), (1, 2), 12.0)
    solo = run_campaign(plan, tmp_path / "j1", LocalEngine(1), progress=False)
    pair = run_campaign(plan, tmp_path / "j2", LocalEngine(2), progress=False)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        dask = run_campaign(plan, tmp_path / "dask", DaskEngine(cluster.scheduler_address),
                            progress=False)
    assert main(["sim", "paper_circle", "--seed", "2", "--duration", "12", "--set", setting,
                 "--no-trace", "--out", str(tmp_path / "sim")]) == 0
    sim = json.loads((tmp_path / "sim" / "metrics.json").read_text())
    for res in (solo, pair, dask):
        assert res.ok == 2, res.status
    for task in plan.tasks:
        ref = reproducible_view(_metrics(solo, task))
        assert ref["uavs"]["uav1"]["samples"] > 0 and ref["bus"]["published"] > 0
        assert ref["bus"]["dropped"] == 0 and ref["bus"]["decode_errors"] == 0
        assert reproducible_view(_metrics(pair, task)) == ref
        assert reproducible_view(_metrics(dask, task)) == ref
        series = (solo.folder.run_dir(task) / "series.json").read_text()
        assert (dask.folder.run_dir(task) / "series.json").read_text() == series
    assert reproducible_view(sim) == reproducible_view(_metrics(solo, plan.tasks[1]))
    assert (tmp_path / "sim" / "series.json").read_text() == \
        (solo.folder.run_dir(plan.tasks[1]) / "series.json").read_text()


@pytest.mark.slow
@pytest.mark.processes
def test_a_failing_real_run_is_recorded_while_the_others_finish(tmp_path):
    plan = build_plan("paper_circle", (), (), (1, 2, 3, 4), 12.0)
    res = run_campaign(plan, tmp_path / "c", LocalEngine(2, run_fn=flaky_real_run),
                       progress=False)
    st = {r["seed"]: r for r in res.status.values()}
    assert [st[s]["status"] for s in (1, 2, 3, 4)] == ["ok", "failed", "failed", "ok"]
    assert st[2]["error"] == "RuntimeError: seed 2 is unlucky"
    assert st[3]["error"] == "worker process died (SIGKILL)"
    assert _metrics(res, plan.tasks[3])["uavs"]["uav1"]["samples"] > 0


@pytest.mark.slow
@pytest.mark.processes
def test_sigint_stops_cleanly_and_the_same_command_resumes(tmp_path):
    out = tmp_path / "c"
    cmd = [sys.executable, "-m", "agents", "campaign", "paper_circle", "--seeds", "1-4",
           "--duration", "12", "--jobs", "1", "--no-plots", "--out", str(out)]
    with (tmp_path / "log1").open("w") as log:
        proc = subprocess.Popen(cmd, cwd=REPO, stdout=log, stderr=subprocess.STDOUT)
        try:
            wait_until(lambda: list(out.glob("runs/*/run.json")), 120.0, "a finished run")
            proc.send_signal(signal.SIGINT)
            assert proc.wait(timeout=60) == 130, (tmp_path / "log1").read_text()
        finally:
            if proc.poll() is None:
                proc.kill()
    doc = json.loads((out / "campaign.json").read_text())
    done = {r["run"] for r in doc["runs"] if r["status"] == "ok"}
    assert doc["status"] == "interrupted" and 1 <= len(done) < 4, doc["runs"]
    assert {r["status"] for r in doc["runs"]} <= {"ok", "pending"}
    stamps = {n: (out / "runs" / n / "metrics.json").stat().st_mtime_ns for n in done}
    again = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stdout + again.stderr
    assert f"resumed: {len(done)} finished runs kept" in again.stdout
    doc = json.loads((out / "campaign.json").read_text())
    assert doc["status"] == "complete" and doc["runs_ok"] == 4
    assert {r["run"] for r in doc["runs"] if r["reused"]} == done
    assert stamps == {n: (out / "runs" / n / "metrics.json").stat().st_mtime_ns for n in done}


@pytest.mark.slow
@pytest.mark.processes
def test_a_campaign_killed_in_the_middle_resumes(tmp_path):
    """SIGKILL to the coordinator and its workers (no clean-up of any kind): the same
    command keeps the runs that finished and redoes the rest."""
    out = tmp_path / "c"
    cmd = [sys.executable, "-m", "agents", "campaign", "paper_circle", "--seeds", "1-4",
           "--duration", "12", "--jobs", "1", "--no-plots", "--out", str(out)]
    with (tmp_path / "log1").open("w") as log:
        proc = subprocess.Popen(cmd, cwd=REPO, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
        try:
            wait_until(lambda: list(out.glob("runs/*/run.json")), 120.0, "a finished run")
        finally:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)
    wait_until(lambda: not _group_alive(proc.pid), 30.0, "the killed campaign's processes")
    # A run is finished when its run.json, written last, says so (a kill between its
    # metrics.json and its run.json leaves it to be run again).
    finished = {p.parent.name for p in out.glob("runs/*/run.json")
                if json.loads(p.read_text()).get("status") == "ok"}
    assert 1 <= len(finished) < 4
    again = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stdout + again.stderr
    doc = json.loads((out / "campaign.json").read_text())
    assert doc["status"] == "complete" and doc["runs_ok"] == 4
    assert {r["run"] for r in doc["runs"] if r["reused"]} == finished


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.mark.slow
@pytest.mark.processes
def test_sweep_campaign_draws_its_plots(tmp_path, capsys):
    out = tmp_path / "c"
    assert main(["campaign", "paper_circle", "--seeds", "1-2", "--duration", "14", "--jobs",
                 "2", "--sweep", "uav.uav1.init_pos_std_m=0.05,0.1", "--out", str(out)]) == 0
    names = {p.name for p in out.glob("*.png")}
    assert names == {"consistency_p00_uav1.png", "consistency_p01_uav1.png",
                     "sweep_uav_uav1_init_pos_std_m_uav1.png"}
    assert "uav.uav1.init_pos_std_m=0.1" in capsys.readouterr().out
