// Validates a glTF binary with the Khronos glTF validator: prints its report's summary as JSON.
import { readFileSync } from "node:fs";
import validator from "gltf-validator";

const path = process.argv[2];
const report = await validator.validateBytes(new Uint8Array(readFileSync(path)), { maxIssues: 100 });
console.log(JSON.stringify({ issues: report.issues, info: report.info }));
