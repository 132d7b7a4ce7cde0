"""Log Foxglove messages by topic into one Foxglove SDK context.

The context is what the sinks read: `open_mcap` records it to a file, `start_server`
serves it over the Foxglove WebSocket protocol; one `FoxgloveSink` can feed both.
A topic's channel is created on its first message, typed by the message's class
(`foxglove.channels.<Class>Channel`, protobuf) or, for a dict, as a JSON channel
with the schema given for that topic.
"""

from __future__ import annotations

import foxglove
from foxglove import channels as fc

__all__ = ["FoxgloveSink"]


class FoxgloveSink:
    """Topic → channel in a fresh `foxglove.Context` (so runs in one process do not share
    channels).

    Parameters
    ----------
    json_schemas : topic suffix (the part after the last ``/``) → JSON schema of the dict
        messages logged on topics ending so.
    """

    def __init__(self, json_schemas: dict[str, dict]) -> None:
        self.context = foxglove.Context()
        self._schemas = json_schemas
        self._channels: dict[str, object] = {}
        self.logged = 0

    def log(self, topic: str, msg, log_time_ns: int) -> None:
        """Log ``msg`` (a Foxglove message or a dict) on ``topic`` at ``log_time_ns``."""
        ch = self._channels.get(topic)
        if ch is None:
            ch = self._channels[topic] = self._channel(topic, msg)
        ch.log(msg, log_time=log_time_ns)
        self.logged += 1

    def _channel(self, topic: str, msg):
        if isinstance(msg, dict):
            schema = self._schemas[topic.rsplit("/", 1)[-1]]
            return foxglove.Channel(topic, schema=schema, context=self.context)
        return getattr(fc, f"{type(msg).__name__}Channel")(topic, context=self.context)

    def topics(self) -> list[str]:
        """Topics that have a channel, in order of their first message."""
        return list(self._channels)

    def close(self) -> None:
        for ch in self._channels.values():
            ch.close()
        self._channels.clear()
