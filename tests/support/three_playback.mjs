// hyperskin tests: plays a glTF/GLB file with three.js (npm three) in plain node and writes every
// mesh vertex's world position at every key time of every animation, as three's renderer places it.
// Usage: node tests/support/three_playback.mjs FILE.glb|FILE.gltf OUT.bin [--rate R]   (`npm ci` at the repository
// root first). --rate R: each clip is also played between its keys, at every i / R s from its first key to its last
// (tests/engine/agreement_tests.cmake plays at 240 Hz); without it, at the key times only.
// Exits 0 on success, 1 when three cannot load the file, 2 on bad usage or an unwritable OUT.bin.
//
// No DOM in node, so the loader gets a plugin (hyperskin_node_io) that changes two things and nothing
// that touches geometry, skins or animation:
//   - textures: every texture is an empty THREE.Texture (image decoding needs self.URL, Blob URLs and an
//     <img> or createImageBitmap, none of which node has);
//   - buffers: a .gltf's buffer URIs are read from disk next to the file, data: URIs decoded by node's
//     fetch (three's FileLoader needs file: URLs in fetch and ProgressEvent, which node lacks); the GLB
//     binary chunk goes through three as usual.
// Compressed files are decoded as a browser decodes them:
//   - EXT_meshopt_compression: GLTFLoader.setMeshoptDecoder(MeshoptDecoder), three's
//     examples/jsm/libs/meshopt_decoder.module.js (WebAssembly, runs in node as it is);
//   - KHR_draco_mesh_compression: GLTFLoader.setDRACOLoader(DRACOLoader) with three's glTF build of the
//     Draco decoder (examples/jsm/libs/draco/gltf/). DRACOLoader runs its own worker source (decoder and
//     DRACOWorker, from a Blob URL) in a Web Worker; node has Blob URLs but no Web Worker, so a small
//     Worker class (NodeBlobWorker) runs that same source in a node worker_threads Worker, forwarding
//     postMessage / onmessage. DRACOLoader's FileLoader fetch of the decoder files is replaced by reading
//     them from disk. The decoding code is DRACOLoader's, unchanged.
//
// What is evaluated, per clip (file order) and per key time (the sorted union of the clip's track times; with
// --rate R also every Math.fround(i / R) from the first key to the last, in one sorted list with the keys):
//   one AnimationMixer on gltf.scene; only this clip's action plays (LoopOnce, clampWhenFinished, weight 1,
//   other actions stopped, so nodes this clip does not animate are back at their loaded pose);
//   action.time = t, mixer.update(0): with a zero delta three evaluates the tracks at exactly t, with no
//   looping or clamping, so the last key is reached exactly;
//   scene.updateMatrixWorld(true) and skeleton.update(), as WebGLRenderer does before drawing;
//   per Mesh / SkinnedMesh / Points / Line in scene traversal order, vertex i at
//   mesh.matrixWorld * mesh.getVertexPosition(i) (for Points and Lines, which three never skins, Mesh's
//   getVertexPosition: the morph targets, as points.glsl and meshbasic.glsl apply them).
// getVertexPosition applies the morph targets (relative, as GLTFLoader sets them up) and, for a
// SkinnedMesh, bindMatrixInverse * sum_j w_j boneWorld_j boneInverse_j bindMatrix * p: the CPU copy of
// skinning_vertex.glsl. Its result is in the mesh's local space; the vertex shader then applies
// modelViewMatrix = viewMatrix * matrixWorld (project_vertex.glsl), hence matrixWorld here for skinned and
// plain meshes alike. GLTFLoader binds with an identity bindMatrix and keeps AttachedBindMode, so for a
// skinned mesh matrixWorld * bindMatrixInverse = I and the node's own transform drops out, as glTF requires.
// The math is three's float64 math on the file's float32 data; the GPU does the same in float32.
//
// OUT.bin, little-endian:
//   uint32 mesh_count; per mesh: int32 node, int32 mesh, int32 primitive (glTF indices; -1 if unknown),
//                                uint32 vertex_count
//   uint32 clip_count; per clip: uint32 key_count; float32 times[key_count];
//                                then per key, per mesh: float32 xyz[vertex_count][3] (world space),
//                                float32 normal[vertex_count][3] (world space, unit; zero without NORMAL)
//   with --rate only, after the last clip: uint32 0x5359454B ("KEYS"); per clip: uint8 is_key[key_count] (1 where the
//                                time is one of the clip's key times, 0 between keys)
// The same format comes from tools/blender_playback.py (OUT.bin form) and tests/support/sample_playback.cpp
// (hyperskin's own evaluation); tests/support/compare_playback.mjs compares such files. Each producer takes a clip's
// key times from the same channels (those with a target node) and the times between them by the same float32
// rounding of i / R, so that their time lists are equal.
// A normal is computed as three's vertex shader computes it (morphnormal_vertex, skinnormal_vertex,
// defaultnormal_vertex.glsl): the NORMAL attribute plus its morph targets times their influences; for a
// SkinnedMesh, times bindMatrixInverse * sum_j w_j boneMatrix_j * bindMatrix as a direction (w = 0); then the
// normal matrix (inverse transpose) of matrixWorld, made unit length.
import fs from 'node:fs';
import path from 'node:path';
import { resolveObjectURL } from 'node:buffer';
import { createRequire } from 'node:module';
import { Worker as ThreadWorker } from 'node:worker_threads';

