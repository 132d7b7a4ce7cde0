"""The simulator's topology: one in-process router, every agent's session a client of it."""

import socket

import agents.runner as runner
from agents.runner import SwarmRunner
from agents.scenario import load_scenario


def test_every_session_is_a_client_of_one_router():
    sc = load_scenario("leapfrog_fallback").with_duration(0.5)
    r = SwarmRunner(sc, 1)
    try:
        r.start()
        assert r.router is not None
        assert all(b.session.info.routers_zid() == [r.router.zid()] for b in r.buses)
        assert all(b.session.info.peers_zid() == [] for b in r.buses)
        assert len(r.buses) == len(sc.ugvs) + len(sc.beacons) + len(sc.uavs)
    finally:
        r.close()


def test_a_port_taken_before_zenoh_binds_it_is_replaced(monkeypatch):
    # The free port the runner drew for its router is bound by someone else first.
    real, drawn, held = runner.free_loopback_port, [], []

    def draw():
        port = real()
        drawn.append(port)
        if len(drawn) == 1:
            s = socket.socket()
            s.bind(("127.0.0.1", port))
            s.listen()
            held.append(s)
        return port

    monkeypatch.setattr(runner, "free_loopback_port", draw)
    try:
        sc = load_scenario("leapfrog_fallback").with_duration(1.0)
        doc = SwarmRunner(sc, 1).run().metrics
    finally:
        for s in held:
            s.close()
    assert len(drawn) == 2
    assert doc["bus"]["dropped"] == 0
    assert doc["bus"]["delivered"] > 0


def test_metrics_count_each_uavs_fixes_due_published_received_and_fused():
    sc = load_scenario("leapfrog_fallback").with_duration(12.0)
    doc = SwarmRunner(sc, 1).run().metrics
    rate_hz = sc.radio.ranging.rate_hz
    for uid, m in doc["uavs"].items():
        radio, laser = m["fix_flow"]["radio"], m["fix_flow"]["laser"]
        assert radio["due"] == round(12.0 * rate_hz) + 1, uid   # a round at t = 0 too
        assert radio["fused"] == m["fixes_fused"]["radio"]
        assert radio["fused"] <= radio["received"] == radio["published"] <= radio["due"]
        assert radio["fused"] >= 0.95 * radio["due"]
        assert "due" not in laser
        assert laser["received"] == laser["published"]
        assert laser["fused"] == m["fixes_fused"]["laser"]
