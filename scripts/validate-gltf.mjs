// Usage: node scripts/validate-gltf.mjs <path to gltf-validator package> <dir>
// Validates every .gltf/.glb under <dir> (recursively, in sorted order),
// loading external resources (buffers, images) relative to each file.
// Prints a summary per file and every issue; exits 1 on any error, on an
// exception, or when no file was found.
import { createRequire } from "node:module";
import { readFile, readdir } from "node:fs/promises";
import path from "node:path";

const [validatorDir, root] = process.argv.slice(2);
if (!validatorDir || !root) {
  console.error("usage: node validate-gltf.mjs <gltf-validator dir> <assets dir>");
  process.exit(2);
}
const require = createRequire(import.meta.url);
const validator = require(path.resolve(validatorDir));
const SEVERITY = ["error", "warning", "info", "hint"];

async function findAssets(dir) {
  const entries = await readdir(dir, { withFileTypes: true });
  entries.sort((a, b) => (a.name < b.name ? -1 : a.name > b.name ? 1 : 0));
  const found = [];
  for (const e of entries) {
    const full = path.join(dir, e.name);
    if (e.isDirectory()) {
      found.push(...(await findAssets(full)));
    } else if (/\.(gltf|glb)$/i.test(e.name)) {
      found.push(full);
    }
  }
  return found;
}

async function validate(file) {
  const data = new Uint8Array(await readFile(file));
  const report = await validator.validateBytes(data, {
    uri: file,
    maxIssues: 0,
    writeTimestamp: false,
    externalResourceFunction: async (uri) =>
      new Uint8Array(
        await readFile(path.resolve(path.dirname(file), decodeURIComponent(uri))),
      ),
  });
  const i = report.issues;
  console.log(
    `${file}: ${i.numErrors} errors, ${i.numWarnings} warnings, ` +
      `${i.numInfos} infos, ${i.numHints} hints`,
  );
  for (const m of i.messages) {
    const where = m.pointer ?? (m.offset !== undefined ? `@${m.offset}` : "");
    console.log(`  ${SEVERITY[m.severity] ?? m.severity} ${m.code} ${where}: ${m.message}`);
  }
  return i.numErrors;
}

const files = await findAssets(root);
if (files.length === 0) {
  console.error(`no .gltf or .glb files under ${root}`);
  process.exit(1);
}
console.log(`gltf-validator ${validator.version()}: ${files.length} file(s)`);
let failed = 0;
for (const file of files) {
  try {
    if ((await validate(file)) > 0) failed++;
  } catch (err) {
    console.error(`${file}: validation failed: ${err}`);
    failed++;
  }
}
if (failed > 0) {
  console.error(`${failed} of ${files.length} file(s) have errors`);
  process.exit(1);
}
console.log("all glTF assets valid (no errors)");
