// Validates glTF/GLB files with the Khronos glTF validator and prints one JSON report per file.
// Exit status: 0 when no file has errors, 1 when any has, 2 on usage or I/O problems.
// Usage: node validate.mjs FILE...
import { readFile } from "node:fs/promises";
import path from "node:path";
import validator from "gltf-validator";

const files = process.argv.slice(2);
if (files.length === 0) {
  console.error("usage: node validate.mjs FILE...");
  process.exit(2);
}
let failed = false;
for (const file of files) {
  try {
    const bytes = new Uint8Array(await readFile(file));
    const report = await validator.validateBytes(bytes, {
      uri: path.basename(file),
      maxIssues: 50,
      externalResourceFunction: (uri) =>
        readFile(path.resolve(path.dirname(file), decodeURIComponent(uri))).then((b) => new Uint8Array(b)),
    });
    const { numErrors, numWarnings, numInfos, messages } = report.issues;
    console.log(JSON.stringify({ file, numErrors, numWarnings, numInfos, messages }));
    if (numErrors > 0) failed = true;
  } catch (e) {
    console.log(JSON.stringify({ file, numErrors: 1, fatal: String(e) }));
    failed = true;
  }
}
process.exit(failed ? 1 : 0);
