// Validate a .glb or .gltf file (with the files it names beside it) by the Khronos
// glTF-Validator, installed by scripts/setup.sh into .tools/, and print its report as
// JSON. Usage: node scripts/validate_gltf.mjs FILE.glb|FILE.gltf
// The exit status is 0 when the report has no errors and no warnings, 1 when it has,
// and 2 when the file cannot be read or the validator is missing.
import { readFile } from "node:fs/promises";
import { createRequire } from "node:module";
import path from "node:path";
import { fileURLToPath } from "node:url";

const root = path.resolve(path.dirname(fileURLToPath(import.meta.url)), "..");
const require = createRequire(path.join(root, ".tools", "package.json"));

const file = process.argv[2];
if (!file) {
    console.error("usage: node scripts/validate_gltf.mjs FILE.glb|FILE.gltf");
    process.exit(2);
}
let validator;
try {
    validator = require("gltf-validator");
} catch {
    console.error("gltf-validator is not installed: run bash scripts/setup.sh (it needs npm)");
    process.exit(2);
}
// A relative URI as the bytes of a file name: its percent escapes are bytes (RFC 3986),
// which need not be UTF-8, as the name of a file need not be.
function uriBytes(uri) {
    const parts = [];
    for (let i = 0; i < uri.length;) {
        if (uri[i] === "%" && /^[0-9A-Fa-f]{2}$/.test(uri.slice(i + 1, i + 3))) {
            parts.push(Buffer.from([parseInt(uri.slice(i + 1, i + 3), 16)]));
            i += 3;
        } else {
            const ch = String.fromCodePoint(uri.codePointAt(i));
            parts.push(Buffer.from(ch, "utf8"));
            i += ch.length;
        }
    }
    return Buffer.concat(parts);
}

let bytes;
try {
    bytes = new Uint8Array(await readFile(file));
} catch (error) {
    console.error(`cannot read ${file}: ${error.message}`);
    process.exit(2);
}
const report = await validator.validateBytes(bytes, {
    uri: path.basename(file),
    maxIssues: 0,
    externalResourceFunction: (uri) =>
        readFile(Buffer.concat([Buffer.from(path.dirname(file) + path.sep), uriBytes(uri)]))
            .then((data) => new Uint8Array(data)),
});
console.log(JSON.stringify(report, null, 1));
process.exit(report.issues.numErrors === 0 && report.issues.numWarnings === 0 ? 0 : 1);
