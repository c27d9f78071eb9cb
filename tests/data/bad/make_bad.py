#!/usr/bin/env python3
# hyperskin test data: writes the small broken glTF/GLB inputs of this folder (run: python3 make_bad.py).
# Each file starts from one valid morph-target triangle and breaks one thing; tests/import_test.cpp
# lists the message phrase each must produce. The import must fail cleanly (exit 2 in the CLI).
import base64
import copy
import json
import math
import os
import struct

HERE = os.path.dirname(os.path.abspath(__file__))


def f32(*values):
    return struct.pack("<%df" % len(values), *values)


def pad4(b, fill=b"\0"):
    return b + fill * ((4 - len(b) % 4) % 4)


def base_parts():
    """The valid file: mesh 'tri' (3 vertices, 2 morph targets), one weights animation with 3 keys."""
    parts = [
        f32(0, 0, 0, 1, 0, 0, 0, 1, 0),              # 0 POSITION
        f32(0, 0, 1, 0, 0, 1, 0, 0, 1),              # 1 target 0
        f32(1, 0, 0, 0, 1, 0, 0, 0, 0),              # 2 target 1
        struct.pack("<3H", 0, 1, 2),                 # 3 indices
        f32(0, 0.5, 1),                              # 4 key times
        f32(0, 0, 1, 0, 0, 1),                       # 5 weights per key
    ]
    gltf = {
        "asset": {"version": "2.0", "generator": "hyperskin make_bad.py"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"name": "n", "mesh": 0}],
        "meshes": [{
            "name": "tri",
            "primitives": [{"attributes": {"POSITION": 0}, "indices": 3,
                            "targets": [{"POSITION": 1}, {"POSITION": 2}]}],
            "weights": [0, 0],
        }],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"},
            {"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC3"},
            {"bufferView": 2, "componentType": 5126, "count": 3, "type": "VEC3"},
            {"bufferView": 3, "componentType": 5123, "count": 3, "type": "SCALAR"},
            {"bufferView": 4, "componentType": 5126, "count": 3, "type": "SCALAR"},
            {"bufferView": 5, "componentType": 5126, "count": 6, "type": "SCALAR"},
        ],
        "animations": [{
            "name": "a",
            "samplers": [{"input": 4, "output": 5, "interpolation": "LINEAR"}],
            "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}],
        }],
    }
    return gltf, parts


def assemble(gltf, parts):
    """Packs the parts into one buffer (4-byte aligned views); returns (gltf, bin)."""
    gltf = copy.deepcopy(gltf)
    blob = b""
    views = []
    for p in parts:
        blob = pad4(blob)
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(p)})
        blob += p
    blob = pad4(blob)
    # Fields a variant set in bufferViews[i] override the computed view i.
    given = gltf.get("bufferViews", [])
    gltf["bufferViews"] = [dict(views[i], **(given[i] if i < len(given) else {})) for i in range(len(views))] + given[len(views):]
    gltf["buffers"] = [{"byteLength": len(blob)}]
    return gltf, blob


def glb_bytes(gltf, blob, json_length_delta=0, bin_length_delta=0, version=2, magic=b"glTF"):
    text = pad4(json.dumps(gltf, allow_nan=True).encode(), b" ")
    body = struct.pack("<I4s", len(text) + json_length_delta, b"JSON") + text
    if blob:
        body += struct.pack("<I4s", len(blob) + bin_length_delta, b"BIN\0") + blob
    return magic + struct.pack("<II", version, 12 + len(body)) + body


def read_glb(path):
    """A GLB's JSON and binary chunk (as a bytearray)."""
    with open(path, "rb") as f:
        data = f.read()
    json_length = struct.unpack_from("<I", data, 12)[0]
    gltf = json.loads(data[20:20 + json_length])
    at = 20 + json_length
    blob = bytearray()
    if at + 8 <= len(data):
        blob = bytearray(data[at + 8:at + 8 + struct.unpack_from("<I", data, at)[0]])
    return gltf, blob


def write(name, data):
    with open(os.path.join(HERE, name), "wb") as f:
        f.write(data)


def glb(name, gltf, parts, **kw):
    g, blob = assemble(gltf, parts)
    write(name, glb_bytes(g, blob, **kw))


def gltf_file(name, gltf, parts, uri=None, indent=1):
    g, blob = assemble(gltf, parts)
    g["buffers"][0]["uri"] = uri if uri is not None else "data:application/octet-stream;base64," + base64.b64encode(blob).decode()
    write(name, json.dumps(g, indent=indent, allow_nan=True).encode())


def variant(edit):
    g, p = base_parts()
    edit(g, p)
    return g, p


