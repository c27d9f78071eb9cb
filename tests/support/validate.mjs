// hyperskin tests: validates glTF/GLB files with the Khronos glTF validator (npm gltf-validator).
// Usage: node tests/support/validate.mjs FILE...   (run `npm install` at the repository root first)
// Prints per file the error/warning/info counts and every error message; exits 1 if any file has
// errors, 2 on bad usage or when a file cannot be read or parsed at all.
import fs from 'node:fs';
import path from 'node:path';
import { createRequire } from 'node:module';

const require = createRequire(import.meta.url);
const validator = require('gltf-validator');

async function validateFile(file) {
    const bytes = new Uint8Array(fs.readFileSync(file));
    const folder = path.dirname(path.resolve(file));
    const report = await validator.validateBytes(bytes, {
        uri: path.basename(file),
        maxIssues: 0,  // no limit
        // .gltf files may name external buffers and images relative to their own folder.
        externalResourceFunction: (uri) =>
            new Promise((resolve, reject) => {
                const resolved = path.resolve(folder, decodeURIComponent(uri));
                fs.readFile(resolved, (error, data) => {
                    if (error) reject(error.toString());
                    else resolve(new Uint8Array(data));
                });
            }),
    });
    const issues = report.issues;
    console.log(`${file}: ${issues.numErrors} errors, ${issues.numWarnings} warnings, ` +
                `${issues.numInfos} infos, ${issues.numHints} hints`);
    for (const message of issues.messages) {
        if (message.severity === 0) {
            console.log(`  error ${message.code} at ${message.pointer ?? ''}: ${message.message}`);
        } else if (process.env.HYPERSKIN_VALIDATE_VERBOSE) {
            const kind = ['error', 'warning', 'info', 'hint'][message.severity] ?? 'issue';
            console.log(`  ${kind} ${message.code} at ${message.pointer ?? ''}: ${message.message}`);
        }
    }
    return issues.numErrors;
}

const files = process.argv.slice(2);
if (files.length === 0) {
    console.error('usage: node tests/support/validate.mjs FILE...');
    process.exit(2);
}
let errors = 0;
let failed = false;
for (const file of files) {
    try {
        errors += await validateFile(file);
    } catch (error) {
        console.log(`${file}: could not validate: ${error}`);
        failed = true;
    }
}
process.exit(failed ? 2 : errors > 0 ? 1 : 0);
