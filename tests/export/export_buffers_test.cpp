// hyperskin tests: the stored geometry and buffers (position grid, sparse targets, channel views, bytes).
// API and license in include/hyperskin/hyperskin.h.
#include "support/export_cases.h"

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
