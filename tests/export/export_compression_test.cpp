// hyperskin tests: the output options (meshopt, Draco, KHR_mesh_quantization, rigid bones) as a decoder reads them.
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

// A bone that nearly collapses (scale 1.5, 1, 0.002): meshopt's EXPONENTIAL filter shares one exponent per key, so
// the smallest component keeps 2^-16 of itself only with the bits between it and the largest added, as
// ExportSettings::precise_scales asks (16 bits alone leave it 2^-16 of 1.5, about 1 % of it; 23 bits, the encoder's
// most, 2^-22 of 1.5). Each stored scale against the same file written without compression.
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
        // A rigid bone is one node, or over a bind that is no rotation (quantized positions) an unanimated hs_joint
        // below it, for Blender (addBoneNodes): never a turned or scaled one.
        for (size_t n = 0; n < model.nodes.size() && option.rigid; ++n) {
            const tinygltf::Node& node = model.nodes[n];
            if (node.name.rfind("hs_joint_", 0) != 0) continue;
            EXPECT_TRUE(node.rotation.empty() && node.scale.empty() && node.translation.empty()) << node.name;
            for (const tinygltf::AnimationChannel& channel : model.animations[0].channels)
                EXPECT_NE(channel.target_node, int(n)) << node.name << " is animated";
        }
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

}  // namespace
}  // namespace hyperskin::test