import * as THREE from 'three';
import { DRACOLoader } from 'three/addons/loaders/DRACOLoader.js';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { MeshoptDecoder } from 'three/addons/libs/meshopt_decoder.module.js';

const require = createRequire(import.meta.url);
const dracoFolder = path.join(path.dirname(require.resolve('three')), '..', 'examples', 'jsm', 'libs', 'draco', 'gltf');

// The Web Worker API on node's worker_threads, for DRACOLoader: `new Worker(blobUrl)` runs the Blob's
// script with `self`, `self.postMessage` and `onmessage` as a Web Worker has them.
class NodeBlobWorker {
    constructor(url) {
        this.onmessage = null;
        this.queue = [];
        this.thread = null;
        this.ready = resolveObjectURL(url).text().then((source) => {
            const prelude = "const { parentPort } = require('node:worker_threads');\n" +
                'globalThis.self = globalThis;\n' +
                'self.postMessage = (message, transfer) => parentPort.postMessage(message, transfer);\n' +
                "parentPort.on('message', (data) => onmessage({ data }));\n";
            this.thread = new ThreadWorker(prelude + source, { eval: true });
            this.thread.on('message', (data) => this.onmessage?.({ data }));
            this.thread.on('error', (error) => console.error(`Draco worker: ${error?.message ?? error}`));
            for (const [message, transfer] of this.queue) this.thread.postMessage(message, transfer);
            this.queue = [];
        });
    }
    postMessage(message, transfer) {
        if (this.thread) this.thread.postMessage(message, transfer);
        else this.queue.push([message, transfer]);
    }
    terminate() {
        this.ready.then(() => this.thread?.terminate());
    }
}
globalThis.Worker ??= NodeBlobWorker;

function nodeDracoLoader() {
    const dracoLoader = new DRACOLoader();
    dracoLoader.setDecoderPath(dracoFolder + path.sep);
    dracoLoader._loadLibrary = (url, responseType) => {
        const bytes = fs.readFileSync(url);
        return Promise.resolve(responseType === 'text' ? bytes.toString('utf8')
            : bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength));
    };
    return dracoLoader;
}

function usage() {
    console.error('usage: node tests/support/three_playback.mjs FILE.glb|FILE.gltf OUT.bin [--rate R]');
    process.exit(2);
}

// Loader overrides for node (see the header): empty textures, external buffers from disk.
function nodeIoPlugin(folder) {
    return (parser) => {
        parser.loadTexture = () => Promise.resolve(new THREE.Texture());
        parser.loadTextureImage = () => Promise.resolve(new THREE.Texture());
        const loadBuffer = parser.loadBuffer.bind(parser);
        parser.loadBuffer = (index) => {
            const uri = parser.json.buffers[index].uri;
            if (uri === undefined) return loadBuffer(index);
            if (uri.startsWith('data:')) return fetch(uri).then((response) => response.arrayBuffer());
            const bytes = fs.readFileSync(path.resolve(folder, decodeURIComponent(uri)));
            return Promise.resolve(bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength));
        };
        return { name: 'hyperskin_node_io' };
    };
}

