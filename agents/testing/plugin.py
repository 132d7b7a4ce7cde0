"""The ``relnav`` pytest plugin: fixtures to test a subsystem against a swarm over Zenoh.

Registered by the package (entry point ``relnav`` in ``pytest11``). Nothing of the
project is imported until a test requests a fixture, so a pytest run that uses none
of them pays nothing. See docs/testing.md.

- ``relnav_router``: a Zenoh router in this process on a free loopback port
  (`agents.testing.harness.Router`: ``endpoint``, ``client_config()``).
- ``relnav_session``: a client session to it with helpers (`RelnavClient`:
  ``publish_fix``, ``wait_for``, ``collect``, ``publish``, ``bus``).
- ``relnav_swarm``: a factory ``relnav_swarm(scenario, ids=None, seed=None, speed=1.0)``
  that starts a scenario's agents on that router in this process (`Swarm`); every swarm
  started is stopped after the test.
"""

from __future__ import annotations

import pytest


@pytest.fixture
def relnav_router():
    from agents.testing.harness import Router

    router = Router()
    yield router
    router.close()


@pytest.fixture
def relnav_session(relnav_router):
    from agents.testing.harness import RelnavClient
    from swarm_relnav.bus import RelnavBus

    client = RelnavClient(RelnavBus.open(relnav_router.client_config()))
    yield client
    client.close()


@pytest.fixture
def relnav_swarm(relnav_router):
    from agents.testing.harness import Swarm

    started: list = []

    def start(scenario, **kwargs):
        swarm = Swarm(relnav_router, scenario, **kwargs)
        started.append(swarm)
        return swarm

    yield start
    for swarm in started:
        swarm.close()
