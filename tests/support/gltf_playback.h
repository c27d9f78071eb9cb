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
#include <map>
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

// Blender's rotation between two keys (Blender 3.4's glTF importer, blender/imp/gltf2_blender_animation_node.py: a
// key whose dot with the one before is negative is negated, then each component is an fcurve of its own,
// interpolated linearly, and the pose evaluation normalises the result): nlerp where three.js slerps.
inline Eigen::Quaterniond blenderNlerp(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b, double u) {
    Eigen::Quaterniond q;
    q.coeffs() = (1 - u) * a.coeffs() + u * (a.coeffs().dot(b.coeffs()) < 0 ? -1.0 : 1.0) * b.coeffs();
    return q.normalized();
}

// Node poses of `animation` at time t (-1: no animation, the default pose); rotations slerped as three.js and
// hyperskin do, or with `blender` as Blender does (blenderNlerp).
inline std::vector<Trs> samplePose(const tinygltf::Model& model, int animation, double t, bool blender = false) {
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
            trs.r = blender ? blenderNlerp(a, b, u) : a.slerp(u, b);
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

// The rigid part of a matrix as Blender's Matrix.decompose() takes it (mat3_to_rot_size: the columns made unit, all
// negated where that leaves a mirror): the translation column, then the rotation.
inline Eigen::Matrix4d blenderRigidPart(const Eigen::Matrix4d& m) {
    Eigen::Matrix3d rotation = m.topLeftCorner<3, 3>().colwise().normalized();
    if (rotation.determinant() < 0) rotation = -rotation;
    Eigen::Matrix4d rigid = Eigen::Matrix4d::Identity();
    rigid.topLeftCorner<3, 3>() = Eigen::Quaterniond(rotation).normalized().toRotationMatrix();
    rigid.topRightCorner<3, 1>() = m.topRightCorner<3, 1>();
    return rigid;
}

// The bind pose Blender's importer gives each joint of skin `s` (blender/imp/gltf2_blender_vnode.py, pick_bind_pose
// and calc_bone_matrices, default settings), relative to the armature: the nodes from the armature (the deepest
// common ancestor of the joints and the skeleton, or its parent where that is a joint) down to the joint each add
// the rigid part of inverse_bind[parent] * inverse_bind[node]^-1 where the node and its parent both have one (the
// skeleton counts as the identity), else the rotation and translation of their default TRS (scale left out).
inline std::vector<Eigen::Matrix4d> blenderBinds(const tinygltf::Model& model, int s) {
    const tinygltf::Skin& skin = model.skins.at(size_t(s));
    std::vector<int> parent(model.nodes.size(), -1);
    for (size_t n = 0; n < model.nodes.size(); ++n)
        for (int child : model.nodes[n].children) parent[size_t(child)] = int(n);
    auto path = [&](int n) {
        std::vector<int> up;
        for (; n >= 0; n = parent[size_t(n)]) up.insert(up.begin(), n);
        return up;
    };
    std::vector<int> common = path(skin.skeleton >= 0 ? skin.skeleton : skin.joints.front());
    for (int joint : skin.joints) {
        const std::vector<int> other = path(joint);
        size_t same = 0;
        while (same < common.size() && same < other.size() && common[same] == other[same]) ++same;
        common.resize(same);
    }
    int arma = common.empty() ? -1 : common.back();
    if (std::find(skin.joints.begin(), skin.joints.end(), arma) != skin.joints.end()) arma = parent[size_t(arma)];
    const std::vector<double> ibm = readAccessor(model, skin.inverseBindMatrices);
    std::map<int, Eigen::Matrix4d> inverse_binds;
    int skeleton = skin.skeleton;
    if (skeleton >= 0 && std::find(skin.joints.begin(), skin.joints.end(), skeleton) != skin.joints.end())
        skeleton = parent[size_t(skeleton)];
    inverse_binds[skeleton] = Eigen::Matrix4d::Identity();  // -1: the importer's root
    for (size_t j = 0; j < skin.joints.size(); ++j)
        inverse_binds[skin.joints[j]] = Eigen::Map<const Eigen::Matrix4d>(&ibm[16 * j]);
    std::function<Eigen::Matrix4d(int)> bind = [&](int n) -> Eigen::Matrix4d {
        if (n == arma || n < 0) return Eigen::Matrix4d::Identity();
        Eigen::Matrix4d local;
        if (inverse_binds.count(n) && inverse_binds.count(parent[size_t(n)])) {
            local = blenderRigidPart(inverse_binds[parent[size_t(n)]] * inverse_binds[n].inverse());
        } else {
            Trs trs = defaultTrs(model.nodes[size_t(n)]);
            trs.s = Eigen::Vector3d::Ones();
            local = blenderRigidPart(trsMatrix(trs));
        }
        return bind(parent[size_t(n)]) * local;
    };
    std::vector<Eigen::Matrix4d> binds;
    for (int joint : skin.joints) binds.push_back(bind(joint));
    return binds;
}

// skinnedPositions as Blender shows them: its importer first skins POSITION into the bind pose (blender/imp/
// gltf2_blender_mesh.py skin_into_bind_pose, with blenderBinds), then Blender's armature deforms that by each joint's
// world pose times its bind's inverse; the same as glTF's where every joint's bind times its inverse bind matrix is
// one matrix.
inline Eigen::Matrix3Xd blenderSkinnedPositions(const tinygltf::Model& model, int node, int p,
                                                const std::vector<Eigen::Matrix4d>& world) {
    const tinygltf::Node& n = model.nodes.at(size_t(node));
    const tinygltf::Skin& skin = model.skins.at(size_t(n.skin));
    const tinygltf::Primitive& primitive = model.meshes.at(size_t(n.mesh)).primitives.at(size_t(p));
    const std::vector<double> ibm = readAccessor(model, skin.inverseBindMatrices);
    const std::vector<Eigen::Matrix4d> binds = blenderBinds(model, n.skin);
    const std::vector<double> position = readAccessor(model, primitive.attributes.at("POSITION"));
    const size_t V = position.size() / 3;
    std::vector<Eigen::Matrix4d> to_bind(V, Eigen::Matrix4d::Zero()), deform(V, Eigen::Matrix4d::Zero());
    for (int set = 0; primitive.attributes.count("JOINTS_" + std::to_string(set)); ++set) {
        const std::vector<double> joints = readAccessor(model, primitive.attributes.at("JOINTS_" + std::to_string(set)));
        const std::vector<double> weights = readAccessor(model, primitive.attributes.at("WEIGHTS_" + std::to_string(set)));
        for (size_t i = 0; i < V; ++i)
            for (int c = 0; c < 4; ++c) {
                const double w = weights[4 * i + size_t(c)];
                const size_t j = size_t(joints[4 * i + size_t(c)]);
                if (w == 0) continue;
                to_bind[i] += w * binds[j] * Eigen::Map<const Eigen::Matrix4d>(&ibm[16 * j]);
                deform[i] += w * world[size_t(skin.joints[j])] * binds[j].inverse();
            }
    }
    Eigen::Matrix3Xd out(3, Eigen::Index(V));
    for (size_t i = 0; i < V; ++i) {
        const Eigen::Vector4d x(position[3 * i], position[3 * i + 1], position[3 * i + 2], 1.0);
        out.col(Eigen::Index(i)) = (deform[i] * to_bind[i] * x).head<3>();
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
