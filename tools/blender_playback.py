# hyperskin: plays a glTF/GLB in Blender (Debian's `blender`, its bundled glTF importer) and writes what Blender
# shows, in glTF coordinates (y up). Two forms:
#
#   blender -b --factory-startup --python tools/blender_playback.py -- FILE.glb FOLDER
#   build/hyperskin report FOLDER FILE.glb --match-vertices
#
# writes each key time of the first animation as an OBJ frame, one file per key; the report then gives the
# distance between Blender's vertices and hyperskin's own evaluation of FILE.glb. OBJ folders are read at 30 fps, so
# the comparison holds for files whose key times are k / 30 s (every file made from the corpus or the samples);
# other key times are refused. Blender may reorder or split vertices (hence --match-vertices); all mesh objects of
# the scene are written into each frame, in name order.
#
#   blender -b --factory-startup --python tools/blender_playback.py -- FILE.glb OUT.bin [--rate R]
#
# writes every clip at its key times (with --rate R also at every i / R s from its first key to its last) in the
# binary format of tests/support/three_playback.mjs (its header), which tests/support/compare_playback.mjs compares
# with three.js's and hyperskin's playback of the same file (tests/engine/agreement_tests.cmake). Per glTF node and
# primitive one mesh, its vertices in the file's order and count: the importer keeps, per primitive in order, the
# vertices its indices use in increasing index order (no merging of vertices by default), which gives the pairing;
# a vertex no index uses is not in Blender's mesh and is written as NaN. Normals are written as zero (Blender
# shows its own). Per clip: the importer makes one action per object and animation (NLA tracks named by
# the animation) with glTF time t at frame t * fps; the clip's actions are made active as the importer does for
# the first one, every other object without action, and every object, pose bone and shape key first returns to
# its imported value (so that nodes this clip does not animate are at their loaded pose, as in three.js), then
# scene.frame_set(frame, subframe) at each time.
# Python standard library and Blender's bpy only. License: MIT, as the project.
import json
import math
import os
import struct
import sys

import bpy
import numpy


def read_gltf(path):
    """The JSON document of a .glb or .gltf and its buffers (bytes)."""
    with open(path, "rb") as f:
        data = f.read()
    buffers = []
    if data[:4] == b"glTF":
        length = struct.unpack_from("<I", data, 12)[0]
        doc = json.loads(data[20:20 + length])
        offset = 20 + length
        if offset + 8 <= len(data):
            bin_length = struct.unpack_from("<I", data, offset)[0]
            buffers.append(data[offset + 8:offset + 8 + bin_length])
    else:
        doc = json.loads(data)
        import base64
        import urllib.parse
        for b in doc.get("buffers", []):
            uri = b.get("uri", "")
            if uri.startswith("data:"):
                buffers.append(base64.b64decode(uri.split(",", 1)[1]))
            else:
                with open(os.path.join(os.path.dirname(path), urllib.parse.unquote(uri)), "rb") as f:
                    buffers.append(f.read())
    return doc, buffers


def read_accessor(doc, buffers, index):
    """An accessor's values as a numpy array of count x components (float32 FLOAT, integers as stored; no sparse)."""
    accessor = doc["accessors"][index]
    dtype = {5120: numpy.int8, 5121: numpy.uint8, 5122: numpy.int16, 5123: numpy.uint16, 5125: numpy.uint32,
             5126: numpy.float32}[accessor["componentType"]]
    components = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}[accessor["type"]]
    count = accessor["count"]
    if "sparse" in accessor or "bufferView" not in accessor:
        sys.exit("blender_playback.py: accessor %d is sparse or has no buffer view" % index)
    view = doc["bufferViews"][accessor["bufferView"]]
    start = view.get("byteOffset", 0) + accessor.get("byteOffset", 0)
    item = numpy.dtype(dtype).itemsize
    stride = view.get("byteStride", item * components)
    blob = buffers[view["buffer"]]
    rows = numpy.ndarray((count, components), dtype=dtype, buffer=blob, offset=start,
                         strides=(stride, item))
    return numpy.array(rows)


def clip_key_times(doc, buffers, animation):
    """Key times of an animation: the sorted union of the inputs of its channels that target a node."""
    times = set()
    for channel in animation["channels"]:
        if channel.get("target", {}).get("node") is None:
            continue
        sampler = animation["samplers"][channel["sampler"]]
        times.update(float(t) for t in read_accessor(doc, buffers, sampler["input"])[:, 0])
    return sorted(times)


def play_times(keys, rate):
    """The keys, with rate > 0 also every float32(i / rate) from the first key to the last, sorted; and whether each is
    a key (the float32 rounding of tests/support/three_playback.mjs, so that both play the same times)."""
    if rate <= 0 or not keys:
        return list(keys), [1] * len(keys)
    first, last = keys[0], keys[-1]
    every = set(keys)
    for i in range(int(math.floor(first * rate)) - 1, int(math.ceil(last * rate)) + 2):
        t = float(numpy.float32(i / rate))
        if first <= t <= last:
            every.add(t)
    keyset = set(keys)
    times = sorted(every)
    return times, [1 if t in keyset else 0 for t in times]


