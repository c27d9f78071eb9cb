# hyperskin: plays a glTF/GLB in Blender (Debian's `blender`, its bundled glTF importer) and writes what Blender
# shows at each key time of the first animation as OBJ frames, in glTF coordinates (y up), one file per key:
#
#   blender -b --factory-startup --python tools/blender_playback.py -- FILE.glb FOLDER
#   build/hyperskin report FOLDER FILE.glb --match-vertices
#
# The report then gives the distance between Blender's vertices and hyperskin's own evaluation of FILE.glb.
# OBJ folders are read at 30 fps, so the comparison holds for files whose key times are k / 30 s (every file
# made from the corpus or the samples); other key times are refused. Blender may reorder or split vertices
# (hence --match-vertices); all mesh objects of the scene are written into each frame, in name order.
# Python standard library and Blender's bpy only. License: MIT, as the project.
import json
import os
import struct
import sys

import bpy
import numpy

# Debian 12's Blender 3.4 glTF importer still uses numpy.bool, which Debian's numpy 1.24 no longer has.
if not hasattr(numpy, "bool") or numpy.bool is not bool:
    try:
        numpy.bool = bool
    except Exception:
        pass


def key_times(path):
    """Key times of the first animation (the union over its samplers), read from the file's JSON."""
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
        for b in doc.get("buffers", []):
            uri = b.get("uri", "")
            if uri.startswith("data:"):
                buffers.append(base64.b64decode(uri.split(",", 1)[1]))
            else:
                with open(os.path.join(os.path.dirname(path), uri), "rb") as f:
                    buffers.append(f.read())
    animations = doc.get("animations", [])
    if not animations:
        sys.exit("blender_playback.py: %s has no animation" % path)
    times = set()
    for sampler in animations[0]["samplers"]:
        accessor = doc["accessors"][sampler["input"]]
        view = doc["bufferViews"][accessor["bufferView"]]
        start = view.get("byteOffset", 0) + accessor.get("byteOffset", 0)
        blob = buffers[view["buffer"]]
        times.update(struct.unpack_from("<%df" % accessor["count"], blob, start))
    return sorted(times)


def main():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    if len(argv) != 2:
        sys.exit("usage: blender -b --factory-startup --python tools/blender_playback.py -- FILE.glb FOLDER")
    path, folder = argv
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
