#!/usr/bin/env python3
# hyperskin sample generator: a waving, breathing tentacle as morph-target glTF and as OBJ frames.
# Python 3 standard library only; run from anywhere: python3 samples/make_tentacle.py
# Writes (next to this script):
#   tentacle.glb          290 vertices, 576 triangles, 40 frames at 30 fps, one morph target per frame
#                         (the same layout as the shared corpus: one-hot weights animation, LINEAR)
#   tentacle-obj/         10 of those frames (every 4th) as frame-1.obj .. frame-10.obj
#   tentacle-rest.obj     the straight rest pose, for `--rest`
# The motion is not linear blend skinning: the centre line bends along a travelling wave (curvature
# grows towards the tip), turns out of plane, and the radius breathes, so a skinning fit has a real,
# small error.
import json
import math
import os
import struct

RINGS = 24          # rings along the tentacle
SEGMENTS = 12       # vertices per ring
LENGTH = 2.0        # metres, base at the origin, along +y
FRAMES = 40
FPS = 30.0
OBJ_EVERY = 4       # frame stride of the OBJ sequence

HERE = os.path.dirname(os.path.abspath(__file__))


def matmul(a, b):
    return [[sum(a[r][k] * b[k][c] for k in range(3)) for c in range(3)] for r in range(3)]


def apply(m, v):
    return [sum(m[r][k] * v[k] for k in range(3)) for r in range(3)]


def rot_z(angle):
    c, s = math.cos(angle), math.sin(angle)
    return [[c, -s, 0], [s, c, 0], [0, 0, 1]]


def rot_x(angle):
    c, s = math.cos(angle), math.sin(angle)
    return [[1, 0, 0], [0, c, -s], [0, s, c]]


def radius(u):
    return 0.22 * (1.0 - u) + 0.04 * u


def pose(t):
    """Vertices of the tentacle at time t (None: the straight rest pose)."""
    ds = LENGTH / (RINGS - 1)
    frame = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    centre = [0.0, 0.0, 0.0]
    vertices = []
    for r in range(RINGS):
        u = r / (RINGS - 1)
        if r > 0:
            step = apply(frame, [0.0, ds, 0.0])
            centre = [centre[i] + step[i] for i in range(3)]
            if t is not None:
                phase = 2 * math.pi * (t / (FRAMES / FPS))
                bend = 2.4 * u * math.sin(2 * math.pi * u * 0.8 - phase) * ds
                twist = 1.0 * u * math.sin(2 * math.pi * u * 0.5 - phase + 1.0) * ds
                frame = matmul(frame, matmul(rot_z(bend), rot_x(twist)))
        breathe = 1.0 if t is None else 1.0 + 0.12 * math.sin(2 * math.pi * (2 * u - 2 * t * FPS / FRAMES))
        for s in range(SEGMENTS):
            a = 2 * math.pi * s / SEGMENTS
            offset = apply(frame, [radius(u) * breathe * math.cos(a), 0.0, radius(u) * breathe * math.sin(a)])
            vertices.append([centre[i] + offset[i] for i in range(3)])
    # Caps: the base centre and the tip, one step beyond the last ring.
    vertices.insert(0, [0.0, 0.0, 0.0])
    tip = apply(frame, [0.0, 0.5 * ds, 0.0])
    vertices.append([centre[i] + tip[i] for i in range(3)])
    return vertices


def triangles():
    tris = []
    ring = lambda r, s: 1 + r * SEGMENTS + s % SEGMENTS
    for s in range(SEGMENTS):  # base cap, facing -y
        tris.append((0, ring(0, s), ring(0, s + 1)))
    for r in range(RINGS - 1):
        for s in range(SEGMENTS):
            a, b = ring(r, s), ring(r, s + 1)
            c, d = ring(r + 1, s), ring(r + 1, s + 1)
            tris.append((a, c, b))
            tris.append((b, c, d))
    tip = 1 + RINGS * SEGMENTS
    for s in range(SEGMENTS):  # tip cap
        tris.append((tip, ring(RINGS - 1, s + 1), ring(RINGS - 1, s)))
    return tris


def f32(x):
    return struct.unpack("<f", struct.pack("<f", x))[0]