def key_times(path):
    """Key times of the first animation (the union over its channels), read from the file's JSON: where it has
    channels other than rotations, theirs only, since hyperskin's rotation channels also have keys between the clip's
    ones (where Blender's interpolation of rotations would part from three.js's, docs/algorithm.md)."""
    doc, buffers = read_gltf(path)
    animations = doc.get("animations", [])
    if not animations:
        sys.exit("blender_playback.py: %s has no animation" % path)
    channels = animations[0]["channels"]
    others = [c for c in channels if c.get("target", {}).get("path") != "rotation"]
    times = set()
    for channel in others or channels:
        sampler = animations[0]["samplers"][channel["sampler"]]
        times.update(float(t) for t in read_accessor(doc, buffers, sampler["input"])[:, 0])
    return sorted(times)


def fix_numpy_bool():
    # Debian 12's Blender 3.4 glTF importer still uses numpy.bool, which Debian's numpy 1.24 no longer has.
    if not hasattr(numpy, "bool") or numpy.bool is not bool:
        try:
            numpy.bool = bool
        except Exception:
            pass


def import_gltf(path):
    """Imports the file into an empty scene; returns the importer's glTF object (its vnodes map glTF nodes to
    Blender objects) and the imported values of every object, pose bone and shape key, taken before the importer
    adds the animations."""
    from io_scene_gltf2.blender.imp.gltf2_blender_scene import BlenderScene
    captured = {}
    create_animations = BlenderScene.create_animations

    def snapshot_then_create_animations(gltf):
        captured["gltf"] = gltf
        captured["rest"] = snapshot()
        create_animations(gltf)

    BlenderScene.create_animations = staticmethod(snapshot_then_create_animations)
    try:
        bpy.ops.wm.read_factory_settings(use_empty=True)
        bpy.ops.import_scene.gltf(filepath=os.path.abspath(path))
    finally:
        BlenderScene.create_animations = staticmethod(create_animations)
    if "gltf" not in captured:
        sys.exit("blender_playback.py: %s: the importer made no scene" % path)
    return captured["gltf"], captured["rest"]


TRANSFORM = ("location", "rotation_mode", "rotation_quaternion", "rotation_euler", "rotation_axis_angle", "scale")


def snapshot():
    """The transform properties of every object and pose bone and the value of every shape key, as they are now."""
    values = []
    for obj in bpy.data.objects:
        values.append((obj, {p: copy_value(getattr(obj, p)) for p in TRANSFORM}))
        if obj.pose:
            for bone in obj.pose.bones:
                values.append((bone, {p: copy_value(getattr(bone, p)) for p in TRANSFORM}))
    for key in bpy.data.shape_keys:
        for block in key.key_blocks:
            values.append((block, {"value": block.value}))
    return values


def copy_value(value):
    return value if isinstance(value, (str, float, int)) else tuple(value)


def restore(values):
    for target, properties in values:
        for name, value in properties.items():
            setattr(target, name, value)


