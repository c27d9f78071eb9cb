// hyperskin tests: a written glTF's skin evaluated on the test side (node poses of a clip, world matrices, LBS
// of POSITION by JOINTS/WEIGHTS and the inverse bind matrices), to check what the exporter wrote against the
// skin it was given. API and license in include/hyperskin/hyperskin.h.
#pragma once

#include "gltf_files.h"
#include "helpers.h"

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <tiny_gltf.h>

#include <algorithm>
#include <functional>
#include <string>
#include <vector>

namespace hyperskin::test {

struct Trs {
    Eigen::Vector3d t = Eigen::Vector3d::Zero();
    Eigen::Quaterniond r = Eigen::Quaterniond::Identity();
    Eigen::Vector3d s = Eigen::Vector3d::Ones();
    Eigen::Matrix4d matrix;  // used when `has_matrix`
    bool has_matrix = false;
};

inline Trs defaultTrs(const tinygltf::Node& node) {
    Trs trs;
    if (node.matrix.size() == 16) {
        trs.has_matrix = true;
        for (int c = 0; c < 4; ++c)
            for (int r = 0; r < 4; ++r) trs.matrix(r, c) = node.matrix[size_t(4 * c + r)];
    }
    if (node.translation.size() == 3) trs.t = Eigen::Vector3d(node.translation[0], node.translation[1], node.translation[2]);
    if (node.rotation.size() == 4) trs.r = Eigen::Quaterniond(node.rotation[3], node.rotation[0], node.rotation[1], node.rotation[2]);
    if (node.scale.size() == 3) trs.s = Eigen::Vector3d(node.scale[0], node.scale[1], node.scale[2]);
    return trs;
}

inline Eigen::Matrix4d trsMatrix(const Trs& trs) {
    if (trs.has_matrix) return trs.matrix;
    Eigen::Affine3d a = Eigen::Affine3d::Identity();
    a.translate(trs.t);
    a.rotate(trs.r.normalized());
    a.scale(trs.s);
    return a.matrix();
}

// Node poses of `animation` at time t (-1: no animation, the default pose).
inline std::vector<Trs> samplePose(const tinygltf::Model& model, int animation, double t) {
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
            Eigen::Quaterniond a(output[k * 4 + 3], output[k * 4], output[k * 4 + 1], output[k * 4 + 2]);
            Eigen::Quaterniond b(output[k1 * 4 + 3], output[k1 * 4], output[k1 * 4 + 1], output[k1 * 4 + 2]);
            trs.r = a.slerp(u, b);
        } else if (channel.target_path == "translation" || channel.target_path == "scale") {
            Eigen::Vector3d a(output[k * 3], output[k * 3 + 1], output[k * 3 + 2]);
            Eigen::Vector3d b(output[k1 * 3], output[k1 * 3 + 1], output[k1 * 3 + 2]);
            (channel.target_path == "translation" ? trs.t : trs.s) = (1 - u) * a + u * b;
        }
        (void)width;
    }
    return pose;
}

inline std::vector<Eigen::Matrix4d> worldMatrices(const tinygltf::Model& model, const std::vector<Trs>& pose) {
    std::vector<int> parent(model.nodes.size(), -1);
    for (size_t n = 0; n < model.nodes.size(); ++n)
        for (int child : model.nodes[n].children) parent[size_t(child)] = int(n);
    std::vector<Eigen::Matrix4d> world(model.nodes.size());
    std::function<Eigen::Matrix4d(int)> compute = [&](int n) -> Eigen::Matrix4d {
        const Eigen::Matrix4d local = trsMatrix(pose[size_t(n)]);
        return parent[size_t(n)] < 0 ? local : Eigen::Matrix4d(compute(parent[size_t(n)]) * local);
    };
    for (size_t n = 0; n < model.nodes.size(); ++n) world[n] = compute(int(n));
    return world;
}

// Skinned POSITION of primitive `p` of the mesh of skinned node `node`: 3 x V.
inline Eigen::Matrix3Xd skinnedPositions(const tinygltf::Model& model, int node, int p, const std::vector<Eigen::Matrix4d>& world) {
    const tinygltf::Node& n = model.nodes.at(size_t(node));
    const tinygltf::Skin& skin = model.skins.at(size_t(n.skin));
    const tinygltf::Primitive& primitive = model.meshes.at(size_t(n.mesh)).primitives.at(size_t(p));
    const std::vector<double> ibm = readAccessor(model, skin.inverseBindMatrices);
    std::vector<Eigen::Matrix4d> joint(skin.joints.size());
    for (size_t j = 0; j < skin.joints.size(); ++j)
        joint[j] = world[size_t(skin.joints[j])] * Eigen::Map<const Eigen::Matrix4d>(&ibm[16 * j]);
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
inline void expectAnimationMatches(const tinygltf::Model& model, int animation, int node, int p, const AnimatedMesh& mesh,
                            const Eigen::MatrixXd& expected, double tolerance) {
    for (int k = 0; k < int(mesh.times.size()); ++k) {
        const std::vector<Eigen::Matrix4d> world = worldMatrices(model, samplePose(model, animation, mesh.times(k)));
        const Eigen::Matrix3Xd got = skinnedPositions(model, node, p, world);
        const Eigen::MatrixXd want = expected.middleRows(3 * k, 3);
        expectMatrixNear(got, want, tolerance, "frame " + std::to_string(k));
    }
}

}  // namespace hyperskin::test
