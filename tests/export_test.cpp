// hyperskin tests: glTF export (skin, joints, animation, buffers). API and license in src/hyperskin.h.
#include "compressed_output.h"
#include "gltf_files.h"
#include "helpers.h"
#include "internal.h"

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include <array>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>

namespace hyperskin::test {
namespace {

namespace fs = std::filesystem;
using Eigen::Matrix3d;
using Eigen::Matrix4d;
using Eigen::Quaterniond;
using Eigen::Vector3d;

// ---------------------------------------------------------------------------------------------
// Inputs
// ---------------------------------------------------------------------------------------------

// Largest-remainder rounding of the weights to 8 or 16 bits (exact column sums), 4S x V streams;
// `skinning.weights` becomes the dequantised values. Local so the export tests need no quantize.cpp.
QuantizedSkin localQuantize(Skinning& skinning, int bits) {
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
Eigen::MatrixXd localSkin(const Eigen::Matrix3Xf& rest, const Skinning& skinning) {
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

std::string tempPath(const std::string& name) {
    const fs::path folder = fs::temp_directory_path() / "hyperskin_export_test";
    fs::create_directories(folder);
    return (folder / name).string();
}

// ---------------------------------------------------------------------------------------------
// Reading the output back and evaluating its skin
// ---------------------------------------------------------------------------------------------

// count x components doubles (float and normalized/unnormalized integer components).
std::vector<double> readAccessor(const tinygltf::Model& model, int index, bool raw = false) {
    const tinygltf::Accessor& accessor = model.accessors.at(size_t(index));
    const bool normalized = accessor.normalized && !raw;
    const int components = tinygltf::GetNumComponentsInType(uint32_t(accessor.type));
    const int size = tinygltf::GetComponentSizeInBytes(uint32_t(accessor.componentType));
    auto component = [&](const unsigned char* p, int type) -> double {
        switch (type) {
            case TINYGLTF_COMPONENT_TYPE_FLOAT: {
                float f;
                std::memcpy(&f, p, 4);
                return f;
            }
            case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return normalized ? p[0] / 255.0 : p[0];
            case TINYGLTF_COMPONENT_TYPE_BYTE: {
                int8_t b;
                std::memcpy(&b, p, 1);
                return normalized ? std::max(b / 127.0, -1.0) : b;
            }
            case TINYGLTF_COMPONENT_TYPE_SHORT: {
                int16_t h;
                std::memcpy(&h, p, 2);
                return normalized ? std::max(h / 32767.0, -1.0) : h;
            }
            case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
                uint16_t u;
                std::memcpy(&u, p, 2);
                return normalized ? u / 65535.0 : u;
            }
            case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
                uint32_t u;
                std::memcpy(&u, p, 4);
                return u;
            }
            default: ADD_FAILURE() << "unexpected component type " << type; return 0;
        }
    };
    auto viewData = [&](int view_index, size_t offset) {
        const tinygltf::BufferView& view = model.bufferViews.at(size_t(view_index));
        return model.buffers.at(size_t(view.buffer)).data.data() + view.byteOffset + offset;
    };
    // Zeros without a bufferView (a sparse accessor over zeros), then the sparse elements substituted.
    std::vector<double> out(accessor.count * size_t(components), 0.0);
    if (accessor.bufferView >= 0) {
        const size_t stride = accessor.ByteStride(model.bufferViews.at(size_t(accessor.bufferView)));
        const unsigned char* base = viewData(accessor.bufferView, accessor.byteOffset);
        for (size_t e = 0; e < accessor.count; ++e)
            for (int c = 0; c < components; ++c)
                out[e * size_t(components) + size_t(c)] = component(base + e * stride + size_t(c * size), accessor.componentType);
    }
    if (accessor.sparse.isSparse) {
        const int index_type = accessor.sparse.indices.componentType;
        const size_t index_size = size_t(tinygltf::GetComponentSizeInBytes(uint32_t(index_type)));
        const unsigned char* indices = viewData(accessor.sparse.indices.bufferView, size_t(accessor.sparse.indices.byteOffset));
        const unsigned char* values = viewData(accessor.sparse.values.bufferView, size_t(accessor.sparse.values.byteOffset));
        for (size_t e = 0; e < size_t(accessor.sparse.count); ++e) {
            uint32_t at = 0;
            std::memcpy(&at, indices + e * index_size, index_size);  // little-endian, as glTF stores it
            for (int c = 0; c < components; ++c)
                out.at(size_t(at) * size_t(components) + size_t(c)) =
                    component(values + (e * size_t(components) + size_t(c)) * size_t(size), accessor.componentType);
        }
    }
    return out;
}

// Raw integer components (for the weight sums).
std::vector<uint32_t> readIntegers(const tinygltf::Model& model, int index) {
    const std::vector<double> values = readAccessor(model, index, /*raw=*/true);
    return std::vector<uint32_t>(values.begin(), values.end());
}

struct Trs {
    Vector3d t = Vector3d::Zero();
    Quaterniond r = Quaterniond::Identity();
    Vector3d s = Vector3d::Ones();
    Matrix4d matrix;  // used when `has_matrix`
    bool has_matrix = false;
};

Trs defaultTrs(const tinygltf::Node& node) {
    Trs trs;
    if (node.matrix.size() == 16) {
        trs.has_matrix = true;
        for (int c = 0; c < 4; ++c)
            for (int r = 0; r < 4; ++r) trs.matrix(r, c) = node.matrix[size_t(4 * c + r)];
    }
    if (node.translation.size() == 3) trs.t = Vector3d(node.translation[0], node.translation[1], node.translation[2]);
    if (node.rotation.size() == 4) trs.r = Quaterniond(node.rotation[3], node.rotation[0], node.rotation[1], node.rotation[2]);
    if (node.scale.size() == 3) trs.s = Vector3d(node.scale[0], node.scale[1], node.scale[2]);
    return trs;
}

Matrix4d trsMatrix(const Trs& trs) {
    if (trs.has_matrix) return trs.matrix;
    Eigen::Affine3d a = Eigen::Affine3d::Identity();
    a.translate(trs.t);
    a.rotate(trs.r.normalized());
    a.scale(trs.s);
    return a.matrix();
}

// Node poses of `animation` at time t (-1: no animation, the default pose).
std::vector<Trs> samplePose(const tinygltf::Model& model, int animation, double t) {
    std::vector<Trs> pose;
    for (const tinygltf::Node& node : model.nodes) pose.push_back(defaultTrs(node));
    if (animation < 0) return pose;
    const tinygltf::Animation& anim = model.animations.at(size_t(animation));
    for (const tinygltf::AnimationChannel& channel : anim.channels) {
        const tinygltf::AnimationSampler& sampler = anim.samplers.at(size_t(channel.sampler));
        const std::vector<double> input = readAccessor(model, sampler.input);
        const std::vector<double> output = readAccessor(model, sampler.output);
        const size_t n = input.size(), width = output.size() / n;
        size_t k = 0;
        while (k + 1 < n && input[k + 1] <= t) ++k;
        size_t k1 = std::min(k + 1, n - 1);
        double u = (k1 == k || t <= input[k]) ? 0.0 : (t - input[k]) / (input[k1] - input[k]);
        if (sampler.interpolation == "STEP") u = 0;
        u = std::clamp(u, 0.0, 1.0);
        Trs& trs = pose[size_t(channel.target_node)];
        if (channel.target_path == "rotation") {
            Quaterniond a(output[k * 4 + 3], output[k * 4], output[k * 4 + 1], output[k * 4 + 2]);
            Quaterniond b(output[k1 * 4 + 3], output[k1 * 4], output[k1 * 4 + 1], output[k1 * 4 + 2]);
            trs.r = a.slerp(u, b);
        } else if (channel.target_path == "translation" || channel.target_path == "scale") {
            Vector3d a(output[k * 3], output[k * 3 + 1], output[k * 3 + 2]);
            Vector3d b(output[k1 * 3], output[k1 * 3 + 1], output[k1 * 3 + 2]);
            (channel.target_path == "translation" ? trs.t : trs.s) = (1 - u) * a + u * b;
        }
        (void)width;
    }
    return pose;
}

std::vector<Matrix4d> worldMatrices(const tinygltf::Model& model, const std::vector<Trs>& pose) {
    std::vector<int> parent(model.nodes.size(), -1);
    for (size_t n = 0; n < model.nodes.size(); ++n)
        for (int child : model.nodes[n].children) parent[size_t(child)] = int(n);
    std::vector<Matrix4d> world(model.nodes.size());
    std::function<Matrix4d(int)> compute = [&](int n) -> Matrix4d {
        const Matrix4d local = trsMatrix(pose[size_t(n)]);
        return parent[size_t(n)] < 0 ? local : Matrix4d(compute(parent[size_t(n)]) * local);
    };
    for (size_t n = 0; n < model.nodes.size(); ++n) world[n] = compute(int(n));
    return world;
}

// Skinned POSITION of primitive `p` of the mesh of skinned node `node`: 3 x V.
Eigen::Matrix3Xd skinnedPositions(const tinygltf::Model& model, int node, int p, const std::vector<Matrix4d>& world) {
    const tinygltf::Node& n = model.nodes.at(size_t(node));
    const tinygltf::Skin& skin = model.skins.at(size_t(n.skin));
    const tinygltf::Primitive& primitive = model.meshes.at(size_t(n.mesh)).primitives.at(size_t(p));
    const std::vector<double> ibm = readAccessor(model, skin.inverseBindMatrices);
    std::vector<Matrix4d> joint(skin.joints.size());
    for (size_t j = 0; j < skin.joints.size(); ++j)
        joint[j] = world[size_t(skin.joints[j])] * Eigen::Map<const Matrix4d>(&ibm[16 * j]);
    const std::vector<double> position = readAccessor(model, primitive.attributes.at("POSITION"));
    const size_t V = position.size() / 3;
    Eigen::Matrix3Xd out = Eigen::Matrix3Xd::Zero(3, Eigen::Index(V));
    for (int set = 0; primitive.attributes.count("JOINTS_" + std::to_string(set)); ++set) {
        const std::vector<double> joints = readAccessor(model, primitive.attributes.at("JOINTS_" + std::to_string(set)));
        const std::vector<double> weights = readAccessor(model, primitive.attributes.at("WEIGHTS_" + std::to_string(set)));
        for (size_t i = 0; i < V; ++i)
            for (int c = 0; c < 4; ++c) {
                const double w = weights[4 * i + size_t(c)];
                if (w == 0) continue;
                const Eigen::Vector4d x(position[3 * i], position[3 * i + 1], position[3 * i + 2], 1.0);
                out.col(Eigen::Index(i)) += w * (joint[size_t(joints[4 * i + size_t(c)])] * x).head<3>();
            }
    }
    return out;
}

// Checks the skinned output of node `node` primitive `p` against 3F x V `expected` at the clip's keys.
void expectAnimationMatches(const tinygltf::Model& model, int animation, int node, int p, const AnimatedMesh& mesh,
                            const Eigen::MatrixXd& expected, double tolerance) {
    for (int k = 0; k < int(mesh.times.size()); ++k) {
        const std::vector<Matrix4d> world = worldMatrices(model, samplePose(model, animation, mesh.times(k)));
        const Eigen::Matrix3Xd got = skinnedPositions(model, node, p, world);
        const Eigen::MatrixXd want = expected.middleRows(3 * k, 3);
        expectMatrixNear(got, want, tolerance, "frame " + std::to_string(k));
    }
}

// Runs tests/validate.mjs on the files; skips when node or the validator package is missing.
void expectValid(const std::vector<std::string>& files) {
    if (!validatorInstalled())
        GTEST_SKIP() << "glTF validator not installed (run `npm install` at " << repositoryRoot().string() << ")";
    expectValidatorPasses(files, tempPath("validate.log"));
}

// ---------------------------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------------------------

struct BarCase {
    AnimatedMesh mesh;
    Skinning skinning;
    QuantizedSkin quantized;
    Eigen::MatrixXd expected;  // 3F x V: LBS with the dequantised weights
};

BarCase makeBarCase(int frames) {
    BarCase c;
    c.mesh = makeTwoBoneBar(frames, &c.skinning);
    c.quantized = localQuantize(c.skinning, 8);
    c.expected = localSkin(c.mesh.rest, c.skinning);
    return c;
}

class ExportBar : public ::testing::TestWithParam<bool> {};

TEST_P(ExportBar, ObjInputRoundTripsThroughTheSkin) {
    const bool binary = GetParam();
    BarCase c = makeBarCase(10);
    Scene scene;
    scene.path = "bar_frames";
    scene.meshes.push_back(c.mesh);
    const std::string path = tempPath(binary ? "bar.glb" : "bar.gltf");
    ExportSettings settings;
    settings.binary = binary;
    ExportStats stats;
    std::vector<std::string> warnings;
    const Status status = writeGltf(scene, {c.skinning}, {c.quantized}, path, settings, &stats, &warnings);
    ASSERT_TRUE(status.ok) << status.message;
    EXPECT_TRUE(warnings.empty()) << warnings.front();
    EXPECT_EQ(stats.file_bytes, int64_t(fs::file_size(path)));
    const int64_t V = c.mesh.rest.cols(), F = c.mesh.times.size();
    EXPECT_EQ(stats.skin_bytes, 8 * V);          // JOINTS_0 + WEIGHTS_0, one byte per component
    EXPECT_EQ(stats.inverse_bind_bytes, 2 * 64);  // two bones, no static joint
    // Per bone translation + rotation (+ joint rotation/scale when needed), 4 bytes per float.
    EXPECT_GE(stats.animation_bytes, 4 * F + 2 * (12 + 16) * F);

    tinygltf::Model model = loadModel(path, true);
    ASSERT_EQ(model.skins.size(), 1u);
    ASSERT_EQ(model.meshes.size(), 1u);
    ASSERT_EQ(model.animations.size(), 1u);
    EXPECT_EQ(model.animations[0].name, "bend");
    EXPECT_EQ(model.asset.generator, "hyperskin " HYPERSKIN_VERSION);
    EXPECT_EQ(model.buffers.size(), 1u);
    const tinygltf::Primitive& primitive = model.meshes[0].primitives[0];
    EXPECT_TRUE(primitive.targets.empty());
    const tinygltf::Accessor& joints = model.accessors[size_t(primitive.attributes.at("JOINTS_0"))];
    const tinygltf::Accessor& weights = model.accessors[size_t(primitive.attributes.at("WEIGHTS_0"))];
    EXPECT_EQ(joints.componentType, TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE);
    EXPECT_EQ(weights.componentType, TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE);
    EXPECT_TRUE(weights.normalized);
    EXPECT_EQ(primitive.attributes.count("JOINTS_1"), 0u);
    const std::vector<uint32_t> raw = readIntegers(model, primitive.attributes.at("WEIGHTS_0"));
    for (size_t i = 0; i < raw.size() / 4; ++i)
        ASSERT_EQ(raw[4 * i] + raw[4 * i + 1] + raw[4 * i + 2] + raw[4 * i + 3], 255u) << "vertex " << i;

    int skinned_node = -1;
    for (size_t n = 0; n < model.nodes.size(); ++n)
        if (model.nodes[n].skin >= 0) skinned_node = int(n);
    ASSERT_GE(skinned_node, 0);
    // Rest pose (no animation) shows POSITION = rest.
    const Eigen::Matrix3Xd rest = skinnedPositions(model, skinned_node, 0, worldMatrices(model, samplePose(model, -1, 0)));
    expectMatrixNear(rest, c.mesh.rest.cast<double>(), 1e-6, "rest pose");
    expectAnimationMatches(model, 0, skinned_node, 0, c.mesh, c.expected, 1e-5);
    expectValid({path});
}

INSTANTIATE_TEST_SUITE_P(Export, ExportBar, ::testing::Values(true, false),
                         [](const ::testing::TestParamInfo<bool>& param) { return param.param ? "Glb" : "Gltf"; });

TEST(Export, SixteenBitAndFloatWeights) {
    BarCase c = makeBarCase(6);
    Scene scene;
    scene.meshes.push_back(c.mesh);
    Skinning skinning16;
    makeTwoBoneBar(6, &skinning16);
    const QuantizedSkin q16 = localQuantize(skinning16, 16);
    const std::string path16 = tempPath("bar16.glb");
    ASSERT_TRUE(writeGltf(scene, {skinning16}, {q16}, path16, ExportSettings{}, nullptr, nullptr).ok);
    tinygltf::Model model = loadModel(path16, true);
    const tinygltf::Primitive& primitive = model.meshes[0].primitives[0];
    EXPECT_EQ(model.accessors[size_t(primitive.attributes.at("WEIGHTS_0"))].componentType,
              TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT);
    const std::vector<uint32_t> raw = readIntegers(model, primitive.attributes.at("WEIGHTS_0"));
    for (size_t i = 0; i < raw.size() / 4; ++i)
        ASSERT_EQ(raw[4 * i] + raw[4 * i + 1] + raw[4 * i + 2] + raw[4 * i + 3], 65535u) << "vertex " << i;
    expectAnimationMatches(model, 0, 0, 0, c.mesh, localSkin(c.mesh.rest, skinning16), 1e-5);

    // No quantized streams: float weights from the solve.
    Skinning truth;
    makeTwoBoneBar(6, &truth);
    const std::string path_float = tempPath("bar_float.glb");
    ASSERT_TRUE(writeGltf(scene, {truth}, {}, path_float, ExportSettings{}, nullptr, nullptr).ok);
    model = loadModel(path_float, true);
    EXPECT_EQ(model.accessors[size_t(model.meshes[0].primitives[0].attributes.at("WEIGHTS_0"))].componentType,
              TINYGLTF_COMPONENT_TYPE_FLOAT);
    expectAnimationMatches(model, 0, 0, 0, c.mesh, c.mesh.frames.cast<double>(), 1e-5);
    expectValid({path16, path_float});
}

// A hand-built morph-target document: node 0 (translated, rotated, scaled) shows mesh 0 with the bar
// as primitive 0 (one target per frame, one-hot weights animation) and a static quad as primitive 1;
// node 1 shows the same mesh and is not converted; animation 1 moves node 1; a PNG texture.
struct MorphDocument {
    std::shared_ptr<Document> document;
    AnimatedMesh mesh;
    Matrix4d bind;
};

// The scene an import of the document would give: its one morphed instance.
Scene sceneOf(const MorphDocument& d) {
    Scene scene;
    scene.path = d.document->path;
    scene.document = d.document;
    scene.meshes.push_back(d.mesh);
    return scene;
}

template <typename T>
int addData(tinygltf::Model& model, const std::vector<T>& values, int component_type, int type, int count,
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

MorphDocument makeMorphDocument(const BarCase& c) {
    MorphDocument d;
    d.document = std::make_shared<Document>();
    d.document->path = tempPath("hand_built_input.gltf");
    tinygltf::Model& model = d.document->model;
    model.asset.version = "2.0";
    model.buffers.emplace_back();
    const int F = int(c.mesh.times.size()), V = int(c.mesh.rest.cols());
    Eigen::Affine3d bind = Eigen::Affine3d::Identity();
    bind.translate(Vector3d(0.5, -0.25, 0.1));
    bind.rotate(Eigen::AngleAxisd(0.7, Vector3d(1, 2, 3).normalized()));
    bind.scale(2.0);
    d.bind = bind.matrix();
    const Matrix3d linear_inverse = bind.linear().inverse();
    const Eigen::Affine3d inverse = bind.inverse();

    std::vector<float> positions, texcoords;
    for (int i = 0; i < V; ++i) {
        const Vector3d local = inverse * c.mesh.rest.col(i).cast<double>();
        for (int r = 0; r < 3; ++r) positions.push_back(float(local(r)));
        texcoords.push_back(float(i % 12) / 12.0f);
        texcoords.push_back(float(i / 12) / 20.0f);
    }
    tinygltf::Primitive bar;
    bar.attributes["POSITION"] = addData(model, positions, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, V, true, 34962);
    bar.attributes["TEXCOORD_0"] = addData(model, texcoords, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC2, V, false, 34962);
    std::vector<uint16_t> indices;
    for (Eigen::Index e = 0; e < c.mesh.triangles.size(); ++e) indices.push_back(uint16_t(c.mesh.triangles(e)));
    bar.indices = addData(model, indices, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT, TINYGLTF_TYPE_SCALAR,
                          int(indices.size()), false, 34963);
    bar.material = 0;
    bar.mode = TINYGLTF_MODE_TRIANGLES;
    tinygltf::Primitive quad;
    quad.mode = TINYGLTF_MODE_TRIANGLES;
    const std::vector<float> quad_positions = {0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0};
    quad.attributes["POSITION"] = addData(model, quad_positions, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, 4, true, 34962);
    const std::vector<uint16_t> quad_indices = {0, 1, 2, 0, 2, 3};
    quad.indices = addData(model, quad_indices, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT, TINYGLTF_TYPE_SCALAR, 6, false, 34963);
    // Quad targets: target 0 lifts it by 0.1 in z (default weight 0.5, baked into the skinned copy);
    // the others are sparse accessors without a buffer view that change nothing.
    const std::vector<float> lift = {0, 0, 0.1f, 0, 0, 0.1f, 0, 0, 0.1f, 0, 0, 0.1f};
    const int quad_lift = addData(model, lift, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, 4, true, 34962);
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
    const int quad_target = int(model.accessors.size()) - 1;
    for (int k = 0; k < F; ++k) {
        std::vector<float> delta;
        for (int i = 0; i < V; ++i) {
            const Vector3d dw = c.mesh.frames.block<3, 1>(3 * k, i).cast<double>() - c.mesh.rest.col(i).cast<double>();
            const Vector3d dl = linear_inverse * dw;
            for (int r = 0; r < 3; ++r) delta.push_back(float(dl(r)));
        }
        bar.targets.push_back({{"POSITION", addData(model, delta, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, V, true, 34962)}});
        quad.targets.push_back({{"POSITION", k == 0 ? quad_lift : quad_target}});
    }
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

    tinygltf::Node node0, node1;
    node0.name = "BarNode";
    node0.mesh = 0;
    const Quaterniond rotation(bind.linear() / 2.0);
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

    // Animation 0: one-hot weights at each key, one sampler shared by both nodes' channels.
    std::vector<float> times(c.mesh.times.data(), c.mesh.times.data() + F), one_hot;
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

    // Texture: a 1x1 PNG in a buffer view.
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

    d.mesh = c.mesh;
    d.mesh.label = "node 'BarNode' mesh 'Bar' primitive 0";
    d.mesh.node = 0;
    d.mesh.mesh = 0;
    d.mesh.primitive = 0;
    d.mesh.bind = d.bind;
    return d;
}

TEST(Export, MorphDocumentKeepsEverythingElse) {
    BarCase c = makeBarCase(8);
    MorphDocument d = makeMorphDocument(c);
    // The hand-built input is itself valid glTF.
    {
        tinygltf::TinyGLTF writer;
        std::ofstream out(tempPath("hand_built_input.glb"), std::ios::binary);
        ASSERT_TRUE(writer.WriteGltfSceneToStream(&d.document->model, out, false, true));
    }
    const Scene scene = sceneOf(d);
    for (bool binary : {true, false}) {
        SCOPED_TRACE(binary ? "glb" : "gltf");
        const std::string path = tempPath(binary ? "morph.glb" : "morph.gltf");
        ExportSettings settings;
        settings.binary = binary;
        std::vector<std::string> warnings;
        ExportStats stats;
        const Status status = writeGltf(scene, {c.skinning}, {c.quantized}, path, settings, &stats, &warnings);
        ASSERT_TRUE(status.ok) << status.message;
        EXPECT_TRUE(warnings.empty()) << warnings.front();
        EXPECT_EQ(stats.inverse_bind_bytes, 3 * 64);  // two bones and the static joint

        tinygltf::Model model = loadModel(path, true);
        ASSERT_EQ(model.animations.size(), 2u);
        EXPECT_EQ(model.animations[0].name, "bend");
        EXPECT_EQ(model.animations[1].name, "idle");
        // Node 1 keeps the original mesh with its targets and weight channel; node 0 has a copy.
        ASSERT_EQ(model.meshes.size(), 2u);
        EXPECT_EQ(model.nodes[1].mesh, 0);
        EXPECT_EQ(model.meshes[0].primitives[0].targets.size(), 8u);
        const tinygltf::Accessor& kept_sparse = model.accessors[size_t(model.meshes[0].primitives[1].targets[1].at("POSITION"))];
        EXPECT_TRUE(kept_sparse.sparse.isSparse);
        EXPECT_EQ(kept_sparse.bufferView, -1);
        EXPECT_EQ(model.nodes[0].mesh, 1);
        EXPECT_EQ(model.nodes[0].skin, 0);
        const tinygltf::Mesh& skinned = model.meshes[1];
        EXPECT_TRUE(skinned.weights.empty());
        EXPECT_FALSE(skinned.extras.IsObject() && skinned.extras.Has("targetNames"));
        for (const tinygltf::Primitive& primitive : skinned.primitives) {
            EXPECT_TRUE(primitive.targets.empty());
            EXPECT_EQ(primitive.attributes.count("JOINTS_0"), 1u);
            EXPECT_EQ(primitive.attributes.count("WEIGHTS_0"), 1u);
        }
        EXPECT_EQ(skinned.primitives[0].attributes.count("TEXCOORD_0"), 1u);
        EXPECT_EQ(skinned.primitives[0].material, 0);
        int weight_channels = 0;
        for (const tinygltf::AnimationChannel& channel : model.animations[0].channels)
            if (channel.target_path == "weights") {
                EXPECT_EQ(channel.target_node, 1);
                ++weight_channels;
            }
        EXPECT_EQ(weight_channels, 1);
        ASSERT_EQ(model.images.size(), 1u);
        EXPECT_GE(model.images[0].bufferView, 0);
        EXPECT_EQ(model.images[0].image.size(), 68u);
        EXPECT_EQ(model.materials.size(), 1u);
        EXPECT_EQ(model.buffers.size(), 1u);

        expectAnimationMatches(model, 0, 0, 0, d.mesh, c.expected, 1e-5);
        // The static quad stays where node 0 showed it.
        const std::vector<Matrix4d> world = worldMatrices(model, samplePose(model, 0, 0.1));
        const Eigen::Matrix3Xd quad = skinnedPositions(model, 0, 1, world);
        Eigen::Matrix3Xd want(3, 4);
        const Eigen::Affine3d bind(d.bind);
        want << bind * Vector3d(0, 0, 0.05), bind * Vector3d(1, 0, 0.05), bind * Vector3d(1, 1, 0.05),
            bind * Vector3d(0, 1, 0.05);
        expectMatrixNear(quad, want, 1e-6, "static primitive");
        expectValid({tempPath("hand_built_input.glb"), path});
    }
}

TEST(Export, ImageMimeTypeIsTheFormatOfItsBytes) {
    // The PNG of the morph document declared as a JPEG: the validator rejects that (IMAGE_MIME_TYPE_INVALID), and
    // engines that pick a decoder by it fail. The output says what the bytes are, with a warning.
    BarCase c = makeBarCase(5);
    MorphDocument d = makeMorphDocument(c);
    d.document->model.images.at(0).mimeType = "image/jpeg";
    const Scene scene = sceneOf(d);
    for (bool binary : {true, false}) {
        SCOPED_TRACE(binary ? "glb" : "gltf");
        const std::string path = tempPath(binary ? "mime.glb" : "mime.gltf");
        ExportSettings settings;
        settings.binary = binary;
        std::vector<std::string> warnings;
        const Status status = writeGltf(scene, {c.skinning}, {c.quantized}, path, settings, nullptr, &warnings);
        ASSERT_TRUE(status.ok) << status.message;
        ASSERT_EQ(warnings.size(), 1u);
        EXPECT_EQ(warnings[0], "image 0 'pixel': its mimeType is 'image/jpeg' but its data is image/png; written as image/png");
        const tinygltf::Model model = loadModel(path, true);
        ASSERT_EQ(model.images.size(), 1u);
        EXPECT_EQ(model.images[0].mimeType, "image/png");
        expectValid({path});
    }
}

TEST(Export, EmptyObjectsAreWrittenAsObjectsNotNull) {
    // Debian's tinygltf 2.7 writes an object with only default fields as null (tinygltf issue #457): here an
    // empty node in the scene, an empty scene, an empty sampler and an empty KHR_materials_unlit. glTF
    // forbids null, and tinygltf itself cannot read such a file back.
    BarCase c = makeBarCase(5);
    MorphDocument d = makeMorphDocument(c);
    tinygltf::Model& input = d.document->model;
    input.nodes.emplace_back();
    input.scenes.at(0).nodes.push_back(int(input.nodes.size()) - 1);
    input.scenes.emplace_back();
    input.samplers.emplace_back();
    input.materials.at(0).extensions["KHR_materials_unlit"] = tinygltf::Value(tinygltf::Value::Object());
    input.extensionsUsed.push_back("KHR_materials_unlit");
    const Scene scene = sceneOf(d);
    for (bool binary : {true, false}) {
        SCOPED_TRACE(binary ? "glb" : "gltf");
        const std::string path = tempPath(binary ? "empty_objects.glb" : "empty_objects.gltf");
        ExportSettings settings;
        settings.binary = binary;
        const Status status = writeGltf(scene, {c.skinning}, {c.quantized}, path, settings, nullptr, nullptr);
        ASSERT_TRUE(status.ok) << status.message;
        const tinygltf::Model model = loadModel(path, true);
        ASSERT_EQ(model.scenes.size(), 2u);
        int empty_nodes = 0;  // the one added above, still in scene 0
        for (int n : model.scenes[0].nodes) {
            const tinygltf::Node& node = model.nodes.at(size_t(n));
            empty_nodes += node.name.empty() && node.mesh < 0 && node.children.empty() && node.translation.empty() &&
                           node.rotation.empty() && node.scale.empty() && node.matrix.empty();
        }
        EXPECT_EQ(empty_nodes, 1);
        EXPECT_EQ(model.samplers.size(), input.samplers.size());
        EXPECT_EQ(model.materials.at(0).extensions.count("KHR_materials_unlit"), 1u);
        std::ifstream in(path, std::ios::binary);
        const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
        EXPECT_EQ(text.find("null"), std::string::npos);
        expectValid({path});
    }
}

TEST(Export, SamplerNamesAndSkinExtrasAreKept) {
    // Debian's tinygltf 2.7 reads a texture sampler's name and a skin's extras but does not write them.
    BarCase c = makeBarCase(5);
    MorphDocument d = makeMorphDocument(c);
    tinygltf::Model& input = d.document->model;
    tinygltf::Sampler sampler;
    sampler.name = "clamped";
    sampler.wrapS = TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE;
    sampler.extras = tinygltf::Value(tinygltf::Value::Object{{"note", tinygltf::Value(std::string("sampler"))}});
    input.samplers.push_back(sampler);
    input.textures.at(0).sampler = 0;
    tinygltf::Skin skin;  // a skin of node 'Copy' that no mesh uses: carried over as it is
    skin.name = "unused";
    skin.joints = {1};
    skin.extras = tinygltf::Value(tinygltf::Value::Object{{"level", tinygltf::Value(3)}});
    input.skins.push_back(skin);
    const Scene scene = sceneOf(d);
    for (bool binary : {true, false}) {
        SCOPED_TRACE(binary ? "glb" : "gltf");
        const std::string path = tempPath(binary ? "names_extras.glb" : "names_extras.gltf");
        ExportSettings settings;
        settings.binary = binary;
        const Status status = writeGltf(scene, {c.skinning}, {c.quantized}, path, settings, nullptr, nullptr);
        ASSERT_TRUE(status.ok) << status.message;
        const tinygltf::Model model = loadModel(path, true);
        ASSERT_EQ(model.samplers.size(), 1u);
        EXPECT_EQ(model.samplers[0].name, "clamped");
        EXPECT_EQ(model.samplers[0].wrapS, TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE);
        ASSERT_TRUE(model.samplers[0].extras.IsObject());
        EXPECT_EQ(model.samplers[0].extras.Get("note").Get<std::string>(), "sampler");
        const tinygltf::Skin* kept = nullptr;
        for (const tinygltf::Skin& s : model.skins)
            if (s.name == "unused") kept = &s;
        ASSERT_NE(kept, nullptr);
        ASSERT_TRUE(kept->extras.IsObject());
        EXPECT_EQ(kept->extras.Get("level").Get<int>(), 3);
        expectValid({path});
    }
}

TEST(Export, TwoConvertedNodesSharingAMeshGetOneSkinEach) {
    BarCase c = makeBarCase(5);
    MorphDocument d = makeMorphDocument(c);
    // Node 1 shows the same mesh at translation (0, 3, 0); its instance is solved too.
    AnimatedMesh second = d.mesh;
    second.label = "node 'Copy' mesh 'Bar' primitive 0";
    second.node = 1;
    Eigen::Affine3d bind1 = Eigen::Affine3d::Identity();
    bind1.translate(Vector3d(0, 3, 0));
    second.bind = bind1.matrix();
    const Eigen::Affine3d to_second = bind1 * Eigen::Affine3d(d.bind).inverse();
    for (int i = 0; i < int(second.rest.cols()); ++i)
        second.rest.col(i) = (to_second * d.mesh.rest.col(i).cast<double>()).cast<float>();
    Skinning skinning1 = c.skinning;
    for (int k = 0; k < int(second.times.size()); ++k)
        for (int j = 0; j < 2; ++j)
            skinning1.transforms.block<3, 1>(3 * k, 4 * j + 3) -= skinning1.transforms.block<3, 3>(3 * k, 4 * j) * Vector3d(0, 0.5, 0);
    const Eigen::MatrixXd expected1 = localSkin(second.rest, skinning1);
    second.frames = expected1.cast<float>();
    Scene scene;
    scene.document = d.document;
    scene.meshes = {d.mesh, second};
    const std::string path = tempPath("two_nodes.glb");
    std::vector<std::string> warnings;
    const Status status = writeGltf(scene, {c.skinning, skinning1}, {c.quantized, localQuantize(skinning1, 8)}, path,
                                    ExportSettings{}, nullptr, &warnings);
    ASSERT_TRUE(status.ok) << status.message;
    // Node 1 has its own TRS animation ('idle'), which no longer moves its static quad: the skinned node drops
    // the channel (nothing else hangs on node 1), and with it 'idle', which animated nothing else.
    ASSERT_EQ(warnings.size(), 2u);
    EXPECT_NE(warnings[0].find("'Copy'"), std::string::npos) << warnings[0];
    EXPECT_NE(warnings[1].find("'idle'"), std::string::npos) << warnings[1];
    tinygltf::Model model = loadModel(path, true);
    ASSERT_EQ(model.skins.size(), 2u);
    ASSERT_EQ(model.meshes.size(), 2u);
    EXPECT_NE(model.nodes[0].mesh, model.nodes[1].mesh);
    EXPECT_NE(model.nodes[0].skin, model.nodes[1].skin);
    for (const tinygltf::Mesh& mesh : model.meshes)
        for (const tinygltf::Primitive& primitive : mesh.primitives) EXPECT_TRUE(primitive.targets.empty());
    ASSERT_EQ(model.animations.size(), 1u);
    for (const tinygltf::AnimationChannel& channel : model.animations[0].channels) EXPECT_NE(channel.target_path, "weights");
    std::set<std::string> names;
    for (const tinygltf::Node& node : model.nodes) names.insert(node.name);
    EXPECT_TRUE(names.count("hs_bone_3") && names.count("hs_joint_3") && !names.count("hs_bone_4"));
    expectAnimationMatches(model, 0, 0, 0, d.mesh, c.expected, 1e-5);
    expectAnimationMatches(model, 0, 1, 0, second, localSkin(second.rest, skinning1), 1e-5);
    expectValid({path});
}

// Each vertex blends 5 of 6 bones (two JOINTS/WEIGHTS sets), or 300 bones (UNSIGNED_SHORT joints).
Skinning spreadWeights(const AnimatedMesh& mesh, int bones, int influences) {
    const int V = int(mesh.rest.cols()), F = int(mesh.times.size());
    Skinning s;
    std::vector<Eigen::Triplet<double>> w;
    for (int i = 0; i < V; ++i) {
        double sum = 0;
        std::vector<double> raw;
        for (int e = 0; e < influences; ++e) raw.push_back(1.0 + (i * 7 + e * 3) % 5), sum += raw.back();
        for (int e = 0; e < influences; ++e) w.emplace_back((i + e * 37) % bones, i, raw[size_t(e)] / sum);
    }
    s.weights.resize(bones, V);
    s.weights.setFromTriplets(w.begin(), w.end());
    s.transforms.resize(3 * F, 4 * bones);
    for (int k = 0; k < F; ++k)
        for (int j = 0; j < bones; ++j)
            s.transforms.block<3, 4>(3 * k, 4 * j) =
                rigid(Vector3d(1, j % 3, 1), 0.01 * k * (j % 7), Vector3d(0.01 * k, 0.002 * j, 0));
    return s;
}

TEST(Export, ManyInfluencesAndManyJoints) {
    std::vector<std::string> written;
    for (const auto& [bones, influences] : {std::pair<int, int>{6, 5}, std::pair<int, int>{300, 2}}) {
        SCOPED_TRACE(std::to_string(bones) + " bones");
        AnimatedMesh mesh = makeTwoBoneBar(4, nullptr);
        const Skinning truth = spreadWeights(mesh, bones, influences);
        mesh.frames = localSkin(mesh.rest, truth).cast<float>();
        Scene scene;
        scene.meshes.push_back(mesh);
        for (bool quantize : {true, false}) {
            Skinning skinning = truth;
            std::vector<QuantizedSkin> quantized;
            if (quantize) quantized.push_back(localQuantize(skinning, 16));
            const std::string path =
                tempPath("many_" + std::to_string(bones) + (quantize ? "_q" : "_f") + ".glb");
            const Status status = writeGltf(scene, {skinning}, quantized, path, ExportSettings{}, nullptr, nullptr);
            ASSERT_TRUE(status.ok) << status.message;
            tinygltf::Model model = loadModel(path, true);
            const tinygltf::Primitive& primitive = model.meshes[0].primitives[0];
            EXPECT_EQ(primitive.attributes.count("JOINTS_1"), influences > 4 ? 1u : 0u);
            EXPECT_EQ(primitive.attributes.count("WEIGHTS_1"), influences > 4 ? 1u : 0u);
            EXPECT_EQ(model.accessors[size_t(primitive.attributes.at("JOINTS_0"))].componentType,
                      bones > 256 ? TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT : TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE);
            expectAnimationMatches(model, 0, 0, 0, mesh, localSkin(mesh.rest, skinning), 1e-5);
            written.push_back(path);
        }
    }
    expectValid(written);
}

TEST(Export, AffineBoneDecompositionIsContinuous) {
    // Two bones with scale, shear, a mirror and a rotation of more than a full turn; the singular
    // values of bone 0 cross at the middle frame.
    const int F = 41;
    AnimatedMesh mesh = makeTwoBoneBar(F, nullptr);
    Skinning skinning;
    makeTwoBoneBar(F, &skinning);
    for (int k = 0; k < F; ++k) {
        const double u = double(k) / (F - 1);
        Matrix3d shear = Matrix3d::Identity();
        shear(0, 1) = 0.3 + 0.3 * std::sin(3 * u);  // stays sheared: distinct singular values
        const Matrix3d scale0 = Eigen::Vector3d(0.5 + 1.5 * u, 2.0 - 1.5 * u, 1.0 + 0.2 * u).asDiagonal();
        const Matrix3d spin = Eigen::AngleAxisd(2.5 * M_PI * u, Vector3d(0.3, 1, 0.2).normalized()).toRotationMatrix();
        skinning.transforms.block<3, 3>(3 * k, 0) = spin * scale0;
        skinning.transforms.block<3, 1>(3 * k, 3) = Vector3d(u, 0.5 * u, 0);
        const Matrix3d mirror = Eigen::Vector3d(-1, 1, 1).asDiagonal();
        const Matrix3d turn = Eigen::AngleAxisd(-1.5 * M_PI * u, Vector3d(0, 0, 1)).toRotationMatrix();
        skinning.transforms.block<3, 3>(3 * k, 4) = turn * shear * mirror;
        skinning.transforms.block<3, 1>(3 * k, 7) = Vector3d(0, u, -u);
    }
    mesh.frames = localSkin(mesh.rest, skinning).cast<float>();
    const QuantizedSkin quantized = localQuantize(skinning, 16);
    const Eigen::MatrixXd expected = localSkin(mesh.rest, skinning);
    Scene scene;
    scene.meshes.push_back(mesh);
    const std::string path = tempPath("affine.glb");
    const Status status = writeGltf(scene, {skinning}, {quantized}, path, ExportSettings{}, nullptr, nullptr);
    ASSERT_TRUE(status.ok) << status.message;
    tinygltf::Model model = loadModel(path, true);
    expectAnimationMatches(model, 0, 0, 0, mesh, expected, 2e-5);

    int rotation_channels = 0, scale_channels = 0;
    for (const tinygltf::AnimationChannel& channel : model.animations[0].channels) {
        const tinygltf::AnimationSampler& sampler = model.animations[0].samplers[size_t(channel.sampler)];
        const std::vector<double> values = readAccessor(model, sampler.output);
        if (channel.target_path == "scale") {
            ++scale_channels;
            for (size_t k = 1; k < values.size() / 3; ++k)
                EXPECT_LT((Eigen::Map<const Vector3d>(&values[3 * k]) - Eigen::Map<const Vector3d>(&values[3 * k - 3])).norm(), 0.2)
                    << model.nodes[size_t(channel.target_node)].name << " key " << k;
        }
        if (channel.target_path != "rotation") continue;
        ++rotation_channels;
        for (size_t k = 1; k < values.size() / 4; ++k) {
            const Eigen::Map<const Eigen::Vector4d> a(&values[4 * k - 4]), b(&values[4 * k]);
            EXPECT_GE(a.dot(b), 0.0) << model.nodes[size_t(channel.target_node)].name << " key " << k;
            // Smooth input: consecutive keys differ by well under 90 degrees.
            EXPECT_GT(a.dot(b), std::cos(M_PI / 8)) << model.nodes[size_t(channel.target_node)].name << " key " << k;
        }
    }
    EXPECT_EQ(rotation_channels, 4);  // R1 and R2 of both bones
    EXPECT_EQ(scale_channels, 2);
    expectValid({path});
}

// A bone that nearly collapses (scale 1.5, 1, 0.002): meshopt's EXPONENTIAL filter shares one exponent per key, so
// the smallest component keeps 2^-16 of itself only with the bits between it and the largest added, as
// ExportSettings::precise_scales asks (16 bits alone
// left it 2^-16 of 1.5, about 1 % of it; 23 bits, the encoder's most, 2^-22 of 1.5). Each stored scale against the
// same file written without compression.
TEST(ExportOptions, MeshoptScalesKeepEachComponent) {
    if (!meshoptAvailable()) GTEST_SKIP() << "built without meshoptimizer";
    const int F = 21;
    AnimatedMesh mesh = makeTwoBoneBar(F, nullptr);
    Skinning skinning;
    makeTwoBoneBar(F, &skinning);
    for (int k = 0; k < F; ++k) {
        const double u = double(k) / (F - 1);
        const Matrix3d turn = Eigen::AngleAxisd(1.2 * u, Vector3d(0.2, 1, 0.4).normalized()).toRotationMatrix();
        skinning.transforms.block<3, 3>(3 * k, 0) = turn * Eigen::Vector3d(1.5, 1.0, 0.002 * (1 + u)).asDiagonal();
    }
    mesh.frames = localSkin(mesh.rest, skinning).cast<float>();
    Scene scene;
    scene.meshes.push_back(mesh);
    auto scales = [&](Compression compression, bool precise) {
        ExportSettings settings;
        settings.compression = compression;
        settings.precise_scales = precise;
        const std::string path = tempPath(compression == Compression::none ? "scales_plain.glb" : "scales_meshopt.glb");
        EXPECT_TRUE(writeGltf(scene, {skinning}, {localQuantize(skinning, 16)}, path, settings, nullptr, nullptr).ok);
        const tinygltf::Model model = loadModel(compression == Compression::none ? path : decompressed(path), true);
        std::vector<double> values;
        for (const tinygltf::AnimationChannel& channel : model.animations.at(0).channels)
            if (channel.target_path == "scale") {
                const std::vector<double> out = readAccessor(model, model.animations[0].samplers.at(size_t(channel.sampler)).output);
                values.insert(values.end(), out.begin(), out.end());
            }
        return values;
    };
    const std::vector<double> plain = scales(Compression::none, false), packed = scales(Compression::meshopt, true);
    // Without precise_scales, 2^-16 of the key's largest (within 2^-15: the mantissa is signed).
    const std::vector<double> coarse = scales(Compression::meshopt, false);
    ASSERT_EQ(coarse.size(), plain.size());
    double coarse_worst = 0;
    for (size_t n = 0; n < plain.size(); ++n) {
        const size_t key = n - n % 3;
        const double largest = std::max({std::abs(plain[key]), std::abs(plain[key + 1]), std::abs(plain[key + 2])});
        EXPECT_LE(std::abs(coarse[n] - plain[n]), std::ldexp(largest, -15)) << "scale value " << n;
        coarse_worst = std::max(coarse_worst, std::abs(coarse[n] - plain[n]) / std::abs(plain[n]));
    }
    EXPECT_GT(coarse_worst, 1e-3);  // the collapsing component loses about 1 % of itself
    ASSERT_EQ(plain.size(), packed.size());
    ASSERT_GE(plain.size(), size_t(3 * F));
    // Each component within 2^-16 of itself, or where a key spans more than 23 bits, 2^-22 of its largest.
    double worst = 0, smallest = 1;
    for (size_t n = 0; n < plain.size(); ++n) {
        const size_t key = n - n % 3;
        const double largest = std::max({std::abs(plain[key]), std::abs(plain[key + 1]), std::abs(plain[key + 2])});
        const double bound = std::max(std::ldexp(std::abs(plain[n]), -16), std::ldexp(largest, -22));
        EXPECT_LE(std::abs(packed[n] - plain[n]), bound) << "scale value " << n << " of " << plain[n];
        worst = std::max(worst, std::abs(packed[n] - plain[n]) / std::abs(plain[n]));
        smallest = std::min(smallest, std::abs(plain[n]));
    }
    EXPECT_LT(smallest, 0.01);  // the collapsing component is among them
    EXPECT_LE(worst, 1e-4);     // 1 % with a 16-bit mantissa
    EXPECT_GT(worst, 0.0);      // they were rounded
}

TEST(Export, RigidBonesNeedNoScaleOrJointRotation) {
    BarCase c = makeBarCase(5);
    Scene scene;
    scene.meshes.push_back(c.mesh);
    const std::string path = tempPath("rigid.glb");
    ASSERT_TRUE(writeGltf(scene, {c.skinning}, {c.quantized}, path, ExportSettings{}, nullptr, nullptr).ok);
    tinygltf::Model model = loadModel(path, true);
    ASSERT_EQ(model.animations.size(), 1u);
    for (const tinygltf::AnimationChannel& channel : model.animations[0].channels) {
        EXPECT_NE(channel.target_path, "scale");
        EXPECT_EQ(model.nodes[size_t(channel.target_node)].name.rfind("hs_bone_", 0), 0u);
    }
    EXPECT_EQ(model.animations[0].channels.size(), 4u);
}

TEST(Export, StepClipsAndDeterministicOutput) {
    BarCase c = makeBarCase(4);
    c.mesh.clips[0].step = true;
    Scene scene;
    scene.meshes.push_back(c.mesh);
    const std::string a = tempPath("step_a.glb"), b = tempPath("step_b.glb");
    ASSERT_TRUE(writeGltf(scene, {c.skinning}, {c.quantized}, a, ExportSettings{}, nullptr, nullptr).ok);
    ASSERT_TRUE(writeGltf(scene, {c.skinning}, {c.quantized}, b, ExportSettings{}, nullptr, nullptr).ok);
    std::ifstream fa(a, std::ios::binary), fb(b, std::ios::binary);
    const std::string da((std::istreambuf_iterator<char>(fa)), std::istreambuf_iterator<char>());
    const std::string db((std::istreambuf_iterator<char>(fb)), std::istreambuf_iterator<char>());
    EXPECT_EQ(da, db);
    tinygltf::Model model = loadModel(a, true);
    for (const tinygltf::AnimationSampler& sampler : model.animations[0].samplers) EXPECT_EQ(sampler.interpolation, "STEP");
    const GltfFile file = readGltfFile(a);
    for (const nlohmann::json& sampler : file.json["animations"][0]["samplers"])
        EXPECT_EQ(sampler.value("interpolation", std::string()), "STEP");  // written: it is not the default
}

TEST(Export, UnwritableFolderFailsAndLeavesNoFile) {
    BarCase c = makeBarCase(3);
    Scene scene;
    scene.meshes.push_back(c.mesh);
    const fs::path folder = fs::path(tempPath("missing_folder_parent")) / "does" / "not" / "exist";
    const std::string path = (folder / "out.glb").string();
    const Status status = writeGltf(scene, {c.skinning}, {c.quantized}, path, ExportSettings{}, nullptr, nullptr);
    EXPECT_FALSE(status.ok);
    EXPECT_EQ(status.message.rfind(path + ": could not write", 0), 0u) << status.message;
    EXPECT_FALSE(fs::exists(folder));
}

TEST(Export, RefusesToOverwriteTheInput) {
    BarCase c = makeBarCase(3);
    MorphDocument d = makeMorphDocument(c);
    const std::string input = tempPath("input_to_keep.glb");
    {
        std::ofstream out(input, std::ios::binary);
        out << "original";
    }
    d.document->path = input;
    Scene scene;
    scene.path = input;
    scene.document = d.document;
    scene.meshes.push_back(d.mesh);
    const Status status = writeGltf(scene, {c.skinning}, {c.quantized}, input, ExportSettings{}, nullptr, nullptr);
    EXPECT_FALSE(status.ok);
    EXPECT_NE(status.message.find("input"), std::string::npos) << status.message;
    std::ifstream in(input, std::ios::binary);
    const std::string content((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    EXPECT_EQ(content, "original");
}

TEST(Export, NonFiniteTransformIsAnError) {
    BarCase c = makeBarCase(3);
    c.skinning.transforms(4, 5) = std::numeric_limits<double>::quiet_NaN();
    Scene scene;
    scene.meshes.push_back(c.mesh);
    const std::string path = tempPath("nan.glb");
    fs::remove(path);
    const Status status = writeGltf(scene, {c.skinning}, {c.quantized}, path, ExportSettings{}, nullptr, nullptr);
    EXPECT_FALSE(status.ok);
    EXPECT_NE(status.message.find("not finite"), std::string::npos) << status.message;
    EXPECT_FALSE(fs::exists(path));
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
std::vector<OptionCase> everyOptionCase() {
    std::vector<OptionCase> cases;
    for (Compression compression : {Compression::none, Compression::meshopt, Compression::draco})
        for (bool quantize : {false, true})
            for (bool rigid : {false, true})
                for (bool binary : {true, false}) cases.push_back(OptionCase{compression, quantize, rigid, binary});
    for (bool quantize : {false, true})
        for (bool rigid : {false, true}) cases.push_back(OptionCase{Compression::meshopt, quantize, rigid, true, true});
    return cases;
}

bool compressionBuiltIn(Compression compression) {
    return (compression != Compression::meshopt || meshoptAvailable()) &&
           (compression != Compression::draco || dracoAvailable());
}

// The morph document with unit NORMALs on the bar (quantized to bytes with --quantize-mesh).
MorphDocument makeMorphDocumentWithNormals(const BarCase& c) {
    MorphDocument d = makeMorphDocument(c);
    tinygltf::Model& model = d.document->model;
    const int V = int(c.mesh.rest.cols());
    std::vector<float> normals;
    for (int i = 0; i < V; ++i) {
        const Vector3d n = Vector3d(0.0, std::cos(2 * M_PI * (i % 12) / 12), std::sin(2 * M_PI * (i % 12) / 12));
        for (int r = 0; r < 3; ++r) normals.push_back(float(n(r)));
    }
    model.meshes[0].primitives[0].attributes["NORMAL"] =
        addData(model, normals, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, V, false, 34962);
    return d;
}

std::set<std::string> requiredExtensions(const std::string& path) {
    const nlohmann::json j = readGltfFile(path).json;
    std::set<std::string> names;
    if (j.contains("extensionsRequired"))
        for (const auto& name : j["extensionsRequired"]) names.insert(name.get<std::string>());
    std::set<std::string> used;
    if (j.contains("extensionsUsed"))
        for (const auto& name : j["extensionsUsed"]) used.insert(name.get<std::string>());
    EXPECT_EQ(names, used) << path << ": every extension the writer uses is required";
    return names;
}

// Every combination of --compress, --quantize-mesh, --transforms and .glb/.gltf on the hand-built morph
// document (bind transform, texture coordinates, normals, a static primitive, a kept morph mesh with
// sparse targets, an image): the decoded file plays the skin, JOINTS/WEIGHTS are exactly the quantized
// streams, the extensions are listed as required, and the validator reports no error.
TEST(ExportOptions, EveryCombinationPlaysTheSkinAndValidates) {
    BarCase c = makeBarCase(8);
    MorphDocument d = makeMorphDocumentWithNormals(c);
    const Scene scene = sceneOf(d);
    const double D = diagonal(c.mesh);
    std::vector<std::string> written;
    std::vector<double> reference_joints, reference_weights;
    for (const OptionCase& option : everyOptionCase()) {
        SCOPED_TRACE(option.name());
        if (!compressionBuiltIn(option.compression)) continue;
        const std::string path = tempPath("options_" + option.name());
        fs::remove(path);
        ExportStats stats;
        std::vector<std::string> warnings;
        const Status status = writeGltf(scene, {c.skinning}, {c.quantized}, path, option.settings(), &stats, &warnings);
        ASSERT_TRUE(status.ok) << status.message;
        EXPECT_TRUE(warnings.empty()) << warnings.front();
        EXPECT_EQ(stats.file_bytes, int64_t(fs::file_size(path)));
        EXPECT_GT(stats.geometry_bytes, 0);
        EXPECT_GT(stats.skin_bytes, 0);
        EXPECT_GT(stats.animation_bytes, 0);

        std::set<std::string> expected;
        if (option.compression == Compression::meshopt) expected.insert("EXT_meshopt_compression");
        if (option.compression == Compression::draco) expected.insert("KHR_draco_mesh_compression");
        if (option.quantize) expected.insert("KHR_mesh_quantization");
        EXPECT_EQ(requiredExtensions(path), expected);

        tinygltf::Model model = loadModel(decompressed(path), true);
        // Exact float output plays within float rounding; quantized positions (16 bits over the box),
        // Draco positions (16 bits) and meshopt rotations (2^-22 grid or 16-bit quaternion filter) within 1e-4 D.
        const bool exact = option.compression == Compression::none && !option.quantize;
        expectAnimationMatches(model, 0, 0, 0, d.mesh, c.expected, exact ? 1e-5 : 1e-4 * D);

        const tinygltf::Primitive& primitive = model.meshes[size_t(model.nodes[0].mesh)].primitives[0];
        const std::vector<double> joints = readAccessor(model, primitive.attributes.at("JOINTS_0"), true);
        const std::vector<double> weights = readAccessor(model, primitive.attributes.at("WEIGHTS_0"), true);
        if (reference_joints.empty()) {
            reference_joints = joints;
            reference_weights = weights;
        }
        EXPECT_EQ(joints, reference_joints) << "JOINTS_0 changed";
        EXPECT_EQ(weights, reference_weights) << "WEIGHTS_0 changed";
        const tinygltf::Accessor& position = model.accessors[size_t(primitive.attributes.at("POSITION"))];
        if (option.quantize) {
            EXPECT_EQ(position.componentType, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT);
            const tinygltf::Accessor& normal = model.accessors[size_t(primitive.attributes.at("NORMAL"))];
            EXPECT_EQ(normal.componentType, TINYGLTF_COMPONENT_TYPE_BYTE);
            EXPECT_TRUE(normal.normalized);
            const tinygltf::Accessor& uv = model.accessors[size_t(primitive.attributes.at("TEXCOORD_0"))];
            EXPECT_EQ(uv.componentType, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT);
            EXPECT_TRUE(uv.normalized);
        } else {
            EXPECT_EQ(position.componentType, TINYGLTF_COMPONENT_TYPE_FLOAT);
        }
        for (const tinygltf::Node& node : model.nodes)
            if (option.rigid) { EXPECT_NE(node.name.rfind("hs_joint_", 0), 0u) << "rigid bones have one node"; }
        for (const tinygltf::AnimationChannel& channel : model.animations[0].channels) {
            const tinygltf::Accessor& output =
                model.accessors[size_t(model.animations[0].samplers[size_t(channel.sampler)].output)];
            const bool joint_channel = model.nodes[size_t(channel.target_node)].name.rfind("hs_", 0) == 0;
            if (option.rigid && joint_channel) {
                EXPECT_TRUE(channel.target_path == "translation" || channel.target_path == "rotation");
            }
            if (channel.target_path == "rotation") {
                EXPECT_EQ(output.componentType, option.short_rotations ? TINYGLTF_COMPONENT_TYPE_SHORT
                                                                       : TINYGLTF_COMPONENT_TYPE_FLOAT);
            }
        }
        written.push_back(path);
    }
    expectValid(written);
}

// 4000 rotations: a deterministic spread of axes and angles (0 .. pi), no library random numbers.
std::vector<Quaterniond> spreadRotations() {
    const int count = 4000;
    std::vector<Quaterniond> rotations;
    for (int i = 0; i < count; ++i) {
        const double t = (i + 0.5) / count, angle = 3.14159265358979 * std::fmod(i * 0.618033988749895, 1.0);
        const double z = 1 - 2 * t, r = std::sqrt(std::max(0.0, 1 - z * z)), phi = i * 2.399963229728653;
        rotations.push_back(Quaterniond(Eigen::AngleAxisd(angle, Vector3d(r * std::cos(phi), r * std::sin(phi), z))));
    }
    return rotations;
}

// `count` elements of `stride` bytes through meshopt's ATTRIBUTES codec and meshoptimizer's decoder for
// `filter`: the bytes a loader reads.
std::vector<unsigned char> meshoptRoundTrip(const std::vector<unsigned char>& filtered, size_t count, size_t stride,
                                            MeshoptFilter filter) {
    std::vector<unsigned char> encoded, decoded;
    EXPECT_TRUE(meshoptEncode(filtered.data(), count, stride, MeshoptMode::attributes, encoded));
    EXPECT_TRUE(meshoptDecode(encoded.data(), encoded.size(), count, stride, MeshoptMode::attributes, filter, decoded));
    decoded.resize(count * stride);
    return decoded;
}

// Stored keys (x y z w, as a loader reads them) against the unit quaternions they stand for: the engines'
// disagreement |1 - l^2| |R - I| per unit distance from the pivot (mean, max) and the largest rotation error
// |R' - R| <= 2 |q' - q|, of either sign or, with same_sign, of the truth's own sign.
struct KeyErrors {
    double disagreement_mean = 0, disagreement_max = 0, rotation_max = 0;
};
KeyErrors keyErrors(const std::vector<Eigen::Vector4d>& stored, const std::vector<Eigen::Vector4d>& truth, bool same_sign) {
    KeyErrors e;
    for (size_t i = 0; i < stored.size(); ++i) {
        const double length2 = stored[i].squaredNorm();
        const Eigen::Vector4d unit = stored[i] / std::sqrt(length2), q = truth[i];
        const double disagreement = std::abs(1 - length2) * 2 * unit.head<3>().norm();
        e.disagreement_mean += disagreement / double(stored.size());
        e.disagreement_max = std::max(e.disagreement_max, disagreement);
        e.rotation_max = std::max(e.rotation_max, 2 * (same_sign ? (unit - q).norm()
                                                                 : std::min((unit - q).norm(), (unit + q).norm())));
    }
    return e;
}

// Meshopt's 16-bit quaternions have length 1 only to about 3e-5, and engines that use them as stored
// (three.js) and engines that normalise them (Blender, importGltf) then differ by |1 - l^2| |R - I| per
// unit distance from the pivot. The filter picks, near meshopt's own encoding, quaternions whose length is
// closer to 1. Measured on 4000 rotations of any angle: that disagreement mean 1.3e-6, max 3.1e-5 (meshopt's
// own encoding: mean 1.8e-5, max 9.1e-5); rotation error |R' - R| <= 2 |q' - q| at most 2.8e-4 (meshopt's
// own: 8.3e-5). Bounds: mean 3e-6 (a sixth of meshopt's own), max 6e-5, rotation error 5e-4.
TEST(ExportOptions, MeshoptQuaternionsNearUnitLength) {
    if (!meshoptAvailable()) GTEST_SKIP() << "built without meshoptimizer";
    const std::vector<Quaterniond> rotations = spreadRotations();
    const size_t count = rotations.size();
    std::vector<float> xyzw;
    std::vector<Eigen::Vector4d> truth;
    for (const Quaterniond& q : rotations) {
        for (int k = 0; k < 4; ++k) xyzw.push_back(float(q.coeffs()(k)));  // x y z w
        truth.push_back(q.coeffs());
    }
    const std::vector<unsigned char> decoded =
        meshoptRoundTrip(meshoptQuaternionFilter(xyzw, 16), count, 8, MeshoptFilter::quaternion);
    std::vector<Eigen::Vector4d> stored(count);
    for (size_t i = 0; i < count; ++i)
        for (int k = 0; k < 4; ++k) {
            int16_t v;
            std::memcpy(&v, &decoded[8 * i + 2 * size_t(k)], 2);
            stored[i](k) = double(float(v) / 32767.f);
        }
    const KeyErrors e = keyErrors(stored, truth, false);
    std::printf("[ export   ] meshopt quaternions: disagreement mean %.3g max %.3g, rotation error max %.3g\n",
                e.disagreement_mean, e.disagreement_max, e.rotation_max);
    EXPECT_LE(e.disagreement_mean, 3e-6);
    EXPECT_LE(e.disagreement_max, 6e-5);
    EXPECT_LE(e.rotation_max, 5e-4);
}

// The default meshopt rotations: on the 2^-22 grid, they round-trip the EXPONENTIAL layout exactly, and
// their length is so near 1 that engines composing them as stored and engines normalising them agree to
// float precision. Measured on the 4000 rotations of MeshoptQuaternionsNearUnitLength: disagreement
// |1 - l^2| |R - I| mean 3.6e-9, max 1.4e-7 (16-bit keys: 1.3e-6, 3.1e-5); rotation error max 3.1e-6.
// Bounds: mean 2e-8, max 4e-7, rotation error 1e-5 (rounding each component to the grid alone would give a
// mean near 1e-7).
TEST(ExportOptions, MeshoptRotationsOnAUnitGrid) {
    if (!meshoptAvailable()) GTEST_SKIP() << "built without meshoptimizer";
    const double step = 1.0 / (1 << 22);
    const std::vector<Quaterniond> rotations = spreadRotations();
    const size_t count = rotations.size();
    std::vector<float> xyzw;
    std::vector<Eigen::Vector4d> truth;
    for (size_t i = 0; i < count; ++i) {
        // Every other key with the opposite sign (the same rotation): the sign must be kept, for continuity.
        const double sign = i % 2 ? -1.0 : 1.0;
        for (int k = 0; k < 4; ++k) xyzw.push_back(float(sign * rotations[i].coeffs()(k)));
        truth.push_back(Eigen::Vector4d(xyzw[4 * i], xyzw[4 * i + 1], xyzw[4 * i + 2], xyzw[4 * i + 3]).normalized());
    }
    const std::vector<float> grid = unitQuaternionsOnGrid(xyzw, step);
    ASSERT_EQ(grid.size(), xyzw.size());
    const std::vector<unsigned char> decoded =
        meshoptRoundTrip(meshoptFixedPointFilter(grid, step), count, 16, MeshoptFilter::exponential);
    std::vector<float> values(grid.size());
    std::memcpy(values.data(), decoded.data(), values.size() * 4);
    EXPECT_EQ(values, grid) << "the grid values are not what an EXPONENTIAL decoder reads";
    std::vector<Eigen::Vector4d> stored(count);
    for (size_t i = 0; i < count; ++i)
        for (int k = 0; k < 4; ++k) {
            stored[i](k) = values[4 * i + size_t(k)];
            EXPECT_EQ(stored[i](k) / step, std::round(stored[i](k) / step)) << "key " << i << " is not on the grid";
        }
    const KeyErrors e = keyErrors(stored, truth, true);
    std::printf("[ export   ] grid rotations: disagreement mean %.3g max %.3g, rotation error max %.3g\n",
                e.disagreement_mean, e.disagreement_max, e.rotation_max);
    EXPECT_LE(e.disagreement_mean, 2e-8);
    EXPECT_LE(e.disagreement_max, 4e-7);
    EXPECT_LE(e.rotation_max, 1e-5);
}

// Translations in fixed point: every value decodes (meshoptimizer's own EXPONENTIAL decoder) to a multiple
// of one power of two, the largest up to the requested step, so within half of it; values too large for
// 24-bit mantissas at that step get the finest step that fits, which is float32's precision at their size.
TEST(ExportOptions, MeshoptFixedPointTranslations) {
    if (!meshoptAvailable()) GTEST_SKIP() << "built without meshoptimizer";
    auto roundTrip = [](const std::vector<float>& values, double step) {
        const std::vector<unsigned char> decoded =
            meshoptRoundTrip(meshoptFixedPointFilter(values, step), values.size() / 3, 12, MeshoptFilter::exponential);
        std::vector<float> out(values.size());
        std::memcpy(out.data(), decoded.data(), out.size() * 4);
        return out;
    };
    std::vector<float> keys;
    for (int k = 0; k < 60; ++k)  // a smooth path within the unit box, one negative coordinate
        for (float v : {std::sin(0.1f * float(k)), 0.5f * std::cos(0.07f * float(k)), -0.25f + 0.001f * float(k)})
            keys.push_back(v);
    const double step = 1.0 / (1 << 22) * 1.7;  // 2^-22 is the largest power of two up to it
    const std::vector<float> out = roundTrip(keys, step);
    double worst = 0;
    for (size_t k = 0; k < keys.size(); ++k) {
        worst = std::max(worst, std::abs(double(out[k]) - keys[k]));
        const double steps = double(out[k]) * (1 << 22);
        EXPECT_EQ(steps, std::round(steps)) << "value " << k << " is not on the grid";
    }
    EXPECT_LE(worst, 0.5 / (1 << 22));
    EXPECT_GT(worst, 0.0);  // the grid is coarser than float32 here, so some values moved

    // 1000 units away at a step of 2^-22: 1000 * 2^22 does not fit 24 bits; the step becomes 2^-13
    // (1000 < 2^23 * 2^-13 = 1024), float32's own spacing near 1000 is 2^-14.
    std::vector<float> far = {1000.f, 999.123f, -3.f, 0.f, 1e-6f, 998.5f};
    const std::vector<float> far_out = roundTrip(far, 1.0 / (1 << 22));
    for (size_t k = 0; k < far.size(); ++k) EXPECT_LE(std::abs(double(far_out[k]) - far[k]), 0.5 / (1 << 13)) << k;
    EXPECT_EQ(far_out[0], 1000.f);
    EXPECT_EQ(far_out[3], 0.f);
    // No step (no solved mesh): the finest grid that fits, the same here.
    EXPECT_EQ(roundTrip(far, std::numeric_limits<double>::infinity()), far_out);
    EXPECT_EQ(roundTrip({0.f, 0.f, 0.f}, 1e-3), std::vector<float>({0.f, 0.f, 0.f}));
}

// The EXPONENTIAL filter asked for 24 bits: values just below a power of two round up to it, whose mantissa the
// 24-bit field of meshoptimizer 0.18's encoder reads back negated; the wrapper stores 23 bits, so every value
// decodes within 2^-22 of its vector's largest, with its sign.
TEST(ExportOptions, MeshoptExponentialFilterKeepsTheSign) {
    if (!meshoptAvailable()) GTEST_SKIP() << "built without meshoptimizer";
    std::vector<float> values;
    for (int e = -3; e <= 3; ++e)
        for (float v : {std::nextafter(std::ldexp(1.0f, e), 0.0f), -std::nextafter(std::ldexp(1.0f, e), 0.0f)})
            for (float w : {v, 0.5f * v, 0.002f * v}) values.push_back(w);
    ASSERT_EQ(values.size() % 3, 0u);
    const std::vector<unsigned char> decoded = meshoptRoundTrip(meshoptExponentialFilter(values, 3, 24),
                                                                values.size() / 3, 12, MeshoptFilter::exponential);
    std::vector<float> out(values.size());
    std::memcpy(out.data(), decoded.data(), out.size() * 4);
    for (size_t n = 0; n < values.size(); ++n) {
        const double largest = std::abs(values[n - n % 3]);
        EXPECT_LE(std::abs(double(out[n]) - values[n]), std::ldexp(largest, -22)) << "value " << n << " " << values[n];
    }
}

TEST(ExportOptions, MeshoptViewsFollowTheExtension) {
    if (!meshoptAvailable()) GTEST_SKIP() << "built without meshoptimizer";
    BarCase c = makeBarCase(8);
    MorphDocument d = makeMorphDocumentWithNormals(c);
    const Scene scene = sceneOf(d);
    uintmax_t default_size = 0;
    for (bool binary : {true, false}) for (bool short_rotations : {false, true}) {
        SCOPED_TRACE(std::string(binary ? "glb" : "gltf") + (short_rotations ? ", short rotations" : ""));
        const std::string path = tempPath(binary ? "meshopt_rules.glb" : "meshopt_rules.gltf");
        ExportSettings settings;
        settings.binary = binary;
        settings.compression = Compression::meshopt;
        settings.short_rotations = short_rotations;
        ASSERT_TRUE(writeGltf(scene, {c.skinning}, {c.quantized}, path, settings, nullptr, nullptr).ok);
        const GltfFile file = readGltfFile(path);
        const nlohmann::json& j = file.json;
        // Half the rotation bytes before compression (8 per key instead of 16): the smaller file.
        if (short_rotations) { EXPECT_LT(fs::file_size(path), default_size); }
        default_size = fs::file_size(path);
        ASSERT_EQ(j["buffers"].size(), 2u);
        const nlohmann::json& fallback = j["buffers"][1];
        EXPECT_FALSE(fallback.contains("uri"));
        EXPECT_EQ(fallback["extensions"]["EXT_meshopt_compression"]["fallback"], true);
        EXPECT_EQ(j["buffers"][0].contains("uri"), !binary);
        std::map<std::string, int> modes;
        for (size_t v = 0; v < j["bufferViews"].size(); ++v) {
            const nlohmann::json& view = j["bufferViews"][v];
            const bool compressed = view.contains("extensions") && view["extensions"].contains("EXT_meshopt_compression");
            // Only compressed views refer to the fallback buffer, and compressed data is never in it.
            EXPECT_EQ(view["buffer"].get<int>() == 1, compressed) << "view " << v;
            if (!compressed) continue;
            const nlohmann::json& e = view["extensions"]["EXT_meshopt_compression"];
            const size_t stride = e["byteStride"], count = e["count"];
            const std::string mode = e["mode"], filter = e.value("filter", std::string("NONE"));
            ++modes[mode + "/" + filter];
            EXPECT_EQ(e["buffer"], 0);
            EXPECT_EQ(view["byteLength"].get<size_t>(), stride * count) << "view " << v;
            if (view.contains("byteStride")) { EXPECT_EQ(view["byteStride"].get<size_t>(), stride); }
            EXPECT_LE(e.value("byteOffset", size_t(0)) + e["byteLength"].get<size_t>(), file.buffers[0].size());
            EXPECT_LE(view.value("byteOffset", size_t(0)) + view["byteLength"].get<size_t>(),
                      fallback["byteLength"].get<size_t>());
            if (mode == "ATTRIBUTES") { EXPECT_TRUE(stride % 4 == 0 && stride <= 256) << "view " << v; }
            if (mode == "TRIANGLES") { EXPECT_EQ(count % 3, 0u); }
            if (mode != "ATTRIBUTES") { EXPECT_TRUE((stride == 2 || stride == 4) && filter == "NONE"); }
            if (filter == "QUATERNION") { EXPECT_EQ(stride, 8u); }
            if (filter == "EXPONENTIAL") { EXPECT_EQ(stride % 4, 0u); }
        }
        // Vertex streams, skin, key times, inverse binds; the bar's indices; translations in fixed point.
        EXPECT_GT(modes["ATTRIBUTES/NONE"], 0);
        EXPECT_GT(modes["TRIANGLES/NONE"], 0);
        EXPECT_GT(modes["ATTRIBUTES/EXPONENTIAL"], 0);
        // R1 and R2 rotations (the bar is rigid: no scale channel): float keys in fixed point, or with
        // short_rotations the QUATERNION filter's normalized SHORT.
        int rotations = 0;
        for (const nlohmann::json& channel : j["animations"][0]["channels"]) {
            if (channel["target"]["path"] != "rotation") continue;
            const nlohmann::json& output =
                j["accessors"][j["animations"][0]["samplers"][channel["sampler"].get<size_t>()]["output"].get<size_t>()];
            const nlohmann::json& view = j["bufferViews"][output["bufferView"].get<size_t>()];
            EXPECT_EQ(view["extensions"]["EXT_meshopt_compression"].value("filter", std::string("NONE")),
                      short_rotations ? "QUATERNION" : "EXPONENTIAL");
            EXPECT_EQ(output["componentType"], short_rotations ? TINYGLTF_COMPONENT_TYPE_SHORT : TINYGLTF_COMPONENT_TYPE_FLOAT);
            EXPECT_EQ(output.value("normalized", false), short_rotations);
            ++rotations;
        }
        EXPECT_GT(rotations, 0);
    }
}

TEST(ExportOptions, DracoKeepsVertexOrderAndTheSkinExactly) {
    if (!dracoAvailable()) GTEST_SKIP() << "built without Draco";
    BarCase c = makeBarCase(6);
    for (bool quantize : {false, true}) {
        SCOPED_TRACE(quantize ? "quantized" : "float");
        Scene scene;
        scene.path = "bar_frames";
        scene.meshes.push_back(c.mesh);
        const std::string path = tempPath(quantize ? "draco_q.glb" : "draco.glb");
        ExportSettings settings;
        settings.compression = Compression::draco;
        settings.quantize_mesh = quantize;
        const Status status = writeGltf(scene, {c.skinning}, {c.quantized}, path, settings, nullptr, nullptr);
        ASSERT_TRUE(status.ok) << status.message;
        const GltfFile file = readGltfFile(path);
        const nlohmann::json& primitive = file.json["meshes"][0]["primitives"][0];
        ASSERT_TRUE(primitive["extensions"].contains("KHR_draco_mesh_compression"));
        EXPECT_EQ(primitive.value("mode", 4), 4);
        for (const auto& [name, index] : primitive["attributes"].items())
            EXPECT_FALSE(file.json["accessors"][index.get<size_t>()].contains("bufferView")) << name;
        EXPECT_FALSE(file.json["accessors"][primitive["indices"].get<size_t>()].contains("bufferView"));
        tinygltf::Model model = loadModel(decompressed(path), true);
        const tinygltf::Primitive& p = model.meshes[0].primitives[0];
        const std::vector<double> joints = readAccessor(model, p.attributes.at("JOINTS_0"), true);
        const std::vector<double> weights = readAccessor(model, p.attributes.at("WEIGHTS_0"), true);
        const int V = int(c.mesh.rest.cols());
        for (int i = 0; i < V; ++i)
            for (int r = 0; r < 4; ++r) {
                ASSERT_EQ(weights[size_t(4 * i + r)], double(c.quantized.weights(r, i))) << "vertex " << i;
                if (c.quantized.weights(r, i) > 0) {
                    ASSERT_EQ(joints[size_t(4 * i + r)], double(c.quantized.joints(r, i))) << "vertex " << i;
                }
            }
        // Vertex i is vertex i: the rest pose through the skin is the input's rest pose.
        const Eigen::Matrix3Xd rest = skinnedPositions(model, 0, 0, worldMatrices(model, samplePose(model, -1, 0)));
        expectMatrixNear(rest, c.mesh.rest.cast<double>(), 1e-4 * diagonal(c.mesh), "rest pose");
        const std::vector<double> indices = readAccessor(model, p.indices);
        for (Eigen::Index e = 0; e < c.mesh.triangles.size(); ++e)
            ASSERT_EQ(indices[size_t(e)], double(c.mesh.triangles(e))) << "index " << e;
    }
}

// Triangles as input vertex triples, each rotated to start at its smallest index, sorted: the same set
// whatever the triangle order (meshopt reorders triangles; it keeps each triangle's winding).
std::vector<std::array<uint32_t, 3>> triangleSet(const std::vector<double>& indices, const std::vector<uint32_t>* order) {
    std::vector<std::array<uint32_t, 3>> out;
    for (size_t e = 0; e + 2 < indices.size(); e += 3) {
        std::array<uint32_t, 3> t;
        for (int k = 0; k < 3; ++k) t[size_t(k)] = order ? (*order)[size_t(indices[e + size_t(k)])] : uint32_t(indices[e + size_t(k)]);
        std::rotate(t.begin(), std::min_element(t.begin(), t.end()), t.end());
        out.push_back(t);
    }
    std::sort(out.begin(), out.end());
    return out;
}

// --compress meshopt with reorder_vertices: every attribute (the skin's, NORMAL, TEXCOORD_0) and the
// triangles follow the vertices, vertex_order says where each came from, and after restoreVertexOrder
// the file plays exactly what the input-order file plays.
TEST(ExportOptions, MeshoptReorderedVerticesCarryEveryAttribute) {
    if (!meshoptAvailable()) GTEST_SKIP() << "built without meshoptimizer";
    BarCase c = makeBarCase(8);
    MorphDocument d = makeMorphDocumentWithNormals(c);
    const Scene scene = sceneOf(d);
    const int V = int(c.mesh.rest.cols());
    for (bool quantize : {false, true}) {
        SCOPED_TRACE(quantize ? "quantized" : "float");
        ExportSettings settings;
        settings.compression = Compression::meshopt;
        settings.quantize_mesh = quantize;
        const std::string kept_path = tempPath(quantize ? "kept_order_q.glb" : "kept_order.glb");
        const std::string moved_path = tempPath(quantize ? "reordered_q.glb" : "reordered.glb");
        ExportStats kept_stats, moved_stats;
        ASSERT_TRUE(writeGltf(scene, {c.skinning}, {c.quantized}, kept_path, settings, &kept_stats, nullptr).ok);
        settings.reorder_vertices = true;
        ASSERT_TRUE(writeGltf(scene, {c.skinning}, {c.quantized}, moved_path, settings, &moved_stats, nullptr).ok);
        expectValid({moved_path});

        ASSERT_EQ(kept_stats.vertex_order.size(), 1u);
        EXPECT_TRUE(kept_stats.vertex_order[0].empty());
        ASSERT_EQ(moved_stats.vertex_order.size(), 1u);
        const std::vector<uint32_t>& order = moved_stats.vertex_order[0];
        ASSERT_EQ(order.size(), size_t(V));
        std::vector<uint32_t> sorted = order;
        std::sort(sorted.begin(), sorted.end());
        for (int i = 0; i < V; ++i) ASSERT_EQ(sorted[size_t(i)], uint32_t(i)) << "not a permutation";
        int moved = 0;
        for (int i = 0; i < V; ++i) moved += order[size_t(i)] != uint32_t(i);
        EXPECT_GT(moved, V / 4) << "the bar's input order is not its triangles' fetch order";

        const tinygltf::Model kept = loadModel(decompressed(kept_path), true);
        const tinygltf::Model reordered = loadModel(decompressed(moved_path), true);
        const tinygltf::Primitive& a = kept.meshes[size_t(kept.nodes[0].mesh)].primitives[0];
        const tinygltf::Primitive& b = reordered.meshes[size_t(reordered.nodes[0].mesh)].primitives[0];
        ASSERT_EQ(a.attributes.size(), 5u) << "POSITION, NORMAL, TEXCOORD_0, JOINTS_0, WEIGHTS_0";
        ASSERT_EQ(a.attributes.size(), b.attributes.size());
        for (const auto& [name, index] : a.attributes) {
            SCOPED_TRACE(name);
            ASSERT_TRUE(b.attributes.count(name));
            const std::vector<double> x = readAccessor(kept, index, true);
            const std::vector<double> y = readAccessor(reordered, b.attributes.at(name), true);
            ASSERT_EQ(x.size(), y.size());
            const size_t n = x.size() / size_t(V);
            for (int i = 0; i < V; ++i)
                for (size_t k = 0; k < n; ++k)
                    ASSERT_EQ(y[size_t(i) * n + k], x[order[size_t(i)] * n + k]) << "output vertex " << i;
        }
        EXPECT_EQ(triangleSet(readAccessor(reordered, b.indices), &order), triangleSet(readAccessor(kept, a.indices), nullptr));

        // The document's other instances (a static primitive, a kept morph mesh) come along on import; the
        // order belongs to the converted one.
        auto converted = [&](const std::string& path) {
            Scene all, one;
            EXPECT_TRUE(importGltf(path, ImportSettings{}, all, nullptr).ok);
            for (const AnimatedMesh& mesh : all.meshes)
                if (mesh.node == d.mesh.node && mesh.primitive == d.mesh.primitive) one.meshes.push_back(mesh);
            EXPECT_EQ(one.meshes.size(), 1u);
            return one;
        };
        const Scene kept_scene = converted(kept_path);
        Scene moved_scene = converted(moved_path);
        ASSERT_TRUE(kept_scene.meshes.size() == 1 && moved_scene.meshes.size() == 1);
        ASSERT_TRUE(restoreVertexOrder(moved_stats.vertex_order, moved_scene).ok);
        expectMatrixNear(moved_scene.meshes[0].rest, kept_scene.meshes[0].rest, 1e-6 * diagonal(c.mesh), "rest");
        expectMatrixNear(moved_scene.meshes[0].frames, kept_scene.meshes[0].frames, 1e-6 * diagonal(c.mesh), "frames");
    }
}

TEST(ExportOptions, RestoreVertexOrderRejectsWhatIsNotAPermutation) {
    BarCase c = makeBarCase(2);
    Scene scene;
    c.mesh.label = "node 'Bar' mesh 'Bar' primitive 0";
    scene.meshes.push_back(c.mesh);
    const int V = int(c.mesh.rest.cols());
    std::vector<uint32_t> reversal(static_cast<size_t>(V));
    for (int i = 0; i < V; ++i) reversal[size_t(i)] = uint32_t(V - 1 - i);
    Status status = restoreVertexOrder({std::vector<uint32_t>(reversal.begin(), reversal.end() - 1)}, scene);
    EXPECT_FALSE(status.ok);
    EXPECT_NE(status.message.find("node 'Bar' mesh 'Bar' primitive 0: vertex order has"), std::string::npos) << status.message;
    std::vector<uint32_t> twice = reversal;
    twice[0] = twice[1];
    status = restoreVertexOrder({twice}, scene);
    EXPECT_FALSE(status.ok);
    EXPECT_NE(status.message.find("not a permutation"), std::string::npos) << status.message;
    // Reversed and back: vertex V-1-i of the candidate is input vertex i.
    Scene reversed = scene;
    for (int i = 0; i < V; ++i) {
        reversed.meshes[0].rest.col(i) = scene.meshes[0].rest.col(V - 1 - i);
        reversed.meshes[0].frames.col(i) = scene.meshes[0].frames.col(V - 1 - i);
    }
    ASSERT_TRUE(restoreVertexOrder({reversal}, reversed).ok);
    EXPECT_EQ(reversed.meshes[0].rest, scene.meshes[0].rest);
    EXPECT_EQ(reversed.meshes[0].frames, scene.meshes[0].frames);
}

// Fewer position bits (KHR_mesh_quantization, alone or with meshopt, and Draco): fewer bytes, and every
// rest position through the skin within half a grid step (per coordinate) of the input's.
TEST(ExportOptions, PositionBitsSetTheGrid) {
    BarCase c = makeBarCase(6);
    Scene scene;
    scene.path = "bar_frames";
    scene.meshes.push_back(c.mesh);
    const double extent = (c.mesh.rest.rowwise().maxCoeff() - c.mesh.rest.rowwise().minCoeff()).maxCoeff();
    for (Compression compression : {Compression::none, Compression::meshopt, Compression::draco}) {
        if (!compressionBuiltIn(compression)) continue;
        SCOPED_TRACE(compression == Compression::draco ? "draco" : compression == Compression::meshopt ? "meshopt" : "none");
        std::map<int, ExportStats> stats;
        std::map<int, double> worst;
        for (int bits : {16, 10, 8}) {
            ExportSettings settings;
            settings.compression = compression;
            settings.quantize_mesh = compression != Compression::draco;
            settings.position_bits = bits;
            const std::string path = tempPath("position_bits_" + std::to_string(bits) + ".glb");
            ASSERT_TRUE(writeGltf(scene, {c.skinning}, {c.quantized}, path, settings, &stats[bits], nullptr).ok);
            const tinygltf::Model model = loadModel(decompressed(path), true);
            const Eigen::Matrix3Xd rest = skinnedPositions(model, 0, 0, worldMatrices(model, samplePose(model, -1, 0)));
            worst[bits] = (rest - c.mesh.rest.cast<double>()).colwise().norm().maxCoeff();
            // storedRest predicts what the file stores (Draco: its own grid, in float arithmetic).
            expectMatrixNear(rest, storedRest(c.mesh, settings).cast<double>(), 1e-6 * extent, "storedRest");
            const double half_step = 0.5 * extent / double((1 << bits) - 1);
            EXPECT_LE(worst[bits], std::sqrt(3.0) * half_step * 1.01 + 1e-6 * extent) << bits << " bits";
        }
        // Uncompressed, 9 to 16 bits are all unsigned shorts and 8 bits bytes; compressed, fewer bits are fewer bytes.
        if (compression == Compression::none)
            EXPECT_EQ(stats[10].geometry_bytes, stats[16].geometry_bytes);
        else
            EXPECT_LT(stats[10].geometry_bytes, stats[16].geometry_bytes);
        EXPECT_LT(stats[8].geometry_bytes, stats[10].geometry_bytes);
        EXPECT_GT(worst[8], 0.1 * 0.5 * extent / 255.0) << "8 bits should show their grid";
    }
    ExportSettings bad;
    bad.quantize_mesh = true;
    bad.position_bits = 17;
    const Status status = writeGltf(scene, {c.skinning}, {c.quantized}, tempPath("position_bits_17.glb"), bad, nullptr, nullptr);
    EXPECT_FALSE(status.ok);
    EXPECT_NE(status.message.find("position bits must be 8 .. 16"), std::string::npos) << status.message;
}

// The weight rounding's transform refit on the rest positions the file stores (storedRest), as compress does,
// against the refit on the float rest: the written file's error is no larger, and with 8-bit positions
// clearly smaller (tentacle sample, 16 bones: measured RMS 2.0e-3 -> 5.3e-4 of the diagonal, max 3.6e-3 -> 2.0e-3).
// The tentacle sample and its skin solved with `bones` bones.
void solveTentacle(int bones, Scene& scene, Skinning& skinning) {
    ASSERT_TRUE(importGltf(samplesDir() + "/tentacle.glb", ImportSettings{}, scene, nullptr).ok);
    ASSERT_EQ(scene.meshes.size(), 1u);
    SolveSettings solve;
    solve.bones = bones;
    ASSERT_TRUE(solveSkinning(scene.meshes[0], solve, skinning, nullptr, nullptr).ok);
}

TEST(ExportOptions, RefitToTheStoredRestPositions) {
    Scene scene;
    Skinning solved;
    ASSERT_NO_FATAL_FAILURE(solveTentacle(16, scene, solved));
    const AnimatedMesh& mesh = scene.meshes[0];
    ExportSettings settings;
    settings.quantize_mesh = true;
    settings.position_bits = 8;
    std::map<std::string, Report> reports;
    for (const bool to_stored : {false, true}) {
        Skinning skinning = solved;
        AnimatedMesh as_stored = mesh;
        if (to_stored) as_stored.rest = storedRest(mesh, settings);
        const QuantizedSkin q = quantizeSkin(as_stored, 8, skinning);
        const std::string path = tempPath(to_stored ? "refit_stored.glb" : "refit_float.glb");
        ASSERT_TRUE(writeGltf(scene, {skinning}, {q}, path, settings, nullptr, nullptr).ok);
        Scene written;
        ImportSettings at_input;
        SampleTimes times{{mesh.times}, {mesh.clips}};
        at_input.sample = &times;
        ASSERT_TRUE(importGltf(path, at_input, written, nullptr).ok);
        ASSERT_TRUE(compareScenes(scene, written, reports[to_stored ? "stored" : "float"]).ok);
    }
    std::printf("[ export   ] 8-bit positions, refit to the float rest / to the stored rest: RMS %.3g / %.3g D, "
                "max %.3g / %.3g D\n",
                reports["float"].rms_relative, reports["stored"].rms_relative, reports["float"].max_error_relative,
                reports["stored"].max_error_relative);
    EXPECT_LT(reports["stored"].rms_relative, 0.9 * reports["float"].rms_relative);
    EXPECT_LE(reports["stored"].max_error_relative, reports["float"].max_error_relative);
    // Without quantized positions the file stores the float rest.
    EXPECT_EQ(storedRest(mesh, ExportSettings{}), mesh.rest);
}

// With --quantize-mesh residual targets are whole units of the quantized POSITION (residualTargetGrid), written as
// non-normalized BYTE or SHORT (KHR_mesh_quantization) where they fit: the values read back are the fitted targets
// taken to those units (grid.to_world^-1).
TEST(ExportOptions, QuantizedResidualTargetsAreWholePositionUnits) {
    Scene scene;
    Skinning skinning;
    ASSERT_NO_FATAL_FAILURE(solveTentacle(4, scene, skinning));
    const AnimatedMesh& mesh = scene.meshes[0];
    for (const int bits : {8, 14}) {
        SCOPED_TRACE(bits);
        ExportSettings settings;
        settings.quantize_mesh = true;
        settings.position_bits = bits;
        AnimatedMesh as_stored = mesh;
        as_stored.rest = storedRest(mesh, settings);
        Skinning fitted = skinning;
        const QuantizedSkin q = quantizeSkin(as_stored, 8, fitted);
        const TargetGrid grid = residualTargetGrid(mesh, settings);
        ASSERT_EQ(grid.step, 1.0);
        fitResidualTargets(as_stored, 3, grid, fitted);
        const Eigen::Index R = fitted.target_weights.cols();
        ASSERT_GE(R, 3);
        const std::string path = tempPath("quantized_targets_" + std::to_string(bits) + ".glb");
        ASSERT_TRUE(writeGltf(scene, {fitted}, {q}, path, settings, nullptr, nullptr).ok);
        const tinygltf::Model model = loadModel(path, true);
        ASSERT_EQ(model.meshes.size(), 1u);
        const tinygltf::Primitive& primitive = model.meshes[0].primitives[0];
        ASSERT_EQ(primitive.targets.size(), size_t(R));
        const Eigen::Matrix3d to_stored = grid.to_world.inverse();
        for (Eigen::Index r = 0; r < R; ++r) {
            const tinygltf::Accessor& accessor = model.accessors[size_t(primitive.targets[size_t(r)].at("POSITION"))];
            EXPECT_TRUE(accessor.componentType == TINYGLTF_COMPONENT_TYPE_BYTE ||
                        accessor.componentType == TINYGLTF_COMPONENT_TYPE_SHORT)
                << "target " << r << ": component type " << accessor.componentType;
            EXPECT_FALSE(accessor.normalized);
            const std::vector<double> values = readAccessor(model, primitive.targets[size_t(r)].at("POSITION"), true);
            ASSERT_EQ(values.size(), size_t(3 * mesh.rest.cols()));
            for (Eigen::Index i = 0; i < mesh.rest.cols(); ++i) {
                const Eigen::Vector3d expected = to_stored * fitted.targets.block<3, 1>(3 * r, i).cast<double>();
                for (int a = 0; a < 3; ++a)
                    ASSERT_NEAR(values[size_t(3 * i + a)], expected(a), 1e-3) << "target " << r << " vertex " << i;
            }
        }
    }
}

// Morph targets that move few vertices (the key corrections) are written as sparse accessors over zeros: no
// bufferView, the moved vertices' indices and values (BYTE / SHORT whole units with --quantize-mesh), and read back
// as the targets they were, in every storage option that takes targets.
TEST(ExportOptions, MostlyZeroTargetsAreSparse) {
    BarCase c = makeBarCase(6);
    Scene scene;
    scene.path = "bar_frames";
    scene.meshes.push_back(c.mesh);
    const Eigen::Index V = c.mesh.rest.cols(), F = c.mesh.times.size();
    const std::vector<Eigen::Index> moved = {1, 5, V - 1};
    for (const Compression compression : {Compression::none, Compression::meshopt}) {
        for (const bool quantize : {false, true}) {
            SCOPED_TRACE(std::string(compression == Compression::meshopt ? "meshopt" : "none") +
                         (quantize ? " quantized" : ""));
            ExportSettings settings;
            settings.compression = compression;
            settings.quantize_mesh = quantize;
            const TargetGrid grid = residualTargetGrid(c.mesh, settings);
            // Two targets: whole grid steps at three vertices (100 and 1000 steps: BYTE and SHORT when quantized).
            Skinning skinning = c.skinning;
            skinning.targets = Eigen::MatrixXf::Zero(6, V);
            skinning.target_weights = Eigen::MatrixXd::Zero(F, 2);
            const double step = grid.step > 0 ? grid.step : 1e-3;
            for (int r = 0; r < 2; ++r) {
                for (const Eigen::Index i : moved)
                    skinning.targets.block<3, 1>(3 * r, i) =
                        (grid.to_world * Eigen::Vector3d(r == 0 ? 100 : 1000, -3, double(i % 50)) * step).cast<float>();
                skinning.target_weights(r + 1, r) = 1;
            }
            const std::string path = tempPath(std::string("sparse_targets") + (quantize ? "_q" : "") +
                                              (compression == Compression::meshopt ? "_m" : "") + ".glb");
            ASSERT_TRUE(writeGltf(scene, {skinning}, {c.quantized}, path, settings, nullptr, nullptr).ok);
            const nlohmann::json j = readGltfFile(path).json;
            const nlohmann::json& targets = j["meshes"][0]["primitives"][0]["targets"];
            ASSERT_EQ(targets.size(), 2u);
            for (int r = 0; r < 2; ++r) {
                const nlohmann::json& accessor = j["accessors"][targets[size_t(r)]["POSITION"].get<size_t>()];
                EXPECT_FALSE(accessor.contains("bufferView")) << accessor.dump();
                ASSERT_TRUE(accessor.contains("sparse")) << accessor.dump();
                EXPECT_EQ(accessor["sparse"]["count"], moved.size());
                EXPECT_EQ(accessor["count"], V);
                if (quantize) {
                    EXPECT_EQ(accessor["componentType"], r == 0 ? TINYGLTF_COMPONENT_TYPE_BYTE : TINYGLTF_COMPONENT_TYPE_SHORT);
                }
            }
            // Read back through the importer (sparse substituted into zeros) at the keys: the skin with its targets.
            Scene written;
            ImportSettings at_input;
            SampleTimes times{{c.mesh.times}, {c.mesh.clips}};
            at_input.sample = &times;
            ASSERT_TRUE(importGltf(path, at_input, written, nullptr).ok);
            ASSERT_EQ(written.meshes.size(), 1u);
            AnimatedMesh as_stored = c.mesh;
            as_stored.rest = storedRest(c.mesh, settings);
            const Eigen::MatrixXd expected = skinVertices(as_stored, skinning);  // weights as stored (localQuantize)
            ASSERT_EQ(written.meshes[0].frames.rows(), expected.rows());
            EXPECT_LT((written.meshes[0].frames.cast<double>() - expected).cwiseAbs().maxCoeff(), 1e-3 * diagonal(c.mesh));
        }
    }
}

// A node scaled to 0 has no positions in the mesh's own space: storedRest gives NaN, which compress refuses
// (cli.input.flattened_quantized), for both grids, and converts no NaN to an integer on the way (undefined
// behaviour that clang's UndefinedBehaviorSanitizer reported in the quantize_mesh grid).
TEST(ExportOptions, StoredRestOfASingularBindIsNaN) {
    BarCase c = makeBarCase(3);
    AnimatedMesh mesh = c.mesh;
    mesh.bind = Eigen::Matrix4d::Identity();
    mesh.bind(1, 1) = 0;
    for (const Compression compression : {Compression::none, Compression::draco}) {
        ExportSettings settings;
        settings.quantize_mesh = compression == Compression::none;
        settings.compression = compression;
        const Eigen::Matrix3Xf stored = storedRest(mesh, settings);
        ASSERT_EQ(stored.cols(), mesh.rest.cols());
        EXPECT_TRUE(stored.array().isNaN().all()) << (settings.quantize_mesh ? "quantize_mesh" : "draco");
    }
    EXPECT_EQ(storedRest(mesh, ExportSettings{}), mesh.rest);  // nothing stored in the mesh's space: unchanged
}

// The joint channels' keys share one buffer view per kind (key times, translations, rotations), which their
// accessors tile back to back, plain or meshopt-compressed as one stream; the animation bytes are then
// exactly those views' stored bytes.
TEST(ExportOptions, JointChannelsShareOneViewPerKind) {
    BarCase c = makeBarCase(12);
    Scene scene;
    scene.path = "bar_frames";
    scene.meshes.push_back(c.mesh);
    for (Compression compression : {Compression::none, Compression::meshopt}) {
        if (!compressionBuiltIn(compression)) continue;
        SCOPED_TRACE(compression == Compression::none ? "none" : "meshopt");
        const std::string path = tempPath("shared_views.glb");
        ExportSettings settings;
        settings.compression = compression;
        ExportStats stats;
        ASSERT_TRUE(writeGltf(scene, {c.skinning}, {c.quantized}, path, settings, &stats, nullptr).ok);
        const nlohmann::json j = readGltfFile(path).json;
        std::map<int, std::vector<std::pair<size_t, size_t>>> ranges;  // view -> accessors' byte ranges
        std::map<std::string, std::set<int>> views_of_path;
        size_t channels = 0;
        for (const nlohmann::json& animation : j["animations"])
            for (const nlohmann::json& channel : animation["channels"]) {
                const nlohmann::json& sampler = animation["samplers"][channel["sampler"].get<size_t>()];
                EXPECT_FALSE(sampler.contains("interpolation"));  // LINEAR, the default, is left out
                ++channels;
                for (const char* role : {"input", "output"}) {
                    const nlohmann::json& accessor = j["accessors"][sampler[role].get<size_t>()];
                    const int view = accessor["bufferView"];
                    const std::string path_name = role == std::string("input") ? "time" : channel["target"]["path"];
                    views_of_path[path_name].insert(view);
                    const size_t component = accessor["componentType"] == 5126 ? 4 : 2;  // float or normalized short
                    const size_t width = accessor["type"] == "SCALAR" ? 1 : accessor["type"] == "VEC3" ? 3 : 4;
                    const size_t begin = accessor.value("byteOffset", size_t(0));
                    ranges[view].push_back({begin, begin + accessor["count"].get<size_t>() * component * width});
                }
            }
        EXPECT_EQ(channels, 4u);  // two bones, translation and rotation each
        ASSERT_EQ(views_of_path.size(), 3u);
        for (const auto& [path_name, views] : views_of_path) EXPECT_EQ(views.size(), 1u) << path_name;
        ASSERT_EQ(ranges.size(), 3u);
        int64_t stored = 0;
        int compressed_views = 0;
        for (auto& [view, accessor_ranges] : ranges) {
            std::sort(accessor_ranges.begin(), accessor_ranges.end());
            accessor_ranges.erase(std::unique(accessor_ranges.begin(), accessor_ranges.end()), accessor_ranges.end());
            size_t end = 0;
            for (const auto& range : accessor_ranges) {
                EXPECT_EQ(range.first, end) << "view " << view;  // back to back, no gap, no overlap
                end = range.second;
            }
            const nlohmann::json& v = j["bufferViews"][size_t(view)];
            EXPECT_EQ(end, v["byteLength"].get<size_t>()) << "view " << view;
            const bool compressed = v.contains("extensions") && v["extensions"].contains("EXT_meshopt_compression");
            // (a view that the codec would not shrink, such as 12 key times, stays plain)
            EXPECT_TRUE(!compressed || compression == Compression::meshopt) << "view " << view;
            compressed_views += compressed;
            stored += compressed ? v["extensions"]["EXT_meshopt_compression"]["byteLength"].get<int64_t>()
                                 : int64_t(end);
        }
        if (compression == Compression::meshopt) { EXPECT_GE(compressed_views, 2); }  // translations, rotations
        EXPECT_EQ(stats.animation_bytes, stored);
        // And every tile plays its bone's keys (meshopt rotations within their 16 bits).
        tinygltf::Model model = loadModel(decompressed(path), true);
        int skinned_node = -1;
        for (size_t n = 0; n < model.nodes.size(); ++n)
            if (model.nodes[n].skin >= 0) skinned_node = int(n);
        ASSERT_GE(skinned_node, 0);
        expectAnimationMatches(model, 0, skinned_node, 0, c.mesh, c.expected,
                               compression == Compression::none ? 1e-5 : 1e-4 * diagonal(c.mesh));
    }
}

TEST(ExportOptions, GeometryBytesAreTheStoredRestGeometry) {
    BarCase c = makeBarCase(30);
    Scene scene;
    scene.path = "bar_frames";
    scene.meshes.push_back(c.mesh);
    const int64_t V = c.mesh.rest.cols(), T = c.mesh.triangles.cols();
    std::map<std::string, ExportStats> stats;
    for (const OptionCase& option : everyOptionCase()) {
        if (!option.binary || option.rigid || !compressionBuiltIn(option.compression)) continue;
        const std::string path = tempPath("bytes_" + option.name());
        ASSERT_TRUE(writeGltf(scene, {c.skinning}, {c.quantized}, path, option.settings(), &stats[option.name()], nullptr).ok);
    }
    // Float positions and 16-bit indices; quantized: 3 unsigned shorts per position (padding not counted).
    EXPECT_EQ(stats["none_affine.glb"].geometry_bytes, 12 * V + 2 * 3 * T);
    EXPECT_EQ(stats["none_q_affine.glb"].geometry_bytes, 6 * V + 2 * 3 * T);
    EXPECT_EQ(stats["none_affine.glb"].skin_bytes, 8 * V);
    for (const char* name : {"meshopt_affine.glb", "meshopt_q_affine.glb", "draco_affine.glb", "draco_q_affine.glb"}) {
        if (!stats.count(name)) continue;
        SCOPED_TRACE(name);
        EXPECT_GT(stats[name].geometry_bytes, 0);
        EXPECT_LT(stats[name].geometry_bytes, stats["none_affine.glb"].geometry_bytes);
        EXPECT_LT(stats[name].file_bytes, stats["none_affine.glb"].file_bytes);
        EXPECT_LE(stats[name].skin_bytes, stats["none_affine.glb"].skin_bytes);
    }
    if (stats.count("meshopt_affine.glb")) {
        EXPECT_LT(stats["meshopt_affine.glb"].animation_bytes, stats["none_affine.glb"].animation_bytes);
        EXPECT_LT(stats["meshopt_affine.glb"].inverse_bind_bytes, stats["none_affine.glb"].inverse_bind_bytes + 1);
    }
    if (stats.count("draco_affine.glb")) {  // Draco leaves the animation as it is
        EXPECT_EQ(stats["draco_affine.glb"].animation_bytes, stats["none_affine.glb"].animation_bytes);
    }
}

TEST(ExportOptions, CompressedOutputIsDeterministic) {
    BarCase c = makeBarCase(5);
    Scene scene;
    scene.path = "bar_frames";
    scene.meshes.push_back(c.mesh);
    for (const OptionCase& option : everyOptionCase()) {
        if (option.compression == Compression::none || !option.quantize || !compressionBuiltIn(option.compression))
            continue;
        SCOPED_TRACE(option.name());
        const std::string a = tempPath("same_a_" + option.name()), b = tempPath("same_b_" + option.name());
        ASSERT_TRUE(writeGltf(scene, {c.skinning}, {c.quantized}, a, option.settings(), nullptr, nullptr).ok);
        ASSERT_TRUE(writeGltf(scene, {c.skinning}, {c.quantized}, b, option.settings(), nullptr, nullptr).ok);
        EXPECT_TRUE(readBytes(a) == readBytes(b));
    }
}

TEST(ExportOptions, RigidBonesAreOneNodeEach) {
    BarCase c = makeBarCase(5);
    Scene scene;
    scene.meshes.push_back(c.mesh);
    const std::string path = tempPath("rigid_one_node.glb");
    ExportSettings settings;
    settings.rigid = true;
    std::vector<std::string> warnings;
    ASSERT_TRUE(writeGltf(scene, {c.skinning}, {c.quantized}, path, settings, nullptr, &warnings).ok);
    EXPECT_TRUE(warnings.empty()) << warnings.front();
    tinygltf::Model model = loadModel(path, true);
    ASSERT_EQ(model.skins.size(), 1u);
    for (int joint : model.skins[0].joints) {
        EXPECT_EQ(model.nodes[size_t(joint)].name.rfind("hs_bone_", 0), 0u);
        EXPECT_TRUE(model.nodes[size_t(joint)].children.empty());
    }
    EXPECT_EQ(model.animations[0].channels.size(), 4u);  // translation + rotation of two bones
    expectAnimationMatches(model, 0, 0, 0, c.mesh, c.expected, 1e-5);

    // A transform that is not a rotation is written as its nearest rotation, with a warning naming it.
    Skinning scaled = c.skinning;
    scaled.transforms.block<3, 3>(3 * 2, 4) *= 1.01;
    warnings.clear();
    ASSERT_TRUE(writeGltf(scene, {scaled}, {c.quantized}, path, settings, nullptr, &warnings).ok);
    ASSERT_EQ(warnings.size(), 1u);
    EXPECT_NE(warnings[0].find("bone 1 frame 2 is not a rotation"), std::string::npos) << warnings[0];
    expectValid({path});
}

}  // namespace
}  // namespace hyperskin::test
