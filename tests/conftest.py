"""Shared test helpers: free loopback ports for Zenoh/MAVLink tests; compiled kernels."""

from __future__ import annotations

import socket

import pytest


def pytest_sessionstart(session) -> None:
    """Compile (clean checkout) or load the laser kernels once, before any test starts.

    The cache lands beside the modules, so agent processes that tests start later
    load it instead of each compiling for tens of seconds inside a test's timeout.
    """
    from swarm_relnav.laser import ScanGeometry
    from swarm_relnav.laser.warmup import warm_up

    warm_up(ScanGeometry.paper())


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def tcp_port() -> int:
    return free_tcp_port()


@pytest.fixture
def udp_port() -> int:
    return free_udp_port()