def main():
    g, p = base_parts()
    good_g, good_blob = assemble(g, p)
    good = glb_bytes(good_g, good_blob)

    # Container
    write("empty.glb", b"")
    write("truncated.glb", good[: len(good) // 2])
    write("tiny.glb", good[:10])
    write("bad_magic.glb", b"glTX" + good[4:])
    write("bad_version.glb", glb_bytes(good_g, good_blob, version=1))
    write("json_chunk_past_end.glb", glb_bytes(good_g, good_blob, json_length_delta=4096))
    write("bin_chunk_past_end.glb", glb_bytes(good_g, good_blob, bin_length_delta=64))
    write("bin_chunk_missing.glb", glb_bytes(good_g, b""))
    write("bin_chunk_short.glb", glb_bytes(good_g, good_blob[:40]))
    write("bad_json.gltf", b'{"asset": {"version": "2.0"}, "nodes": [')

    # Data layer
    glb("buffer_view_past_buffer.glb", *variant(lambda g, p: g.update(bufferViews=[{"byteLength": 4096}])))
    glb("accessor_past_view.glb", *variant(lambda g, p: g["accessors"][0].update(byteOffset=24)))
    glb("bounds_mismatch.glb", *variant(lambda g, p: g["accessors"][0].update(min=[0, 0, 0], max=[1, 0, 0])))
    glb("stride_too_small.glb", *variant(lambda g, p: g.update(bufferViews=[{"byteStride": 8}])))

    def sparse(index, values_offset):
        def edit(g, p):
            p.append(struct.pack("<H", index))   # view 6: sparse indices
            p.append(f32(5, 5, 5))              # view 7: sparse values
            g["accessors"][2]["sparse"] = {"count": 1,
                                           "indices": {"bufferView": 6, "componentType": 5123},
                                           "values": {"bufferView": 7, "byteOffset": values_offset}}
        return edit
    glb("sparse_past_view.glb", *variant(sparse(1, 100)))
    glb("sparse_index_out_of_range.glb", *variant(sparse(7, 0)))

    def image_view(g, p):
        p.append(b"\x89PNG")                    # view 6: a (too short) image
        g["bufferViews"] = [{} for _ in range(6)] + [{"byteLength": 4096}]
        g["images"] = [{"bufferView": 6, "mimeType": "image/png"}]
    glb("image_view_past_buffer.glb", *variant(image_view))

    # Types and counts per use
    glb("position_vec2.glb", *variant(lambda g, p: g["accessors"][0].update(type="VEC2")))
    glb("indices_float.glb", *variant(lambda g, p: g["meshes"][0]["primitives"][0].update(indices=4)))
    glb("index_out_of_range.glb", *variant(lambda g, p: p.__setitem__(3, struct.pack("<3H", 0, 1, 3))))
    glb("target_count_mismatch.glb", *variant(lambda g, p: g["accessors"][2].update(count=2)))
    glb("weights_output_count.glb", *variant(lambda g, p: g["accessors"][5].update(count=5)))
    glb("cubic_output_count.glb", *variant(lambda g, p: g["animations"][0]["samplers"][0].update(interpolation="CUBICSPLINE")))
    glb("input_not_float.glb", *variant(lambda g, p: g["accessors"][4].update(componentType=5123)))
    glb("bad_interpolation.glb", *variant(lambda g, p: g["animations"][0]["samplers"][0].update(interpolation="SMOOTH")))

    # Values
    glb("nan_position.glb", *variant(lambda g, p: p.__setitem__(0, f32(0, 0, 0, math.nan, 0, 0, 0, 1, 0))))
    glb("inf_target.glb", *variant(lambda g, p: p.__setitem__(2, f32(1, 0, 0, 0, 1, 0, 0, 0, math.inf))))
    glb("non_increasing_times.glb", *variant(lambda g, p: p.__setitem__(4, f32(0, 0.5, 0.5))))
    glb("nan_key_time.glb", *variant(lambda g, p: p.__setitem__(4, f32(0, math.nan, 1))))
    glb("nan_weight_output.glb", *variant(lambda g, p: p.__setitem__(5, f32(0, 0, 1, math.nan, 0, 1))))

    # Node graph and animation targets
    glb("node_cycle.glb", *variant(lambda g, p: g.update(nodes=[{"name": "n", "mesh": 0, "children": [1]}, {"children": [0]}])))
    glb("two_parents.glb", *variant(lambda g, p: g.update(
        nodes=[{"name": "n", "mesh": 0, "children": [2]}, {"children": [2]}, {}], scenes=[{"nodes": [0, 1]}])))
    glb("scene_lists_child.glb", *variant(lambda g, p: g.update(
        nodes=[{"name": "n", "mesh": 0, "children": [1]}, {"name": "c"}], scenes=[{"nodes": [0, 1]}])))
    glb("scene_lists_twice.glb", *variant(lambda g, p: g.update(scenes=[{"nodes": [0, 0]}])))
    glb("rotation_not_unit.glb", *variant(lambda g, p: g["nodes"][0].update(rotation=[0, 0, 0, 2])))
    glb("child_missing.glb", *variant(lambda g, p: g["nodes"][0].update(children=[9])))

    def weights_on_empty_node(g, p):
        g["nodes"].append({"name": "empty"})
        g["animations"][0]["channels"][0]["target"]["node"] = 1
    glb("weights_without_targets.glb", *variant(weights_on_empty_node))

    # JSON tinygltf would misread: indices beyond int, negative byte offsets and strides
    glb("mesh_index_huge.glb", *variant(lambda g, p: g["nodes"][0].update(mesh=2 ** 40)))
    glb("channel_node_huge.glb", *variant(lambda g, p: g["animations"][0]["channels"][0]["target"].update(node=2 ** 33)))
    glb("accessor_offset_negative.glb", *variant(lambda g, p: g["accessors"][0].update(byteOffset=-12)))
    glb("stride_negative.glb", *variant(lambda g, p: g.update(bufferViews=[{"byteStride": -12}])))
    glb("extension_used_twice.glb", *variant(lambda g, p: g.update(
        extensionsUsed=["KHR_materials_emissive_strength", "KHR_materials_emissive_strength"])))
    glb("extension_required_unknown.glb", *variant(lambda g, p: g.update(
        extensionsUsed=["KHR_bogus"], extensionsRequired=["KHR_bogus"])))
    # A 5000-character name: the message shows its first 77 characters and "...".
    glb("extension_required_long.glb", *variant(lambda g, p: g.update(
        extensionsUsed=["KHR_" + "x" * 4996], extensionsRequired=["KHR_" + "x" * 4996])))

    # Properties glTF requires, or requires of a type, that tinygltf read as absent (a skin without joints failed
    # with no message, an odd byteStride with tinygltf's text, and the others loaded and were written back invalid)
    glb("skin_without_joints.glb", *variant(lambda g, p: g.update(skins=[{}])))
    glb("channel_without_target.glb", *variant(lambda g, p: g["animations"][0]["channels"][0].pop("target")))
    glb("channel_target_number.glb", *variant(lambda g, p: g["animations"][0]["channels"][0].update(target=1)))
    glb("animation_without_channels.glb", *variant(lambda g, p: g["animations"][0].update(channels=[])))
    glb("mesh_without_primitives.glb", *variant(lambda g, p: g["meshes"][0].update(primitives=[])))
    glb("primitive_without_attributes.glb", *variant(lambda g, p: g["meshes"][0]["primitives"][0].pop("attributes")))
    glb("target_empty.glb", *variant(lambda g, p: g["meshes"][0]["primitives"][0]["targets"].__setitem__(1, {})))
    glb("accessor_type_unknown.glb", *variant(lambda g, p: g["accessors"][0].update(type="vec3")))
    glb("sparse_without_indices.glb", *variant(lambda g, p: g["accessors"][2].update(
        sparse={"count": 1, "values": {"bufferView": 0}})))
    glb("image_without_source.glb", *variant(lambda g, p: g.update(images=[{"name": "lost"}])))
    glb("emissive_factor_short.glb", *variant(lambda g, p: g.update(materials=[{"emissiveFactor": [0, 0]}])))
    glb("stride_odd.glb", *variant(lambda g, p: g.update(bufferViews=[{"byteStride": 13}])))
    glb("stride_zero.glb", *variant(lambda g, p: g.update(bufferViews=[{"byteStride": 0}])))
    glb("accessor_max_string.glb", *variant(lambda g, p: g["accessors"][0].update(min=[0, 0, 0], max=[1, "x", 0])))

    def camera(perspective):
        def edit(g, p):
            g["cameras"] = [{"type": "perspective", "perspective": perspective}]
            g["nodes"].append({"camera": 0})
            g["scenes"][0]["nodes"].append(1)
        return edit
    glb("camera_znear_zero.glb", *variant(camera({"yfov": 0.8, "znear": 0})))
    glb("camera_yfov_zero.glb", *variant(camera({"yfov": 0, "znear": 0.1})))
    glb("camera_zfar_below_znear.glb", *variant(camera({"yfov": 0.8, "znear": 1, "zfar": 0.5})))

    # Nesting deeper than the importer's limit of 256 (tinygltf's recursive parse overflowed the stack)
    def deep(g, p):
        g["nodes"][0]["extras"] = json.loads("[" * 300 + "]" * 300)
    gltf_file("deep_extras.gltf", *variant(deep), indent=None)
    glb("deep_extras.glb", *variant(deep))

    # References the output carries over: materials, textures, cameras, every vertex attribute
    def prim(g):
        return g["meshes"][0]["primitives"][0]

    def textured(texture_index, texture):
        def edit(g, p):
            g["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": {"index": texture_index}}}]
            g["textures"] = [texture]
            prim(g)["material"] = 0
        return edit
    glb("material_missing.glb", *variant(lambda g, p: prim(g).update(material=9)))
    glb("texcoord_missing.glb", *variant(textured(0, {})))
    glb("texture_missing.glb", *variant(textured(7, {})))
    glb("texture_source_missing.glb", *variant(textured(0, {"source": 9})))
    glb("texture_sampler_missing.glb", *variant(textured(0, {"sampler": 4})))
    def extension_texture_missing(g, p):
        textured(0, {})(g, p)
        g["materials"][0]["extensions"] = {"KHR_materials_clearcoat": {"clearcoatFactor": 1,
                                                                      "clearcoatTexture": {"index": 6}}}
        g["extensionsUsed"] = ["KHR_materials_clearcoat"]
    glb("material_extension_texture_missing.glb", *variant(extension_texture_missing))

    def extension_source_missing(g, p):
        textured(0, {"extensions": {"EXT_texture_webp": {"source": 3}}})(g, p)
        g["extensionsUsed"] = ["EXT_texture_webp"]
    glb("texture_extension_source_missing.glb", *variant(extension_source_missing))
    glb("material_factor_range.glb", *variant(lambda g, p: (g.update(materials=[{"pbrMetallicRoughness": {
        "baseColorFactor": [1, 0.5, 2, 1]}}]), prim(g).update(material=0))))
    glb("camera_missing.glb", *variant(lambda g, p: g["nodes"][0].update(camera=3)))
    glb("normal_missing.glb", *variant(lambda g, p: prim(g)["attributes"].update(NORMAL=99)))
    glb("normal_scalar.glb", *variant(lambda g, p: prim(g)["attributes"].update(NORMAL=5)))

    def normal_count(g, p):
        g["accessors"].append({"bufferView": 1, "componentType": 5126, "count": 2, "type": "VEC3"})
        prim(g)["attributes"]["NORMAL"] = 6
    glb("normal_count_mismatch.glb", *variant(normal_count))
    def extra_attribute(name, data, type_):
        def edit(g, p):
            p.append(data)  # view 6
            g["accessors"].append({"bufferView": 6, "componentType": 5126, "count": 3, "type": type_})
            prim(g)["attributes"][name] = 6
        return edit
    glb("nan_texcoord.glb", *variant(extra_attribute("TEXCOORD_0", f32(0, 0, math.nan, 0, 1, 1), "VEC2")))
    glb("normal_zero_length.glb", *variant(extra_attribute("NORMAL", f32(0, 0, 1, 0, 0, 0, 0, 0, 1), "VEC3")))
    glb("texcoord_vec3.glb", *variant(lambda g, p: prim(g)["attributes"].update(TEXCOORD_0=1)))
    glb("target_normal_missing.glb", *variant(lambda g, p: prim(g)["targets"][1].update(NORMAL=42)))

    # An image uri naming a folder (the input's own)
    gltf_file("image_uri_folder.gltf", *variant(lambda g, p: g.update(images=[{"uri": "."}])))

    # Schema-valid but inconsistent: what glTF requires beyond the schema (the Khronos validator's errors), which
    # the output would otherwise carry over or which the evaluation would take as given
    def rotation_channel(quaternions):
        def edit(g, p):
            p.append(f32(0, 1))                   # view 6: key times
            p.append(f32(*quaternions))           # view 7: rotations
            g["accessors"] += [{"bufferView": 6, "componentType": 5126, "count": 2, "type": "SCALAR"},
                               {"bufferView": 7, "componentType": 5126, "count": 2, "type": "VEC4"}]
            g["animations"][0]["samplers"].append({"input": 6, "output": 7})
            g["animations"][0]["channels"].append({"sampler": 1, "target": {"node": 0, "path": "rotation"}})
        return edit
    glb("key_time_negative.glb", *variant(lambda g, p: p.__setitem__(4, f32(-1, 0, 1))))
    glb("channel_target_twice.glb", *variant(lambda g, p: g["animations"][0]["channels"].append(
        {"sampler": 0, "target": {"node": 0, "path": "weights"}})))
    glb("rotation_output_not_unit.glb", *variant(rotation_channel([0, 0, 0, 2, 0, 0, 0, 1])))
    glb("matrix_projective.glb", *variant(lambda g, p: g["nodes"][0].update(
        matrix=[1, 0, 0, 0.5, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1])))
    glb("matrix_shear.glb", *variant(lambda g, p: g["nodes"][0].update(
        matrix=[1, 0, 0, 0, 0.5, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1])))
    glb("skin_mesh_without_joints.glb", *variant(lambda g, p: (g.update(skins=[{"joints": [0]}]),
                                                               g["nodes"][0].update(skin=0))))

    def tangent_w(g, p):
        p.append(f32(0, 0, 1, 0, 0, 1, 0, 0, 1))             # view 6: NORMAL
        p.append(f32(1, 0, 0, 1, 1, 0, 0, 0.5, 1, 0, 0, 1))  # view 7: TANGENT, w 0.5 at vertex 1
        g["accessors"] += [{"bufferView": 6, "componentType": 5126, "count": 3, "type": "VEC3"},
                           {"bufferView": 7, "componentType": 5126, "count": 3, "type": "VEC4"}]
        prim(g)["attributes"].update(NORMAL=6, TANGENT=7)
    glb("tangent_w_not_sign.glb", *variant(tangent_w))
    glb("texcoord_set_gap.glb", *variant(extra_attribute("TEXCOORD_1", f32(0, 0, 1, 0, 0, 1), "VEC2")))

    def ibm_last_row(g, p):
        p.append(struct.pack("<12B", *([0] * 12)))           # view 6: JOINTS_0
        p.append(f32(*([1, 0, 0, 0] * 3)))                    # view 7: WEIGHTS_0
        p.append(f32(1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0.25, 0, 0, 0, 1))  # view 8: IBM, m[3][2] = 0.25
        g["accessors"] += [{"bufferView": 6, "componentType": 5121, "count": 3, "type": "VEC4"},
                           {"bufferView": 7, "componentType": 5126, "count": 3, "type": "VEC4"},
                           {"bufferView": 8, "componentType": 5126, "count": 1, "type": "MAT4"}]
        prim(g)["attributes"].update(JOINTS_0=6, WEIGHTS_0=7)
        g["skins"] = [{"joints": [0], "inverseBindMatrices": 8}]
        g["nodes"][0]["skin"] = 0
    glb("ibm_last_row.glb", *variant(ibm_last_row))

    # Compressed data: variants of two files of ../compressed (see its README.md)
    def compressed(name, source, edit):
        g, blob = read_glb(os.path.join(HERE, "..", "compressed", source))
        edit(g, blob)
        write(name, glb_bytes(g, bytes(blob)))

    def meshopt(view):
        return lambda g: g["bufferViews"][view]["extensions"]["EXT_meshopt_compression"]
    compressed("meshopt_truncated.glb", "SimpleSkin.gltfpack-cc.glb",
               lambda g, b: meshopt(0)(g).update(byteLength=20))
    compressed("meshopt_bad_mode.glb", "SimpleSkin.gltfpack-cc.glb",
               lambda g, b: meshopt(0)(g).update(mode="VERTICES"))
    compressed("meshopt_count_mismatch.glb", "SimpleSkin.gltfpack-cc.glb",
               lambda g, b: meshopt(0)(g).update(count=9))

    def draco_garbage(g, b):
        view = g["meshes"][0]["primitives"][0]["extensions"]["KHR_draco_mesh_compression"]["bufferView"]
        start = g["bufferViews"][view].get("byteOffset", 0)
        b[start:start + g["bufferViews"][view]["byteLength"]] = b"\x5a" * g["bufferViews"][view]["byteLength"]
    compressed("draco_bad_bytes.glb", "SimpleSkin.gltf-transform-draco.glb", draco_garbage)
    compressed("draco_count_mismatch.glb", "SimpleSkin.gltf-transform-draco.glb",
               lambda g, b: g["accessors"][g["meshes"][0]["primitives"][0]["attributes"]["POSITION"]].update(count=9))

    # URIs outside the input's folder, and a missing external buffer
    gltf_file("uri_parent.gltf", g, p, uri="../x.bin")
    gltf_file("uri_absolute.gltf", g, p, uri="/etc/hostname")
    gltf_file("missing_bin.gltf", g, p, uri="missing.bin")

    def image(g, p):
        g["images"] = [{"uri": "..%2Fsecret.png"}]
    gltf_file("image_uri_parent.gltf", *variant(image))


if __name__ == "__main__":
    main()
