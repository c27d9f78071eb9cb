// The "Expected numbers" table of samples/README.md: runs `hyperskin compress` on the bundled samples with each
// row's options and prints the table; with --check, compares it with the table in samples/README.md and exits 1
// where they differ (the test cli.sample_numbers).
//   node tools/sample_numbers.mjs build/hyperskin            print the table (paste it into samples/README.md)
//   node tools/sample_numbers.mjs build/hyperskin --check    compare with samples/README.md
import { execFileSync } from 'node:child_process';
import { mkdtempSync, readFileSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join, dirname } from 'node:path';
import { fileURLToPath } from 'node:url';

const root = join(dirname(fileURLToPath(import.meta.url)), '..');
const [binary, mode] = process.argv.slice(2);
if (!binary || (mode && mode !== '--check')) {
  console.error('usage: node tools/sample_numbers.mjs HYPERSKIN [--check]');
  process.exit(2);
}
const rows = [
  ['samples/tentacle.glb', []],
  ['samples/tentacle.glb', ['--compress', 'meshopt']],
  ['samples/tentacle.glb', ['--bones', '8', '--influences', '2', '--weight-bits', '16']],
  ['samples/tentacle-obj', ['--rest', 'samples/tentacle-rest.obj', '--bones', '6']],
];
const g = (x, digits) => Number(x.toPrecision(digits)).toString();
const work = mkdtempSync(join(tmpdir(), 'hyperskin-samples-'));
const lines = [
  '| input | options | e_rms | RMS % D | max % D | max between keys % D | input bytes | output bytes |',
  '|---|---|---:|---:|---:|---:|---:|---:|',
];
try {
  for (const [input, options] of rows) {
    const json = join(work, 'report.json');
    execFileSync(binary, ['compress', input, '-o', join(work, 'out.glb'), '-q', ...options, '-r', json],
                 { cwd: root, stdio: ['ignore', 'ignore', 'inherit'] });
    const r = JSON.parse(readFileSync(json, 'utf8'));
    const between = r.max_error_between_keys === null ? '-' : g(100 * r.max_error_between_keys_relative, 2);
    lines.push(`| \`${input}\` | ${options.length ? '`' + options.join(' ') + '`' : 'defaults'} | ${g(r.e_rms, 3)} | ` +
               `${g(100 * r.rms_relative, 2)} | ${g(100 * r.max_error_relative, 2)} | ${between} | ` +
               `${r.input_bytes} | ${r.output_bytes} |`);
  }
} finally {
  rmSync(work, { recursive: true, force: true });
}
const table = lines.join('\n');
if (!mode) {
  console.log(table);
} else {
  const readme = readFileSync(join(root, 'samples/README.md'), 'utf8');
  if (!readme.includes(table)) {
    console.error('samples/README.md does not hold the table these runs give:\n' + table);
    process.exit(1);
  }
  console.log('samples/README.md: the expected numbers hold');
}
