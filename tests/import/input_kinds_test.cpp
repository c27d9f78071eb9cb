// hyperskin tests: the input kinds through the whole pipeline (import, solve, quantize, export, report).
// API and license in include/hyperskin/hyperskin.h. Inputs: tests/data/inputs (made by make_inputs.py there; its
// README says what each holds). Each test imports, solves and quantizes every animated instance, writes the
// result, imports it again at the input's key times and compares, as `hyperskin compress` does.
#include "support/compressed_output.h"
#include "support/conversion.h"
#include "support/gltf_files.h"
#include "support/helpers.h"

#include <tiny_gltf.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <string>
#include <vector>

namespace hyperskin::test {
namespace {

namespace fs = std::filesystem;

int nodeNamed(const tinygltf::Model& model, const std::string& name) {
    for (size_t n = 0; n < model.nodes.size(); ++n)
        if (model.nodes[n].name == name) return int(n);
    ADD_FAILURE() << "no node '" << name << "'";
    return -1;
}

Eigen::Matrix3Xf frameAt(const AnimatedMesh& mesh, double time, int clip = 0) {
    const ClipRange& c = mesh.clips.at(size_t(clip));
    for (int k = c.first_frame; k < c.first_frame + c.frame_count; ++k)
        if (std::abs(double(mesh.times(k)) - time) < 1e-6) return mesh.frames.middleRows(3 * k, 3);
    ADD_FAILURE() << mesh.label << ": no frame at time " << time << " in clip " << clip;
    return Eigen::Matrix3Xf::Zero(3, mesh.rest.cols());
}

std::vector<float> clipTimes(const AnimatedMesh& mesh, int clip) {
    const ClipRange& c = mesh.clips.at(size_t(clip));
    return std::vector<float>(mesh.times.data() + c.first_frame, mesh.times.data() + c.first_frame + c.frame_count);
}

// ---------------------------------------------------------------------------------------------
// Skinned input, re-solved to fewer bones (level of detail)
// ---------------------------------------------------------------------------------------------

TEST(InputKinds, SkinnedInputResolvedToFewerBones) {
    // skinned_chain.glb: 8 joints 0.5 apart up a tube of 15 rings x 8; clip 'bend' (keys 0, 0.25 .. 2) bends
    // joints 1-7 about z, clip 'wave' (keys 0 0.2 0.5 0.9 1.4) turns joint 0 about y by 0.8 t and swings 4-7.
    const std::string output = outputPath("skinned_chain_3_bones.glb");
    Conversion c;
    convert(inputPath("skinned_chain.glb"), output, bones(3, 3), c);
    ASSERT_FALSE(HasFatalFailure());
    ASSERT_EQ(c.input.meshes.size(), 1u);
    const AnimatedMesh& mesh = c.input.meshes[0];
    EXPECT_EQ(mesh.label, "node 'tube' mesh 'tube' primitive 0");
    ASSERT_EQ(mesh.rest.cols(), 120);
    ASSERT_EQ(mesh.clips.size(), 2u);
    EXPECT_EQ(mesh.clips[0].name, "bend");
    EXPECT_EQ(clipTimes(mesh, 0), (std::vector<float>{0, 0.25f, 0.5f, 0.75f, 1, 1.25f, 1.5f, 1.75f, 2}));
    EXPECT_EQ(mesh.clips[1].name, "wave");
    EXPECT_EQ(clipTimes(mesh, 1), (std::vector<float>{0, 0.2f, 0.5f, 0.9f, 1.4f}));
    // Ring 0 (y = 0) follows joint 0 alone: still in 'bend', turned about y by 0.8 t in 'wave'.
    for (int i = 0; i < 8; ++i) {
        EXPECT_LT((frameAt(mesh, 1.25, 0).col(i) - mesh.rest.col(i)).norm(), 1e-6) << "vertex " << i;
        const Eigen::Vector3f turned =
            (Eigen::AngleAxisd(0.8 * 0.9, Eigen::Vector3d::UnitY()) * mesh.rest.col(i).cast<double>()).cast<float>();
        EXPECT_LT((frameAt(mesh, 0.9, 1).col(i) - turned).norm(), 1e-5) << "vertex " << i;
    }

    // 3 bones reproduce the 8-joint chain closely (about RMS 0.29 %, max 1.1 % of D).
    EXPECT_EQ(c.report.meshes, 1);
    EXPECT_EQ(c.report.frames, 14);
    EXPECT_LT(c.report.rms_relative, 0.01);
    EXPECT_LT(c.report.max_error_relative, 0.03);
    EXPECT_GT(c.report.rms, 0.0);  // a zero would mean the comparison saw the input again
    EXPECT_EQ(c.skinnings[0].weights.rows(), 3);

    // The output's mesh is driven by a 3-joint skin; the input's 8-joint skin is gone.
    const tinygltf::Model model = loadModel(output);
    const int tube = nodeNamed(model, "tube");
    ASSERT_GE(tube, 0);
    ASSERT_GE(model.nodes[size_t(tube)].skin, 0);
    const tinygltf::Skin& skin = model.skins[size_t(model.nodes[size_t(tube)].skin)];
    EXPECT_EQ(skin.joints.size(), 3u);
    for (const tinygltf::Skin& s : model.skins) EXPECT_NE(s.name, "chain");
    // The channels of the old joints, which moved only the baked skin, are gone; the joint nodes stay.
    const tinygltf::Model in = loadModel(inputPath("skinned_chain.glb"));
    ASSERT_EQ(in.skins.size(), 1u);
    std::set<std::string> old_joints;
    for (int joint : in.skins[0].joints) old_joints.insert(in.nodes.at(size_t(joint)).name);
    ASSERT_EQ(old_joints.size(), 8u);
    for (const std::string& name : old_joints) EXPECT_GE(nodeNamed(model, name), 0);
    for (const tinygltf::Animation& animation : model.animations)
        for (const tinygltf::AnimationChannel& channel : animation.channels)
            EXPECT_EQ(old_joints.count(model.nodes.at(size_t(channel.target_node)).name), 0u)
                << animation.name << " still animates old joint " << model.nodes[size_t(channel.target_node)].name;
    ASSERT_EQ(model.animations.size(), 2u);
    EXPECT_EQ(model.animations[0].name, "bend");
    EXPECT_EQ(model.animations[1].name, "wave");
    expectValid({inputPath("skinned_chain.glb"), output});
}

// ---------------------------------------------------------------------------------------------
// Skinned and morphed: one mesh with a skin and morph targets
// ---------------------------------------------------------------------------------------------

// skinned_morph.gltf by hand: vertex (x, y, z) of the tube (9 rings from y = 0 to 2, 8 segments, radius 0.2)
// gets bulge (x s, 0, z s), s = 0.5 sin(pi y / 2), and lean (0, 0, 0.05 y^2), morphed first; then joint 0
// (fixed, at the origin) and joint 1 (at (0, 2, 0), turned about z by `angle`) blend it with weights
// 1 - w, w, w = round(255 y / 2) / 255.
Eigen::Matrix3Xf flexerAt(double angle, double bulge, double lean) {
    Eigen::Matrix3Xf out(3, 72);
    const Eigen::Vector3d pivot(0, 2, 0);
    const Eigen::Matrix3d R = Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    for (int r = 0; r < 9; ++r)
        for (int s = 0; s < 8; ++s) {
            const double a = 2 * M_PI * s / 8, y = 2.0 * r / 8;
            Eigen::Vector3d p(0.2 * std::cos(a), y, 0.2 * std::sin(a));
            const double b = 0.5 * std::sin(M_PI * y / 2);
            p += bulge * Eigen::Vector3d(p.x() * b, 0, p.z() * b) + lean * Eigen::Vector3d(0, 0, 0.05 * y * y);
            const double w = std::round(255 * y / 2) / 255;
            out.col(r * 8 + s) = ((1 - w) * p + w * (R * (p - pivot) + pivot)).cast<float>();
        }
    return out;
}

TEST(InputKinds, SkinnedAndMorphedMesh) {
    const std::string output = outputPath("skinned_morph.glb");
    Conversion c;
    convert(inputPath("skinned_morph.gltf"), output, bones(3, 3), c);
    ASSERT_FALSE(HasFatalFailure());
    ASSERT_EQ(c.input.meshes.size(), 1u);
    const AnimatedMesh& mesh = c.input.meshes[0];
    // Rotation keys 0 0.5 1 1.5 and weight keys 0 0.75 1.5: the frames are at their union.
    ASSERT_EQ(mesh.clips.size(), 1u);
    EXPECT_EQ(clipTimes(mesh, 0), (std::vector<float>{0, 0.5f, 0.75f, 1, 1.5f}));
    expectMatrixNear(frameAt(mesh, 0), flexerAt(0, 0, 0), 1e-6, "t = 0");
    // t = 0.5: joint 1 at 0.5 rad, weights 2/3 of the way to (1, 0); t = 0.75: slerp halfway back to 0,
    // weights (1, 0); t = 1.5: -0.5 rad, weights (0.5, 1).
    expectMatrixNear(frameAt(mesh, 0.5), flexerAt(0.5, 2.0 / 3, 0), 1e-5, "t = 0.5");
    expectMatrixNear(frameAt(mesh, 0.75), flexerAt(0.25, 1, 0), 1e-5, "t = 0.75");
    expectMatrixNear(frameAt(mesh, 1.5), flexerAt(-0.5, 0.5, 1), 1e-5, "t = 1.5");

    // About RMS 0.03 %, max 0.11 % of D.
    EXPECT_LT(c.report.rms_relative, 0.001);
    EXPECT_LT(c.report.max_error_relative, 0.004);

    // The converted mesh keeps no targets and no weights channel: the skin alone plays both.
    const tinygltf::Model model = loadModel(output);
    const int flexer = nodeNamed(model, "flexer");
    ASSERT_GE(flexer, 0);
    const tinygltf::Node& node = model.nodes[size_t(flexer)];
    ASSERT_GE(node.skin, 0);
    EXPECT_EQ(model.skins[size_t(node.skin)].joints.size(), 3u);
    for (const tinygltf::Primitive& p : model.meshes[size_t(node.mesh)].primitives) EXPECT_TRUE(p.targets.empty());
    for (const tinygltf::Animation& a : model.animations)
        for (const tinygltf::AnimationChannel& ch : a.channels) EXPECT_NE(ch.target_path, "weights");
    expectValid({inputPath("skinned_morph.gltf"), output});
}

// ---------------------------------------------------------------------------------------------
// Several clips with different key times
// ---------------------------------------------------------------------------------------------

TEST(InputKinds, ClipsWithDifferentKeyTimesKeepTheirKeys) {
    for (const bool binary : {true, false}) {
        SCOPED_TRACE(binary ? "glb" : "gltf");
        const std::string output = outputPath(binary ? "multi_clip.glb" : "multi_clip.gltf");
        Conversion c;
        convert(inputPath("multi_clip.glb"), output, bones(3, 3), c, binary);
        ASSERT_FALSE(HasFatalFailure());
        ASSERT_EQ(c.input.meshes.size(), 1u);
        const AnimatedMesh& mesh = c.input.meshes[0];
        ASSERT_EQ(mesh.clips.size(), 3u);
        EXPECT_EQ(mesh.clips[0].name, "swing");
        EXPECT_EQ(mesh.clips[0].frame_count, 11);
        EXPECT_EQ(mesh.clips[1].name, "late");
        EXPECT_EQ(clipTimes(mesh, 1), (std::vector<float>{1, 1.25f, 2}));
        EXPECT_EQ(mesh.clips[1].first_frame, 11);
        EXPECT_EQ(mesh.clips[2].name, "snap");
        EXPECT_EQ(clipTimes(mesh, 2), (std::vector<float>{0, 0.4f}));
        EXPECT_TRUE(mesh.clips[2].step);
        EXPECT_FALSE(mesh.clips[0].step);
        // About RMS 0.014 %, max 0.04 % of D.
        EXPECT_LT(c.report.rms_relative, 0.0005);
        EXPECT_LT(c.report.max_error_relative, 0.002);

        // At its own key times the output has the same clips: one animation per clip, the input's keys (and, in the
        // rotation channels, the keys between them that Blender needs to play them as three.js does).
        Scene own;
        Status st = importGltf(output, ImportSettings{}, own, nullptr);
        ASSERT_TRUE(st.ok) << st.message;
        ASSERT_EQ(own.meshes.size(), 1u);
        ASSERT_EQ(own.meshes[0].clips.size(), 3u);
        for (int k = 0; k < 3; ++k) {
            const ClipRange& a = mesh.clips[size_t(k)];
            const ClipRange& b = own.meshes[0].clips[size_t(k)];
            EXPECT_EQ(b.name, a.name);
            EXPECT_EQ(b.animation, a.animation);
            EXPECT_EQ(b.step, a.step) << a.name;
            const std::vector<float> own_times = clipTimes(own.meshes[0], k), times = clipTimes(mesh, k);
            EXPECT_TRUE(std::includes(own_times.begin(), own_times.end(), times.begin(), times.end())) << a.name;
            EXPECT_EQ(own_times.front(), times.front()) << a.name;
            EXPECT_EQ(own_times.back(), times.back()) << a.name;
        }
        expectValid({output});
    }
}

// A STEP channel in a clip with LINEAR ones: the clip's written joints are LINEAR, so they jump only where a frame
// just below each STEP key holds the value before it. step_mix.glb, clip 'hop': STEP weights jump at 0.7 and 1.1 s
// while the node turns (keys every 0.1 s). Joints that blended over the whole interval before a jump would be far
// off (tens of % of D) just before it; the between-keys rounds of `compress` narrow it further.
TEST(InputKinds, StepChannelAmongLinearOnesJumpsAtItsKeys) {
    const std::string output = outputPath("step_mix.glb");
    Conversion c;
    convert(inputPath("step_mix.glb"), output, bones(8, 4), c);
    ASSERT_FALSE(HasFatalFailure());
    ASSERT_EQ(c.input.meshes.size(), 1u);
    const AnimatedMesh& mesh = c.input.meshes[0];
    ASSERT_EQ(mesh.clips.size(), 1u);
    EXPECT_FALSE(mesh.clips[0].step);
    const std::vector<float> times = clipTimes(mesh, 0);
    for (const float jump : {0.7f, 1.1f}) {
        const auto at = std::find(times.begin(), times.end(), std::nextafter(jump, 0.0f));
        ASSERT_NE(at, times.end()) << "no frame just below " << jump;
        ASSERT_EQ(*(at + 1), jump);
        const Eigen::Index k = mesh.clips[0].first_frame + (at - times.begin());
        EXPECT_GT((mesh.frames.middleRows(3 * k, 3) - mesh.frames.middleRows(3 * k + 3, 3)).colwise().norm().maxCoeff(),
                  0.05 * c.report.diagonal);
    }
    EXPECT_EQ(std::count_if(times.begin(), times.end(), [](float t) { return t != std::round(10 * t) / 10; }), 2);
    EXPECT_LT(c.report.max_error_relative, 0.002);

    // Input and output between the keys, just before each jump and elsewhere.
    SampleTimes sample;
    ClipRange clip = mesh.clips[0];
    const std::vector<float> between = {0.05f, 0.45f, 0.65f, 0.69f, 0.6999f, 1.05f, 1.09f, 1.0999f};
    clip.first_frame = 0;
    clip.frame_count = int(between.size());
    sample.times_per_mesh.push_back(Eigen::Map<const Eigen::VectorXf>(between.data(), Eigen::Index(between.size())));
    sample.clips_per_mesh.push_back({clip});
    ImportSettings at;
    at.sample = &sample;
    Scene input, written;
    ASSERT_TRUE(importGltf(inputPath("step_mix.glb"), at, input, nullptr).ok);
    ASSERT_TRUE(importGltf(output, at, written, nullptr).ok);
    ASSERT_EQ(input.meshes.size(), 1u);
    ASSERT_EQ(written.meshes.size(), 1u);
    for (size_t k = 0; k < between.size(); ++k) {
        const Eigen::Index r = 3 * Eigen::Index(k);
        const double error = (input.meshes[0].frames.middleRows(r, 3) - written.meshes[0].frames.middleRows(r, 3))
                                 .colwise()
                                 .norm()
                                 .maxCoeff();
        EXPECT_LT(error, 0.01 * c.report.diagonal) << "at " << between[k] << " s";
    }
    expectValid({output});
}

// ---------------------------------------------------------------------------------------------
// Several primitives sharing one skeleton
// ---------------------------------------------------------------------------------------------

TEST(InputKinds, PrimitivesSharingOneSkeleton) {
    // shared_skeleton.glb: skin 'spine' (4 joints) drives mesh 'body' (primitives 'lower' and 'upper', two
    // materials) and mesh 'cap'.
    const std::string output = outputPath("shared_skeleton.glb");
    Conversion c;
    convert(inputPath("shared_skeleton.glb"), output, bones(3, 3), c);
    ASSERT_FALSE(HasFatalFailure());
    ASSERT_EQ(c.input.meshes.size(), 3u);
    EXPECT_EQ(c.input.meshes[0].label, "node 'body' mesh 'body' primitive 0");
    EXPECT_EQ(c.input.meshes[1].label, "node 'body' mesh 'body' primitive 1");
    EXPECT_EQ(c.input.meshes[2].label, "node 'cap' mesh 'cap' primitive 0");
    for (const AnimatedMesh& mesh : c.input.meshes) {
        EXPECT_TRUE(mesh.animated) << mesh.label;
        EXPECT_EQ(mesh.times.size(), 6) << mesh.label;
    }
    // Each instance is solved on its own; all three are compared (about RMS 0.011 %).
    EXPECT_EQ(c.report.meshes, 3);
    EXPECT_EQ(c.report.vertices, 56 + 56 + 24);
    EXPECT_LT(c.report.rms_relative, 0.0005);
    EXPECT_LT(c.report.max_error_relative, 0.002);

    const tinygltf::Model model = loadModel(output);
    for (const char* name : {"body", "cap"}) {
        const int n = nodeNamed(model, name);
        ASSERT_GE(n, 0);
        const tinygltf::Node& node = model.nodes[size_t(n)];
        ASSERT_GE(node.skin, 0) << name;
        EXPECT_NE(model.skins[size_t(node.skin)].name, "spine") << name;
        const tinygltf::Mesh& mesh = model.meshes[size_t(node.mesh)];
        for (const tinygltf::Primitive& p : mesh.primitives) {
            EXPECT_EQ(p.attributes.count("JOINTS_0"), 1u) << name;
            EXPECT_EQ(p.attributes.count("WEIGHTS_0"), 1u) << name;
        }
    }
    const tinygltf::Mesh& body = model.meshes[size_t(model.nodes[size_t(nodeNamed(model, "body"))].mesh)];
    ASSERT_EQ(body.primitives.size(), 2u);
    EXPECT_EQ(body.primitives[0].material, 0);
    EXPECT_EQ(body.primitives[1].material, 1);
    for (const tinygltf::Skin& s : model.skins) EXPECT_NE(s.name, "spine");
    expectValid({inputPath("shared_skeleton.glb"), output});
}

// Determinant of a node's local transform (matrix, or T R S: the sign of the scales' product).
double localDeterminant(const tinygltf::Node& node) {
    if (node.matrix.size() == 16) return Eigen::Map<const Eigen::Matrix4d>(node.matrix.data()).topLeftCorner<3, 3>().determinant();
    return node.scale.size() == 3 ? node.scale[0] * node.scale[1] * node.scale[2] : 1.0;
}

TEST(InputKinds, MirroredNodeKeepsItsWindingOrder) {
    // mirrored.glb: node 'mirrored' (a root) has scale (-1, 1, 1). Engines reverse the winding order of a node
    // whose global determinant is negative, skinned or not; the skin mirrors the vertices as the node did, so
    // the node must keep its mirror or every front face turns inside out.
    const std::string output = outputPath("mirrored.glb");
    Conversion c;
    convert(inputPath("mirrored.glb"), output, bones(2, 2), c);
    ASSERT_FALSE(HasFatalFailure());
    ASSERT_EQ(c.input.meshes.size(), 1u);
    EXPECT_EQ(c.report.meshes, 1);
    EXPECT_LT(c.report.max_error_relative, 1e-3);
    const tinygltf::Model in = loadModel(inputPath("mirrored.glb")), out = loadModel(output);
    const int n = nodeNamed(out, "mirrored");
    ASSERT_GE(n, 0);
    ASSERT_GE(out.nodes[size_t(n)].skin, 0);
    const double in_det = localDeterminant(in.nodes[0]), out_det = localDeterminant(out.nodes[size_t(n)]);
    ASSERT_LT(in_det, 0);
    // The front face of every triangle (its winding in world space, reversed where the determinant is
    // negative) points the same way at every frame.
    const AnimatedMesh &a = c.input.meshes[0], &b = c.written.meshes[0];
    ASSERT_EQ(a.frames.rows(), b.frames.rows());
    for (Eigen::Index k = 0; k < a.frames.rows() / 3; ++k)
        for (Eigen::Index t = 0; t < a.triangles.cols(); ++t) {
            auto normal = [&](const AnimatedMesh& m, double det) {
                const Eigen::Matrix3Xd p = m.frames.middleRows(3 * k, 3).cast<double>();
                const Eigen::Vector3d p0 = p.col(a.triangles(0, t)), p1 = p.col(a.triangles(1, t)),
                                      p2 = p.col(a.triangles(2, t));
                return Eigen::Vector3d((det < 0 ? -1.0 : 1.0) * (p1 - p0).cross(p2 - p0));
            };
            ASSERT_GT(normal(a, in_det).dot(normal(b, out_det)), 0) << "frame " << k << " triangle " << t;
        }
    expectValid({inputPath("mirrored.glb"), output});
}

// Engines do not instance a skinned mesh (three.js draws an EXT_mesh_gpu_instancing node as an InstancedMesh,
// unskinned), so an instanced node stays as morph targets; another node showing the same mesh is solved.
TEST(InputKinds, InstancedNodeIsLeftAsMorphTargets) {
    const std::string output = outputPath("instanced.glb");
    Conversion c;
    convert(inputPath("instanced.glb"), output, bones(3, 3), c);
    ASSERT_FALSE(HasFatalFailure());
    ASSERT_EQ(c.input.meshes.size(), 2u);
    EXPECT_FALSE(c.input.meshes[0].instanced);
    EXPECT_TRUE(c.input.meshes[1].instanced);
    EXPECT_EQ(c.report.meshes, 2);
    EXPECT_LT(c.report.max_error_relative, 1e-3);
    const tinygltf::Model out = loadModel(output);
    const int single = nodeNamed(out, "single"), grove = nodeNamed(out, "grove");
    ASSERT_GE(single, 0);
    ASSERT_GE(grove, 0);
    EXPECT_GE(out.nodes[size_t(single)].skin, 0);
    EXPECT_LT(out.nodes[size_t(grove)].skin, 0);
    EXPECT_EQ(out.nodes[size_t(grove)].extensions.count("EXT_mesh_gpu_instancing"), 1u);
    const tinygltf::Mesh& kept = out.meshes[size_t(out.nodes[size_t(grove)].mesh)];
    ASSERT_EQ(kept.primitives.size(), 1u);
    EXPECT_EQ(kept.primitives[0].targets.size(), 1u);
    EXPECT_NE(out.nodes[size_t(single)].mesh, out.nodes[size_t(grove)].mesh);
    int weight_channels = 0;
    for (const tinygltf::AnimationChannel& channel : out.animations.at(0).channels)
        weight_channels += channel.target_node == grove && channel.target_path == "weights";
    EXPECT_EQ(weight_channels, 1);
    expectValid({output});
}

// three.js draws Points and LineSegments unskinned: node 'cloud' (points only) stays as morph targets; node
// 'tufted' (a tube of triangles and lines) is skinned, the lines with it.
TEST(InputKinds, PointsAndLinesAreLeftAsMorphTargetsUnlessTheirNodeIsSkinned) {
    const std::string output = outputPath("points_lines.glb");
    Conversion c;
    convert(inputPath("points_lines.glb"), output, bones(3, 3), c);
    ASSERT_FALSE(HasFatalFailure());
    ASSERT_EQ(c.input.meshes.size(), 3u);
    EXPECT_TRUE(c.input.meshes[0].points_or_lines);
    EXPECT_FALSE(c.input.meshes[1].points_or_lines);
    EXPECT_TRUE(c.input.meshes[2].points_or_lines);
    EXPECT_NE(leftAsMorphTargets(c.input, 0), "");
    EXPECT_EQ(leftAsMorphTargets(c.input, 1), "");
    EXPECT_EQ(leftAsMorphTargets(c.input, 2), "");
    EXPECT_EQ(c.report.meshes, 3);
    EXPECT_LT(c.report.max_error_relative, 1e-4);
    const tinygltf::Model out = loadModel(output);
    const int cloud = nodeNamed(out, "cloud"), tufted = nodeNamed(out, "tufted");
    ASSERT_GE(cloud, 0);
    ASSERT_GE(tufted, 0);
    EXPECT_LT(out.nodes[size_t(cloud)].skin, 0);
    const tinygltf::Mesh& points = out.meshes[size_t(out.nodes[size_t(cloud)].mesh)];
    EXPECT_EQ(points.primitives.at(0).mode, TINYGLTF_MODE_POINTS);
    EXPECT_EQ(points.primitives.at(0).targets.size(), 1u);
    EXPECT_GE(out.nodes[size_t(tufted)].skin, 0);
    for (const tinygltf::Primitive& primitive : out.meshes[size_t(out.nodes[size_t(tufted)].mesh)].primitives) {
        EXPECT_TRUE(primitive.targets.empty());
        EXPECT_EQ(primitive.attributes.count("JOINTS_0"), 1u);
    }
    int weight_channels = 0;
    for (const tinygltf::AnimationChannel& channel : out.animations.at(0).channels) {
        EXPECT_NE(channel.target_node, tufted) << channel.target_path;
        weight_channels += channel.target_node == cloud && channel.target_path == "weights";
    }
    EXPECT_EQ(weight_channels, 1);
    expectValid({output});
}

// A skinned mesh ignores its node's transform: the converted node drops it and its channels where nothing else
// uses them, and keeps them for a camera on the same node.
TEST(InputKinds, ConvertedNodeKeepsItsTransformOnlyWhereSomethingUsesIt) {
    // containers/wave.glb: node 'wave' (no children) at (0.5, 0, 0) with a rotation channel and a weights channel.
    auto channelsOn = [](const tinygltf::Model& model, int node) {
        int count = 0;
        for (const tinygltf::Animation& animation : model.animations)
            for (const tinygltf::AnimationChannel& channel : animation.channels) count += channel.target_node == node;
        return count;
    };
    const tinygltf::Model in = loadModel(inputPath("containers/wave.glb"));
    ASSERT_EQ(nodeNamed(in, "wave"), 0);
    ASSERT_EQ(in.nodes[0].translation.size(), 3u);
    ASSERT_EQ(channelsOn(in, 0), 2);
    enum Variant { plain, camera_animated, camera_static };
    for (const Variant variant : {plain, camera_animated, camera_static}) {
        std::string input = inputPath("containers/wave.glb");
        if (variant != plain) {  // the same file with a camera on node 'wave', and without its rotation channel
            tinygltf::Model model = in;
            tinygltf::Camera lens;
            lens.type = "perspective";
            lens.perspective.yfov = 0.8;
            lens.perspective.znear = 0.1;
            lens.perspective.zfar = 100;  // tinygltf writes 0 otherwise, which glTF forbids
            model.cameras.push_back(lens);
            model.nodes[0].camera = 0;
            if (variant == camera_static) {
                std::vector<tinygltf::AnimationChannel>& channels = model.animations[0].channels;
                channels.erase(std::remove_if(channels.begin(), channels.end(),
                                              [](const tinygltf::AnimationChannel& channel) {
                                                  return channel.target_path == "rotation";
                                              }),
                               channels.end());
            }
            input = outputPath("wave_camera_input_" + std::to_string(int(variant)) + ".glb");
            tinygltf::TinyGLTF writer;
            ASSERT_TRUE(writer.WriteGltfSceneToFile(&model, input, true, true, true, true));
        }
        const std::string output = outputPath("wave_" + std::to_string(int(variant)) + ".glb");
        Conversion c;
        convert(input, output, bones(2, 2), c);
        ASSERT_FALSE(HasFatalFailure());
        EXPECT_LT(c.report.max_error_relative, 1e-4);
        const tinygltf::Model out = loadModel(output);
        const int n = nodeNamed(out, "wave");
        ASSERT_GE(n, 0);
        ASSERT_GE(out.nodes[size_t(n)].skin, 0);
        EXPECT_EQ(out.nodes[size_t(n)].camera, variant == plain ? -1 : 0);
        EXPECT_EQ(out.nodes[size_t(n)].translation.size(), variant == plain ? 0u : 3u) << "it places the camera";
        EXPECT_EQ(channelsOn(out, n), variant == camera_animated ? 1 : 0) << "the rotation channel moves the camera";
        expectValid({output});
    }
}

// Without animation, and in a clip that leaves it alone, the output shows what the input shows: its default blend.
TEST(InputKinds, DefaultMorphWeightsAreTheStillPose) {
    // default_weights.glb: mesh.weights [0.6, 0.3]; clip 'grow' ramps them from 0 to there, clip 'bob' moves only
    // another node. The joints' own TRS (what engines show where no channel animates them) hold that pose.
    for (const bool rigid : {false, true}) {
        const std::string output = outputPath(rigid ? "default_weights_rigid.glb" : "default_weights.glb");
        SolveSettings settings = bones(4, 4);
        settings.rigid = rigid;
        Conversion c;
        convert(inputPath("default_weights.glb"), output, settings, c);
        ASSERT_FALSE(HasFatalFailure());
        ASSERT_EQ(c.input.meshes.size(), 1u);
        const AnimatedMesh& in = c.input.meshes[0];
        const double diagonal = c.report.diagonal;
        ASSERT_EQ(in.still.cols(), in.rest.cols());
        ASSERT_GT((in.still - in.rest).colwise().norm().maxCoeff(), 0.05 * diagonal);  // the base would be far off
        EXPECT_LT(c.report.max_error_relative, 0.01);
        // The written file's still pose as the importer evaluates it, against the input's (compareScenes).
        EXPECT_LT(c.report.max_error_still, 0.01 * diagonal) << (rigid ? "rigid" : "affine");
        expectValid({output});
    }
}

// A still pose that no key shows: node_weights.glb's node weights [0, 0.8] use the target that clip 'sway' leaves
// at 0. Fitted after the solve, with weights solved for the keys only, it would be about 100 times the largest
// error at a key off; the solve fits it as one more frame.
TEST(InputKinds, StillPoseThatNoKeyShows) {
    for (const bool rigid : {false, true}) {
        SCOPED_TRACE(rigid ? "rigid" : "affine");
        const std::string output = outputPath(rigid ? "node_weights_rigid.glb" : "node_weights.glb");
        SolveSettings settings = bones(4, 4);
        settings.rigid = rigid;
        Conversion c;
        convert(inputPath("node_weights.glb"), output, settings, c);
        ASSERT_FALSE(HasFatalFailure());
        ASSERT_EQ(c.input.meshes.size(), 1u);
        const AnimatedMesh& in = c.input.meshes[0];
        ASSERT_EQ(in.still.cols(), in.rest.cols());
        for (Eigen::Index k = 0; k < in.frames.rows() / 3; ++k)  // the still pose is far from every key
            ASSERT_GT((in.frames.middleRows(3 * k, 3) - in.still).colwise().norm().maxCoeff(), 0.05 * c.report.diagonal);
        EXPECT_LT(c.report.max_error_relative, 0.002);
        EXPECT_LT(c.report.max_error_still_relative, rigid ? 0.004 : 0.002);  // the written still pose (compareScenes)
        expectValid({output});
    }
}

// ---------------------------------------------------------------------------------------------
// Containers: GLB, .gltf with external .bin files, .gltf with data: URIs
// ---------------------------------------------------------------------------------------------

TEST(InputKinds, SameAnimationInEveryContainer) {
    // containers/: one document as GLB (one BIN chunk), as .gltf with two external buffers
    // ("wave-geometry.bin" and "buffers/wave%5Fkeys.bin", i.e. buffers/wave_keys.bin), and with data: URIs.
    const std::string folder = inputPath("containers");
    const std::vector<std::string> inputs = {folder + "/wave.glb", folder + "/wave.gltf",
                                             folder + "/wave-embedded.gltf"};
    const int64_t sizes[] = {int64_t(fs::file_size(inputs[0])),
                             int64_t(fs::file_size(inputs[1]) + fs::file_size(folder + "/wave-geometry.bin") +
                                     fs::file_size(folder + "/buffers/wave_keys.bin")),
                             int64_t(fs::file_size(inputs[2]))};
    std::vector<Conversion> conversions(inputs.size());
    for (size_t f = 0; f < inputs.size(); ++f) {
        SCOPED_TRACE(inputs[f]);
        for (const bool binary : {true, false}) {
            const std::string output = outputPath("wave-" + std::to_string(f) + (binary ? ".glb" : ".gltf"));
            Conversion c;
            convert(inputs[f], output, bones(3, 3), c, binary);
            ASSERT_FALSE(HasFatalFailure());
            EXPECT_EQ(c.input.input_bytes, sizes[f]);
            ASSERT_EQ(c.input.meshes.size(), 1u);
            // About RMS 2.4e-8 of D (one rotating, linearly morphed tube).
            EXPECT_LT(c.report.rms_relative, 1e-6);
            // A .gltf output embeds its buffers: it does not lean on the input's .bin files.
            if (!binary) {
                const tinygltf::Model model = loadModel(output);
                for (const tinygltf::Buffer& buffer : model.buffers)
                    EXPECT_TRUE(buffer.uri.empty() || buffer.uri.rfind("data:", 0) == 0) << buffer.uri;
            }
            expectValid({inputs[f], output});
            if (binary) conversions[f] = std::move(c);
        }
    }
    // The three read identically and give the same result.
    const AnimatedMesh& a = conversions[0].input.meshes.at(0);
    for (size_t f = 1; f < inputs.size(); ++f) {
        SCOPED_TRACE(inputs[f]);
        const AnimatedMesh& b = conversions[f].input.meshes.at(0);
        EXPECT_EQ(b.label, a.label);
        EXPECT_TRUE(b.rest == a.rest);
        EXPECT_TRUE(b.frames == a.frames);
        EXPECT_TRUE(b.times == a.times);
        EXPECT_TRUE(b.triangles == a.triangles);
        EXPECT_EQ(b.morph_target_bytes, a.morph_target_bytes);
        EXPECT_EQ(conversions[f].report.rms, conversions[0].report.rms);
        EXPECT_EQ(conversions[f].report.max_error, conversions[0].report.max_error);
    }
}

// ---------------------------------------------------------------------------------------------
// An animation that moves no mesh: reported and passed through, not solved
// ---------------------------------------------------------------------------------------------

TEST(InputKinds, MeshesThatNoAnimationMovesPassThroughUnchanged) {
    // passthrough.gltf: 'moving' is morphed by 'go'; 'still_morph' shares its mesh, but its weights channel
    // stays 0; 'still_node' has a translation channel that holds its translation; 'static' has no channel;
    // 'empty' (no mesh) is moved.
    const std::string input = inputPath("passthrough.gltf");
    Scene plain;
    std::vector<std::string> warnings;
    Status st = importGltf(input, ImportSettings{}, plain, &warnings);
    ASSERT_TRUE(st.ok) << st.message;
    ASSERT_EQ(plain.meshes.size(), 1u);
    EXPECT_EQ(plain.meshes[0].label, "node 'moving' mesh 'pushed' primitive 0");
    const std::vector<std::string> expected_warnings = {
        "node 'still_morph' mesh 'pushed' primitive 0: no animation moves it; passed through",
        "node 'still_node' mesh 'box' primitive 0: no animation moves it; passed through",
        "node 'static' mesh 'box' primitive 0: no animation moves it; passed through"};
    EXPECT_EQ(warnings, expected_warnings);

    const std::string output = outputPath("passthrough.glb");
    Conversion c;
    convert(input, output, bones(2, 2), c);
    ASSERT_FALSE(HasFatalFailure());
    ASSERT_EQ(c.input.meshes.size(), 4u);
    EXPECT_TRUE(c.input.meshes[0].animated);
    for (size_t m = 1; m < 4; ++m) {
        EXPECT_FALSE(c.input.meshes[m].animated) << c.input.meshes[m].label;
        EXPECT_EQ(c.skinnings[m].weights.cols(), 0) << c.input.meshes[m].label << " was solved";
    }
    EXPECT_EQ(c.report.meshes, 1);
    EXPECT_LT(c.report.rms_relative, 1e-6);

    // In the output the three are where they were, with their meshes, targets and channels, and no skin.
    ASSERT_EQ(c.written.meshes.size(), 4u);
    for (size_t m = 1; m < 4; ++m) {
        const AnimatedMesh& before = c.input.meshes[m];
        const AnimatedMesh& after = c.written.meshes[m];
        EXPECT_EQ(after.label, before.label);
        EXPECT_FALSE(after.animated) << after.label;
        EXPECT_TRUE(after.rest == before.rest) << after.label;
        EXPECT_TRUE(after.triangles == before.triangles) << after.label;
    }
    const tinygltf::Model in = loadModel(input);
    const tinygltf::Model out = loadModel(output);
    for (const char* name : {"still_morph", "still_node", "static"}) {
        const int a = nodeNamed(in, name), b = nodeNamed(out, name);
        ASSERT_GE(a, 0);
        ASSERT_GE(b, 0);
        const tinygltf::Node& node = out.nodes[size_t(b)];
        EXPECT_EQ(node.skin, -1) << name;
        EXPECT_EQ(node.translation, in.nodes[size_t(a)].translation) << name;
        const tinygltf::Primitive& p_in = in.meshes[size_t(in.nodes[size_t(a)].mesh)].primitives.at(0);
        const tinygltf::Primitive& p_out = out.meshes[size_t(node.mesh)].primitives.at(0);
        EXPECT_EQ(p_out.targets.size(), p_in.targets.size()) << name;
        EXPECT_EQ(p_out.attributes.count("JOINTS_0"), 0u) << name;
    }
    std::set<std::pair<std::string, std::string>> channels;  // (node name, path) of the output's channels
    for (const tinygltf::AnimationChannel& ch : out.animations.at(0).channels)
        channels.insert({out.nodes[size_t(ch.target_node)].name, ch.target_path});
    EXPECT_EQ(channels.count({"still_morph", "weights"}), 1u);
    EXPECT_EQ(channels.count({"still_node", "translation"}), 1u);
    EXPECT_EQ(channels.count({"empty", "translation"}), 1u);
    EXPECT_EQ(channels.count({"moving", "weights"}), 0u);
    expectValid({input, output});
}

// glTF requires min and max on every POSITION accessor, but tinygltf and three.js read a file without them: the
// output gets the bounds of its data (the validator rejects it otherwise, MESH_PRIMITIVE_POSITION_ACCESSOR_WITHOUT_BOUNDS).
TEST(InputKinds, PositionsWithoutBoundsGetThem) {
    tinygltf::Model model = loadModel(inputPath("passthrough.gltf"));
    std::map<std::string, std::pair<std::vector<double>, std::vector<double>>> bounds;  // mesh name: static POSITION's
    for (const tinygltf::Mesh& mesh : model.meshes)
        for (const tinygltf::Primitive& primitive : mesh.primitives) {
            std::vector<int> positions = {primitive.attributes.at("POSITION")};
            for (const auto& target : primitive.targets) positions.push_back(target.at("POSITION"));
            tinygltf::Accessor& rest = model.accessors[size_t(positions[0])];
            bounds[mesh.name] = {rest.minValues, rest.maxValues};
            for (int a : positions) model.accessors[size_t(a)].minValues.clear(), model.accessors[size_t(a)].maxValues.clear();
        }
    const std::string input = outputPath("unbounded_input.gltf");
    tinygltf::TinyGLTF writer;
    ASSERT_TRUE(writer.WriteGltfSceneToFile(&model, input, true, true, true, false));
    const std::string output = outputPath("unbounded.glb");
    Conversion c;
    convert(input, output, bones(2, 2), c);
    ASSERT_FALSE(HasFatalFailure());
    EXPECT_LT(c.report.rms_relative, 1e-6);
    const tinygltf::Model out = loadModel(output);
    int checked = 0;
    for (const tinygltf::Mesh& mesh : out.meshes)
        for (const tinygltf::Primitive& primitive : mesh.primitives) {
            std::vector<int> positions = {primitive.attributes.at("POSITION")};
            for (const auto& target : primitive.targets) positions.push_back(target.at("POSITION"));
            for (int a : positions) {
                EXPECT_EQ(out.accessors[size_t(a)].minValues.size(), 3u) << mesh.name;
                EXPECT_EQ(out.accessors[size_t(a)].maxValues.size(), 3u) << mesh.name;
            }
            if (mesh.name == "box") {
                EXPECT_EQ(out.accessors[size_t(positions[0])].minValues, bounds.at("box").first);
                EXPECT_EQ(out.accessors[size_t(positions[0])].maxValues, bounds.at("box").second);
                ++checked;
            }
        }
    EXPECT_GE(checked, 1) << "the static mesh 'box' is in the output";
    expectValid({output});
}

TEST(InputKinds, AccessorOfZerosIsNotDecodedWhole) {
    // An accessor without a buffer view is zeros (valid glTF): here 16 unused ones of 2.5e8 VEC4 floats each (4 GB as
    // floats, each under the 4 GiB limit) in a file of 8 KB. Their bounds and finiteness are checked from what they
    // store, not by decoding each whole (8 GB of doubles, in the input and again in the written file).
    tinygltf::Model model = loadModel(inputPath("multi_clip.glb"));
    tinygltf::Accessor zeros;
    zeros.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT;
    zeros.type = TINYGLTF_TYPE_VEC4;
    zeros.count = 250000000;
    for (int k = 0; k < 16; ++k) model.accessors.push_back(zeros);
    const std::string input = outputPath("zeros_input.glb");
    tinygltf::TinyGLTF writer;
    ASSERT_TRUE(writer.WriteGltfSceneToFile(&model, input, true, true, true, true));
    const auto start = std::chrono::steady_clock::now();
    Conversion c;
    convert(input, outputPath("zeros.glb"), bones(2, 2), c);
    ASSERT_FALSE(HasFatalFailure());
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    EXPECT_LT(seconds, 5.0) << "about 0.05 s; decoding the zeros took 50 s";
    EXPECT_LT(c.report.rms_relative, 1e-2);
}

TEST(InputKinds, FileWhoseAnimationMovesNoMeshIsWrittenThroughUnsolved) {
    // static_only.gltf: the only animation moves an empty node. Nothing is solved; `compress` writes the
    // file through (tests cli.input.static_only*), which is writeGltf with no skinning at all.
    const std::string input = inputPath("static_only.gltf");
    Scene scene;
    std::vector<std::string> warnings;
    Status st = importGltf(input, ImportSettings{}, scene, &warnings);
    ASSERT_TRUE(st.ok) << st.message;
    EXPECT_TRUE(scene.meshes.empty());
    EXPECT_EQ(warnings, std::vector<std::string>{"node 'static' mesh 'box' primitive 0: no animation moves it; passed through"});
    Report report;
    st = compareScenes(scene, scene, report);
    EXPECT_FALSE(st.ok);

    Scene all;
    ImportSettings import_settings;
    import_settings.include_static = true;
    ASSERT_TRUE(importGltf(input, import_settings, all, nullptr).ok);
    ASSERT_EQ(all.meshes.size(), 1u);
    EXPECT_FALSE(all.meshes[0].animated);
    const std::string output = outputPath("static_only.glb");
    st = writeGltf(all, {Skinning()}, {QuantizedSkin()}, output, ExportSettings{}, nullptr, nullptr);
    ASSERT_TRUE(st.ok) << st.message;
    Scene written;
    ASSERT_TRUE(importGltf(output, import_settings, written, nullptr).ok);
    ASSERT_EQ(written.meshes.size(), 1u);
    EXPECT_TRUE(written.meshes[0].rest == all.meshes[0].rest);
    EXPECT_TRUE(written.meshes[0].triangles == all.meshes[0].triangles);
    const tinygltf::Model in = loadModel(input);
    const tinygltf::Model out = loadModel(output);
    EXPECT_EQ(out.nodes.size(), in.nodes.size());
    EXPECT_TRUE(out.skins.empty());
    ASSERT_EQ(out.animations.size(), 1u);
    ASSERT_EQ(out.animations[0].channels.size(), 1u);
    const tinygltf::AnimationChannel& channel = out.animations[0].channels[0];
    EXPECT_EQ(out.nodes.at(size_t(channel.target_node)).name, "empty");
    EXPECT_EQ(channel.target_path, "translation");
    expectValid({output});
}

// KHR_animation_pointer channels name no node; tinygltf drops such channels on reading, so the output lost them
// (the material colour and the light of animation_pointer.glb stood still). They are carried over as they are,
// except one that animates morph weights the skin replaced: clip 'fade' (only that) is left out, with a warning.
TEST(InputKinds, AnimationPointerChannelsAreCarriedOver) {
    const std::string output = outputPath("animation_pointer.glb");
    Conversion c;
    convert(inputPath("animation_pointer.glb"), output, bones(3, 3), c);
    ASSERT_FALSE(HasFatalFailure());
    EXPECT_LT(c.report.max_error_relative, 1e-3);
    const nlohmann::json out = readGltfFile(output).json;
    ASSERT_EQ(out["animations"].size(), 1u);
    const nlohmann::json& sway = out["animations"][0];
    EXPECT_EQ(sway["name"], "sway");
    std::vector<std::string> pointers;
    for (const nlohmann::json& channel : sway["channels"]) {
        const nlohmann::json& target = channel["target"];
        if (target["path"] != "pointer") continue;
        EXPECT_FALSE(target.contains("node"));
        pointers.push_back(target["extensions"]["KHR_animation_pointer"]["pointer"].get<std::string>());
        const nlohmann::json& sampler = sway["samplers"][channel["sampler"].get<size_t>()];
        const nlohmann::json& values = out["accessors"][sampler["output"].get<size_t>()];
        EXPECT_EQ(values["count"], 3);
        EXPECT_EQ(values["type"], pointers.back() == "/nodes/1/translation" ? "VEC3" : "VEC4");
    }
    EXPECT_EQ(pointers, (std::vector<std::string>{"/materials/0/pbrMetallicRoughness/baseColorFactor",
                                                  "/nodes/1/translation"}));
    EXPECT_EQ(out["nodes"][1]["name"], "lamp");
    bool told = false;
    for (const std::string& w : c.warnings) told |= w.find("'/nodes/0/weights'") != std::string::npos;
    EXPECT_TRUE(told);
    expectValid({output});
}

// A scale channel that may mirror keeps the converted node's transform and its channels: scale_channels.glb's
// 'stretched' (keys all above 0) loses its translation and the 3 channels that a skinned mesh ignores (else the
// validator's ANIMATION_CHANNEL_TARGET_NODE_SKIN and NODE_SKINNED_MESH_LOCAL_TRANSFORMS warnings). Only a scale channel
// that may change sign keeps them: 'flipper' (x from 1 to -1) mirrors, and the winding order follows its determinant.
TEST(InputKinds, ScaleChannelKeepsTheNodeTransformOnlyWhereItMayMirror) {
    const std::string output = outputPath("scale_channels.glb");
    Conversion c;
    convert(inputPath("scale_channels.glb"), output, bones(3, 3), c);
    ASSERT_FALSE(HasFatalFailure());
    EXPECT_LT(c.report.max_error_relative, 1e-4);
    const tinygltf::Model out = loadModel(output);
    auto channelsOn = [&](int node) {
        std::set<std::string> paths;
        for (const tinygltf::Animation& animation : out.animations)
            for (const tinygltf::AnimationChannel& channel : animation.channels)
                if (channel.target_node == node) paths.insert(channel.target_path);
        return paths;
    };
    const int stretched = nodeNamed(out, "stretched"), flipper = nodeNamed(out, "flipper");
    ASSERT_GE(stretched, 0);
    ASSERT_GE(flipper, 0);
    EXPECT_GE(out.nodes[size_t(stretched)].skin, 0);
    EXPECT_TRUE(out.nodes[size_t(stretched)].translation.empty());
    EXPECT_TRUE(channelsOn(stretched).empty());
    EXPECT_EQ(out.nodes[size_t(flipper)].translation.size(), 3u);
    EXPECT_EQ(channelsOn(flipper), (std::set<std::string>{"rotation", "scale"}));
    expectValid({output});
}

}  // namespace
}  // namespace hyperskin::test