function load(file, dracoLoader) {
    const bytes = fs.readFileSync(file);
    const data = bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength);
    const loader = new GLTFLoader();
    loader.register(nodeIoPlugin(path.dirname(path.resolve(file))));
    loader.setMeshoptDecoder(MeshoptDecoder);
    loader.setDRACOLoader(dracoLoader);
    return new Promise((resolve, reject) => loader.parse(data, '', resolve, reject));
}

// glTF node / mesh / primitive of a three mesh. A one-primitive glTF mesh is its node's object; the
// primitives of a larger one are children of the node's Group. EXT_mesh_gpu_instancing replaces each by an
// InstancedMesh that has only its node's association (or none, as a child of the node's Group), so there the mesh
// is the node's and the primitive the object's place among its siblings.
function gltfIndices(json, associations, object) {
    const own = associations.get(object) ?? {};
    const parent = object.parent ? associations.get(object.parent) ?? {} : {};
    let node = own.nodes ?? (own.primitives !== undefined ? parent.nodes : undefined);
    let mesh = own.meshes, primitive = own.primitives;
    if (object.isInstancedMesh && primitive === undefined) {
        if (node === undefined) node = parent.nodes;
        const meshIndex = node !== undefined ? json.nodes[node].mesh : undefined;
        if (meshIndex !== undefined) {
            mesh = meshIndex;
            primitive = own.nodes !== undefined ? 0 : object.parent.children.filter((o) => o.isMesh).indexOf(object);
        }
    }
    return [node ?? -1, mesh ?? -1, primitive ?? -1];
}

const args = process.argv.slice(2);
let rate = 0;  // 0: key times only
const rateAt = args.indexOf('--rate');
if (rateAt >= 0) {
    rate = Number(args[rateAt + 1]);
    if (!(rate > 0 && rate <= 100000)) usage();
    args.splice(rateAt, 2);
}
const [file, out] = args;
if (!file || !out || args.length > 2) usage();

// The clip's times: its key times `keys` (sorted float32 values), with `rate` also every Math.fround(i / rate) from the
// first key to the last; and per time whether it is a key.
function playTimes(keys) {
    if (!rate || keys.length === 0) return { times: Float32Array.from(keys), isKey: new Uint8Array(keys.length).fill(1) };
    const first = keys[0], last = keys[keys.length - 1];
    const all = new Set(keys);
    for (let i = Math.floor(first * rate) - 1; i <= Math.ceil(last * rate) + 1; ++i) {
        const t = Math.fround(i / rate);
        if (t >= first && t <= last) all.add(t);
    }
    const keySet = new Set(keys);
    const times = Float32Array.from([...all].sort((a, b) => a - b));
    return { times, isKey: Uint8Array.from(times, (t) => (keySet.has(t) ? 1 : 0)) };
}

let gltf;
const dracoLoader = nodeDracoLoader();
try {
    gltf = await load(file, dracoLoader);
} catch (error) {
    console.error(`${file}: three.js could not load it: ${error?.message ?? error}`);
    process.exit(1);
} finally {
    dracoLoader.dispose();  // ends the worker threads, so that node exits
}
const scene = gltf.scene;
const meshes = [];
scene.traverse((object) => {
    if (object.isMesh || object.isPoints || object.isLine) meshes.push(object);
});
const skeletons = [...new Set(meshes.filter((mesh) => mesh.isSkinnedMesh).map((mesh) => mesh.skeleton))];

const chunks = [];
const uint32 = (value) => chunks.push(new Uint32Array([value]));
uint32(meshes.length);
for (const mesh of meshes) {
    chunks.push(new Int32Array(gltfIndices(gltf.parser.json, gltf.parser.associations, mesh)));
    uint32(mesh.geometry.attributes.position.count);
}

