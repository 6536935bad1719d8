// A third-party client of the Foxglove WebSocket protocol for tests/test_live_view.py: @foxglove/ws-protocol's
// FoxgloveClient over the `ws` package (both found through NODE_PATH; the test installs them).
//
// Usage: node live_client.js [--count] URL [TOPIC ...]
//   Connects to URL, retrying while nothing listens there yet (for at most RETRY_MS), subscribes to every
//   channel advertised on the TOPICs given (none: on every topic), and prints one JSON line per event on stdout:
//     {"event": "advertise", "topic", "encoding", "schemaName", "schemaEncoding", "schema"}
//     {"event": "subscribe", "topic", "timeMs"}       timeMs: the wall clock when it was asked for
//     {"event": "message", "topic", "logTimeNs", "data"}   data: the message's JSON text
//     {"event": "close"}                              the server went away; the process then ends (0)
//   --count: no message lines, but {"event": "counts", "counts": {topic: messages}} before the close line
//   (a viewer that costs little besides the protocol, for benchmarks/live_bench.py).
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const WebSocket = require("ws");

const RETRY_MS = 30000;
// foxglove-sdk's server speaks the same protocol under the name it now has, "foxglove.sdk.v1"; the client
// leaves the choice to the socket it is given, so both names are offered, as the Foxglove app does.
const SUBPROTOCOLS = [FoxgloveClient.SUPPORTED_SUBPROTOCOL, "foxglove.sdk.v1"];
const args = process.argv.slice(2);
const countOnly = args[0] === "--count";
const [url, ...wanted] = countOnly ? args.slice(1) : args;
const counts = {};
const started = Date.now();
const decoder = new TextDecoder();

function emit(event) {
  process.stdout.write(JSON.stringify(event) + "\n");
}

function connect() {
  const client = new FoxgloveClient({ ws: new WebSocket(url, SUBPROTOCOLS) });
  const topics = new Map(); // subscription id -> topic
  let opened = false;
  client.on("open", () => {
    opened = true;
  });
  client.on("error", () => {
    // Before the server listens the socket fails to connect: try again; after, the close event ends us.
    if (!opened && Date.now() - started < RETRY_MS) {
      setTimeout(connect, 100);
    }
  });
  client.on("advertise", (channels) => {
    for (const ch of channels) {
      emit({ event: "advertise", topic: ch.topic, encoding: ch.encoding, schemaName: ch.schemaName,
             schemaEncoding: ch.schemaEncoding, schema: ch.schema });
      if (wanted.length === 0 || wanted.includes(ch.topic)) {
        emit({ event: "subscribe", topic: ch.topic, timeMs: Date.now() });
        topics.set(client.subscribe(ch.id), ch.topic);
      }
    }
  });
  client.on("message", ({ subscriptionId, timestamp, data }) => {
    const topic = topics.get(subscriptionId);
    if (countOnly) {
      counts[topic] = (counts[topic] || 0) + 1;
    } else {
      emit({ event: "message", topic, logTimeNs: timestamp.toString(), data: decoder.decode(data) });
    }
  });
  // No process.exit(): it would cut off what is still on its way down the stdout pipe; with the socket
  // closed and no retry pending, node ends by itself once that is written.
  client.on("close", () => {
    if (opened) {
      if (countOnly) {
        emit({ event: "counts", counts });
      }
      emit({ event: "close" });
    } else if (Date.now() - started >= RETRY_MS) {
      process.exitCode = 1;
    }
  });
}

connect();
