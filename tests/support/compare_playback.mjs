// hyperskin tests: compares two or three playback files (the format of tests/support/three_playback.mjs, its header)
// of one glTF file: three.js's (three_playback.mjs), Blender's (tools/blender_playback.py) and hyperskin's own
// evaluation (sample_playback.cpp). Every pair of the given files is compared: per clip, the largest distance of a
// vertex between the two at the clip's key times and at the times between keys, in % of the rest diagonal D.
// Usage: node tests/support/compare_playback.mjs [--threshold T] [--diagonal D | --report REPORT.json]
//          NAME=FILE.bin NAME=FILE.bin [NAME=FILE.bin]
//   --threshold T   largest distance allowed, as a fraction of D (default 1e-4)
//   --diagonal D    D in mesh units; --report: D is the "diagonal" of a `hyperskin compress --report` JSON (the input's
//                   rest-pose bounding-box diagonal, as hyperskin's reports give errors); without either, the bounding
//                   box of every position of the first file (a larger D, said in the output)
// Exits 0 when every pair is within T x D everywhere, 1 when some pair is not (each such clip is marked FAIL), 2 on
// bad usage, an unreadable file, or files that do not pair: meshes are paired by glTF node, mesh and primitive
// index and must have the same vertex count; each clip must have the same times in both, and the same key marks.
// Times without the key marks (files written without --rate) are all key times. A vertex that is NaN in either file
// (Blender leaves out the vertices no index uses) is not compared. Normals are compared where both files have one
// (a non-zero normal): the largest angle is printed, not checked.
import fs from 'node:fs';

function usage(message) {
    if (message) console.error(`compare_playback.mjs: ${message}`);
    console.error('usage: node tests/support/compare_playback.mjs [--threshold T] [--diagonal D | --report REPORT.json] ' +
                  'NAME=FILE.bin NAME=FILE.bin [NAME=FILE.bin]');
    process.exit(2);
}

function fail(message) {
    console.error(`compare_playback.mjs: ${message}`);
    process.exit(2);
}

// The playback file at `path`: meshes (ids, vertex count), clips (times, key marks, per time per mesh the byte offset
// of its positions; normals follow them).
function readPlayback(path) {
    let bytes;
    try {
        bytes = fs.readFileSync(path);
    } catch (error) {
        fail(`${path}: cannot read: ${error.message}`);
    }
    const buffer = bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength);
    const view = new DataView(buffer);
    let at = 0;
    const need = (n, what) => {
        if (at + n > buffer.byteLength) fail(`${path}: cut short in ${what}`);
    };
    const u32 = (what) => (need(4, what), at += 4, view.getUint32(at - 4, true));
    const i32 = (what) => (need(4, what), at += 4, view.getInt32(at - 4, true));
    const meshes = [];
    const meshCount = u32('the mesh count');
    for (let m = 0; m < meshCount; ++m) {
        const node = i32('the mesh table'), mesh = i32('the mesh table'), primitive = i32('the mesh table');
        meshes.push({ node, mesh, primitive, vertices: u32('the mesh table'), key: `${node}/${mesh}/${primitive}` });
    }
    const clips = [];
    const clipCount = u32('the clip count');
    for (let c = 0; c < clipCount; ++c) {
        const count = u32(`clip ${c}`);
        need(4 * count, `clip ${c} times`);
        const times = new Float32Array(buffer.slice(at, at + 4 * count));
        at += 4 * count;
        const frames = [];
        for (let k = 0; k < count; ++k) {
            const offsets = [];
            for (const mesh of meshes) {
                need(24 * mesh.vertices, `clip ${c} positions`);
                offsets.push(at);
                at += 24 * mesh.vertices;
            }
            frames.push(offsets);
        }
        clips.push({ times, isKey: new Uint8Array(count).fill(1), frames });
    }
    if (at < buffer.byteLength) {
        if (u32('the key marks') !== 0x5359454b) fail(`${path}: bytes after the last clip that are not key marks`);
        for (const clip of clips) {
            need(clip.times.length, 'the key marks');
            clip.isKey = new Uint8Array(buffer.slice(at, at + clip.times.length));
            at += clip.times.length;
        }
        if (at !== buffer.byteLength) fail(`${path}: bytes after the key marks`);
    }
    return { path, buffer, meshes, clips };
}

