"""Real processes on loopback: a rover dies and comes back, the router restarts under
client-mode agents, and SIGINT/SIGTERM leave the partial metrics and trace of a run.

Each test starts its router and agents itself (`python -m agents ...`) through the
`spawn` fixture, which kills whatever is still running at teardown. Faults are injected
at set swarm times (the agents' clock, from the epoch they print when they start).
"""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from agents.scenario import load_scenario
from swarm_relnav.bus import RelnavBus, state_key, zenoh_config
from swarm_relnav.sim.trace import read_trace
from swarm_relnav.wire import NavState
from tests.conftest import AGENT_START_RE, AGENTS, free_tcp_port, short_paper

pytestmark = [pytest.mark.processes, pytest.mark.slow]
SPEED = 5.0


def _wall_of(epoch_unix_s: float, t_swarm_s: float) -> float:
    return epoch_unix_s + t_swarm_s / SPEED


def _wait_for_swarm_time(epoch_unix_s: float, t_swarm_s: float) -> None:
    """Return when the agents' swarm clock reads ``t_swarm_s`` (a known instant)."""
    time.sleep(max(0.0, _wall_of(epoch_unix_s, t_swarm_s) - time.time()))


ZENOH = Path(__file__).resolve().parents[1] / "configs" / "zenoh"
LEASE_S = 3.0      # transport lease of configs/zenoh/router.json5 and client.json5, wall s


def _start_router(spawn, ep: str, *extra: str):
    router = spawn([*AGENTS, "router", "--listen", ep, *extra])
    router.expect(r"^router \S+ listening on")
    return router


def _start_pair(spawn, common: list[str], uav_extra=()):
    """UGV and UAV agents with the same options; returns them and the agreed epoch."""
    ugv = spawn([*AGENTS, "agent", "ugv", "--id", "ugv1", *common])
    uav = spawn([*AGENTS, "agent", "uav", "--id", "uav1", *common, *uav_extra])
    epoch = float(ugv.expect(AGENT_START_RE.pattern).group(3))
    uav.expect(AGENT_START_RE.pattern)
    return ugv, uav, epoch


def _modes_after(timeline, t0):
    return [(t, m) for t, m in timeline if t >= t0]


def test_uav_notices_a_dead_rover_through_liveliness_and_resumes_when_it_returns(tmp_path,
                                                                                 spawn):
    """Given router, UGV and UAV (client mode, 5x, 60 s paper_circle, seed 3, the shipped
    router/client configs with their 3 s lease), when the UGV process is killed at swarm
    t = 30 s and started again once the router has dropped its token, then the UAV drops
    the laser source within the lease (liveliness), coasts, takes the laser back when the
    new UGV process joins, and ends within 1 m of the truth."""
    sc = short_paper(tmp_path, 60.0, seed=3)
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    out = tmp_path / "out"
    _start_router(spawn, ep, "--zenoh-config", str(ZENOH / "router.json5"))
    common = ["--scenario", str(sc), "--speed", str(SPEED), "--zenoh-config",
              str(ZENOH / "client.json5"), "--connect", ep, "--start-in", "3"]
    with RelnavBus.open(zenoh_config("client", connect=[ep])) as bus:
        rovers = bus.watch_alive("ugv")
        states = bus.subscribe(state_key("uav1"), expected=NavState)
        ugv, uav, epoch = _start_pair(spawn, common, ("--out", str(out)))
        ev = rovers.get(timeout=10.0)
        assert ev is not None and (ev.event, ev.agent_id) == ("join", "ugv1")
        _wait_for_swarm_time(epoch, 30.0)
        assert ugv.stop(signal.SIGKILL, timeout_s=5.0) == -signal.SIGKILL
        t_kill = (time.time() - epoch) * SPEED
        ev = rovers.get(timeout=LEASE_S + 2.0)
        assert ev is not None and (ev.event, ev.agent_id) == ("leave", "ugv1")
        # The new rover starts once the UAV has said it coasts: started earlier, a UAV
        # slowed by a loaded machine could take the leave and the join in one step.
        deadline = time.monotonic() + LEASE_S + 10.0
        while True:
            rec = states.get(timeout=max(0.0, deadline - time.monotonic()))
            assert rec is not None, "the UAV never reported aiding 'none' after the kill"
            if rec.msg is not None and rec.msg.aiding == "none":
                break
    ugv2 = spawn([*AGENTS, "agent", "ugv", "--id", "ugv1", *common])
    ugv2.expect(AGENT_START_RE.pattern)
    uav.expect(r"done at t=60\.000 s", timeout_s=30.0)
    assert uav.wait(10.0) == 0
    u = json.loads((out / "metrics-uav1.json").read_text())["uavs"]["uav1"]
    after = _modes_after(u["aiding_timeline"], t_kill - 0.5)
    print("kill at", t_kill, "timeline after:", after)
    # Usually at once (the killed process's TCP link closes: 0.06 s in one run), at the
    # latest when the lease runs out; plus one 25 ms step.
    assert after and after[0][1] == "none" and after[0][0] - t_kill < LEASE_S * SPEED + 0.5
    assert any(m == "laser" for _, m in after[1:])                          # resumed
    assert u["pos_err_final_m"] < 1.0


