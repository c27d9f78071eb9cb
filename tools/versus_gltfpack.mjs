// hyperskin benchmark: the strict verdict against gltfpack, the tool a user would pick instead.
//
//   node tools/versus_gltfpack.mjs FOLDER... [--out DIR] [--tool build/hyperskin]
//
// For every animated .glb/.gltf directly in each FOLDER or one folder below it (the Khronos samples' layout), sorted
// by path, and for each gltfpack point (`-cc`, `-cc -vp 12`, `-vp 10`, `-vp 8`):
//   - gltfpack writes the file; `hyperskin report INPUT OUTPUT --match-vertices` measures it at the input's keys
//     (RMS and max, as a share of the diagonal; nearest-vertex pairing, since gltfpack welds and reorders).
//   - hyperskin writes the same input with the same codec (meshopt for -cc, none otherwise) and gltfpack's errors as
//     its targets: `compress --max-error MAX --rms-error RMS`, which measures its own max densely between keys too.
//   - The verdict is WIN where hyperskin's file has no more bytes, no more RMS and no more max error (its max at and
//     between keys against gltfpack's at the keys only), else LOSE, naming what it lost on.
// Prints one table row per point, then per file how many points were won, and the byte ratio at `-cc -vp 12`.
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const root = path.join(path.dirname(fileURLToPath(import.meta.url)), '..');
const args = process.argv.slice(2);
function option(name, fallback) {
  const i = args.indexOf(name);
  if (i < 0) return fallback;
  const value = args[i + 1];
  args.splice(i, 2);
  return value;
}
const out = option('--out', fs.mkdtempSync(path.join(os.tmpdir(), 'hyperskin-versus-')));
const tool = path.resolve(option('--tool', path.join(root, 'build', 'hyperskin')));
if (args.length === 0 || args.some((a) => a.startsWith('-'))) {
  console.error('usage: node tools/versus_gltfpack.mjs FOLDER... [--out DIR] [--tool PATH]');
  process.exit(1);
}
const gltfpack = path.join(root, 'node_modules', '.bin', 'gltfpack');
for (const [what, file] of [['hyperskin', tool], ['gltfpack (npm ci)', gltfpack]])
  if (!fs.existsSync(file)) {
    console.error(`error: ${what} not found at ${file}`);
    process.exit(1);
  }
fs.mkdirSync(out, { recursive: true });

const env = { ...process.env, OMP_WAIT_POLICY: 'passive' };
function run(command, argv) {
  const start = process.hrtime.bigint();
  execFileSync(command, argv, { stdio: ['ignore', 'ignore', 'pipe'], env, maxBuffer: 1 << 26 });
  return Number(process.hrtime.bigint() - start) / 1e9;
}
const percent = (x) => (100 * x).toPrecision(3);
const isModel = (f) => f.endsWith('.glb') || f.endsWith('.gltf');

const inputs = [];
for (const folder of args) {
  for (const entry of fs.readdirSync(folder, { withFileTypes: true })) {
    const full = path.join(folder, entry.name);
    if (entry.isFile() && isModel(entry.name)) inputs.push(full);
    else if (entry.isDirectory())
      for (const inner of fs.readdirSync(full)) if (isModel(inner)) inputs.push(path.join(full, inner));
  }
}
inputs.sort();

const points = [['-cc'], ['-cc', '-vp', '12'], ['-vp', '10'], ['-vp', '8']];
console.log(`versus gltfpack: ${inputs.length} files, outputs in ${out}`);
console.log('');
console.log('| file | gltfpack | their bytes | their RMS % D | their max % D (keys) | our bytes | our RMS % D | ' +
            'our max % D (keys and between) | bytes ratio | verdict |');
console.log('|---|---|---:|---:|---:|---:|---:|---:|---:|---|');
const summary = [];
for (const input of inputs) {
  const name = path.basename(input).replace(/\.(glb|gltf)$/, '');
  let won = 0, tried = 0, ratio12 = null;
  for (const point of points) {
    const tag = point.join('').replace(/-/g, '');
    const theirs = path.join(out, `${name}-gltfpack-${tag}.glb`), theirJson = `${theirs}.json`;
    try {
      run(gltfpack, ['-i', input, '-o', theirs, ...point]);
      run(tool, ['report', input, theirs, '--match-vertices', '--json', theirJson]);
    } catch {
      console.log(`| ${name} | ${point.join(' ')} | not measured (gltfpack or the report failed: no animated mesh?) | | | | | | | |`);
      continue;
    }
    const g = JSON.parse(fs.readFileSync(theirJson, 'utf8'));
    const theirBytes = fs.statSync(theirs).size;
    // A target of 0 means none: an exact gltfpack file is matched to a millionth of the diagonal.
    const maxTarget = Math.max(g.max_error_relative, 1e-6), rmsTarget = Math.max(g.rms_relative, 1e-9);
    const ours = path.join(out, `${name}-hyperskin-${tag}.glb`), ourJson = `${ours}.json`;
    try {
      run(tool, ['compress', input, '-o', ours, '--compress', point.includes('-cc') ? 'meshopt' : 'none',
        '--max-error', String(maxTarget), '--rms-error', String(rmsTarget), '--report', ourJson, '--quiet']);
    } catch (e) {
      console.log(`| ${name} | ${point.join(' ')} | ${theirBytes} | ${percent(g.rms_relative)} | ` +
        `${percent(g.max_error_relative)} | failed: ${String(e.stderr || e).split('\n')[0]} | | | | LOSE |`);
      ++tried;
      continue;
    }
    const h = JSON.parse(fs.readFileSync(ourJson, 'utf8'));
    const ourMax = Math.max(h.max_error_relative, h.max_error_between_keys_relative ?? 0);
    const lost = [];
    if (h.output_bytes > theirBytes) lost.push('bytes');
    if (h.rms_relative > g.rms_relative * 1.001 + 1e-12) lost.push('RMS');
    if (ourMax > g.max_error_relative * 1.001 + 1e-12) lost.push('max');
    ++tried;
    if (lost.length === 0) ++won;
    const ratio = h.output_bytes / theirBytes;
    if (point.join(' ') === '-cc -vp 12') ratio12 = ratio;
    console.log(`| ${name} | ${point.join(' ')} | ${theirBytes} | ${percent(g.rms_relative)} | ` +
      `${percent(g.max_error_relative)} | ${h.output_bytes} | ${percent(h.rms_relative)} | ${percent(ourMax)} | ` +
      `${ratio.toFixed(2)} | ${lost.length === 0 ? 'WIN' : 'LOSE (' + lost.join(', ') + ')'} |`);
  }
  if (tried > 0)
    summary.push(`${name}: ${won} of ${tried} gltfpack points won` +
      (ratio12 === null ? '' : `; at -cc -vp 12 our bytes are ${ratio12.toFixed(2)}x theirs`));
}
console.log('');
for (const line of summary) console.log(line);