const args = process.argv.slice(2);
let threshold = 1e-4, diagonal = 0, diagonalFrom = '';
const files = [];
for (let i = 0; i < args.length; ++i) {
    const arg = args[i];
    if (arg === '--threshold') {
        threshold = Number(args[++i]);
        if (!(threshold >= 0)) usage('--threshold needs a number');
    } else if (arg === '--diagonal') {
        diagonal = Number(args[++i]);
        if (!(diagonal > 0)) usage('--diagonal needs a positive number');
        diagonalFrom = '--diagonal';
    } else if (arg === '--report') {
        const report = args[++i];
        if (!report) usage('--report needs a file');
        try {
            diagonal = Number(JSON.parse(fs.readFileSync(report, 'utf8')).diagonal);
        } catch (error) {
            fail(`${report}: cannot read its diagonal: ${error.message}`);
        }
        if (!(diagonal > 0)) fail(`${report}: no positive "diagonal"`);
        diagonalFrom = report;
    } else {
        const eq = arg.indexOf('=');
        if (eq <= 0) usage(`'${arg}' is not NAME=FILE.bin`);
        files.push({ name: arg.slice(0, eq), ...readPlayback(arg.slice(eq + 1)) });
    }
}
if (files.length < 2 || files.length > 3) usage('two or three files');

// Without a given D: the bounding box of every position of the first file.
if (!diagonal) {
    const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
    const first = files[0];
    for (const clip of first.clips)
        for (const offsets of clip.frames)
            first.meshes.forEach((mesh, m) => {
                const xyz = new Float32Array(first.buffer, offsets[m], 3 * mesh.vertices);
                for (let j = 0; j < xyz.length; ++j)
                    if (!Number.isNaN(xyz[j])) lo[j % 3] = Math.min(lo[j % 3], xyz[j]), hi[j % 3] = Math.max(hi[j % 3], xyz[j]);
            });
    diagonal = Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]);
    diagonalFrom = `the bounding box of every position in ${first.path}`;
    if (!(diagonal > 0)) fail('no positions to take a diagonal from; give --diagonal or --report');
}
console.log(`D = ${diagonal.toPrecision(6)} (from ${diagonalFrom}); limit ${threshold} x D = ` +
            `${(100 * threshold).toPrecision(3)} % of D`);

const percent = (d) => `${(100 * d / diagonal).toExponential(2)} %`;
const limit = threshold * diagonal;
let failed = false;

