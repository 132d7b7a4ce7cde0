"""The simulator's topology: one in-process router, every agent's session a client of it."""

import socket

import agents.runner as runner
from agents.runner import SwarmRunner
from agents.scenario import load_scenario


def test_every_session_is_a_client_of_one_router():
    sc = load_scenario("leapfrog_fallback").with_duration(0.5)
    r = SwarmRunner(sc, 1)
    try:
        r._make_agents()
        r._handshake()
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
