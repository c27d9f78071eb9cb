// hyperskin tests: the kept morph-target meshes in KHR_mesh_quantization integers (kept_geometry.cpp): what is
// stored, where the dequantization goes, and that the file plays as the input within the grid's error.
// API and license in include/hyperskin/hyperskin.h.
#include "support/export_cases.h"

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include <cmath>
#include <cstring>
#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <vector>

namespace hyperskin::test {
namespace {

using Eigen::Vector3d;

// A tube along x (length 2, radius 0.2, `rings` x 12 vertices) with radial normals and morph targets, on node 0
// (translated, turned, scaled by 1.5, its rotation animated); clip "morph" keys 0, 0.5, 1, 1.5 s: the weights of
// the targets one after the other (at most 1 in all), as node 0's weights channel.
struct TubeOptions {
    int rings = 21;
    bool fold = false;         // one more target that moves vertices by up to 1.5 (more than half the box side)
    bool later_static = false; // node 1 after it shows a static mesh without targets
    bool second_node = false;  // node 1 shows the same morph-target mesh with its own weights channel
};

std::vector<unsigned char> tubeDocument(const TubeOptions& options) {
    tinygltf::Model model;
    model.asset.version = "2.0";
    model.buffers.emplace_back();
    const int segments = 12, V = options.rings * segments;
    std::vector<float> positions, normals, bulge, bulge_normals, bend, bend_normals, nudge, fold;
    for (int r = 0; r < options.rings; ++r)
        for (int s = 0; s < segments; ++s) {
            const double x = -1.0 + 2.0 * r / (options.rings - 1), a = 2 * M_PI * s / segments;
            const Vector3d n(0, std::cos(a), std::sin(a));
            positions.insert(positions.end(), {float(x), float(0.2 * n.y()), float(0.2 * n.z())});
            normals.insert(normals.end(), {0.0f, float(n.y()), float(n.z())});
            const double grow = 0.05 * (1 - x * x);  // radial: NORMAL unchanged
            bulge.insert(bulge.end(), {0.0f, float(grow * n.y()), float(grow * n.z())});
            bulge_normals.insert(bulge_normals.end(), {0.0f, 0.0f, 0.0f});
            // y += 0.3 x^2: the normals lean by the slope.
            bend.insert(bend.end(), {0.0f, float(0.3 * x * x), 0.0f});
            const Vector3d leaned = (n + Vector3d(-0.6 * x * n.y(), 0, 0)).normalized();
            for (int c = 0; c < 3; ++c) bend_normals.push_back(float(leaned(c) - n(c)));
            // A few steps of the grid (2 / 65535) on one ring: BYTE.
            nudge.insert(nudge.end(), {0.0f, 0.0f, r == 3 ? float(40 * 2.0 / 65535) : 0.0f});
            fold.insert(fold.end(), {0.0f, float(0.75 * (x + 1)), 0.0f});
        }
    std::vector<uint16_t> indices;
    for (int r = 0; r + 1 < options.rings; ++r)
        for (int s = 0; s < segments; ++s) {
            const int a = r * segments + s, b = r * segments + (s + 1) % segments;
            indices.insert(indices.end(), {uint16_t(a), uint16_t(a + segments), uint16_t(b), uint16_t(b),
                                           uint16_t(a + segments), uint16_t(b + segments)});
        }
    constexpr int kFloat32 = TINYGLTF_COMPONENT_TYPE_FLOAT;
    tinygltf::Primitive primitive;
    primitive.mode = TINYGLTF_MODE_TRIANGLES;
    primitive.attributes["POSITION"] = addData(model, positions, kFloat32, TINYGLTF_TYPE_VEC3, V, true, 34962);
    primitive.attributes["NORMAL"] = addData(model, normals, kFloat32, TINYGLTF_TYPE_VEC3, V, false, 34962);
    primitive.indices = addData(model, indices, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT, TINYGLTF_TYPE_SCALAR,
                                int(indices.size()), false, 34963);
    auto target = [&](const std::vector<float>& position, const std::vector<float>* normal) {
        std::map<std::string, int> t;
        t["POSITION"] = addData(model, position, kFloat32, TINYGLTF_TYPE_VEC3, V, true, 34962);
        if (normal) t["NORMAL"] = addData(model, *normal, kFloat32, TINYGLTF_TYPE_VEC3, V, false, 34962);
        primitive.targets.push_back(t);
    };
    target(bulge, &bulge_normals);
    target(bend, &bend_normals);
    target(nudge, nullptr);
    if (options.fold) target(fold, nullptr);
    const int T = int(primitive.targets.size());
    tinygltf::Mesh mesh;
    mesh.name = "tube";
    mesh.primitives.push_back(primitive);
    mesh.weights.assign(size_t(T), 0.0);
    model.meshes.push_back(mesh);

    tinygltf::Node node;
    node.name = "morph";
    node.mesh = 0;
    node.translation = {0.5, -1.0, 2.0};
    const Eigen::Quaterniond turn(Eigen::AngleAxisd(0.4, Vector3d(1, 2, 3).normalized()));
    node.rotation = {turn.x(), turn.y(), turn.z(), turn.w()};
    node.scale = {1.5, 1.5, 1.5};
    node.weights.assign(size_t(T), 0.0);
    model.nodes.push_back(node);
    model.scenes.emplace_back();
    model.scenes[0].nodes.push_back(0);
    model.defaultScene = 0;

    // Keys: all zero, then each target alone at weight 1 (T + 1 keys, 0.5 s apart).
    std::vector<float> times, weights, rotations;
    for (int k = 0; k <= T; ++k) {
        times.push_back(0.5f * float(k));
        for (int t = 0; t < T; ++t) weights.push_back(k == t + 1 ? 1.0f : 0.0f);
        const Eigen::Quaterniond q = turn * Eigen::Quaterniond(Eigen::AngleAxisd(0.3 * k, Vector3d::UnitZ()));
        rotations.insert(rotations.end(), {float(q.x()), float(q.y()), float(q.z()), float(q.w())});
    }
    tinygltf::Animation animation;
    animation.name = "morph";
    const int input = addData(model, times, kFloat32, TINYGLTF_TYPE_SCALAR, int(times.size()), true);
    auto channel = [&](int node_index, const std::string& path, const std::vector<float>& values, int type) {
        tinygltf::AnimationSampler sampler;
        sampler.input = input;
        sampler.output = addData(model, values, kFloat32, type,
                                 int(values.size()) / (type == TINYGLTF_TYPE_VEC4 ? 4 : 1));
        sampler.interpolation = "LINEAR";
        animation.samplers.push_back(sampler);
        tinygltf::AnimationChannel c;
        c.sampler = int(animation.samplers.size()) - 1;
        c.target_node = node_index;
        c.target_path = path;
        animation.channels.push_back(c);
    };
    channel(0, "weights", weights, TINYGLTF_TYPE_SCALAR);
    channel(0, "rotation", rotations, TINYGLTF_TYPE_VEC4);
    if (options.second_node) {
        tinygltf::Node other;
        other.name = "twin";
        other.mesh = 0;
        other.translation = {-2.0, 0.0, 0.0};
        model.nodes.push_back(other);
        model.scenes[0].nodes.push_back(1);
        std::vector<float> reversed(weights.rbegin(), weights.rend());
        channel(1, "weights", reversed, TINYGLTF_TYPE_SCALAR);
    }
    if (options.later_static) {
        tinygltf::Mesh box;
        box.name = "box";
        tinygltf::Primitive p;
        p.mode = TINYGLTF_MODE_TRIANGLES;
        const std::vector<float> corners = {0, 0, 0, 1, 0, 0, 0, 1, 0};
        p.attributes["POSITION"] = addData(model, corners, kFloat32, TINYGLTF_TYPE_VEC3, 3, true, 34962);
        box.primitives.push_back(p);
        model.meshes.push_back(box);
        tinygltf::Node still;
        still.name = "still";
        still.mesh = int(model.meshes.size()) - 1;
        model.nodes.push_back(still);
        model.scenes[0].nodes.push_back(int(model.nodes.size()) - 1);
    }
    model.animations.push_back(animation);

    tinygltf::TinyGLTF writer;
    std::ostringstream out;
    EXPECT_TRUE(writer.WriteGltfSceneToStream(&model, out, false, true));
    const std::string text = out.str();
    return std::vector<unsigned char>(text.begin(), text.end());
}

// The document read as compress reads it (every instance, static ones too).
Scene importScene(const std::vector<unsigned char>& bytes, const std::string& name) {
    ImportSettings settings;
    settings.include_static = true;
    Scene scene;
    std::vector<std::string> warnings;
    const Status status = importGltfBytes(bytes, name, settings, scene, &warnings);
    EXPECT_TRUE(status.ok) << status.message;
    return scene;
}
Scene importFile(const std::string& path) {
    ImportSettings settings;
    settings.include_static = true;
    Scene scene;
    std::vector<std::string> warnings;
    const Status status = importGltf(path, settings, scene, &warnings);
    EXPECT_TRUE(status.ok) << status.message;
    return scene;
}

// The JSON chunk of a GLB.
nlohmann::json glbJson(const std::vector<unsigned char>& bytes) {
    uint32_t length = 0;
    if (bytes.size() >= 20) std::memcpy(&length, bytes.data() + 12, 4);
    EXPECT_GE(bytes.size(), 20 + size_t(length));
    return nlohmann::json::parse(bytes.begin() + 20, bytes.begin() + 20 + std::ptrdiff_t(length));
}

// The scene written with every instance kept (no skinning).
std::vector<unsigned char> writeKept(const Scene& scene, const ExportSettings& settings) {
    std::vector<unsigned char> bytes;
    ExportStats stats;
    std::vector<std::string> warnings;
    const Status status = writeGltfBytes(scene, std::vector<Skinning>(scene.meshes.size()), {}, settings, bytes, &stats,
                                         &warnings);
    EXPECT_TRUE(status.ok) << status.message;
    EXPECT_EQ(stats.geometry_bytes, 0);  // the kept meshes' data counts as none of the skins' parts
    EXPECT_EQ(stats.target_bytes, 0);
    EXPECT_EQ(stats.file_bytes, int64_t(bytes.size()));
    return bytes;
}

tinygltf::Model parse(const std::vector<unsigned char>& bytes) {
    tinygltf::TinyGLTF loader;
    loader.SetImageLoader([](tinygltf::Image*, const int, std::string*, std::string*, int, int, const unsigned char*,
                             int, void*) { return true; },
                          nullptr);
    tinygltf::Model model;
    std::string error, warning;
    EXPECT_TRUE(loader.LoadBinaryFromMemory(&model, &error, &warning, bytes.data(), unsigned(bytes.size())))
        << error << warning;
    return model;
}

// The largest distance of any vertex of any instance, at every key of the input, between the input and the output
// played at the input's keys; the instances pair by index. only: that instance alone (-1: all).
double largestError(const Scene& input, const std::vector<unsigned char>& output, int only = -1) {
    SampleTimes sample;
    for (const AnimatedMesh& mesh : input.meshes) {
        sample.times_per_mesh.push_back(mesh.times);
        sample.clips_per_mesh.push_back(mesh.clips);
    }
    ImportSettings settings;
    settings.include_static = true;
    settings.sample = &sample;
    Scene written;
    std::vector<std::string> warnings;
    const Status status = importGltfBytes(output, "written.glb", settings, written, &warnings);
    EXPECT_TRUE(status.ok) << status.message;
    EXPECT_EQ(written.meshes.size(), input.meshes.size());
    double largest = 0;
    for (size_t m = 0; m < input.meshes.size() && m < written.meshes.size(); ++m) {
        if (only >= 0 && int(m) != only) continue;
        const AnimatedMesh& a = input.meshes[m];
        const AnimatedMesh& b = written.meshes[m];
        EXPECT_EQ(a.rest.cols(), b.rest.cols());
        if (a.rest.cols() != b.rest.cols()) continue;
        const Eigen::Index F = a.times.size();
        for (Eigen::Index k = 0; k < F; ++k)
            largest = std::max(
                largest, (frameOf(a, k).cast<double>() - frameOf(b, k).cast<double>()).colwise().norm().maxCoeff());
    }
    return largest;
}

// Half a grid step in each coordinate, in world units (the node scales by 1.5), with float32 rounding of the
// world positions on top: the most a stored rest or morph extreme, or a blend of them with weights summing to at
// most 1, lies from the input's.
double gridError(double step) { return std::sqrt(3.0) / 2 * step * 1.5 * (1 + 1e-6) + 2e-6; }

int componentType(const tinygltf::Model& model, int accessor) {
    return model.accessors.at(size_t(accessor)).componentType;
}

// The component type of the POSITION of mesh 0's primitive 0.
int positionType(const tinygltf::Model& model) {
    return componentType(model, model.meshes.at(0).primitives.at(0).attributes.at("POSITION"));
}

TEST(ExportKept, MorphTargetMeshIsQuantizedUnderAChildNode) {
    const std::vector<unsigned char> input = tubeDocument({});
    const Scene scene = importScene(input, "tube.glb");
    ASSERT_EQ(scene.meshes.size(), 1u);
    ExportSettings settings;
    settings.quantize_mesh = true;
    const std::vector<unsigned char> bytes = writeKept(scene, settings);
    EXPECT_LT(bytes.size(), input.size());
    const tinygltf::Model model = parse(bytes);

    for (const auto* list : {&model.extensionsUsed, &model.extensionsRequired})
        EXPECT_NE(std::find(list->begin(), list->end(), "KHR_mesh_quantization"), list->end());
    // Node 0 keeps its name, transform and rotation channel; its mesh moved to its one child.
    ASSERT_EQ(model.nodes.size(), 2u);
    const tinygltf::Node& parent = model.nodes[0];
    EXPECT_EQ(parent.name, "morph");
    EXPECT_EQ(parent.mesh, -1);
    EXPECT_TRUE(parent.weights.empty());
    EXPECT_EQ(parent.scale, (std::vector<double>{1.5, 1.5, 1.5}));
    EXPECT_EQ(parent.translation, (std::vector<double>{0.5, -1.0, 2.0}));
    ASSERT_EQ(parent.children, (std::vector<int>{1}));
    const tinygltf::Node& child = model.nodes[1];
    EXPECT_EQ(child.mesh, 0);
    EXPECT_TRUE(child.rotation.empty());
    EXPECT_TRUE(child.matrix.empty());
    ASSERT_EQ(child.scale.size(), 3u);
    ASSERT_EQ(child.translation.size(), 3u);
    const double step = child.scale[0];
    EXPECT_EQ(child.scale[1], step);
    EXPECT_EQ(child.scale[2], step);
    // 65535 steps over the box's largest side (x: 2; the bend reaches y = 0.5 at most), rounded up to 5 digits.
    EXPECT_GE(step, 2.0 / 65535);
    EXPECT_LT(step, 2.0 / 65535 * (1 + 1e-4));
    // The box's corner: the bulge reaches a radius of 0.25.
    EXPECT_NEAR(child.translation[0], -1.0, step);
    EXPECT_NEAR(child.translation[1], -0.25, step);
    EXPECT_NEAR(child.translation[2], -0.25, step);
    EXPECT_EQ(child.weights, (std::vector<double>{0, 0, 0}));  // the node's weights move with the mesh
    ASSERT_EQ(model.animations.size(), 1u);
    int weights = 0, rotations = 0;
    for (const tinygltf::AnimationChannel& channel : model.animations[0].channels) {
        if (channel.target_path == "weights") {
            EXPECT_EQ(channel.target_node, 1);
            ++weights;
        }
        if (channel.target_path == "rotation") {
            EXPECT_EQ(channel.target_node, 0);
            ++rotations;
        }
    }
    EXPECT_EQ(weights, 1);
    EXPECT_EQ(rotations, 1);

    // What is stored: positions as unsigned shorts, the targets in whole steps (SHORT; BYTE where they fit),
    // normals and their deltas as normalized bytes; the vertices in the input's order.
    ASSERT_EQ(model.meshes.size(), 1u);
    const tinygltf::Mesh& mesh = model.meshes[0];
    EXPECT_EQ(mesh.weights, (std::vector<double>{0, 0, 0}));
    const tinygltf::Primitive& primitive = mesh.primitives.at(0);
    const tinygltf::Accessor& position = model.accessors.at(size_t(primitive.attributes.at("POSITION")));
    EXPECT_EQ(position.componentType, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT);
    EXPECT_FALSE(position.normalized);
    EXPECT_EQ(position.count, size_t(21 * 12));
    const tinygltf::Accessor& normal = model.accessors.at(size_t(primitive.attributes.at("NORMAL")));
    EXPECT_EQ(normal.componentType, TINYGLTF_COMPONENT_TYPE_BYTE);
    EXPECT_TRUE(normal.normalized);
    ASSERT_EQ(primitive.targets.size(), 3u);
    EXPECT_EQ(componentType(model, primitive.targets[0].at("POSITION")), TINYGLTF_COMPONENT_TYPE_SHORT);
    EXPECT_EQ(componentType(model, primitive.targets[1].at("POSITION")), TINYGLTF_COMPONENT_TYPE_SHORT);
    EXPECT_EQ(componentType(model, primitive.targets[2].at("POSITION")), TINYGLTF_COMPONENT_TYPE_BYTE);
    for (int t : {0, 1}) {
        const tinygltf::Accessor& delta = model.accessors.at(size_t(primitive.targets[size_t(t)].at("NORMAL")));
        EXPECT_EQ(delta.componentType, TINYGLTF_COMPONENT_TYPE_BYTE) << "target " << t;
        EXPECT_TRUE(delta.normalized);
    }
    // The stored rest, dequantized by the child's TRS, is the input's POSITION to half a step.
    const tinygltf::Model& source = scene.document->model;
    const std::vector<double> stored = readAccessor(model, primitive.attributes.at("POSITION"));
    const std::vector<double> original =
        readAccessor(source, source.meshes[0].primitives[0].attributes.at("POSITION"));
    ASSERT_EQ(stored.size(), original.size());
    for (size_t e = 0; e < stored.size(); ++e)
        EXPECT_NEAR(child.translation[e % 3] + step * stored[e], original[e], step / 2 * (1 + 1e-6)) << e;
    const double error = largestError(scene, bytes);
    EXPECT_LT(error, gridError(step));
    EXPECT_GT(error, 0);

    // Without quantize_mesh the mesh stays on its node as the input has it.
    settings.quantize_mesh = false;
    const tinygltf::Model plain = parse(writeKept(scene, settings));
    EXPECT_EQ(plain.nodes.size(), 1u);
    EXPECT_EQ(plain.nodes[0].mesh, 0);
    EXPECT_EQ(positionType(plain), TINYGLTF_COMPONENT_TYPE_FLOAT);

    const std::string path = tempPath("kept_tube.glb");
    std::ofstream(path, std::ios::binary)
        .write(reinterpret_cast<const char*>(bytes.data()), std::streamsize(bytes.size()));
    expectValid({path});
}

// A target that moves vertices by more than half the box side (32767 steps at 16 bits) does not fit SHORT: it is
// stored as FLOAT whole steps, exact on the grid, and the other targets stay SHORT or BYTE.
TEST(ExportKept, TargetBeyondShortIsFloatWholeSteps) {
    TubeOptions options;
    options.fold = true;
    const Scene scene = importScene(tubeDocument(options), "fold.glb");
    ExportSettings settings;
    settings.quantize_mesh = true;
    const std::vector<unsigned char> bytes = writeKept(scene, settings);
    const tinygltf::Model model = parse(bytes);
    ASSERT_EQ(model.nodes.size(), 2u);
    const tinygltf::Primitive& primitive = model.meshes.at(0).primitives.at(0);
    ASSERT_EQ(primitive.targets.size(), 4u);
    EXPECT_EQ(componentType(model, primitive.targets[0].at("POSITION")), TINYGLTF_COMPONENT_TYPE_SHORT);
    EXPECT_EQ(componentType(model, primitive.targets[2].at("POSITION")), TINYGLTF_COMPONENT_TYPE_BYTE);
    const int fold = primitive.targets[3].at("POSITION");
    EXPECT_EQ(componentType(model, fold), TINYGLTF_COMPONENT_TYPE_FLOAT);
    double largest = 0;
    for (double v : readAccessor(model, fold)) {
        EXPECT_EQ(v, std::round(v));
        largest = std::max(largest, std::abs(v));
    }
    EXPECT_GT(largest, 32767);
    EXPECT_LE(largest, 65535);
    EXPECT_LT(largestError(scene, bytes), gridError(model.nodes[1].scale[0]));
}

// The child comes after every node of the input, and an import lists instances in node order: a node after the kept
// one that keeps showing a mesh would come before the child, so the kept mesh stays on its node, as floats.
TEST(ExportKept, NodeBeforeAnotherMeshStaysFloat) {
    TubeOptions options;
    options.later_static = true;
    const Scene scene = importScene(tubeDocument(options), "later.glb");
    ASSERT_EQ(scene.meshes.size(), 2u);
    ExportSettings settings;
    settings.quantize_mesh = true;
    const std::vector<unsigned char> bytes = writeKept(scene, settings);
    const tinygltf::Model model = parse(bytes);
    ASSERT_EQ(model.nodes.size(), 2u);
    EXPECT_EQ(model.nodes[0].mesh, 0);
    EXPECT_EQ(positionType(model), TINYGLTF_COMPONENT_TYPE_FLOAT);
    EXPECT_EQ(largestError(scene, bytes), 0);
}

// Two kept nodes that show one mesh: it is quantized once, and each node shows it through a child of its own that
// its weights channel animates.
TEST(ExportKept, SharedMeshIsQuantizedOnce) {
    TubeOptions options;
    options.second_node = true;
    const Scene scene = importScene(tubeDocument(options), "twins.glb");
    ASSERT_EQ(scene.meshes.size(), 2u);
    ExportSettings settings;
    settings.quantize_mesh = true;
    const std::vector<unsigned char> bytes = writeKept(scene, settings);
    const tinygltf::Model model = parse(bytes);
    ASSERT_EQ(model.meshes.size(), 1u);
    ASSERT_EQ(model.nodes.size(), 4u);
    EXPECT_EQ(model.nodes[0].children, (std::vector<int>{2}));
    EXPECT_EQ(model.nodes[1].children, (std::vector<int>{3}));
    EXPECT_EQ(model.nodes[2].mesh, 0);
    EXPECT_EQ(model.nodes[3].mesh, 0);
    std::set<int> weight_targets;
    for (const tinygltf::AnimationChannel& channel : model.animations.at(0).channels)
        if (channel.target_path == "weights") weight_targets.insert(channel.target_node);
    EXPECT_EQ(weight_targets, (std::set<int>{2, 3}));
    EXPECT_LT(largestError(scene, bytes), gridError(model.nodes[2].scale[0]));
}

// A solved node before a kept one that shared its mesh: the solved node is skinned on a copy of the mesh
// (convertNode), so the kept node is the mesh's only user and shows it, quantized, through a child; the kept mesh's
// data counts as none of the skin's parts in ExportStats.
TEST(ExportKept, KeptNodeAfterASolvedOne) {
    TubeOptions options;
    options.second_node = true;
    const Scene scene = importScene(tubeDocument(options), "pair.glb");
    ASSERT_EQ(scene.meshes.size(), 2u);
    const AnimatedMesh& solved = scene.meshes[0];
    const Eigen::Index V = solved.rest.cols(), F = solved.times.size();
    std::vector<Skinning> skinnings(2);
    skinnings[0].weights.resize(1, V);  // one bone at the identity: a valid skin, if not a good one
    for (Eigen::Index i = 0; i < V; ++i) skinnings[0].weights.insert(0, i) = 1.0;
    skinnings[0].transforms.resize(3 * F, 4);
    for (Eigen::Index k = 0; k < F; ++k) skinnings[0].transforms.block<3, 4>(3 * k, 0).setIdentity();
    ExportSettings settings;
    settings.quantize_mesh = true;
    std::vector<unsigned char> bytes;
    ExportStats stats;
    std::vector<std::string> warnings;
    const Status status = writeGltfBytes(scene, skinnings, {}, settings, bytes, &stats, &warnings);
    ASSERT_TRUE(status.ok) << status.message;
    EXPECT_GT(stats.geometry_bytes, 0);  // the skinned copy's
    EXPECT_EQ(stats.target_bytes, 0);    // no residual targets; the kept mesh's are not counted
    const tinygltf::Model model = parse(bytes);
    ASSERT_GE(model.nodes[0].skin, 0);
    const tinygltf::Node& twin = model.nodes.at(1);
    EXPECT_EQ(twin.mesh, -1);
    ASSERT_EQ(twin.children.size(), 1u);
    const tinygltf::Node& child = model.nodes.at(size_t(twin.children[0]));
    EXPECT_NE(child.mesh, model.nodes[0].mesh);
    EXPECT_EQ(componentType(model, model.meshes.at(size_t(child.mesh)).primitives[0].attributes.at("POSITION")),
              TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT);
    // The kept instance (1) plays as the input within the grid (its node does not scale); the identity skin (0) is
    // another matter.
    EXPECT_LT(largestError(scene, bytes, 1), gridError(child.scale[0]) / 1.5);
}

// A node that shows the mesh but that the scene does not list (a caller's choice) keeps it as it is: the kept node
// after it, which shows the same mesh, keeps it too (a quantized copy beside the float mesh would only add bytes).
TEST(ExportKept, MeshAlsoShownByANodeThatStaysIsLeftFloat) {
    TubeOptions options;
    options.second_node = true;
    Scene scene = importScene(tubeDocument(options), "copy.glb");
    ASSERT_EQ(scene.meshes.size(), 2u);
    ASSERT_EQ(scene.meshes[0].node, 0);
    scene.meshes.erase(scene.meshes.begin());  // only node 1 ("twin") is passed
    ExportSettings settings;
    settings.quantize_mesh = true;
    const tinygltf::Model model = parse(writeKept(scene, settings));
    ASSERT_EQ(model.meshes.size(), 1u);
    ASSERT_EQ(model.nodes.size(), 2u);
    EXPECT_EQ(model.nodes[0].mesh, 0);
    EXPECT_EQ(model.nodes[1].mesh, 0);
    EXPECT_EQ(positionType(model), TINYGLTF_COMPONENT_TYPE_FLOAT);
}

// Meshopt compresses the quantized views; the file plays as the input within the grid's error.
TEST(ExportKept, MeshoptPlaysWithinTheGrid) {
    if (!meshoptAvailable()) GTEST_SKIP() << "built without meshoptimizer";
    const Scene scene = importScene(tubeDocument({}), "tube.glb");
    ExportSettings settings;
    settings.quantize_mesh = true;
    const std::vector<unsigned char> plain = writeKept(scene, settings);
    settings.compression = Compression::meshopt;
    const std::vector<unsigned char> bytes = writeKept(scene, settings);
    EXPECT_EQ(bytes, writeKept(scene, settings));  // the same bytes every time
    const nlohmann::json json = glbJson(bytes);
    ASSERT_EQ(json["nodes"].size(), 2u);
    EXPECT_EQ(json["nodes"][1]["mesh"], 0);
    const auto& used = json["extensionsRequired"];
    EXPECT_NE(std::find(used.begin(), used.end(), "EXT_meshopt_compression"), used.end());
    EXPECT_NE(std::find(used.begin(), used.end(), "KHR_mesh_quantization"), used.end());
    const tinygltf::Model model = parse(plain);
    EXPECT_LT(largestError(scene, bytes), gridError(model.nodes[1].scale[0]));
    EXPECT_EQ(largestError(scene, bytes), largestError(scene, plain));  // meshopt keeps the integers exactly
}

// A mesh so small that the child node and the integers' bounds cost more JSON than the integers save stays float.
TEST(ExportKept, TinyMeshStaysFloat) {
    const Scene scene = importFile(samplePath("SimpleMorph/SimpleMorph.gltf"));
    ASSERT_EQ(scene.meshes.size(), 1u);
    ExportSettings settings;
    settings.quantize_mesh = true;
    const tinygltf::Model model = parse(writeKept(scene, settings));
    EXPECT_EQ(model.nodes.size(), 1u);
    EXPECT_EQ(positionType(model), TINYGLTF_COMPONENT_TYPE_FLOAT);
}

// KHR_animation_pointer channels of the node's morph weights follow the mesh to the child.
TEST(ExportKept, PointerChannelsOfTheWeightsFollowTheMesh) {
    const Scene scene = importFile(dataDir() + "/inputs/animation_pointer.glb");
    ExportSettings settings;
    settings.quantize_mesh = true;
    const std::vector<unsigned char> bytes = writeKept(scene, settings);
    const nlohmann::json json = glbJson(bytes);
    ASSERT_EQ(json["nodes"].size(), 3u);
    EXPECT_EQ(json["nodes"][2]["mesh"], 0);
    std::vector<std::string> pointers;
    for (const auto& animation : json["animations"])
        for (const auto& channel : animation["channels"]) {
            EXPECT_NE(channel["target"].value("node", -1), 0) << channel.dump();
            if (channel["target"].contains("extensions"))
                pointers.push_back(channel["target"]["extensions"]["KHR_animation_pointer"]["pointer"]);
        }
    EXPECT_NE(std::find(pointers.begin(), pointers.end(), "/nodes/2/weights"), pointers.end());
    EXPECT_EQ(std::find(pointers.begin(), pointers.end(), "/nodes/0/weights"), pointers.end());
    EXPECT_NE(std::find(pointers.begin(), pointers.end(), "/nodes/1/translation"), pointers.end());
}

}  // namespace
}  // namespace hyperskin::test