// One pair of files: every mesh of a in b, every clip, time and vertex.
function comparePair(a, b) {
    const label = `${a.name} vs ${b.name}`;
    const inB = new Map(b.meshes.map((mesh, m) => [mesh.key, m]));
    const pairs = [];
    for (let m = 0; m < a.meshes.length; ++m) {
        const mesh = a.meshes[m];
        const n = inB.get(mesh.key);
        if (n === undefined) fail(`${label}: node ${mesh.node} mesh ${mesh.mesh} primitive ${mesh.primitive} of ${a.path} is not in ${b.path}`);
        if (b.meshes[n].vertices !== mesh.vertices)
            fail(`${label}: node ${mesh.node} primitive ${mesh.primitive}: ${mesh.vertices} vertices in ${a.path}, ` +
                 `${b.meshes[n].vertices} in ${b.path}`);
        pairs.push([m, n]);
    }
    if (b.meshes.length !== a.meshes.length) {
        const inA = new Set(a.meshes.map((mesh) => mesh.key));
        const extra = b.meshes.filter((mesh) => !inA.has(mesh.key)).map((mesh) => mesh.key);
        fail(`${label}: ${b.path} has meshes (node/mesh/primitive) ${extra.join(', ')} that ${a.path} lacks`);
    }
    const overall = [0, 0];  // [between keys, at keys], over every clip
    if (a.clips.length !== b.clips.length) fail(`${label}: ${a.clips.length} clips in ${a.path}, ${b.clips.length} in ${b.path}`);
    for (let c = 0; c < a.clips.length; ++c) {
        const ca = a.clips[c], cb = b.clips[c];
        if (ca.times.length !== cb.times.length || ca.times.some((t, k) => t !== cb.times[k]))
            fail(`${label}: clip ${c}: the times differ (${ca.times.length} in ${a.path} from ${ca.times[0]} to ` +
                 `${ca.times[ca.times.length - 1]}, ${cb.times.length} in ${b.path} from ${cb.times[0]} to ` +
                 `${cb.times[cb.times.length - 1]})`);
        if (ca.isKey.some((v, k) => v !== cb.isKey[k])) fail(`${label}: clip ${c}: the key marks differ`);
        if (ca.times.length === 0) continue;
        const worst = [{ d: 0, at: 'nowhere', n: 0 }, { d: 0, at: 'nowhere', n: 0 }];  // [between keys, at keys]
        let worstAngle = 0, normals = 0;
        for (let k = 0; k < ca.times.length; ++k) {
            const w = worst[ca.isKey[k]];
            for (const [m, n] of pairs) {
                const mesh = a.meshes[m], V = mesh.vertices;
                const pa = new Float32Array(a.buffer, ca.frames[k][m], 3 * V), pb = new Float32Array(b.buffer, cb.frames[k][n], 3 * V);
                const na = new Float32Array(a.buffer, ca.frames[k][m] + 12 * V, 3 * V);
                const nb = new Float32Array(b.buffer, cb.frames[k][n] + 12 * V, 3 * V);
                for (let i = 0; i < V; ++i) {
                    const dx = pa[3 * i] - pb[3 * i], dy = pa[3 * i + 1] - pb[3 * i + 1], dz = pa[3 * i + 2] - pb[3 * i + 2];
                    const d = Math.hypot(dx, dy, dz);
                    if (Number.isNaN(d)) continue;
                    ++w.n;
                    if (d > w.d) {
                        w.d = d;
                        w.at = `node ${mesh.node} primitive ${mesh.primitive} t ${ca.times[k].toFixed(6)} vertex ${i}`;
                    }
                    const la = Math.hypot(na[3 * i], na[3 * i + 1], na[3 * i + 2]);
                    const lb = Math.hypot(nb[3 * i], nb[3 * i + 1], nb[3 * i + 2]);
                    if (!(la > 0 && lb > 0)) continue;
                    const cos = (na[3 * i] * nb[3 * i] + na[3 * i + 1] * nb[3 * i + 1] + na[3 * i + 2] * nb[3 * i + 2]) / (la * lb);
                    worstAngle = Math.max(worstAngle, Math.acos(Math.min(1, Math.max(-1, cos))) * 180 / Math.PI);
                    ++normals;
                }
            }
        }
        overall[0] = Math.max(overall[0], worst[0].d);
        overall[1] = Math.max(overall[1], worst[1].d);
        const bad = worst[1].d > limit || worst[0].d > limit;
        failed ||= bad;
        const keys = ca.isKey.reduce((s, v) => s + v, 0);
        const between = worst[0].n ? `between keys ${percent(worst[0].d)} (${worst[0].at})` : 'no times between keys';
        console.log(`${bad ? 'FAIL' : 'ok  '} ${label} clip ${c} (${keys} keys, ${ca.times.length - keys} between): ` +
                    `at keys ${percent(worst[1].d)} (${worst[1].at}); ${between}` +
                    (normals ? `; normals within ${worstAngle.toExponential(2)} degrees` : ''));
    }
    console.log(`${overall[0] > limit || overall[1] > limit ? 'FAIL' : 'ok  '} ${label}: at keys ${percent(overall[1])}, ` +
                `between keys ${percent(overall[0])} (every clip)`);
}

for (let i = 0; i < files.length; ++i)
    for (let j = i + 1; j < files.length; ++j) comparePair(files[i], files[j]);
process.exit(failed ? 1 : 0);
