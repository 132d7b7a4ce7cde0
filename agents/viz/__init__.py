"""Looking at a swarm: Foxglove channels (MCAP file, WebSocket) and ROS 2 bags.

`channels` turns wire messages and simulator truth into Foxglove messages (pure);
`sink` logs them into a Foxglove SDK context that an MCAP writer or a WebSocket
server reads; `observer` is what the simulator and the agent command call. The
Foxglove SDK is the optional extra ``swarm-relnav[viz]``: nothing here imports it
until a recording or a live view is asked for.
"""

from swarm_relnav.errors import ConfigError

__all__ = ["VizUnavailableError", "require_sdk"]

_INSTALL = "pip install 'swarm-relnav[viz]'"


class VizUnavailableError(ConfigError):
    """The Foxglove SDK (the optional ``viz`` extra) is not installed."""


def require_sdk(flag: str) -> None:
    """Raise `VizUnavailableError` naming ``flag`` and the install command when the
    Foxglove SDK cannot be imported."""
    try:
        import foxglove  # noqa: F401
    except ImportError as exc:
        raise VizUnavailableError(f"{flag} needs the Foxglove SDK: {_INSTALL}") from exc