def play_to_bin(path, out, rate):
    from io_scene_gltf2.blender.imp.gltf2_blender_animation import BlenderAnimation
    doc, buffers = read_gltf(path)
    gltf, rest = import_gltf(path)
    scene = bpy.context.scene
    fps = scene.render.fps  # the importer's: glTF time t is at frame t * scene.render.fps

    # glTF node -> Blender object showing its mesh.
    objects = {}
    for vnode in gltf.vnodes.values():
        if getattr(vnode, "mesh_node_idx", None) is not None and vnode.blender_object is not None:
            objects[vnode.mesh_node_idx] = vnode.blender_object

    # Per glTF node and primitive: (node, mesh, primitive, vertex count, object, Blender index of each used vertex).
    meshes = []
    for n, node in enumerate(doc.get("nodes", [])):
        if "mesh" not in node:
            continue
        obj = objects.get(n)
        base = 0
        for p, primitive in enumerate(doc["meshes"][node["mesh"]]["primitives"]):
            if "POSITION" not in primitive.get("attributes", {}):
                continue
            count = doc["accessors"][primitive["attributes"]["POSITION"]]["count"]
            if "indices" in primitive:
                used = numpy.unique(read_accessor(doc, buffers, primitive["indices"])[:, 0].astype(numpy.int64))
            else:
                used = numpy.arange(count)
            meshes.append((n, node["mesh"], p, count, obj, used, base))
            base += len(used)
        if obj is not None and obj.type == "MESH" and len(obj.data.vertices) != base:
            sys.exit("blender_playback.py: node %d: Blender's mesh has %d vertices, expected %d (the primitives' used "
                     "vertices)" % (n, len(obj.data.vertices), base))

    chunks = [struct.pack("<I", len(meshes))]
    for n, m, p, count, _, _, _ in meshes:
        chunks.append(struct.pack("<iiiI", n, m, p, count))
    animations = doc.get("animations", [])
    chunks.append(struct.pack("<I", len(animations)))
    flags = []
    for a, animation in enumerate(animations):
        times, is_key = play_times(clip_key_times(doc, buffers, animation), rate)
        flags.append(bytes(is_key))
        chunks.append(struct.pack("<I", len(times)))
        chunks.append(numpy.asarray(times, dtype="<f4").tobytes())
        restore(rest)
        BlenderAnimation.restore_animation(gltf, gltf.data.animations[a].track_name)
        for t in times:
            frame = t * fps
            whole = math.floor(frame)
            scene.frame_set(int(whole), subframe=frame - whole)
            depsgraph = bpy.context.evaluated_depsgraph_get()
            positions = {}  # object name -> world positions in glTF axes, Blender's vertex order
            for _, _, _, count, obj, used, base in meshes:
                if obj is None or obj.name in positions:
                    continue
                evaluated = obj.evaluated_get(depsgraph)
                mesh = evaluated.to_mesh()
                co = numpy.empty(3 * len(mesh.vertices), dtype=numpy.float64)
                mesh.vertices.foreach_get("co", co)
                evaluated.to_mesh_clear()
                world = numpy.array(evaluated.matrix_world, dtype=numpy.float64)
                p = co.reshape(-1, 3) @ world[:3, :3].T + world[:3, 3]
                positions[obj.name] = numpy.stack([p[:, 0], p[:, 2], -p[:, 1]], axis=1)  # Blender z up -> glTF y up
            for _, _, _, count, obj, used, base in meshes:
                xyz = numpy.full((count, 3), numpy.nan, dtype="<f4")
                if obj is not None:
                    xyz[used] = positions[obj.name][base:base + len(used)]
                chunks.append(xyz.tobytes())
                chunks.append(numpy.zeros((count, 3), dtype="<f4").tobytes())
    if rate > 0:
        chunks.append(struct.pack("<I", 0x5359454B))  # "KEYS"
        chunks.extend(flags)
    with open(out, "wb") as f:
        f.write(b"".join(chunks))
    print("blender_playback.py: %d clip(s), %d time(s) of %d mesh primitive(s) written to %s"
          % (len(animations), sum(len(f) for f in flags), len(meshes), out))


def main():
    fix_numpy_bool()
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    rate = 0.0
    if "--rate" in argv:
        at = argv.index("--rate")
        try:
            rate = float(argv[at + 1])
        except (IndexError, ValueError):
            rate = -1.0
        if not 0 < rate <= 100000:
            sys.exit("blender_playback.py: --rate needs a number of samples per second")
        del argv[at:at + 2]
    if len(argv) != 2:
        sys.exit("usage: blender -b --factory-startup --python tools/blender_playback.py -- FILE.glb FOLDER\n"
                 "       blender -b --factory-startup --python tools/blender_playback.py -- FILE.glb OUT.bin [--rate R]")
    path, folder = argv
    if folder.endswith(".bin"):
        play_to_bin(path, folder, rate)
        return
    if rate:
        sys.exit("blender_playback.py: --rate is for OUT.bin only")
    times = key_times(path)
    for k, t in enumerate(times):
        if abs(t * 30 - round(t * 30)) > 1e-3 or round(t * 30) != k:
            sys.exit("blender_playback.py: key %d at %.6f s is not at %d / 30 s" % (k, t, k))

    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=os.path.abspath(path))
    scene = bpy.context.scene
    fps = scene.render.fps / scene.render.fps_base
    meshes = sorted((o for o in scene.objects if o.type == "MESH"), key=lambda o: o.name)
    os.makedirs(folder, exist_ok=True)
    for k, t in enumerate(times):
        frame = t * fps
        scene.frame_set(int(frame), subframe=frame - int(frame))
        depsgraph = bpy.context.evaluated_depsgraph_get()
        lines, base = [], 0
        for obj in meshes:
            evaluated = obj.evaluated_get(depsgraph)
            mesh = evaluated.to_mesh()
            world = evaluated.matrix_world
            for v in mesh.vertices:
                p = world @ v.co
                lines.append("v %.9g %.9g %.9g" % (p.x, p.z, -p.y))  # Blender z up -> glTF y up
            for polygon in mesh.polygons:
                lines.append("f " + " ".join(str(base + i + 1) for i in polygon.vertices))
            base += len(mesh.vertices)
            evaluated.to_mesh_clear()
        with open(os.path.join(folder, "frame-%04d.obj" % k), "w") as out:
            out.write("\n".join(lines) + "\n")
    print("blender_playback.py: %d frames of %d mesh object(s) written to %s" % (len(times), len(meshes), folder))


main()
