// hyperskin tests: what the export tests write: the two-bone bar with its quantized skin, the hand-built
// morph-target document, every combination of the output options. API and license in
// include/hyperskin/hyperskin.h.
#pragma once

#include "compressed_output.h"
#include "gltf_files.h"
#include "gltf_playback.h"
#include "helpers.h"
#include "gltf/codecs.h"
#include "gltf/document.h"
#include "solve/solve_internal.h"

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <tiny_gltf.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace hyperskin::test {

// ---------------------------------------------------------------------------------------------
// Inputs
// ---------------------------------------------------------------------------------------------

// Largest-remainder rounding of the weights to 8 or 16 bits (exact column sums), 4S x V streams;
// `skinning.weights` becomes the dequantised values. Local so the export tests need no quantize.cpp.
inline QuantizedSkin localQuantize(Skinning& skinning, int bits) {
    const int V = int(skinning.weights.cols());
    const int full = (1 << bits) - 1;
    int K = 1;
    for (int i = 0; i < V; ++i) K = std::max(K, int(skinning.weights.col(i).nonZeros()));
    const int rows = (K + 3) / 4 * 4;
    QuantizedSkin q;
    q.weight_bits = bits;
    q.joints.setZero(rows, V);
    q.weights.setZero(rows, V);
    std::vector<Eigen::Triplet<double>> dequantised;
    for (int i = 0; i < V; ++i) {
        std::vector<std::pair<int, double>> entries;
        for (Eigen::SparseMatrix<double>::InnerIterator it(skinning.weights, i); it; ++it)
            entries.emplace_back(int(it.row()), it.value());
        std::vector<int> units(entries.size());
        std::vector<std::pair<double, int>> remainders;
        int sum = 0;
        for (size_t e = 0; e < entries.size(); ++e) {
            const double scaled = entries[e].second * full;
            units[e] = int(std::floor(scaled));
            sum += units[e];
            remainders.emplace_back(-(scaled - units[e]), int(e));
        }
        std::sort(remainders.begin(), remainders.end());
        for (int r = 0; sum < full; ++r, ++sum) ++units[size_t(remainders[size_t(r)].second)];
        for (size_t e = 0; e < entries.size(); ++e) {
            q.joints(int(e), i) = uint16_t(entries[e].first);
            q.weights(int(e), i) = uint16_t(units[e]);
            if (units[e] > 0) dequantised.emplace_back(entries[e].first, i, double(units[e]) / full);
        }
    }
    skinning.weights.setFromTriplets(dequantised.begin(), dequantised.end());
    return q;
}

// LBS of the rest pose: 3F x V (local, so the test does not depend on solve.cpp's skinVertices).
inline Eigen::MatrixXd localSkin(const Eigen::Matrix3Xf& rest, const Skinning& skinning) {
    const int F = int(skinning.transforms.rows() / 3), V = int(rest.cols());
    Eigen::MatrixXd out = Eigen::MatrixXd::Zero(3 * F, V);
    for (int i = 0; i < V; ++i)
        for (Eigen::SparseMatrix<double>::InnerIterator it(skinning.weights, i); it; ++it)
            for (int k = 0; k < F; ++k)
                out.block<3, 1>(3 * k, i) +=
                    it.value() * skinning.transforms.block<3, 4>(3 * k, 4 * int(it.row())) *
                    Eigen::Vector4d(rest(0, i), rest(1, i), rest(2, i), 1.0);
    return out;
}

// Where the export tests write their files.
inline std::string tempPath(const std::string& name) { return tempFile("hyperskin_export_test", name); }

// Runs tests/support/validate.mjs on the files; skips when node or the validator package is missing.
inline void expectValid(const std::vector<std::string>& files) {
    if (!validatorInstalled())
        GTEST_SKIP() << "glTF validator not installed (run `npm install` at " << repositoryRoot().string() << ")";
    expectValidatorPasses(files, tempPath("validate.log"));
}

struct BarCase {
    AnimatedMesh mesh;
    Skinning skinning;
    QuantizedSkin quantized;
    Eigen::MatrixXd expected;  // 3F x V: LBS with the dequantised weights
};

inline BarCase makeBarCase(int frames) {
    BarCase c;
    c.mesh = makeTwoBoneBar(frames, &c.skinning);
    c.quantized = localQuantize(c.skinning, 8);
    c.expected = localSkin(c.mesh.rest, c.skinning);
    return c;
}

// A hand-built morph-target document: node 0 (translated, rotated, scaled) shows mesh 0 with the bar
// as primitive 0 (one target per frame, one-hot weights animation) and a static quad as primitive 1;
// node 1 shows the same mesh and is not converted; animation 1 moves node 1; a PNG texture.
struct MorphDocument {
    std::shared_ptr<Document> document;
    AnimatedMesh mesh;
    Eigen::Matrix4d bind;
};

// The scene an import of the document would give: its one morphed instance.
inline Scene sceneOf(const MorphDocument& d) {
    Scene scene;
    scene.path = d.document->path;
    scene.document = d.document;
    scene.meshes.push_back(d.mesh);
    return scene;
}

template <typename T>
inline int addData(tinygltf::Model& model, const std::vector<T>& values, int component_type, int type, int count,
            bool min_max = false, int target = 0) {
    std::vector<unsigned char>& data = model.buffers[0].data;
    while (data.size() % 4) data.push_back(0);
    tinygltf::BufferView view;
    view.buffer = 0;
    view.byteOffset = data.size();
    view.byteLength = values.size() * sizeof(T);
    view.target = target;
    const auto* bytes = reinterpret_cast<const unsigned char*>(values.data());
    data.insert(data.end(), bytes, bytes + view.byteLength);
    model.bufferViews.push_back(view);
    tinygltf::Accessor accessor;
    accessor.bufferView = int(model.bufferViews.size()) - 1;
    accessor.componentType = component_type;
    accessor.type = type;
    accessor.count = size_t(count);
    if (min_max) {
        const int components = tinygltf::GetNumComponentsInType(uint32_t(type));
        accessor.minValues.assign(size_t(components), 1e300);
        accessor.maxValues.assign(size_t(components), -1e300);
        for (size_t e = 0; e < values.size(); ++e) {
            accessor.minValues[e % size_t(components)] = std::min(accessor.minValues[e % size_t(components)], double(values[e]));
            accessor.maxValues[e % size_t(components)] = std::max(accessor.maxValues[e % size_t(components)], double(values[e]));
        }
    }
    model.accessors.push_back(accessor);
    return int(model.accessors.size()) - 1;
}

// makeMorphDocument, step 1: the bar as primitive 0 in node 0's frame (`inverse`: world to node 0), with texture
// coordinates, triangles and material 0.
inline tinygltf::Primitive addMorphBar(tinygltf::Model& model, const AnimatedMesh& mesh, const Eigen::Affine3d& inverse) {
    const int V = int(mesh.rest.cols());
    std::vector<float> positions, texcoords;
    for (int i = 0; i < V; ++i) {
        const Eigen::Vector3d local = inverse * mesh.rest.col(i).cast<double>();
        for (int r = 0; r < 3; ++r) positions.push_back(float(local(r)));
        texcoords.push_back(float(i % 12) / 12.0f);
        texcoords.push_back(float(i / 12) / 20.0f);
    }
    tinygltf::Primitive bar;
    bar.attributes["POSITION"] = addData(model, positions, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, V, true, 34962);
    bar.attributes["TEXCOORD_0"] = addData(model, texcoords, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC2, V, false, 34962);
    std::vector<uint16_t> indices;
    for (Eigen::Index e = 0; e < mesh.triangles.size(); ++e) indices.push_back(uint16_t(mesh.triangles(e)));
    bar.indices = addData(model, indices, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT, TINYGLTF_TYPE_SCALAR,
                          int(indices.size()), false, 34963);
    bar.material = 0;
    bar.mode = TINYGLTF_MODE_TRIANGLES;
    return bar;
}

// The static quad of primitive 1 and the accessors of its two kinds of target.
struct MorphQuad {
    tinygltf::Primitive primitive;
    int lift = -1;       // POSITION target that lifts it by 0.1 in z
    int unchanged = -1;  // sparse POSITION target without a buffer view that changes nothing
};

// makeMorphDocument, step 2: the quad (no targets yet) and its target accessors.
inline MorphQuad addMorphQuad(tinygltf::Model& model) {
    MorphQuad q;
    tinygltf::Primitive& quad = q.primitive;
    quad.mode = TINYGLTF_MODE_TRIANGLES;
    const std::vector<float> quad_positions = {0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0};
    quad.attributes["POSITION"] = addData(model, quad_positions, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, 4, true, 34962);
    const std::vector<uint16_t> quad_indices = {0, 1, 2, 0, 2, 3};
    quad.indices = addData(model, quad_indices, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT, TINYGLTF_TYPE_SCALAR, 6, false, 34963);
    // Quad targets: target 0 lifts it by 0.1 in z (default weight 0.5, baked into the skinned copy);
    // the others are sparse accessors without a buffer view that change nothing.
    const std::vector<float> lift = {0, 0, 0.1f, 0, 0, 0.1f, 0, 0, 0.1f, 0, 0, 0.1f};
    q.lift = addData(model, lift, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, 4, true, 34962);
    const std::vector<uint16_t> sparse_indices = {2};
    const std::vector<float> sparse_values = {0, 0, 0};
    const int sparse_index_data = addData(model, sparse_indices, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT, TINYGLTF_TYPE_SCALAR, 1);
    const int sparse_value_data = addData(model, sparse_values, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, 1);
    tinygltf::Accessor sparse;
    sparse.bufferView = -1;
    sparse.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT;
    sparse.type = TINYGLTF_TYPE_VEC3;
    sparse.count = 4;
    sparse.minValues = {0, 0, 0};
    sparse.maxValues = {0, 0, 0};
    sparse.sparse.isSparse = true;
    sparse.sparse.count = 1;
    sparse.sparse.indices.bufferView = model.accessors[size_t(sparse_index_data)].bufferView;
    sparse.sparse.indices.byteOffset = 0;
    sparse.sparse.indices.componentType = TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT;
    sparse.sparse.values.bufferView = model.accessors[size_t(sparse_value_data)].bufferView;
    sparse.sparse.values.byteOffset = 0;
    model.accessors.resize(size_t(sparse_index_data));  // the helper accessors were only for the views
    model.accessors.push_back(sparse);
    q.unchanged = int(model.accessors.size()) - 1;
    return q;
}

// makeMorphDocument, step 3: one target per frame, the bar's displacement from the rest pose in node 0's frame
// (`linear_inverse`: the inverse of its world transform's 3x3 part); the quad's first target lifts it.
inline void addMorphFrameTargets(tinygltf::Model& model, const AnimatedMesh& mesh, const Eigen::Matrix3d& linear_inverse,
                                 tinygltf::Primitive& bar, MorphQuad& quad) {
    const int F = int(mesh.times.size()), V = int(mesh.rest.cols());
    for (int k = 0; k < F; ++k) {
        std::vector<float> delta;
        for (int i = 0; i < V; ++i) {
            const Eigen::Vector3d dw = mesh.frames.block<3, 1>(3 * k, i).cast<double>() - mesh.rest.col(i).cast<double>();
            const Eigen::Vector3d dl = linear_inverse * dw;
            for (int r = 0; r < 3; ++r) delta.push_back(float(dl(r)));
        }
        bar.targets.push_back({{"POSITION", addData(model, delta, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, V, true, 34962)}});
        quad.primitive.targets.push_back({{"POSITION", k == 0 ? quad.lift : quad.unchanged}});
    }
}

// makeMorphDocument, step 4: mesh 0 "Bar" of the two primitives, F named targets.
inline void addMorphMesh(tinygltf::Model& model, const tinygltf::Primitive& bar, const tinygltf::Primitive& quad, int F) {
    tinygltf::Mesh mesh;
    mesh.name = "Bar";
    mesh.primitives = {bar, quad};
    mesh.weights.assign(size_t(F), 0.0);
    mesh.weights[0] = 0.5;  // frame 0 equals the rest pose: only the quad shows it
    tinygltf::Value::Object extras;
    tinygltf::Value::Array names;
    for (int k = 0; k < F; ++k) names.emplace_back("frame" + std::to_string(k));
    extras["targetNames"] = tinygltf::Value(names);
    mesh.extras = tinygltf::Value(extras);
    model.meshes.push_back(mesh);
}

// makeMorphDocument, step 5: node 0 at `bind` and node 1 (translated), both showing mesh 0, in scene 0.
inline void addMorphNodes(tinygltf::Model& model, const Eigen::Affine3d& bind) {
    tinygltf::Node node0, node1;
    node0.name = "BarNode";
    node0.mesh = 0;
    const Eigen::Quaterniond rotation(bind.linear() / 2.0);
    node0.translation = {0.5, -0.25, 0.1};
    node0.rotation = {rotation.x(), rotation.y(), rotation.z(), rotation.w()};
    node0.scale = {2, 2, 2};
    node1.name = "Copy";
    node1.mesh = 0;
    node1.translation = {0, 3, 0};
    model.nodes = {node0, node1};
    tinygltf::Scene gltf_scene;
    gltf_scene.nodes = {0, 1};
    model.scenes.push_back(gltf_scene);
    model.defaultScene = 0;
}

// makeMorphDocument, step 6: animation 0 "bend", one-hot weights at each of the key times, one sampler shared by
// both nodes' channels; animation 1 "idle" moves node 1.
inline void addMorphAnimations(tinygltf::Model& model, const Eigen::VectorXf& key_times) {
    const int F = int(key_times.size());
    std::vector<float> times(key_times.data(), key_times.data() + F), one_hot;
    for (int k = 0; k < F; ++k)
        for (int t = 0; t < F; ++t) one_hot.push_back(t == k ? 1.0f : 0.0f);
    tinygltf::Animation bend;
    bend.name = "bend";
    tinygltf::AnimationSampler sampler;
    sampler.input = addData(model, times, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_SCALAR, F, true);
    sampler.output = addData(model, one_hot, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_SCALAR, F * F);
    sampler.interpolation = "LINEAR";
    bend.samplers.push_back(sampler);
    for (int n = 0; n < 2; ++n) {
        tinygltf::AnimationChannel channel;
        channel.sampler = 0;
        channel.target_node = n;
        channel.target_path = "weights";
        bend.channels.push_back(channel);
    }
    tinygltf::Animation idle;
    idle.name = "idle";
    const std::vector<float> idle_times = {0, 1}, idle_translation = {0, 3, 0, 0, 3.5f, 0};
    tinygltf::AnimationSampler idle_sampler;
    idle_sampler.input = addData(model, idle_times, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_SCALAR, 2, true);
    idle_sampler.output = addData(model, idle_translation, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, 2);
    idle.samplers.push_back(idle_sampler);
    tinygltf::AnimationChannel idle_channel;
    idle_channel.sampler = 0;
    idle_channel.target_node = 1;
    idle_channel.target_path = "translation";
    idle.channels.push_back(idle_channel);
    model.animations = {bend, idle};
}

// makeMorphDocument, step 7: material 0 "Checker", textured by a 1x1 PNG in a buffer view.
inline void addMorphTexture(tinygltf::Model& model) {
    static const unsigned char kPng[] = {
        0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a, 0x00, 0x00, 0x00, 0x0d, 0x49, 0x48, 0x44, 0x52, 0x00,
        0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x01, 0x08, 0x04, 0x00, 0x00, 0x00, 0xb5, 0x1c, 0x0c, 0x02, 0x00,
        0x00, 0x00, 0x0b, 0x49, 0x44, 0x41, 0x54, 0x78, 0xda, 0x63, 0x64, 0x60, 0x00, 0x00, 0x00, 0x06, 0x00,
        0x02, 0x30, 0x81, 0xd0, 0x2f, 0x00, 0x00, 0x00, 0x00, 0x49, 0x45, 0x4e, 0x44, 0xae, 0x42, 0x60, 0x82};
    std::vector<unsigned char>& data = model.buffers[0].data;
    while (data.size() % 4) data.push_back(0);
    tinygltf::BufferView image_view;
    image_view.buffer = 0;
    image_view.byteOffset = data.size();
    image_view.byteLength = sizeof(kPng);
    data.insert(data.end(), kPng, kPng + sizeof(kPng));
    model.bufferViews.push_back(image_view);
    tinygltf::Image image;
    image.name = "pixel";
    image.bufferView = int(model.bufferViews.size()) - 1;
    image.mimeType = "image/png";
    image.as_is = true;
    image.image.assign(kPng, kPng + sizeof(kPng));
    model.images.push_back(image);
    tinygltf::Texture texture;
    texture.source = 0;
    model.textures.push_back(texture);
    tinygltf::Material material;
    material.name = "Checker";
    material.pbrMetallicRoughness.baseColorTexture.index = 0;
    model.materials.push_back(material);
}

inline MorphDocument makeMorphDocument(const BarCase& c) {
    MorphDocument d;
    d.document = std::make_shared<Document>();
    d.document->path = tempPath("hand_built_input.gltf");
    tinygltf::Model& model = d.document->model;
    model.asset.version = "2.0";
    model.buffers.emplace_back();
    const int F = int(c.mesh.times.size());
    Eigen::Affine3d bind = Eigen::Affine3d::Identity();
    bind.translate(Eigen::Vector3d(0.5, -0.25, 0.1));
    bind.rotate(Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()));
    bind.scale(2.0);
    d.bind = bind.matrix();
    const Eigen::Matrix3d linear_inverse = bind.linear().inverse();
    const Eigen::Affine3d inverse = bind.inverse();

    tinygltf::Primitive bar = addMorphBar(model, c.mesh, inverse);
    MorphQuad quad = addMorphQuad(model);
    addMorphFrameTargets(model, c.mesh, linear_inverse, bar, quad);
    addMorphMesh(model, bar, quad.primitive, F);
    addMorphNodes(model, bind);
    addMorphAnimations(model, c.mesh.times);
    addMorphTexture(model);

    d.mesh = c.mesh;
    d.mesh.label = "node 'BarNode' mesh 'Bar' primitive 0";
    d.mesh.node = 0;
    d.mesh.mesh = 0;
    d.mesh.primitive = 0;
    d.mesh.bind = d.bind;
    return d;
}

