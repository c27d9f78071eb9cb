// hyperskin tests: glTF export of the skin (joints, weights, bones, animation) and its errors.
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
    // Node 1 has its own TRS animation ('idle'), which does not move its static quad once skinned: the skinned
    // node drops the channel (nothing else hangs on node 1), and with it 'idle', which animated nothing else.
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

// The largest distance between Blender's and three.js's playback of node 0 primitive 0 over animation 0 (at its input
// keys, every 1/240 s and 7 points between them) or, with animation -1, at the default pose, over the diagonal.
double blenderGap(const tinygltf::Model& model, const AnimatedMesh& mesh, int animation) {
    std::vector<double> times{0.0};
    if (animation >= 0) {
        times.clear();
        const double last = mesh.times(mesh.times.size() - 1);
        for (int i = 0; i / 240.0 <= last; ++i) times.push_back(i / 240.0);
        for (Eigen::Index k = 0; k + 1 < mesh.times.size(); ++k)
            for (int i = 0; i < 8; ++i) times.push_back(mesh.times(k) + (mesh.times(k + 1) - mesh.times(k)) * i / 8);
    }
    const double diagonal = (mesh.rest.rowwise().maxCoeff() - mesh.rest.rowwise().minCoeff()).cast<double>().norm();
    double gap = 0;
    for (double t : times) {
        const Eigen::Matrix3Xd three =
            skinnedPositions(model, 0, 0, worldMatrices(model, samplePose(model, animation, t)));
        const Eigen::Matrix3Xd blender =
            blenderSkinnedPositions(model, 0, 0, worldMatrices(model, samplePose(model, animation, t, true)));
        gap = std::max(gap, (three - blender).colwise().norm().maxCoeff());
    }
    return gap / diagonal;
}

TEST(Export, BlenderPlaysAffineBonesBetweenKeysAsThreeJs) {
    // Three keys: bone 1 turns 100 degrees a key while it stretches, bone 0 turns about another axis. Blender
    // interpolates the rotations by nlerp, three.js by slerp, so the rotation channels get keys between (on the
    // slerp); the translation and scale channels keep the clip's.
    const int F = 3;
    AnimatedMesh mesh = makeTwoBoneBar(F, nullptr);
    Skinning skinning;
    makeTwoBoneBar(F, &skinning);
    for (int k = 0; k < F; ++k) {
        const double u = double(k) / (F - 1);
        const Matrix3d stretch = Eigen::Vector3d(1 + 0.8 * u, 1 - 0.3 * u, 1 + 0.2 * u).asDiagonal();
        const Matrix3d twist = Eigen::AngleAxisd(0.7 * u, Vector3d(1, 0, 0)).toRotationMatrix();
        skinning.transforms.block<3, 3>(3 * k, 4) =
            Eigen::AngleAxisd(3.5 * u, Vector3d(0, 0.3, 1).normalized()).toRotationMatrix() * stretch * twist;
        skinning.transforms.block<3, 3>(3 * k, 0) = Eigen::AngleAxisd(1.2 * u, Vector3d(0, 1, 0)).toRotationMatrix();
    }
    mesh.frames = localSkin(mesh.rest, skinning).cast<float>();
    const QuantizedSkin quantized = localQuantize(skinning, 8);
    const Eigen::MatrixXd expected = localSkin(mesh.rest, skinning);
    Scene scene;
    scene.meshes.push_back(mesh);
    const std::string path = tempPath("affine_between_keys.glb");
    ASSERT_TRUE(writeGltf(scene, {skinning}, {quantized}, path, ExportSettings{}, nullptr, nullptr).ok);
    const tinygltf::Model model = loadModel(path, true);
    expectAnimationMatches(model, 0, 0, 0, mesh, expected, 2e-5);
    EXPECT_LT(blenderGap(model, mesh, 0), 1e-4);
    const tinygltf::Animation& animation = model.animations[0];
    int rotations = 0;
    for (const tinygltf::AnimationChannel& channel : animation.channels) {
        const tinygltf::AnimationSampler& sampler = animation.samplers[size_t(channel.sampler)];
        const std::vector<double> times = readAccessor(model, sampler.input);
        if (channel.target_path != "rotation") {
            EXPECT_EQ(times.size(), size_t(F)) << channel.target_path;
            continue;
        }
        ++rotations;
        // The keys between the clip's lie on three.js's slerp between those.
        const std::vector<double> values = readAccessor(model, sampler.output);
        auto key = [&](size_t i) {
            return Quaterniond(values[4 * i + 3], values[4 * i], values[4 * i + 1], values[4 * i + 2]);
        };
        std::vector<size_t> clip_keys;  // where the clip's keys are among the channel's
        for (size_t i = 0; i < times.size(); ++i)
            if (clip_keys.size() < size_t(F) && std::abs(times[i] - mesh.times(Eigen::Index(clip_keys.size()))) < 1e-7)
                clip_keys.push_back(i);
        ASSERT_EQ(clip_keys.size(), size_t(F));
        for (size_t c = 0; c + 1 < clip_keys.size(); ++c) {
            const size_t a = clip_keys[c], b = clip_keys[c + 1];
            for (size_t i = a + 1; i < b; ++i) {
                const double u = (times[i] - times[a]) / (times[b] - times[a]);
                EXPECT_LT((key(a).slerp(u, key(b)).coeffs() - key(i).coeffs()).norm(), 1e-6) << "key " << i;
            }
        }
    }
    EXPECT_EQ(rotations, 3);  // R1 and R2 of bone 1, R1 of bone 0 (a rotation: its R2 stays at rest)
    // Without the keys between (the same file with the clip's rotation keys only), three.js shows the same and Blender
    // is far off.
    tinygltf::Model sparse = model;
    for (tinygltf::AnimationSampler& sampler : sparse.animations[0].samplers) {
        const std::vector<double> times = readAccessor(sparse, sampler.input);
        if (times.size() == size_t(F)) continue;
        const std::vector<double> values = readAccessor(sparse, sampler.output);
        std::vector<float> kept_times, kept_values;
        for (size_t k = 0; k < times.size() && kept_times.size() < size_t(F); ++k) {
            if (std::abs(times[k] - mesh.times(Eigen::Index(kept_times.size()))) > 1e-7) continue;
            kept_times.push_back(float(times[k]));
            for (int r = 0; r < 4; ++r) kept_values.push_back(float(values[4 * k + size_t(r)]));
        }
        ASSERT_EQ(kept_times.size(), size_t(F));
        sampler.input = addData(sparse, kept_times, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_SCALAR, F, true);
        sampler.output = addData(sparse, kept_values, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC4, F);
    }
    EXPECT_GT(blenderGap(sparse, mesh, 0), 1e-3);
    for (double t = 0; t <= mesh.times(F - 1); t += 1 / 240.0) {
        const Eigen::Matrix3Xd dense = skinnedPositions(model, 0, 0, worldMatrices(model, samplePose(model, 0, t)));
        const Eigen::Matrix3Xd kept = skinnedPositions(sparse, 0, 0, worldMatrices(sparse, samplePose(sparse, 0, t)));
        EXPECT_LT((dense - kept).cwiseAbs().maxCoeff(), 1e-5) << "t " << t;
    }
    expectValid({path});
}

