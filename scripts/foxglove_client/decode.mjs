// Decodes recorded messages as Foxglove does a bag's: each with its schema text (ros2msg, parsed by
// @foxglove/rosmsg), its CDR bytes read by @foxglove/rosmsg2-serialization. The tests' check that a bag opens in the
// live view's layout.
//
//   node decode.mjs MESSAGES.json   ([{topic, schema, data_b64}, ...])
// Prints {topics: {topic: {decoded, errors}}, progress: [{iteration, cost_e, accepted, state}, ...]}.
import { readFileSync } from "node:fs";

import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";

const readers = new Map(); // schema text -> reader
const topics = {};
const progress = [];
for (const { topic, schema, data_b64: data } of JSON.parse(readFileSync(process.argv[2], "utf8"))) {
  const t = (topics[topic] ??= { decoded: 0, errors: [] });
  try {
    if (!readers.has(schema)) {
      readers.set(schema, new MessageReader(parse(schema, { ros2: true })));
    }
    const msg = readers.get(schema).readMessage(Buffer.from(data, "base64"));
    t.decoded += 1;
    if (topic.endsWith("/tuner/progress")) {
      const r = msg.record;
      progress.push({ iteration: Number(r.iteration), cost_e: r.cost_e, accepted: r.accepted, state: msg.state });
    }
  } catch (error) {
    if (t.errors.length < 5) {
      t.errors.push(String(error));
    }
  }
}
console.log(JSON.stringify({ topics, progress }));