def write_glb(path, rest, frames, tris):
    V, F = len(rest), len(frames)
    bin_data = bytearray()
    views, accessors = [], []

    def add(payload, target=None):
        while len(bin_data) % 4:
            bin_data.append(0)
        view = {"buffer": 0, "byteOffset": len(bin_data), "byteLength": len(payload)}
        if target:
            view["target"] = target
        bin_data.extend(payload)
        views.append(view)
        return len(views) - 1

    def vec3_accessor(points):
        flat = [f32(c) for p in points for c in p]
        view = add(struct.pack("<%df" % len(flat), *flat), 34962)
        lo = [min(flat[i::3]) for i in range(3)]
        hi = [max(flat[i::3]) for i in range(3)]
        accessors.append({"bufferView": view, "componentType": 5126, "count": len(points), "type": "VEC3",
                          "min": lo, "max": hi})
        return len(accessors) - 1

    position = vec3_accessor(rest)
    index_values = [i for t in tris for i in t]
    indices_view = add(struct.pack("<%dH" % len(index_values), *index_values), 34963)
    accessors.append({"bufferView": indices_view, "componentType": 5123, "count": len(index_values),
                      "type": "SCALAR", "min": [min(index_values)], "max": [max(index_values)]})
    indices = len(accessors) - 1
    rest32 = [[f32(c) for c in p] for p in rest]
    targets = []
    for frame in frames:
        displacement = [[f32(p[i]) - rest32[v][i] for i in range(3)] for v, p in enumerate(frame)]
        targets.append({"POSITION": vec3_accessor(displacement)})
    times = [k / FPS for k in range(F)]
    times_view = add(struct.pack("<%df" % F, *times))
    accessors.append({"bufferView": times_view, "componentType": 5126, "count": F, "type": "SCALAR",
                      "min": [f32(times[0])], "max": [f32(times[-1])]})
    times_accessor = len(accessors) - 1
    one_hot = [1.0 if j == k else 0.0 for k in range(F) for j in range(F)]
    weights_view = add(struct.pack("<%df" % len(one_hot), *one_hot))
    accessors.append({"bufferView": weights_view, "componentType": 5126, "count": len(one_hot), "type": "SCALAR"})
    weights_accessor = len(accessors) - 1
    while len(bin_data) % 4:
        bin_data.append(0)

    gltf = {
        "asset": {"version": "2.0", "generator": "hyperskin samples/make_tentacle.py",
                  "extras": {"frameCount": F, "fps": FPS}},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"name": "Tentacle", "mesh": 0}],
        "meshes": [{"name": "Tentacle",
                    "primitives": [{"attributes": {"POSITION": position}, "indices": indices, "mode": 4,
                                    "targets": targets}],
                    "weights": [0.0] * F,
                    "extras": {"targetNames": ["frame-%d" % (k + 1) for k in range(F)]}}],
        "animations": [{"name": "wave",
                        "samplers": [{"input": times_accessor, "output": weights_accessor,
                                      "interpolation": "LINEAR"}],
                        "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}]}],
        "buffers": [{"byteLength": len(bin_data)}],
        "bufferViews": views,
        "accessors": accessors,
    }
    text = json.dumps(gltf, separators=(",", ":")).encode()
    text += b" " * ((4 - len(text) % 4) % 4)
    total = 12 + 8 + len(text) + 8 + len(bin_data)
    with open(path, "wb") as out:
        out.write(struct.pack("<III", 0x46546C67, 2, total))
        out.write(struct.pack("<II", len(text), 0x4E4F534A) + text)
        out.write(struct.pack("<II", len(bin_data), 0x004E4942) + bytes(bin_data))


def write_obj(path, vertices, tris):
    with open(path, "w") as out:
        out.write("# hyperskin sample: tentacle (samples/make_tentacle.py)\n")
        for p in vertices:
            out.write("v %.6g %.6g %.6g\n" % tuple(p))
        for t in tris:
            out.write("f %d %d %d\n" % (t[0] + 1, t[1] + 1, t[2] + 1))


def main():
    tris = triangles()
    rest = pose(None)
    frames = [pose(k / FPS) for k in range(FRAMES)]
    write_glb(os.path.join(HERE, "tentacle.glb"), rest, frames, tris)
    folder = os.path.join(HERE, "tentacle-obj")
    os.makedirs(folder, exist_ok=True)
    for n, k in enumerate(range(0, FRAMES, OBJ_EVERY)):
        write_obj(os.path.join(folder, "frame-%d.obj" % (n + 1)), frames[k], tris)
    write_obj(os.path.join(HERE, "tentacle-rest.obj"), rest, tris)
    print("tentacle: %d vertices, %d triangles, %d frames" % (len(rest), len(tris), FRAMES))


if __name__ == "__main__":
    main()