TEST(Export, BlenderBindsAStillPoseAsTheGltf) {
    // Default morph weights show a still pose (Skinning::still) with rotation and non-uniform scale, where the nodes
    // rest. Blender binds a joint by its nodes' rest rotation and translation unless it and its parent are joints:
    // without hs_bind_N below hs_joint_N that would be the still pose less its scale, and the mesh would bind wrong.
    BarCase c = makeBarCase(4);
    c.skinning.still = Eigen::MatrixXd(3, 8);
    const Matrix3d scale = Eigen::Vector3d(1.3, 0.8, 1.1).asDiagonal();
    c.skinning.still.block<3, 3>(0, 0) = Eigen::AngleAxisd(0.4, Vector3d(1, 0, 0)).toRotationMatrix() * scale;
    c.skinning.still.block<3, 3>(0, 4) =
        Eigen::AngleAxisd(-0.6, Vector3d(0, 1, 1).normalized()).toRotationMatrix() * scale.inverse() *
        Eigen::AngleAxisd(0.3, Vector3d(0, 0, 1)).toRotationMatrix();
    c.skinning.still.col(3) = Vector3d(0.1, 0, 0);
    c.skinning.still.col(7) = Vector3d(0, -0.2, 0.1);
    Skinning still = c.skinning;
    still.transforms = c.skinning.still;
    c.mesh.still = localSkin(c.mesh.rest, still).cast<float>();
    Scene scene;
    scene.meshes.push_back(c.mesh);
    for (const bool quantize : {true, false}) {
        SCOPED_TRACE(quantize ? "quantized" : "float");
        ExportSettings settings;
        settings.quantize_mesh = quantize;
        const std::string path = tempPath(quantize ? "still_blender_q.glb" : "still_blender.glb");
        ASSERT_TRUE(writeGltf(scene, {c.skinning}, {c.quantized}, path, settings, nullptr, nullptr).ok);
        const tinygltf::Model model = loadModel(path, true);
        const double tolerance = quantize ? 5e-5 : 2e-5;  // 16-bit positions over the bar's length of 2
        expectAnimationMatches(model, 0, 0, 0, c.mesh, c.expected, tolerance);
        const Eigen::Matrix3Xd shown = skinnedPositions(model, 0, 0, worldMatrices(model, samplePose(model, -1, 0)));
        EXPECT_LT((shown - c.mesh.still.cast<double>()).cwiseAbs().maxCoeff(), tolerance);
        EXPECT_LT(blenderGap(model, c.mesh, -1), 1e-5);
        EXPECT_LT(blenderGap(model, c.mesh, 0), 1e-4);
        // Two bones: their vertices' joints hs_bind_N, then hs_bone_N, which only Blender's bind reads.
        const tinygltf::Skin& skin = model.skins[0];
        ASSERT_EQ(skin.joints.size(), 4u);
        for (size_t j = 0; j < 4; ++j)
            EXPECT_EQ(model.nodes[size_t(skin.joints[j])].name.rfind(j < 2 ? "hs_bind_" : "hs_bone_", 0), 0u);
        expectValid({path});
    }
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

}  // namespace
}  // namespace hyperskin::test
