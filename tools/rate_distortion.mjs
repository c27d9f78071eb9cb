// hyperskin benchmark: rate-distortion of hyperskin against gltfpack on every animation of a folder.
//
//   node tools/rate_distortion.mjs FOLDER [--bones 8,16,32] [--influences 4] [--position-bits 16] [--vp 14,11,8]
//                                  [--targets 0] [--max-error 0] [--out DIR] [--tool build/hyperskin]
//
// For each .glb directly in FOLDER (sorted by name):
//   - hyperskin: `compress --bones B --influences K --compress meshopt --quantize-mesh --position-bits P` for
//     every B, K and P (8-bit weights), with `--residual-targets R` for every R of --targets (0: none) and
//     `--max-error E` for every E of --max-error (0: none); bits and errors from its JSON report (the
//     error of the written file, re-imported).
//   - gltfpack (npm, the tool a user would pick instead): `-cc -vp N` on the same morph-target input for every N
//     (position and morph-displacement bits); measured with `hyperskin report INPUT OUTPUT --match-vertices`
//     (gltfpack reorders vertices), at the input's key times.
// Prints one markdown row per run: bits per vertex per frame of the whole file, RMS and max vertex error in % of
// the rest pose's bounding-box diagonal at the input's keys, hyperskin's max error midway between keys and the keys
// it added there (see --key-tolerance; not measured for gltfpack, whose report matches vertices), seconds; then, per
// file, whether every gltfpack point is dominated in RMS (some hyperskin point with no more bits and no more RMS
// error) and in both errors (one hyperskin point with no more bits, no more RMS and no more max error).
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const root = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '..');
const args = process.argv.slice(2);
function option(name, fallback) {
  const i = args.indexOf(name);
  if (i < 0) return fallback;
  const value = args[i + 1];
  args.splice(i, 2);
  return value;
}
const bones = option('--bones', '8,16,32').split(',').map(Number);
const influences = option('--influences', '4').split(',').map(Number);
const restBits = option('--position-bits', '16').split(',').map(Number);
const positionBits = option('--vp', '14,11,8').split(',').map(Number);
const targets = option('--targets', '0').split(',').map(Number);
const corrections = option('--max-error', '0').split(',').map(Number);
const out = option('--out', fs.mkdtempSync(path.join(os.tmpdir(), 'hyperskin-rd-')));
const tool = path.resolve(option('--tool', path.join(root, 'build', 'hyperskin')));
const folder = args[0];
if (!folder || folder === '--help' || folder === '-h' || args.length !== 1 || bones.some(isNaN) || influences.some(isNaN) || restBits.some(isNaN) || positionBits.some(isNaN) ||
    targets.some(isNaN) || corrections.some(isNaN)) {
  console.error('usage: node tools/rate_distortion.mjs FOLDER [--bones 8,16,32] [--influences 4] [--position-bits 16] ' +
    '[--vp 14,11,8] [--targets 0] [--max-error 0] ' +
    '[--out DIR] [--tool PATH]');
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

const files = fs.readdirSync(folder).filter((f) => f.endsWith('.glb')).sort();
console.log(`rate-distortion: ${files.length} files of ${folder}, outputs in ${out}`);
console.log('');
console.log('| file | method | setting | bpvf file | RMS % D | max % D | max between keys % D | keys added | e_rms | seconds |');
console.log('|---|---|---|---:|---:|---:|---:|---:|---:|---:|');
const summary = [];
for (const file of files) {
  const input = path.join(folder, file);
  const name = path.basename(file, '.glb');
  const ours = [], theirs = [];
  for (const b of bones)
    for (const k of influences)
      for (const p of restBits)
      for (const t of targets)
      for (const e of corrections) {
        if (k > b) continue;  // more influences than bones: a usage error of compress
        const stem = path.join(out, `${name}-b${b}-k${k}-p${p}-t${t}-e${e}`), output = `${stem}.glb`, json = `${stem}.json`;
        const seconds = run(tool, ['compress', input, '-o', output, '--bones', String(b), '--influences', String(k),
          '--compress', 'meshopt', '--quantize-mesh', '--position-bits', String(p), '--residual-targets', String(t),
          '--max-error', String(e), '--report', json, '--quiet']);
        const r = JSON.parse(fs.readFileSync(json, 'utf8'));
        ours.push(r);
        const withTargets = (r.residual_targets > 0 ? ` + ${r.residual_targets} targets` : '') +
          (e > 0 ? ` + max ${percent(e)} % (${r.correction_targets} keys)` : '');
        console.log(`| ${name} | hyperskin | ${r.bones} bones, K ${r.influences}${withTargets}, meshopt + ${p}-bit mesh | ` +
          `${r.bpvf_file.toFixed(2)} | ${percent(r.rms_relative)} | ${percent(r.max_error_relative)} | ` +
          `${r.max_error_between_keys == null ? 'none' : percent(r.max_error_between_keys_relative)} | ` +
          `${r.keys_added} | ${r.e_rms.toPrecision(3)} | ${seconds.toFixed(1)} |`);
      }
  for (const vp of positionBits) {
    const output = path.join(out, `${name}-gltfpack-vp${vp}.glb`), json = path.join(out, `${name}-gltfpack-vp${vp}.json`);
    const seconds = run(gltfpack, ['-i', input, '-o', output, '-cc', '-vp', String(vp)]);
    run(tool, ['report', input, output, '--match-vertices', '--json', json]);
    const r = JSON.parse(fs.readFileSync(json, 'utf8'));
    theirs.push(r);
    console.log(`| ${name} | gltfpack | -cc -vp ${vp} | ${r.bpvf_file.toFixed(2)} | ${percent(r.rms_relative)} | ` +
      `${percent(r.max_error_relative)} | not measured | | ${r.e_rms.toPrecision(3)} | ${seconds.toFixed(1)} |`);
  }
  const verdict = (what, beats) => {
    const undominated = theirs.filter((g) => !ours.some((h) => beats(h, g)));
    return `${name}: ${undominated.length === 0 ? `every gltfpack point dominated ${what}` :
      `${undominated.length} of ${theirs.length} gltfpack points not dominated ${what} (bpvf ` +
      undominated.map((g) => g.bpvf_file.toFixed(2)).join(', ') + ')'}`;
  };
  summary.push(verdict('in RMS', (h, g) => h.bpvf_file <= g.bpvf_file && h.rms_relative <= g.rms_relative));
  summary.push(verdict('in RMS and max', (h, g) => h.bpvf_file <= g.bpvf_file && h.rms_relative <= g.rms_relative &&
    h.max_error_relative <= g.max_error_relative));
}
console.log('');
for (const line of summary) console.log(line);
