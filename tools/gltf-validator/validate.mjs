#!/usr/bin/env node
// Validates glTF/GLB files with the Khronos glTF validator (npm package `gltf-validator`).
//
//   node tools/gltf-validator/validate.mjs [--quiet | --json] FILE.glb [FILE.gltf ...]
//
// Prints, per file, the counts of errors, warnings, infos and hints and every error and
// warning (code, JSON pointer, message; --quiet: errors only). With --json it prints instead
// one JSON object per line: {"file", "errors", "warnings", "infos", "hints", "error_codes":
// {CODE: count}, "warning_codes": {...}, "info_codes": {...}, "first_errors": [...]} (for
// tests that compare an output's issues with its input's). Exits 1 if any file has an error or cannot be read,
// 2 on bad usage, 0 otherwise. External resources of a .gltf are read from the files next to
// it (Beltrami's outputs are self-contained GLB files, so its tests never need that).
import { readFile } from 'node:fs/promises';
import path from 'node:path';
import validator from 'gltf-validator';

const args = process.argv.slice(2);
const mode = args[0] === '--quiet' || args[0] === '--json' ? args[0] : '';
const files = mode ? args.slice(1) : args;
if (files.length === 0) {
  console.error('usage: validate.mjs [--quiet | --json] FILE.glb [FILE ...]');
  process.exit(2);
}

let failed = false;
for (const file of files) {
  let report;
  try {
    const bytes = new Uint8Array(await readFile(file));
    report = await validator.validateBytes(bytes, {
      uri: file,
      maxIssues: 0,
      externalResourceFunction: (uri) =>
        readFile(path.resolve(path.dirname(file), decodeURIComponent(uri))).then(
          (b) => new Uint8Array(b),
        ),
    });
  } catch (e) {
    if (mode === '--json') {
      console.log(JSON.stringify({ file, failure: String(e) }));
    } else {
      console.log(`${file}: cannot be validated: ${e}`);
    }
    failed = true;
    continue;
  }
  const { numErrors, numWarnings, numInfos, numHints, messages } = report.issues;
  if (numErrors > 0) failed = true;
  if (mode === '--json') {
    const codes = (severity) => {
      const out = {};
      for (const m of messages) {
        if (m.severity === severity) out[m.code] = (out[m.code] ?? 0) + 1;
      }
      return out;
    };
    const firstErrors = messages
      .filter((m) => m.severity === 0)
      .slice(0, 5)
      .map((m) => `${m.code} ${m.pointer ?? ''}: ${m.message}`);
    console.log(
      JSON.stringify({
        file,
        errors: numErrors,
        warnings: numWarnings,
        infos: numInfos,
        hints: numHints,
        error_codes: codes(0),
        warning_codes: codes(1),
        info_codes: codes(2),
        first_errors: firstErrors,
      }),
    );
    continue;
  }
  console.log(
    `${file}: ${numErrors} errors, ${numWarnings} warnings, ${numInfos} infos, ${numHints} hints`,
  );
  for (const m of messages) {
    if (m.severity <= (mode === '--quiet' ? 0 : 1)) {
      const kind = m.severity === 0 ? 'error' : 'warning';
      console.log(`  ${kind} ${m.code} ${m.pointer ?? ''}: ${m.message}`);
    }
  }
}
process.exit(failed ? 1 : 0);
