"""WebSocket client of the live-view benchmark (agents/benchmarks/view.py); not a benchmark module.

``python -m agents.benchmarks._view_client URL`` connects to a Foxglove WebSocket server
(the ``websockets`` package, Foxglove WebSocket protocol: JSON ``advertise`` and
``subscribe``, binary message data frames with opcode 1), subscribes to every channel
as soon as it is advertised and counts the message data frames it receives. Each
``count`` line on standard input is answered with one JSON line: ``subscribed``
(channels), ``received`` (message data frames so far); end of input closes it.
"""

from __future__ import annotations

import json
import re
import sys
import threading

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
MESSAGE_DATA = 0x01
# The SDK's server can advertise a channel to a client that connects while the channel is
# being created before it accepts subscriptions to it; it answers with this status.
_UNKNOWN_CHANNEL = re.compile(r"Unknown channel ID: (\d+)")


class Counter:
    def __init__(self) -> None:
        self.subscribed: dict[int, int] = {}     # channel id -> subscription id
        self.received = 0
        self._next_id = 0

    def subscribe(self, ws, channel_ids: list[int]) -> None:
        subs = []
        for cid in channel_ids:
            self._next_id += 1
            self.subscribed[cid] = self._next_id
            subs.append({"id": self._next_id, "channelId": cid})
        if subs:
            ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def on_text(self, ws, text: str) -> None:
        msg = json.loads(text)
        if msg.get("op") == "advertise":
            self.subscribe(ws, [c["id"] for c in msg["channels"]
                                if c["id"] not in self.subscribed])
        elif msg.get("op") == "status" and (m := _UNKNOWN_CHANNEL.search(msg["message"])):
            cid = int(m.group(1))
            self.subscribed.pop(cid, None)
            self.subscribe(ws, [cid])


def _answer(counter: Counter, ws) -> None:
    for line in sys.stdin:
        if line.strip() == "count":
            print(json.dumps({"subscribed": len(counter.subscribed),
                              "received": counter.received}), flush=True)
    ws.close()


def main(url: str) -> int:
    counter = Counter()
    with connect(url, subprotocols=SUBPROTOCOLS, max_size=None, compression=None) as ws:
        threading.Thread(target=_answer, args=(counter, ws), daemon=True).start()
        try:
            for frame in ws:
                if isinstance(frame, str):
                    counter.on_text(ws, frame)
                elif frame[0] == MESSAGE_DATA:
                    counter.received += 1
        except ConnectionClosed:
            pass
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
