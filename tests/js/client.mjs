// Drive a Foxglove WebSocket server with the protocol's own client (@foxglove/ws-protocol).
//
// node client.mjs URL TOPICS MIN TIMEOUT_MS
//   TOPICS: comma-separated topics to subscribe to once advertised; the client exits 0
//   when each has delivered at least MIN messages, 1 at TIMEOUT_MS. Either way it prints
//   one JSON line: the advertised channels, the message count per topic, the first
//   message of each JSON-encoded topic and the server's status messages.
import wsProtocol from "@foxglove/ws-protocol";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;

const [url, topicList, minArg, timeoutArg] = process.argv.slice(2);
const wanted = new Set(topicList.split(","));
const min = Number(minArg);
const channels = new Map();           // channel id -> channel
const bySubscription = new Map();     // subscription id -> channel
const counts = {};
const firstJson = {};
const statuses = [];                  // the server's status messages (errors, warnings)

function report(code) {
  const advertised = [...channels.values()].map((c) => ({
    topic: c.topic, schemaName: c.schemaName, encoding: c.encoding,
  }));
  console.log(JSON.stringify({ advertised, counts, firstJson, statuses }));
  client.close();
  process.exit(code);
}

// The Foxglove SDK's server names the protocol "foxglove.sdk.v1"; the client's constant is
// still its older name: offer both, the server picks the one it speaks.
const client = new FoxgloveClient({
  ws: new WebSocket(url, ["foxglove.sdk.v1", FoxgloveClient.SUPPORTED_SUBPROTOCOL]),
});
client.on("error", (err) => {
  console.error(`client error: ${err}`);
});
function subscribe(c) {
  bySubscription.set(client.subscribe(c.id), c);
}

// The SDK's server can advertise a channel created while a client connects before it
// accepts subscriptions to it, and answers "Unknown channel ID: N": subscribe again.
client.on("status", (s) => {
  statuses.push(s);
  const m = /Unknown channel ID: (\d+)/.exec(s.message);
  const c = m && channels.get(Number(m[1]));
  if (c) {
    for (const [sid, sc] of bySubscription) {
      if (sc.id === c.id) {
        bySubscription.delete(sid);
      }
    }
    setTimeout(() => subscribe(c), 100);
  }
});
client.on("advertise", (newChannels) => {
  for (const c of newChannels) {
    channels.set(c.id, c);
    if (wanted.has(c.topic)) {
      subscribe(c);
    }
  }
});
client.on("message", ({ subscriptionId, data }) => {
  const c = bySubscription.get(subscriptionId);
  counts[c.topic] = (counts[c.topic] ?? 0) + 1;
  if (c.encoding === "json" && !(c.topic in firstJson)) {
    firstJson[c.topic] = JSON.parse(new TextDecoder().decode(data));
  }
  if ([...wanted].every((t) => (counts[t] ?? 0) >= min)) {
    report(0);
  }
});
setTimeout(() => report(1), Number(timeoutArg));
