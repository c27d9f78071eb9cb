#!/usr/bin/env python3
# hyperskin test data: writes the small valid inputs of this folder (run: python3 make_inputs.py).
# Python 3 standard library only (json, struct, math, base64); the output is deterministic, so running it
# again must leave `git status` clean. README.md says what each file holds and which test reads it.
#
# Every mesh is a tube along +y: `rings` rings of `segments` vertices (vertex i = ring * segments + segment),
# radius 0.2, triangulated between rings, indices UNSIGNED_SHORT.
import base64
import json
import math
import os
import struct

HERE = os.path.dirname(os.path.abspath(__file__))

FLOAT, USHORT, UBYTE = 5126, 5123, 5121
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963


def pad4(data, fill=b"\0"):
    return data + fill * ((4 - len(data) % 4) % 4)


def quat_axis_angle(axis, angle):
    """Unit quaternion (x, y, z, w) for a rotation by `angle` radians about a unit axis."""
    s = math.sin(angle / 2)
    return [axis[0] * s, axis[1] * s, axis[2] * s, math.cos(angle / 2)]


def f32(value):
    """The value as float32 would store it, so min/max match the stored data exactly."""
    return struct.unpack("<f", struct.pack("<f", value))[0]


class Gltf:
    """A glTF document whose binary data lives in one or more buffers of 4-byte aligned views."""

    def __init__(self, generator_note):
        self.doc = {"asset": {"version": "2.0", "generator": "hyperskin tests/data/inputs/make_inputs.py"},
                    "extras": {"made_by": generator_note}}
        self.blobs = [b""]

    def add(self, key, value):
        self.doc.setdefault(key, []).append(value)
        return len(self.doc[key]) - 1

    def view(self, data, buffer=0, target=None):
        while len(self.blobs) <= buffer:
            self.blobs.append(b"")
        self.blobs[buffer] = pad4(self.blobs[buffer])
        v = {"buffer": buffer, "byteOffset": len(self.blobs[buffer]), "byteLength": len(data)}
        if target:
            v["target"] = target
        self.blobs[buffer] += data
        return self.add("bufferViews", v)

    def floats(self, values, type_, comps, buffer=0, target=None, bounds=False):
        data = struct.pack("<%df" % len(values), *values)
        a = {"bufferView": self.view(data, buffer, target), "componentType": FLOAT,
             "count": len(values) // comps, "type": type_}
        if bounds:
            a["min"] = [min(f32(v) for v in values[c::comps]) for c in range(comps)]
            a["max"] = [max(f32(v) for v in values[c::comps]) for c in range(comps)]
        return self.add("accessors", a)

    def ints(self, values, component_type, type_, comps, buffer=0, target=None, normalized=False):
        fmt = {USHORT: "H", UBYTE: "B"}[component_type]
        data = struct.pack("<%d%s" % (len(values), fmt), *values)
        a = {"bufferView": self.view(data, buffer, target), "componentType": component_type,
             "count": len(values) // comps, "type": type_}
        if normalized:
            a["normalized"] = True
        return self.add("accessors", a)

    def _finish(self, uris):
        doc = json.loads(json.dumps(self.doc))
        doc["buffers"] = []
        for b, blob in enumerate(self.blobs):
            entry = {"byteLength": len(blob)}
            if uris[b] is not None:
                entry["uri"] = uris[b]
            doc["buffers"].append(entry)
        return doc

    def write_glb(self, name):
        assert len(self.blobs) == 1, "a GLB holds one binary chunk"
        doc = self._finish([None])
        text = pad4(json.dumps(doc, separators=(",", ":"), sort_keys=True).encode(), b" ")
        blob = pad4(self.blobs[0])
        body = struct.pack("<I4s", len(text), b"JSON") + text + struct.pack("<I4s", len(blob), b"BIN\0") + blob
        write(name, struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body)

    def write_gltf(self, name, files=None):
        """files[b]: (uri, path relative to this folder) of an external buffer; None: a data: URI."""
        files = files or [None] * len(self.blobs)
        uris = []
        for b, f in enumerate(files):
            if f is None:
                uris.append("data:application/octet-stream;base64," + base64.b64encode(self.blobs[b]).decode())
            else:
                uris.append(f[0])
                write(f[1], self.blobs[b])
        doc = self._finish(uris)
        write(name, (json.dumps(doc, indent=1, sort_keys=True) + "\n").encode())


def write(name, data):
    path = os.path.join(HERE, name)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "wb") as out:
        out.write(data)


def tube(rings, segments, y0, y1, radius=0.2):
    """Positions (flat list) and triangle indices of a tube from y0 to y1."""
    positions = []
    for r in range(rings):
        y = y0 + (y1 - y0) * r / (rings - 1)
        for s in range(segments):
            a = 2 * math.pi * s / segments
            positions += [radius * math.cos(a), y, radius * math.sin(a)]
    indices = []
    for r in range(rings - 1):
        for s in range(segments):
            a, b = r * segments + s, r * segments + (s + 1) % segments
            indices += [a, a + segments, b, b, a + segments, b + segments]
    return positions, indices


def chain_weights(positions, joint_spacing, joints):
    """JOINTS_0 / WEIGHTS_0 (4 per vertex) of a chain with joint j at y = j * spacing: each vertex blends
    the two joints around it linearly (weights as 8-bit normalized values summing to exactly 255)."""
    joint_values, weight_values = [], []
    for i in range(0, len(positions), 3):
        t = min(max(positions[i + 1] / joint_spacing, 0.0), joints - 1.0)
        j0 = min(int(math.floor(t)), joints - 2)
        w1 = int(round(255 * (t - j0)))
        # A joint with weight 0 is stored as 0 (the validator warns about unused non-zero joints).
        joint_values += [j0 if w1 < 255 else 0, j0 + 1 if w1 > 0 else 0, 0, 0]
        weight_values += [255 - w1, w1, 0, 0]
    return joint_values, weight_values


def skinned_attributes(g, positions, joint_spacing, joints):
    """POSITION, JOINTS_0 and WEIGHTS_0 accessors (in that order) of a tube skinned by chain_weights."""
    joint_values, weight_values = chain_weights(positions, joint_spacing, joints)
    return {"POSITION": g.floats(positions, "VEC3", 3, target=ARRAY_BUFFER, bounds=True),
            "JOINTS_0": g.ints(joint_values, UBYTE, "VEC4", 4, target=ARRAY_BUFFER),
            "WEIGHTS_0": g.ints(weight_values, UBYTE, "VEC4", 4, target=ARRAY_BUFFER, normalized=True)}


def inverse_translation(y):
    """Column-major 4x4 inverse bind matrix of a joint bound at (0, y, 0)."""
    return [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, -y, 0, 1]


def add_chain(g, joints, spacing, name):
    """Joint nodes j = 0 .. joints-1, each the child of the previous one, (0, spacing, 0) apart; returns them."""
    first = len(g.doc.get("nodes", []))
    nodes = []
    for j in range(joints):
        node = {"name": "%s%d" % (name, j)}
        if j > 0:
            node["translation"] = [0, spacing, 0]
        if j + 1 < joints:
            node["children"] = [first + j + 1]
        nodes.append(g.add("nodes", node))
    return nodes


def rotation_channel(g, animation, node, times_accessor, quats):
    sampler = {"input": times_accessor, "output": g.floats([c for q in quats for c in q], "VEC4", 4)}
    animation["samplers"].append(sampler)
    animation["channels"].append({"sampler": len(animation["samplers"]) - 1,
                                  "target": {"node": node, "path": "rotation"}})


def time_accessor(g, times):
    return g.floats(times, "SCALAR", 1, bounds=True)


# ---------------------------------------------------------------------------------------------
# skinned_chain.glb: a skinned tube with 8 joints and two clips with different key times
# ---------------------------------------------------------------------------------------------

def skinned_chain():
    g = Gltf("an 8-joint skinned tube, clips 'bend' (9 uniform keys) and 'wave' (5 uneven keys)")
    joints, spacing = 8, 0.5
    positions, indices = tube(15, 8, 0.0, spacing * (joints - 1))
    attributes = skinned_attributes(g, positions, spacing, joints)
    g.add("meshes", {"name": "tube", "primitives": [
        {"attributes": attributes, "indices": g.ints(indices, USHORT, "SCALAR", 1, target=ELEMENT_ARRAY_BUFFER)}]})
    chain = add_chain(g, joints, spacing, "joint")
    body = g.add("nodes", {"name": "tube", "mesh": 0, "skin": 0})
    ibm = g.floats([v for j in range(joints) for v in inverse_translation(spacing * j)], "MAT4", 16)
    g.add("skins", {"name": "chain", "joints": chain, "skeleton": chain[0], "inverseBindMatrices": ibm})
    g.add("scenes", {"nodes": [chain[0], body]})
    g.doc["scene"] = 0

    # 'bend': every joint above the root bends about z, a wave along the chain.
    bend_times = [0.25 * k for k in range(9)]
    bend = {"name": "bend", "samplers": [], "channels": []}
    t_bend = time_accessor(g, bend_times)
    for j in range(1, joints):
        quats = [quat_axis_angle([0, 0, 1], 0.25 * math.sin(2 * math.pi * t / 2.0 - 0.6 * j)) for t in bend_times]
        rotation_channel(g, bend, chain[j], t_bend, quats)
    # 'wave': uneven keys; the upper half swings about x, the root turns about y.
    wave_times = [0.0, 0.2, 0.5, 0.9, 1.4]
    wave = {"name": "wave", "samplers": [], "channels": []}
    t_wave = time_accessor(g, wave_times)
    rotation_channel(g, wave, chain[0], t_wave, [quat_axis_angle([0, 1, 0], 0.8 * t) for t in wave_times])
    for j in range(4, joints):
        quats = [quat_axis_angle([1, 0, 0], 0.3 * math.sin(3.0 * t + j)) for t in wave_times]
        rotation_channel(g, wave, chain[j], t_wave, quats)
    g.doc["animations"] = [bend, wave]
    g.write_glb("skinned_chain.glb")


# ---------------------------------------------------------------------------------------------
# skinned_morph.gltf: one mesh both skinned (2 joints) and morphed (2 targets), in one clip whose
# rotation and weight samplers have different key times
# ---------------------------------------------------------------------------------------------

def skinned_morph():
    g = Gltf("a tube skinned to 2 joints with 2 morph targets (bulge, lean); rotation keys 0 0.5 1 1.5, "
             "weight keys 0 0.75 1.5")
    positions, indices = tube(9, 8, 0.0, 2.0)
    bulge, lean = [], []
    for i in range(0, len(positions), 3):
        x, y, z = positions[i:i + 3]
        s = 0.5 * math.sin(math.pi * y / 2.0)  # most in the middle, none at the ends
        bulge += [x * s, 0.0, z * s]
        lean += [0.0, 0.0, 0.05 * y * y]
    attributes = skinned_attributes(g, positions, 2.0, 2)
    targets = [{"POSITION": g.floats(bulge, "VEC3", 3, target=ARRAY_BUFFER, bounds=True)},
               {"POSITION": g.floats(lean, "VEC3", 3, target=ARRAY_BUFFER, bounds=True)}]
    g.add("meshes", {"name": "flexer", "weights": [0, 0], "extras": {"targetNames": ["bulge", "lean"]},
                     "primitives": [{"attributes": attributes, "targets": targets,
                                     "indices": g.ints(indices, USHORT, "SCALAR", 1, target=ELEMENT_ARRAY_BUFFER)}]})
    chain = add_chain(g, 2, 2.0, "bone")
    body = g.add("nodes", {"name": "flexer", "mesh": 0, "skin": 0})
    ibm = g.floats(inverse_translation(0.0) + inverse_translation(2.0), "MAT4", 16)
    g.add("skins", {"name": "flex", "joints": chain, "inverseBindMatrices": ibm})
    g.add("scenes", {"nodes": [chain[0], body]})
    g.doc["scene"] = 0
    flex = {"name": "flex", "samplers": [], "channels": []}
    rotation_times = [0.0, 0.5, 1.0, 1.5]
    rotation_channel(g, flex, chain[1], time_accessor(g, rotation_times),
                     [quat_axis_angle([0, 0, 1], a) for a in (0.0, 0.5, 0.0, -0.5)])
    weight_times = [0.0, 0.75, 1.5]
    flex["samplers"].append({"input": time_accessor(g, weight_times),
                             "output": g.floats([0, 0, 1, 0, 0.5, 1], "SCALAR", 1)})
    flex["channels"].append({"sampler": 1, "target": {"node": body, "path": "weights"}})
    g.doc["animations"] = [flex]
    g.write_gltf("skinned_morph.gltf", [("skinned_morph.bin", "skinned_morph.bin")])


# ---------------------------------------------------------------------------------------------
# multi_clip.glb: a morph-target tube with three clips: uniform keys, keys that start late, and STEP keys
# ---------------------------------------------------------------------------------------------

def multi_clip(name="multi_clip.glb", nodeless_late=False):
    """nodeless_late: clip 'late' has only a channel without a target node (valid glTF: nothing to animate),
    so the output leaves it out and 'snap' moves up to animation 1."""
    g = Gltf("a morph-target tube (2 targets) with clips 'swing' (11 keys 0..1), 'late' (keys 1 1.25 2) "
             "and 'snap' (STEP, keys 0 0.4)" + ("; 'late' targets no node" if nodeless_late else ""))
    positions, indices = tube(11, 8, 0.0, 2.0)
    sway, curl = [], []
    for i in range(0, len(positions), 3):
        y = positions[i + 1]
        sway += [0.1 * y * y, 0.0, 0.0]             # bends towards +x, more at the top
        curl += [0.0, -0.02 * y * y, 0.08 * y * y * y / 4]  # bends towards +z
    attributes = {"POSITION": g.floats(positions, "VEC3", 3, target=ARRAY_BUFFER, bounds=True)}
    targets = [{"POSITION": g.floats(sway, "VEC3", 3, target=ARRAY_BUFFER, bounds=True)},
               {"POSITION": g.floats(curl, "VEC3", 3, target=ARRAY_BUFFER, bounds=True)}]
    g.add("meshes", {"name": "stalk", "weights": [0, 0], "primitives": [
        {"attributes": attributes, "targets": targets,
         "indices": g.ints(indices, USHORT, "SCALAR", 1, target=ELEMENT_ARRAY_BUFFER)}]})
    g.add("nodes", {"name": "stalk", "mesh": 0})
    g.add("scenes", {"nodes": [0]})
    g.doc["scene"] = 0
    clips = [("swing", [0.1 * k for k in range(11)], "LINEAR",
              lambda t: [math.sin(math.pi * t), 0.5 * (1 - math.cos(2 * math.pi * t))]),
             ("late", [1.0, 1.25, 2.0], "LINEAR", lambda t: [0.0, t - 1.0]),
             ("snap", [0.0, 0.4], "STEP", lambda t: [1.0 - 2.5 * t, 2.5 * t])]
    g.doc["animations"] = []
    for clip, times, interpolation, weights in clips:
        output = g.floats([w for t in times for w in weights(t)], "SCALAR", 1)
        target = {"path": "weights"} if nodeless_late and clip == "late" else {"node": 0, "path": "weights"}
        g.doc["animations"].append({
            "name": clip,
            "samplers": [{"input": time_accessor(g, times), "output": output, "interpolation": interpolation}],
            "channels": [{"sampler": 0, "target": target}]})
    g.write_glb(name)


# ---------------------------------------------------------------------------------------------
# shared_skeleton.glb: one skin of 4 joints drives a mesh of two primitives and a second mesh
# ---------------------------------------------------------------------------------------------

def shared_skeleton():
    g = Gltf("one 4-joint skin shared by mesh 'body' (primitives 'lower' and 'upper') and mesh 'cap'")
    joints, spacing = 4, 1.0
    g.doc["materials"] = [{"name": "red", "pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.1, 0.1, 1]}},
                          {"name": "blue", "pbrMetallicRoughness": {"baseColorFactor": [0.1, 0.1, 0.8, 1]}}]

    def skinned_primitive(rings, y0, y1, radius, material):
        positions, indices = tube(rings, 8, y0, y1, radius)
        return {"attributes": skinned_attributes(g, positions, spacing, joints),
                "indices": g.ints(indices, USHORT, "SCALAR", 1, target=ELEMENT_ARRAY_BUFFER),
                "material": material}

    g.add("meshes", {"name": "body", "primitives": [skinned_primitive(7, 0.0, 1.5, 0.2, 0),
                                                    skinned_primitive(7, 1.5, 2.9, 0.18, 1)]})
    g.add("meshes", {"name": "cap", "primitives": [skinned_primitive(3, 2.9, 3.0, 0.25, 1)]})
    chain = add_chain(g, joints, spacing, "spine")
    body = g.add("nodes", {"name": "body", "mesh": 0, "skin": 0})
    cap = g.add("nodes", {"name": "cap", "mesh": 1, "skin": 0})
    ibm = g.floats([v for j in range(joints) for v in inverse_translation(spacing * j)], "MAT4", 16)
    g.add("skins", {"name": "spine", "joints": chain, "inverseBindMatrices": ibm})
    g.add("scenes", {"nodes": [chain[0], body, cap]})
    g.doc["scene"] = 0
    sway = {"name": "sway", "samplers": [], "channels": []}
    times = [0.2 * k for k in range(6)]
    t = time_accessor(g, times)
    for j in range(1, joints):
        rotation_channel(g, sway, chain[j], t,
                         [quat_axis_angle([1, 0, 0], 0.3 * math.sin(math.pi * s + j)) for s in times])
    g.doc["animations"] = [sway]
    g.write_glb("shared_skeleton.glb")


# ---------------------------------------------------------------------------------------------
# containers/: one animation (morph weights and node rotation) as GLB, as .gltf with two external .bin
# files (one in a subfolder, one with a percent-encoded name) and as .gltf with data: URIs
# ---------------------------------------------------------------------------------------------

def wave(split_buffers):
    g = Gltf("the same morph-target and node-rotation animation in three containers")
    geometry, keys = 0, (1 if split_buffers else 0)
    positions, indices = tube(9, 8, 0.0, 1.6)
    lift = []
    for i in range(0, len(positions), 3):
        x, y, z = positions[i:i + 3]
        lift += [0.0, 0.3 * x, 0.1 * y]
    attributes = {"POSITION": g.floats(positions, "VEC3", 3, geometry, ARRAY_BUFFER, bounds=True)}
    targets = [{"POSITION": g.floats(lift, "VEC3", 3, geometry, ARRAY_BUFFER, bounds=True)}]
    g.add("meshes", {"name": "wave", "weights": [0], "primitives": [
        {"attributes": attributes, "targets": targets,
         "indices": g.ints(indices, USHORT, "SCALAR", 1, geometry, ELEMENT_ARRAY_BUFFER)}]})
    g.add("nodes", {"name": "wave", "mesh": 0, "translation": [0.5, 0, 0]})
    g.add("scenes", {"nodes": [0]})
    g.doc["scene"] = 0
    times = [0.0, 0.3, 0.6, 0.9, 1.2]
    t = g.floats(times, "SCALAR", 1, keys, bounds=True)
    rotations = g.floats([c for s in times for c in quat_axis_angle([0, 0, 1], 0.4 * math.sin(4 * s))],
                         "VEC4", 4, keys)
    weights = g.floats([0.5 - 0.5 * math.cos(4 * s) for s in times], "SCALAR", 1, keys)
    g.doc["animations"] = [{"name": "wave",
                            "samplers": [{"input": t, "output": rotations}, {"input": t, "output": weights}],
                            "channels": [{"sampler": 0, "target": {"node": 0, "path": "rotation"}},
                                         {"sampler": 1, "target": {"node": 0, "path": "weights"}}]}]
    return g


def containers():
    wave(False).write_glb("containers/wave.glb")
    wave(True).write_gltf("containers/wave.gltf", [("wave-geometry.bin", "containers/wave-geometry.bin"),
                                                   ("buffers/wave%5Fkeys.bin", "containers/buffers/wave_keys.bin")])
    wave(True).write_gltf("containers/wave-embedded.gltf")


# ---------------------------------------------------------------------------------------------
# passthrough.gltf: one moving mesh and three that an animation targets or could target without moving
# them; static_only.gltf: the animation moves only an empty node
# ---------------------------------------------------------------------------------------------

def passthrough(static_only):
    g = Gltf("static_only: one mesh, an animation of an empty node" if static_only else
             "'moving' is morphed; 'still_morph' (weights stay 0), 'still_node' (translation key = its "
             "translation) and 'static' (no channel) are not moved; 'empty' (no mesh) is animated")
    positions, indices = tube(5, 6, 0.0, 1.0)
    position = g.floats(positions, "VEC3", 3, target=ARRAY_BUFFER, bounds=True)
    index = g.ints(indices, USHORT, "SCALAR", 1, target=ELEMENT_ARRAY_BUFFER)
    g.add("meshes", {"name": "box", "primitives": [{"attributes": {"POSITION": position}, "indices": index}]})
    times = [0.0, 0.5, 1.0]
    t = time_accessor(g, times)
    animation = {"name": "go", "samplers": [], "channels": []}

    def channel(node, path, values, type_, comps):
        animation["samplers"].append({"input": t, "output": g.floats(values, type_, comps)})
        animation["channels"].append({"sampler": len(animation["samplers"]) - 1,
                                      "target": {"node": node, "path": path}})

    if static_only:
        g.add("nodes", {"name": "static", "mesh": 0})
        g.add("nodes", {"name": "empty"})
        channel(1, "translation", [0, 0, 0, 0, 1, 0, 0, 2, 0], "VEC3", 3)
        g.add("scenes", {"nodes": [0, 1]})
    else:
        push = g.floats([v for i in range(0, len(positions), 3) for v in (0.2 * positions[i + 1], 0.0, 0.0)], "VEC3",
                        3, target=ARRAY_BUFFER, bounds=True)
        g.add("meshes", {"name": "pushed", "weights": [0], "primitives": [
            {"attributes": {"POSITION": position}, "indices": index, "targets": [{"POSITION": push}]}]})
        g.add("nodes", {"name": "moving", "mesh": 1})
        g.add("nodes", {"name": "still_morph", "mesh": 1, "translation": [1, 0, 0]})
        g.add("nodes", {"name": "still_node", "mesh": 0, "translation": [2, 0, 0]})
        g.add("nodes", {"name": "static", "mesh": 0, "translation": [3, 0, 0]})
        g.add("nodes", {"name": "empty", "translation": [0, 2, 0]})
        channel(0, "weights", [0.0, 1.0, 0.5], "SCALAR", 1)
        channel(1, "weights", [0.0, 0.0, 0.0], "SCALAR", 1)
        channel(2, "translation", [2, 0, 0] * 3, "VEC3", 3)
        channel(4, "translation", [0, 2, 0, 0, 3, 0, 0, 2, 0], "VEC3", 3)
        g.add("scenes", {"nodes": [0, 1, 2, 3, 4]})
    g.doc["scene"] = 0
    g.doc["animations"] = [animation]
    g.write_gltf("static_only.gltf" if static_only else "passthrough.gltf")

# ---------------------------------------------------------------------------------------------
# sparse_keys.glb: one large motion between two keys, where interpolated joints part from the morph blend
# ---------------------------------------------------------------------------------------------

def sparse_keys():
    g = Gltf("a morph-target tube whose one target (the tube bent by 90 degrees about z, its UVs shifted) is "
             "ramped from 0 to 1 by two keys, 0 and 1 s; an infinite perspective camera (no zfar)")
    positions, indices = tube(9, 8, 0.0, 1.6)
    bend = []
    for i in range(0, len(positions), 3):
        x, y, z = positions[i:i + 3]
        angle = 0.5 * math.pi * y / 1.6  # the tube bends into a quarter circle of radius 1.6 / (pi / 2)
        radius = 1.6 / (0.5 * math.pi)
        bent = [radius - (radius - x) * math.cos(angle), (radius - x) * math.sin(angle), z]
        bend += [f32(bent[0]) - f32(x), f32(bent[1]) - f32(y), 0.0]
    uv = [c for i in range(0, len(positions), 3) for c in (0.5, positions[i + 1] / 1.6)]
    attributes = {"POSITION": g.floats(positions, "VEC3", 3, target=ARRAY_BUFFER, bounds=True),
                  "TEXCOORD_0": g.floats(uv, "VEC2", 2, target=ARRAY_BUFFER)}
    targets = [{"POSITION": g.floats(bend, "VEC3", 3, target=ARRAY_BUFFER, bounds=True),
                "TEXCOORD_0": g.floats([0.25, 0.0] * (len(positions) // 3), "VEC2", 2, target=ARRAY_BUFFER)}]
    g.add("meshes", {"name": "stalk", "weights": [0], "primitives": [
        {"attributes": attributes, "targets": targets,
         "indices": g.ints(indices, USHORT, "SCALAR", 1, target=ELEMENT_ARRAY_BUFFER)}]})
    g.add("nodes", {"name": "stalk", "mesh": 0})
    g.doc["cameras"] = [{"type": "perspective", "perspective": {"yfov": 0.8, "znear": 0.05}}]
    g.add("nodes", {"name": "camera", "camera": 0, "translation": [0.5, 0.8, 4.0]})
    g.add("scenes", {"nodes": [0, 1]})
    g.doc["scene"] = 0
    g.doc["animations"] = [{"name": "bend",
                            "samplers": [{"input": time_accessor(g, [0.0, 1.0]), "output": g.floats([0.0, 1.0], "SCALAR", 1)}],
                            "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}]}]
    g.write_glb("sparse_keys.glb")


def add_two_target_tube(g, sway, curl, weights):
    """Mesh 0, 'stalk': a 9 x 8 tube of height 2 with two targets, a sway in x (sway * y^2) and a curl in y and z
    (curl[0] * y^2, curl[1] * y^3), and default weights `weights`."""
    positions, indices = tube(9, 8, 0.0, 2.0)
    sway_target, curl_target = [], []
    for i in range(0, len(positions), 3):
        y = positions[i + 1]
        sway_target += [sway * y * y, 0.0, 0.0]
        curl_target += [0.0, curl[0] * y * y, curl[1] * y * y * y]
    attributes = {"POSITION": g.floats(positions, "VEC3", 3, target=ARRAY_BUFFER, bounds=True)}
    targets = [{"POSITION": g.floats(sway_target, "VEC3", 3, target=ARRAY_BUFFER, bounds=True)},
               {"POSITION": g.floats(curl_target, "VEC3", 3, target=ARRAY_BUFFER, bounds=True)}]
    g.add("meshes", {"name": "stalk", "weights": weights, "primitives": [
        {"attributes": attributes, "targets": targets,
         "indices": g.ints(indices, USHORT, "SCALAR", 1, target=ELEMENT_ARRAY_BUFFER)}]})


# ---------------------------------------------------------------------------------------------
# shared_mesh.glb: one morph-target mesh shown by two nodes, each with its own weights channel
# ---------------------------------------------------------------------------------------------

def shared_mesh():
    g = Gltf("one morph-target mesh (2 targets) shown by nodes 'left' and 'right', each morphed by its own channel")
    add_two_target_tube(g, 0.1, (-0.02, 0.02), [0, 0])
    g.add("nodes", {"name": "left", "mesh": 0})
    g.add("nodes", {"name": "right", "mesh": 0, "translation": [1.5, 0, 0]})
    g.add("scenes", {"nodes": [0, 1]})
    g.doc["scene"] = 0
    times = [0.25 * k for k in range(5)]
    t = time_accessor(g, times)
    outputs = [g.floats([w for s in times for w in (math.sin(math.pi * s), 0.0)], "SCALAR", 1),
               g.floats([w for s in times for w in (0.0, s)], "SCALAR", 1)]
    g.doc["animations"] = [{"name": "sway",
                            "samplers": [{"input": t, "output": outputs[0]}, {"input": t, "output": outputs[1]}],
                            "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}},
                                         {"sampler": 1, "target": {"node": 1, "path": "weights"}}]}]
    g.write_glb("shared_mesh.glb")


# ---------------------------------------------------------------------------------------------
# mirrored.glb: a morph-target mesh whose node mirrors it (scale -1 in x), so engines reverse its winding
# ---------------------------------------------------------------------------------------------

def add_one_target_tube(g):
    """Mesh 'stalk': a 9 x 8 tube along +y with one target that bends it in x (0.1 y^2), default weight 0."""
    positions, indices = tube(9, 8, 0.0, 2.0)
    sway = [v for i in range(0, len(positions), 3) for v in (0.1 * positions[i + 1] ** 2, 0.0, 0.0)]
    attributes = {"POSITION": g.floats(positions, "VEC3", 3, target=ARRAY_BUFFER, bounds=True)}
    targets = [{"POSITION": g.floats(sway, "VEC3", 3, target=ARRAY_BUFFER, bounds=True)}]
    g.add("meshes", {"name": "stalk", "weights": [0], "primitives": [
        {"attributes": attributes, "targets": targets,
         "indices": g.ints(indices, USHORT, "SCALAR", 1, target=ELEMENT_ARRAY_BUFFER)}]})


def mirrored(name="mirrored.glb", scale=(-1, 1, 1)):
    """flattened.glb: scale (1, 0, 1), a singular node transform (valid glTF): the mesh is flat in the world."""
    g = Gltf("a morph-target tube on a node with scale (-1, 1, 1): a mirror, which reverses the winding order"
             if name == "mirrored.glb" else "a morph-target tube on a node with scale (1, 0, 1): flattened")
    add_one_target_tube(g)
    g.add("nodes", {"name": name[:-4], "mesh": 0, "translation": [0.5, 0, 0], "scale": list(scale)})
    g.add("scenes", {"nodes": [0]})
    g.doc["scene"] = 0
    times = [0.0, 0.5, 1.0]
    g.doc["animations"] = [{"name": "sway",
                            "samplers": [{"input": time_accessor(g, times),
                                          "output": g.floats([0.0, 1.0, 0.0], "SCALAR", 1)}],
                            "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}]}]
    g.write_glb(name)


def instanced():
    g = Gltf("a morph-target tube shown by node 'single' and by node 'grove', which draws it three times "
             "(EXT_mesh_gpu_instancing); clip 'sway' (keys 0 0.5 1) morphs both")
    add_one_target_tube(g)
    offsets = g.floats([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 2.0, 0.0, 0.0], "VEC3", 3)
    g.add("nodes", {"name": "single", "mesh": 0, "translation": [-1.5, 0, 0]})
    g.add("nodes", {"name": "grove", "mesh": 0,
                    "extensions": {"EXT_mesh_gpu_instancing": {"attributes": {"TRANSLATION": offsets}}}})
    g.add("scenes", {"nodes": [0, 1]})
    g.doc["scene"] = 0
    g.doc["extensionsUsed"] = ["EXT_mesh_gpu_instancing"]
    times = time_accessor(g, [0.0, 0.5, 1.0])
    g.doc["animations"] = [{"name": "sway",
                            "samplers": [{"input": times, "output": g.floats([0.0, 1.0, 0.0], "SCALAR", 1)},
                                         {"input": times, "output": g.floats([0.0, 0.5, 1.0], "SCALAR", 1)}],
                            "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}},
                                         {"sampler": 1, "target": {"node": 1, "path": "weights"}}]}]
    g.write_glb("instanced.glb")


def points_lines():
    """Node 'cloud': a POINTS primitive (the tube's vertices) with one target; node 'tufted': a tube of triangles
    and a LINES primitive (its 8 vertical seams), each with one target. Clip 'sway' (keys 0 0.5 1) morphs both."""
    g = Gltf("node 'cloud' draws a morphed point cloud, node 'tufted' a morphed tube (triangles) with morphed "
             "lines; clip 'sway' (keys 0 0.5 1)")
    positions, indices = tube(9, 8, 0.0, 2.0)
    sway = [v for i in range(0, len(positions), 3) for v in (0.1 * positions[i + 1] ** 2, 0.0, 0.0)]

    def attributes():
        return ({"POSITION": g.floats(positions, "VEC3", 3, target=ARRAY_BUFFER, bounds=True)},
                [{"POSITION": g.floats(sway, "VEC3", 3, target=ARRAY_BUFFER, bounds=True)}])
    cloud, cloud_targets = attributes()
    g.add("meshes", {"name": "cloud", "weights": [0], "primitives": [
        {"attributes": cloud, "targets": cloud_targets, "mode": 0}]})
    skin, skin_targets = attributes()
    hair, hair_targets = attributes()
    seams = [v for s in range(8) for r in range(8) for v in (r * 8 + s, (r + 1) * 8 + s)]
    g.add("meshes", {"name": "tufted", "weights": [0], "primitives": [
        {"attributes": skin, "targets": skin_targets,
         "indices": g.ints(indices, USHORT, "SCALAR", 1, target=ELEMENT_ARRAY_BUFFER)},
        {"attributes": hair, "targets": hair_targets, "mode": 1,
         "indices": g.ints(seams, USHORT, "SCALAR", 1, target=ELEMENT_ARRAY_BUFFER)}]})
    g.add("nodes", {"name": "cloud", "mesh": 0, "translation": [-1, 0, 0]})
    g.add("nodes", {"name": "tufted", "mesh": 1, "translation": [1, 0, 0]})
    g.add("scenes", {"nodes": [0, 1]})
    g.doc["scene"] = 0
    times = time_accessor(g, [0.0, 0.5, 1.0])
    weights = g.floats([0.0, 1.0, 0.0], "SCALAR", 1)
    g.doc["animations"] = [{"name": "sway",
                            "samplers": [{"input": times, "output": weights}],
                            "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}},
                                         {"sampler": 0, "target": {"node": 1, "path": "weights"}}]}]
    g.write_glb("points_lines.glb")


def static_obj():
    """Three identical OBJ frames of a tube: an OBJ sequence in which nothing moves."""
    positions, indices = tube(3, 6, 0.0, 1.0)
    lines = ["v %.6g %.6g %.6g" % tuple(positions[i:i + 3]) for i in range(0, len(positions), 3)]
    lines += ["f %d %d %d" % (indices[i] + 1, indices[i + 1] + 1, indices[i + 2] + 1) for i in range(0, len(indices), 3)]
    for frame in range(3):
        write(os.path.join("static_obj", "frame-%d.obj" % frame), ("\n".join(lines) + "\n").encode())


# ---------------------------------------------------------------------------------------------
# default_weights.glb: a morph-target mesh whose default weights are not zero, and a clip that leaves it alone
# ---------------------------------------------------------------------------------------------

def default_weights():
    g = Gltf("a morph-target tube (2 targets) with mesh.weights [0.6, 0.3]: clip 'grow' ramps both weights from 0 "
             "to their defaults; clip 'bob' moves only node 'lamp', so there (and without animation) the tube shows "
             "its default blend")
    add_two_target_tube(g, 0.3, (-0.05, 0.08), [0.6, 0.3])
    g.add("nodes", {"name": "stalk", "mesh": 0})
    g.add("nodes", {"name": "lamp", "translation": [1, 2, 0]})
    g.add("scenes", {"nodes": [0, 1]})
    g.doc["scene"] = 0
    times = [0.25 * k for k in range(5)]
    grow = g.floats([w for s in times for w in (0.6 * s, 0.3 * s)], "SCALAR", 1)
    bob = g.floats([c for s in times for c in (1.0, 2.0 + 0.5 * math.sin(math.pi * s), 0.0)], "VEC3", 3)
    g.doc["animations"] = [
        {"name": "grow", "samplers": [{"input": time_accessor(g, times), "output": grow}],
         "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}]},
        {"name": "bob", "samplers": [{"input": time_accessor(g, times), "output": bob}],
         "channels": [{"sampler": 0, "target": {"node": 1, "path": "translation"}}]}]
    g.write_glb("default_weights.glb")


# ---------------------------------------------------------------------------------------------
# step_mix.glb: a STEP weights channel and a LINEAR rotation channel moving one mesh in one clip
# ---------------------------------------------------------------------------------------------

def step_mix():
    g = Gltf("a morph-target tube (2 targets) whose clip 'hop' has STEP weights (keys 0.2 0.7 1.1) and a LINEAR "
             "rotation of its node about z (keys 0 0.1 .. 1): the weights jump at their keys while the node turns")
    add_two_target_tube(g, 0.4, (-0.1, 0.1), [0, 0])
    g.add("nodes", {"name": "stalk", "mesh": 0})
    g.add("scenes", {"nodes": [0]})
    g.doc["scene"] = 0
    step_times = [0.2, 0.7, 1.1]
    turn_times = [0.1 * k for k in range(11)]
    weights = g.floats([0.0, 0.0, 1.0, 0.5, 0.3, 1.0], "SCALAR", 1)
    turn = g.floats([c for t in turn_times for c in quat_axis_angle([0, 0, 1], 0.8 * t)], "VEC4", 4)
    g.doc["animations"] = [
        {"name": "hop",
         "samplers": [{"input": time_accessor(g, step_times), "output": weights, "interpolation": "STEP"},
                      {"input": time_accessor(g, turn_times), "output": turn}],
         "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}},
                      {"sampler": 1, "target": {"node": 0, "path": "rotation"}}]}]
    g.write_glb("step_mix.glb")


# ---------------------------------------------------------------------------------------------
# node_weights.glb: node.weights use a morph target that no clip animates
# ---------------------------------------------------------------------------------------------

def node_weights():
    g = Gltf("a morph-target tube (2 targets, mesh.weights [0, 0]) on node 'stalk' with node.weights [0, 0.8]: "
             "clip 'sway' animates only the first target, so the pose shown without animation is in no key")
    add_two_target_tube(g, 0.3, (-0.1, 0.15), [0, 0])
    g.add("nodes", {"name": "stalk", "mesh": 0, "weights": [0, 0.8]})
    g.add("scenes", {"nodes": [0]})
    g.doc["scene"] = 0
    times = [0.25 * k for k in range(5)]
    sway = g.floats([w for t in times for w in (math.sin(math.pi * t), 0.0)], "SCALAR", 1)
    g.doc["animations"] = [{"name": "sway", "samplers": [{"input": time_accessor(g, times), "output": sway}],
                            "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}]}]
    g.write_glb("node_weights.glb")


# ---------------------------------------------------------------------------------------------
# armature.glb: a skinned tube whose joints hang below a turned, scaled node, without inverse bind matrices
# ---------------------------------------------------------------------------------------------

def armature():
    g = Gltf("a tube skinned to a 3-joint chain below node 'armature' (turned 0.7 rad about x, scale 1.3), skin "
             "without inverseBindMatrices (identity): clip 'bend' turns the joints, clip 'turn' only the armature")
    positions, indices = tube(9, 8, 0.0, 2.0)
    attributes = skinned_attributes(g, positions, 1.0, 3)
    g.add("meshes", {"name": "tube", "primitives": [
        {"attributes": attributes, "indices": g.ints(indices, USHORT, "SCALAR", 1, target=ELEMENT_ARRAY_BUFFER)}]})
    chain = add_chain(g, 3, 1.0, "joint")
    rig = g.add("nodes", {"name": "armature", "children": [chain[0]], "translation": [1, 0.5, 0],
                          "rotation": quat_axis_angle([1, 0, 0], 0.7), "scale": [1.3, 1.3, 1.3]})
    body = g.add("nodes", {"name": "tube", "mesh": 0, "skin": 0})
    g.add("skins", {"name": "chain", "joints": chain})
    g.add("scenes", {"nodes": [rig, body]})
    g.doc["scene"] = 0
    times = [0.1 * k for k in range(11)]
    bend = {"name": "bend", "samplers": [], "channels": []}
    t_bend = time_accessor(g, times)
    for j in range(3):
        quats = [quat_axis_angle([0, 0, 1], 0.5 * math.sin(3 * t + j)) for t in times]
        rotation_channel(g, bend, chain[j], t_bend, quats)
    turn = {"name": "turn", "samplers": [], "channels": []}
    rotation_channel(g, turn, rig, time_accessor(g, times), [quat_axis_angle([0, 1, 0], t) for t in times])
    g.doc["animations"] = [bend, turn]
    g.write_glb("armature.glb")


# ---------------------------------------------------------------------------------------------
# animation_pointer.glb: KHR_animation_pointer channels (a material colour, a light's node) beside a morph
# ---------------------------------------------------------------------------------------------

def animation_pointer():
    g = Gltf("a morph-target tube; clip 'sway' morphs it (weights channel) and animates, by KHR_animation_pointer, "
             "its material's baseColorFactor and node 'lamp' (a point light); clip 'fade' animates only the tube's "
             "weights, by pointer")
    add_two_target_tube(g, 0.3, (-0.1, 0.15), [0, 0])
    g.doc["meshes"][0]["primitives"][0]["material"] = 0
    g.doc["materials"] = [{"name": "glow", "pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 1]}}]
    g.doc["extensions"] = {"KHR_lights_punctual": {"lights": [{"type": "point", "intensity": 2}]}}
    g.add("nodes", {"name": "stalk", "mesh": 0})
    g.add("nodes", {"name": "lamp", "translation": [0, 3, 0], "extensions": {"KHR_lights_punctual": {"light": 0}}})
    g.add("scenes", {"nodes": [0, 1]})
    g.doc["scene"] = 0
    g.doc["extensionsUsed"] = ["KHR_animation_pointer", "KHR_lights_punctual"]
    times = time_accessor(g, [0.0, 0.5, 1.0])

    def pointer(sampler, path):
        return {"sampler": sampler, "target": {"path": "pointer",
                                               "extensions": {"KHR_animation_pointer": {"pointer": path}}}}
    g.doc["animations"] = [
        {"name": "sway",
         "samplers": [{"input": times, "output": g.floats([0, 0, 1, 0.5, 0, 1], "SCALAR", 1)},
                      {"input": times, "output": g.floats([1, 1, 1, 1, 1, 0, 0, 1, 0, 0, 1, 1], "VEC4", 4)},
                      {"input": times, "output": g.floats([0, 3, 0, 1, 3, 0, 0, 3, 1], "VEC3", 3)}],
         "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}},
                      pointer(1, "/materials/0/pbrMetallicRoughness/baseColorFactor"),
                      pointer(2, "/nodes/1/translation")]},
        {"name": "fade",
         "samplers": [{"input": times, "output": g.floats([0, 0, 0.5, 0.5, 1, 0], "SCALAR", 1)}],
         "channels": [pointer(0, "/nodes/0/weights")]}]
    g.write_glb("animation_pointer.glb")


# ---------------------------------------------------------------------------------------------
# scale_channels.glb: two morph-target nodes with scale channels, one that stays positive and one that mirrors
# ---------------------------------------------------------------------------------------------

def scale_channels():
    g = Gltf("mesh 'stalk' (one target) on node 'stretched', whose scale channel stays positive, and on node "
             "'flipper', whose scale channel turns x from 1 to -1 (it mirrors midway); clip 'pulse' (keys 0 0.5 1) also "
             "morphs and turns both")
    add_one_target_tube(g)
    g.add("nodes", {"name": "stretched", "mesh": 0, "translation": [-1, 0, 0]})
    g.add("nodes", {"name": "flipper", "mesh": 0, "translation": [1, 0, 0]})
    g.add("scenes", {"nodes": [0, 1]})
    g.doc["scene"] = 0
    times = time_accessor(g, [0.0, 0.5, 1.0])
    turn = g.floats([c for a in (0.0, 0.3, 0.6) for c in quat_axis_angle([0, 0, 1], a)], "VEC4", 4)
    weights = g.floats([0.0, 1.0, 0.0], "SCALAR", 1)
    samplers = [{"input": times, "output": weights}, {"input": times, "output": turn},
                {"input": times, "output": g.floats([1, 1, 1, 1.3, 0.8, 1.1, 0.9, 1.2, 1], "VEC3", 3)},
                {"input": times, "output": g.floats([1, 1, 1, 0.2, 1, 1, -1, 1, 1], "VEC3", 3)}]
    channels = []
    for node, scale in ((0, 2), (1, 3)):
        channels += [{"sampler": 0, "target": {"node": node, "path": "weights"}},
                     {"sampler": 1, "target": {"node": node, "path": "rotation"}},
                     {"sampler": scale, "target": {"node": node, "path": "scale"}}]
    g.doc["animations"] = [{"name": "pulse", "samplers": samplers, "channels": channels}]
    g.write_glb("scale_channels.glb")


if __name__ == "__main__":
    skinned_chain()
    skinned_morph()
    multi_clip()
    multi_clip("nodeless_clip.glb", nodeless_late=True)
    shared_skeleton()
    containers()
    passthrough(False)
    passthrough(True)
    static_obj()
    sparse_keys()
    shared_mesh()
    mirrored()
    mirrored("flattened.glb", (1, 0, 1))
    instanced()
    points_lines()
    default_weights()
    armature()
    step_mix()
    node_weights()
    animation_pointer()
    scale_channels()
