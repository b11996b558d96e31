// A Foxglove WebSocket protocol client (@foxglove/ws-protocol) that subscribes to every channel a server advertises
// and decodes every message with the channel's advertised schema (ros2msg text parsed by @foxglove/rosmsg, CDR read
// by @foxglove/rosmsg2-serialization): the tests' and benchmarks/bench_view.py's client of the live view.
//
//   node client.mjs URL OUT.json [--stall]
//
// Prints "subscribed N" once it has subscribed to the N channels of the first advertisement, and "progress STATE I"
// for each /tuner/progress message. On SIGINT/SIGTERM it
// writes OUT.json: per topic the schema name and encoding, messages received and decoded, decode errors, and each
// decoded /tuner/progress record (iteration, cost_e, accepted, state). --stall: after subscribing it stops reading
// the socket (a client that is connected and never reads).
import { writeFileSync } from "node:fs";

import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";
import wsProtocol from "@foxglove/ws-protocol";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;

const [url, out, ...flags] = process.argv.slice(2);
const stall = flags.includes("--stall");
// foxglove-sdk's server speaks the protocol of @foxglove/ws-protocol under the subprotocol name "foxglove.sdk.v1"
// (it refuses the client's own "foxglove.websocket.v1")
const ws = new WebSocket(url, ["foxglove.sdk.v1"]);
const client = new FoxgloveClient({ ws });
const channels = new Map(); // subscription id -> {topic, reader}
const topics = {}; // topic -> summary
const progress = [];
let subscribed = false;

const plain = (v) => (typeof v === "bigint" ? Number(v) : v);

client.on("advertise", (advertised) => {
  for (const ch of advertised) {
    const t = {
      schemaName: ch.schemaName,
      schemaEncoding: ch.schemaEncoding,
      encoding: ch.encoding,
      received: 0,
      decoded: 0,
      errors: [],
    };
    topics[ch.topic] = t;
    try {
      const reader = new MessageReader(parse(ch.schema, { ros2: true }));
      const id = client.subscribe(ch.id);
      channels.set(id, { topic: ch.topic, reader });
    } catch (error) {
      t.errors.push(`schema: ${error}`);
    }
  }
  if (!subscribed) {
    subscribed = true;
    console.log(`subscribed ${channels.size}`);
    if (stall) {
      ws.pause();
      setInterval(() => {}, 1000); // a paused socket keeps no handle active: stay alive until stopped
    }
  }
});

client.on("message", ({ subscriptionId, data }) => {
  const ch = channels.get(subscriptionId);
  if (ch === undefined) {
    return;
  }
  const t = topics[ch.topic];
  t.received += 1;
  try {
    const msg = ch.reader.readMessage(new Uint8Array(data.buffer, data.byteOffset, data.byteLength));
    t.decoded += 1;
    if (ch.topic.endsWith("/tuner/progress")) {
      const r = msg.record;
      progress.push({
        iteration: plain(r.iteration),
        cost_e: r.cost_e,
        accepted: r.accepted,
        state: msg.state,
        campaign_id: msg.campaign_id,
      });
      console.log(`progress ${msg.state} ${plain(msg.iteration)}`);
    }
  } catch (error) {
    if (t.errors.length < 5) {
      t.errors.push(`message: ${error}`);
    }
  }
});

let closedBy = "";
client.on("error", (error) => console.error(`client error: ${error}`));
client.on("close", (event) => {
  closedBy = `server: ${event.code} ${event.reason}`;
  console.log(`closed ${closedBy}`);
  write();
});

const write = () => writeFileSync(out, JSON.stringify({ topics, progress, closedBy }, null, 1));
const finish = () => {
  write();
  ws.terminate();
  process.exit(0);
};
process.on("SIGINT", finish);
process.on("SIGTERM", finish);