const mixer = new THREE.AnimationMixer(scene);
const vertex = new THREE.Vector3();
const normal = new THREE.Vector3(), morphNormal = new THREE.Vector3(), direction = new THREE.Vector4();
const normalMatrix = new THREE.Matrix3(), skinMatrix = new THREE.Matrix4(), boneMatrix = new THREE.Matrix4();
const skinIndex = new THREE.Vector4(), skinWeight = new THREE.Vector4();

// Vertex i's normal as three's shaders turn it (see the header), into `out`; false where the mesh has no NORMAL.
function vertexNormal(mesh, i, out) {
    const geometry = mesh.geometry;
    if (!geometry.attributes.normal) return false;
    out.fromBufferAttribute(geometry.attributes.normal, i);
    const targets = geometry.morphAttributes.normal, influences = mesh.morphTargetInfluences;
    if (targets && influences)
        for (let t = 0; t < targets.length; ++t)
            if (influences[t] !== 0) out.addScaledVector(morphNormal.fromBufferAttribute(targets[t], i), influences[t]);
    if (mesh.isSkinnedMesh) {
        skinIndex.fromBufferAttribute(geometry.attributes.skinIndex, i);
        skinWeight.fromBufferAttribute(geometry.attributes.skinWeight, i);
        skinMatrix.set(0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0);
        for (let c = 0; c < 4; ++c) {
            const weight = skinWeight.getComponent(c);
            if (weight === 0) continue;
            const j = skinIndex.getComponent(c);
            boneMatrix.multiplyMatrices(mesh.skeleton.bones[j].matrixWorld, mesh.skeleton.boneInverses[j]);
            for (let e = 0; e < 16; ++e) skinMatrix.elements[e] += weight * boneMatrix.elements[e];
        }
        skinMatrix.premultiply(mesh.bindMatrixInverse).multiply(mesh.bindMatrix);
        direction.set(out.x, out.y, out.z, 0).applyMatrix4(skinMatrix);
        out.set(direction.x, direction.y, direction.z);
    }
    return out.applyMatrix3(normalMatrix.getNormalMatrix(mesh.matrixWorld)).normalize(), true;
}
uint32(gltf.animations.length);
const keyFlags = [];
for (const clip of gltf.animations) {
    const union = new Set();
    for (const track of clip.tracks) for (const t of track.times) union.add(t);
    const { times, isKey } = playTimes([...union].sort((a, b) => a - b));
    keyFlags.push(isKey);
    uint32(times.length);
    chunks.push(times);

    mixer.stopAllAction();  // the previous clip's nodes return to their loaded pose
    const action = mixer.clipAction(clip);
    action.setLoop(THREE.LoopOnce, 1);
    action.clampWhenFinished = true;
    action.setEffectiveWeight(1);
    action.play();
    for (const t of times) {
        action.time = t;
        mixer.update(0);
        scene.updateMatrixWorld(true);
        for (const skeleton of skeletons) skeleton.update();
        for (const mesh of meshes) {
            const V = mesh.geometry.attributes.position.count;
            const getVertexPosition = mesh.isMesh ? mesh.getVertexPosition : THREE.Mesh.prototype.getVertexPosition;
            const xyz = new Float32Array(3 * V);
            for (let i = 0; i < V; ++i) {
                getVertexPosition.call(mesh, i, vertex).applyMatrix4(mesh.matrixWorld);
                xyz[3 * i] = vertex.x;
                xyz[3 * i + 1] = vertex.y;
                xyz[3 * i + 2] = vertex.z;
            }
            chunks.push(xyz);
            const normals = new Float32Array(3 * V);
            for (let i = 0; i < V; ++i)
                if (vertexNormal(mesh, i, normal)) {
                    normals[3 * i] = normal.x;
                    normals[3 * i + 1] = normal.y;
                    normals[3 * i + 2] = normal.z;
                }
            chunks.push(normals);
        }
    }
}

if (rate) {
    uint32(0x5359454b);  // "KEYS"
    chunks.push(...keyFlags);
}

try {
    fs.writeFileSync(out, Buffer.concat(chunks.map((a) => Buffer.from(a.buffer, a.byteOffset, a.byteLength))));
} catch (error) {
    console.error(`${out}: could not write: ${error.message}`);
    process.exit(2);
}
