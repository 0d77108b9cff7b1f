// Runs the Khronos glTF validator on each file and prints one JSON line per file:
// {"file", "errors", "warnings", "triangles" (the validator's own count, per mesh primitive, not
// per instance), "messages" (errors and warnings)}.   node validate_gltf.mjs FILE...
import { readFileSync } from 'node:fs';
import { dirname, join } from 'node:path';
import validator from 'gltf-validator';

for (const file of process.argv.slice(2)) {
  const report = await validator.validateBytes(new Uint8Array(readFileSync(file)), {
    uri: file,
    maxIssues: 50,
    externalResourceFunction: (uri) =>
      Promise.resolve(new Uint8Array(readFileSync(join(dirname(file), decodeURIComponent(uri))))),
  });
  const messages = report.issues.messages.filter((m) => m.severity <= 1).map((m) => `${m.code} ${m.pointer ?? ''}`);
  console.log(JSON.stringify({
    file,
    errors: report.issues.numErrors,
    warnings: report.issues.numWarnings,
    triangles: report.info?.totalTriangleCount ?? -1,
    messages,
  }));
}
