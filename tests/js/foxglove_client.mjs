// A Foxglove WebSocket client (Foxglove's own @foxglove/ws-protocol, over the `ws` package): connect to URL,
// list every advertised topic, subscribe to the given ones, and print one JSON line per advertisement, per wanted
// channel (topic, encoding, schema) and per received message (topic, data as text), until COUNT messages of each
// wanted topic arrived or TIMEOUT_MS passed (then exit 1, naming what is missing).
// TOPIC "*" subscribes to every channel, prints no messages and, at TIMEOUT_MS, how many arrived (bench/foxglove.py).
// Usage: node foxglove_client.mjs URL COUNT TIMEOUT_MS TOPIC...
import wsProtocol from "@foxglove/ws-protocol";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;

const [url, countArg, timeoutArg, ...topics] = process.argv.slice(2);
const count = Number(countArg);
const every = topics.length === 1 && topics[0] === "*";
const got = Object.fromEntries(every ? [] : topics.map((t) => [t, 0]));
let received = 0;
const bySubscription = new Map();
const decoder = new TextDecoder();
const out = (obj) => process.stdout.write(JSON.stringify(obj) + "\n");

// The SDK's server speaks the protocol as "foxglove.sdk.v1" (the same protocol as ws-protocol's
// "foxglove.websocket.v1", renamed); FoxgloveClient leaves the subprotocol to the socket it is given.
const client = new FoxgloveClient({ ws: new WebSocket(url, ["foxglove.sdk.v1"]) });
const timer = setTimeout(() => {
  if (every) {
    out({ kind: "summary", received, channels: bySubscription.size });
    process.exit(0);
  }
  process.stderr.write(`timeout: received ${JSON.stringify(got)}\n`);
  process.exit(1);
}, Number(timeoutArg));

client.on("serverInfo", (info) => out({ kind: "serverInfo", name: info.name, capabilities: info.capabilities }));
client.on("error", (err) => { process.stderr.write(`error: ${err}\n`); process.exit(1); });
client.on("advertise", (channels) => {
  out({ kind: "advertise", topics: channels.map((ch) => ch.topic) });
  for (const ch of channels) {
    if (!every && !(ch.topic in got)) continue;
    out({ kind: "channel", topic: ch.topic, encoding: ch.encoding, schemaName: ch.schemaName,
          schemaEncoding: ch.schemaEncoding, schema: ch.schema });
    bySubscription.set(client.subscribe(ch.id), ch.topic);
  }
});
client.on("message", ({ subscriptionId, timestamp, data }) => {
  const topic = bySubscription.get(subscriptionId);
  received += 1;
  if (every || topic === undefined || got[topic] >= count) return;
  got[topic] += 1;
  out({ kind: "message", topic, timestamp: timestamp.toString(),
        data: decoder.decode(new Uint8Array(data.buffer, data.byteOffset, data.byteLength)) });
  if (Object.values(got).every((n) => n >= count)) {
    clearTimeout(timer);
    client.close();
    process.exit(0);
  }
});