def test_agents_reconnect_by_themselves_after_a_router_restart(tmp_path, spawn):
    """Given client-mode UGV and UAV behind one router, when the router is killed at
    swarm t = 25 s and restarted on the same endpoint 1 s later, then no agent exits
    early, the UAV sees the rover again and fuses laser fixes after the restart."""
    sc = short_paper(tmp_path, 60.0, seed=3)
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    out = tmp_path / "out"
    router = _start_router(spawn, ep)
    common = ["--scenario", str(sc), "--speed", str(SPEED), "--mode", "client",
              "--connect", ep, "--start-in", "3", "--out", str(out)]
    ugv, uav, epoch = _start_pair(spawn, common)
    _wait_for_swarm_time(epoch, 25.0)
    assert router.stop(signal.SIGKILL, timeout_s=5.0) == -signal.SIGKILL
    _wait_for_swarm_time(epoch, 30.0)   # 1 s of wall time without a router
    t_restart = (time.time() - epoch) * SPEED
    _start_router(spawn, ep)
    for pr in (ugv, uav):
        pr.expect(r"done at t=60\.000 s", timeout_s=30.0)
        assert pr.wait(10.0) == 0
    u = json.loads((out / "metrics-uav1.json").read_text())["uavs"]["uav1"]
    after = _modes_after(u["aiding_timeline"], t_restart)
    print("router back at", t_restart, "timeline after:", after, "whole:",
          u["aiding_timeline"], "fused", u["fixes_fused"])
    assert any(m == "laser" for _, m in after)
    assert u["pos_err_final_m"] < 1.0


def test_sigint_or_sigterm_mid_run_writes_the_partial_metrics_and_trace(tmp_path, spawn):
    """Given a UGV and a UAV as peers, each with ``--out``, when the UAV gets SIGINT and then
    the UGV SIGTERM mid-run, then both exit 0, and each one's metrics file and trace
    (the sim's format, loadable by `read_trace`) cover its run up to the stop."""
    sc = short_paper(tmp_path, 60.0, seed=3)
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    out = tmp_path / "out"
    common = ["--scenario", str(sc), "--speed", str(SPEED), "--out", str(out)]
    ugv = spawn([*AGENTS, "agent", "ugv", "--id", "ugv1", *common, "--listen", ep,
                 "--start-in", "2"])
    uav = spawn([*AGENTS, "agent", "uav", "--id", "uav1", *common, "--connect", ep])
    epoch = float(ugv.expect(AGENT_START_RE.pattern).group(3))
    uav.expect(AGENT_START_RE.pattern)
    _wait_for_swarm_time(epoch, 20.0)
    uav.send_signal(signal.SIGINT)
    uav.expect(r"stopped at t=", timeout_s=10.0)
    assert uav.wait(10.0) == 0
    ugv.send_signal(signal.SIGTERM)
    ugv.expect(r"stopped at t=", timeout_s=10.0)
    assert ugv.wait(10.0) == 0
    doc = json.loads((out / "metrics-uav1.json").read_text())
    t_stop = doc["sim_duration_s"]
    assert 15.0 < t_stop < 40.0
    u = doc["uavs"]["uav1"]
    assert u["samples"] > 0
    # The UAV's trace: its 10 Hz state outputs from the start to the stop (those in flight
    # are the metrics' samples) and one fusion row per fix it handled.
    tr = read_trace(out / "trace-uav1")
    rows = tr.uavs["uav1"]
    takeoff_s = load_scenario(str(sc)).uavs[0].takeoff_s
    assert rows["t_s"][0] < 0.2 and t_stop - 0.2 < rows["t_s"][-1] <= t_stop
    assert np.count_nonzero(rows["t_s"] >= takeoff_s) == u["samples"]
    fusion = tr.fusion["uav1"]
    assert fusion["accepted"].sum() == sum(u["fixes_fused"].values()) > 0
    assert fusion["t_s"].max() <= t_stop
    assert not tr.fixes.size and not tr.detections
    # The UGV's trace: every fix it published and their hit points; a fix for uav1 with
    # its truth, one for "unknown" (no UAV alive to associate it with, after the UAV
    # stopped) without.
    g = json.loads((out / "metrics-ugv1.json").read_text())
    tg = read_trace(out / "trace-ugv1")
    assert tg.fixes.size == g["ugvs"]["ugv1"]["fixes_published"] > 0
    assert g["sim_duration_s"] >= t_stop and tg.fixes["t_s"].max() <= g["sim_duration_s"]
    known = tg.fixes["target"] == "uav1"
    assert np.count_nonzero(known & (tg.fixes["t_s"] < t_stop)) > 0
    assert np.all(np.isfinite(tg.fixes["true_n_m"][known]))
    assert np.all(np.isnan(tg.fixes["true_n_m"][~known]))
    assert tg.detections["ugv1"].size > 0
    print(f"stopped at {t_stop:.2f} s: UAV trace {rows.size} samples, {fusion.size} fusion "
          f"rows; UGV trace {tg.fixes.size} fixes, {tg.detections['ugv1'].size} hit points")
