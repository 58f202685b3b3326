// Runs the Khronos glTF-Validator on a .glb or .gltf file and prints its report's issue
// counts and messages as JSON: {"numErrors", "numWarnings", "numInfos", "numHints", "messages"}.
// Usage: node gltf_validate.mjs FILE
import { readFileSync } from 'node:fs';
import validator from 'gltf-validator';

const [file] = process.argv.slice(2);
const report = await validator.validateBytes(new Uint8Array(readFileSync(file)), { maxIssues: 100 });
const { numErrors, numWarnings, numInfos, numHints, messages } = report.issues;
process.stdout.write(JSON.stringify({ numErrors, numWarnings, numInfos, numHints, messages }));