// ---------------------------------------------------------------------------------------------
// Output options: compression, KHR_mesh_quantization, rigid bones
// ---------------------------------------------------------------------------------------------

struct OptionCase {
    Compression compression = Compression::none;
    bool quantize = false, rigid = false, binary = true, short_rotations = false;
    std::string name() const {
        const char* c = compression == Compression::meshopt ? "meshopt" : compression == Compression::draco ? "draco" : "none";
        return std::string(c) + (short_rotations ? "_short" : "") + (quantize ? "_q" : "") +
               (rigid ? "_rigid" : "_affine") + (binary ? ".glb" : ".gltf");
    }
    ExportSettings settings() const {
        ExportSettings s;
        s.compression = compression;
        s.quantize_mesh = quantize;
        s.rigid = rigid;
        s.binary = binary;
        s.short_rotations = short_rotations;
        return s;
    }
};

// Every --compress x --quantize-mesh x --transforms x .glb/.gltf, and meshopt's --short-rotations (.glb).
inline std::vector<OptionCase> everyOptionCase() {
    std::vector<OptionCase> cases;
    for (Compression compression : {Compression::none, Compression::meshopt, Compression::draco})
        for (bool quantize : {false, true})
            for (bool rigid : {false, true})
                for (bool binary : {true, false}) cases.push_back(OptionCase{compression, quantize, rigid, binary});
    for (bool quantize : {false, true})
        for (bool rigid : {false, true}) cases.push_back(OptionCase{Compression::meshopt, quantize, rigid, true, true});
    return cases;
}

inline bool compressionBuiltIn(Compression compression) {
    return (compression != Compression::meshopt || meshoptAvailable()) &&
           (compression != Compression::draco || dracoAvailable());
}

}  // namespace hyperskin::test
