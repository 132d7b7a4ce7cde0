"""Integration-test support for subsystems that join a swarm: a pytest plugin.

Installed with the package, the plugin (`agents.testing.plugin`, entry point ``relnav``
in the ``pytest11`` group) gives the fixtures ``relnav_router``, ``relnav_session`` and
``relnav_swarm`` (docs/testing.md). It imports nothing of the project until a test asks
for one of them. The pieces behind them are in `agents.testing.harness`.
"""
