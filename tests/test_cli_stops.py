"""No silent success, nothing lost when a run stops: unreachable peers, the benchmark list,
a stopped ``sim``, and run folders that hold exactly one run."""

from __future__ import annotations

import json
import signal
import sys

import pytest
from conftest import ChildProcess, free_tcp_port, short_paper, wait_until

from agents.cli import main

AGENTS = [sys.executable, "-m", "agents"]


@pytest.mark.processes
@pytest.mark.parametrize("command", [["echo"], ["echo", "--mode", "client"],
                                     ["agent", "uav", "--id", "uav1"]])
def test_an_unreachable_connect_endpoint_is_an_error(command, tmp_path):
    """Given nothing listening on the endpoint, when echo (peer or client) or an agent is
    told to connect there, then it says so in one line within the timeout and exits 2."""
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    with ChildProcess([*AGENTS, *command, "--connect", ep, "--connect-timeout", "1"],
                      cwd=tmp_path) as proc:
        assert proc.wait(30.0) == 2
        assert proc.rest() == []
        err = proc.stderr_tail().splitlines()
        assert len(err) == 1 and ep in err[0] and "none reached within 1 s" in err[0], err


@pytest.mark.processes
def test_connect_timeout_0_waits_for_ever(tmp_path):
    """Given echo with --connect-timeout 0 and a router that comes up later, echo says once
    that it waits, is still waiting when the router runs, and ends with 0 when stopped. (A
    client session cannot open before its router does: echo keeps trying.)"""
    port = free_tcp_port()
    ep = f"tcp/127.0.0.1:{port}"
    with ChildProcess([*AGENTS, "echo", "--mode", "client", "--connect", ep,
                       "--connect-timeout", "0"], cwd=tmp_path) as echo:
        wait_until(lambda: f"waiting for {ep}" in echo.stderr_tail(), 60.0, "echo waiting")
        assert echo.stderr_tail().splitlines() == [
            f"swarm-relnav echo: waiting for {ep} (--connect-timeout 0: until one answers)"]
        with ChildProcess([*AGENTS, "router", "--listen", ep], cwd=tmp_path) as router:
            router.expect(r"^router \S+ listening on")
            assert echo.p.poll() is None
            assert echo.stop(signal.SIGINT, 15.0) == 0


def test_bench_lists_its_rows(capsys):
    assert main(["bench", "--list"]) == 0
    names = capsys.readouterr().out.split()
    assert "wire_encode_decode" in names and len(names) == len(set(names)) > 5


def test_bench_only_without_a_match_lists_the_rows(capsys):
    assert main(["bench", "--only", "NOSUCHROW", "--only", "nor_this"]) == 2
    err = capsys.readouterr().err
    assert "NOSUCHROW nor_this: no benchmark matches" in err and "wire_encode_decode" in err


def test_the_default_folder_is_cleared_and_rewritten(tmp_path, monkeypatch, capsys):
    """Given the quick start typed twice, the second run replaces the first's folder."""
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "swarm-relnav-out" / "paper_circle-seed1"
    out.mkdir(parents=True)
    (out / "old_plot.png").write_text("from another run")
    (out / "old_dir").mkdir()
    assert main(["sim", "--duration", "1", "--no-plots"]) == 0
    assert not (out / "old_plot.png").exists() and not (out / "old_dir").exists()
    assert json.loads((out / "metrics.json").read_text())["sim_duration_s"] == 1.0
    assert main(["sim", "--duration", "1", "--no-plots"]) == 0


def test_a_named_folder_holding_files_needs_force(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert main(["sim", "--duration", "1", "--no-plots", "--out", str(out)]) == 2
    assert "--force" in capsys.readouterr().err
    assert (out / "notes.txt").read_text() == "mine"
    assert main(["sim", "--duration", "1", "--no-plots", "--out", str(out), "--force"]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["metrics.json", "series.json", "scenario.resolved.toml", "trace_uav.csv",
         "trace_fixes.csv", "trace_fusion.csv", "trace_detections.csv"])


def test_bench_json_is_checked_before_the_benchmark(tmp_path, capsys):
    assert main(["bench", "--only", "wire_encode_decode", "--json",
                 str(tmp_path / "no" / "b.json")]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "does not exist" in captured.err


@pytest.mark.processes
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_stopped_sim_keeps_what_ran(sig, tmp_path):
    """Given a real sim process, when it gets SIGINT or SIGTERM mid-run, then it writes
    metrics.json marked partial with the time reached, the trace rows up to then, the
    plots and the summary, and exits 128 + the signal."""
    sc = short_paper(tmp_path, 600.0, 1)
    out = tmp_path / "out"
    with ChildProcess([*AGENTS, "sim", str(sc), "--out", str(out), "--speed", "5"],
                      cwd=tmp_path) as proc:
        proc.expect(r"^swarm-relnav sim: ")
        wait_until(lambda: (out / "trace_uav.csv").exists()
                   and len((out / "trace_uav.csv").read_text().splitlines()) > 1,
                   60.0, "trace rows on disk")
        proc.send_signal(sig)
        lines = proc.rest(120.0)
        assert proc.wait(10.0) == 128 + sig
    assert any("stopped by " + signal.Signals(sig).name in line for line in lines), lines
    assert any(line.startswith("scenario ") for line in lines), lines
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["partial"] is True and doc["planned_duration_s"] == 600.0
    assert 0.0 < doc["sim_duration_s"] < 600.0
    rows = (out / "trace_uav.csv").read_text().splitlines()
    t_last = float(rows[-1].split(",")[0])
    assert abs(t_last - doc["sim_duration_s"]) < 1.0
    assert list(out.glob("*.png")), sorted(p.name for p in out.iterdir())


@pytest.mark.processes
def test_a_sim_stopped_while_it_sets_up_still_reports(tmp_path):
    """Given SIGINT as soon as sim has printed its first line (sessions still opening),
    then it still writes metrics.json marked partial at t = 0 and exits 130."""
    out = tmp_path / "out"
    with ChildProcess([*AGENTS, "sim", "--out", str(out), "--no-plots"], cwd=tmp_path) as proc:
        proc.expect(r"^swarm-relnav sim: ")
        proc.send_signal(signal.SIGINT)
        lines = proc.rest(60.0)
        assert proc.wait(10.0) == 130, proc.stderr_tail()
    assert any("stopped by SIGINT" in line for line in lines), lines
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["partial"] is True and doc["sim_duration_s"] < doc["planned_duration_s"]
