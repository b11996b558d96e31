// Runs a Foxglove user script (TypeScript, as a layout holds it) outside Foxglove: transpiled by the typescript
// package, fed the events of EVENTS.json ([{topic, message}, ...]) in order; prints the last output as JSON.
//
//   node run_script.mjs SCRIPT.ts EVENTS.json
import { readFileSync } from "node:fs";

import ts from "typescript";

const [scriptPath, eventsPath] = process.argv.slice(2);
const source = readFileSync(scriptPath, "utf8");
const js = ts.transpileModule(source, {
  compilerOptions: { module: ts.ModuleKind.ES2022, target: ts.ScriptTarget.ES2022 },
}).outputText;
const mod = await import(`data:text/javascript;base64,${Buffer.from(js).toString("base64")}`);
let last = null;
for (const event of JSON.parse(readFileSync(eventsPath, "utf8"))) {
  const out = mod.default(event);
  if (out !== undefined) {
    last = out;
  }
}
console.log(JSON.stringify({ inputs: mod.inputs, output: mod.output, last }));
