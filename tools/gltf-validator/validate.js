// Validates glTF/GLB files with the Khronos glTF validator and prints one JSON line per file:
// {"file", "errors", "warnings", "infos", "hints", "messages": [first issues]}.
// Exit status: 0 when no file has errors, 1 when one has, 2 on bad usage or an unreadable file.
// Usage: node validate.js FILE...   (run `npm ci --prefix tools/gltf-validator` first)
'use strict';
const fs = require('fs');
const path = require('path');
const validator = require('gltf-validator');

async function main(files) {
  if (files.length === 0) {
    console.error('usage: node validate.js FILE...');
    return 2;
  }
  let failed = false;
  for (const file of files) {
    const bytes = new Uint8Array(fs.readFileSync(file));
    const report = await validator.validateBytes(bytes, {
      uri: path.basename(file),
      maxIssues: 100,
      // A .glb has no external resources; refuse any rather than read from disk.
      externalResourceFunction: (uri) => Promise.reject(new Error(`external resource ${uri}`)),
    });
    const issues = report.issues;
    console.log(JSON.stringify({
      file,
      validator: report.validatorVersion,
      errors: issues.numErrors,
      warnings: issues.numWarnings,
      infos: issues.numInfos,
      hints: issues.numHints,
      messages: issues.messages.slice(0, 20),
    }));
    failed = failed || issues.numErrors > 0;
  }
  return failed ? 1 : 0;
}

main(process.argv.slice(2)).then(
  (code) => process.exit(code),
  (err) => {
    console.error(`validate.js: ${err && err.stack ? err.stack : err}`);
    process.exit(2);
  },
);
