// hyperskin: a primitive instance evaluated at its frames: morph targets, node transforms and skinning as
// engines apply them, positions and normals in world space. API and license in hyperskin.h.
#include "import/import.h"

#include "gltf/names.h"
#include "util/util.h"

#include <cmath>

namespace hyperskin {

namespace {

// Columns of N scaled to unit length; zero where they have no direction.
void normalizeColumns(Eigen::Matrix3Xd& N) {
    for (Eigen::Index i = 0; i < N.cols(); ++i) {
        const double length = N.col(i).norm();
        N.col(i) = length > 0 && std::isfinite(length) ? Eigen::Vector3d(N.col(i) / length) : Eigen::Vector3d::Zero();
    }
}

// Normals N as a node with 3x3 part A turns them (its inverse transpose, glTF), made unit; zero where A is
// singular (a node scaled to nothing: no direction).
void turnNormals(const Eigen::Matrix3d& A, Eigen::Matrix3Xd& N) {
    const double det = A.determinant();
    if (det != 0 && std::isfinite(det))
        N = A.inverse().transpose() * N;
    else
        N.setZero();
    normalizeColumns(N);
}

// base + sum_t w[t] targets[t], in double (targets that are empty, or past w, add nothing).
Eigen::Matrix3Xd morphed(const Eigen::Matrix3Xf& base, const std::vector<Eigen::Matrix3Xf>& targets,
                         const std::vector<double>& w) {
    Eigen::Matrix3Xd out = base.cast<double>();
    for (size_t t = 0; t < targets.size() && t < w.size(); ++t)
        if (w[t] != 0 && targets[t].cols() > 0) out += w[t] * targets[t].cast<double>();
    return out;
}

// World-space positions of the instance at the evaluator's current pose with morph weights w; with N and
// normals in the data, its unit normals there too, as engines turn them: by the inverse transpose of the node's
// 3x3 part (glTF), or by the blended 3x3 part of the skin (three.js, skinnormal_vertex.glsl).
void evaluatePositions(const Instance& inst, const Evaluator& ev, const std::vector<double>& w, Eigen::Matrix3Xd& P,
                       Eigen::Matrix3Xd* N = nullptr) {
    const PrimitiveData& d = *inst.data;
    P = morphed(d.base, d.targets, w);
    if (N && d.normals.cols() != P.cols()) N = nullptr;
    if (N) *N = morphed(d.normals, d.normal_targets, w);
    if (!inst.skinned) {
        const Eigen::Matrix4d& W = ev.world(inst.node);
        if (!W.isIdentity(0)) P = (W.topLeftCorner<3, 3>() * P).colwise() + W.topRightCorner<3, 1>();
        if (N) turnNormals(W.topLeftCorner<3, 3>(), *N);
        return;
    }
    std::vector<Eigen::Matrix<double, 3, 4>> J(inst.joint_nodes.size());
    for (size_t j = 0; j < J.size(); ++j) J[j] = (ev.world(inst.joint_nodes[j]) * inst.inverse_bind[j]).topRows<3>();
    const size_t per_vertex = size_t(4 * d.sets);
    for (Eigen::Index i = 0; i < P.cols(); ++i) {
        Eigen::Matrix<double, 3, 4> M = Eigen::Matrix<double, 3, 4>::Zero();
        for (size_t c = 0; c < per_vertex; ++c) {
            const double weight = d.weights[size_t(i) * per_vertex + c];
            const uint32_t joint = d.joints[size_t(i) * per_vertex + c];
            if (weight != 0 && joint < J.size()) M += weight * J[joint];
        }
        P.col(i) = M.leftCols<3>() * P.col(i) + M.col(3);
        if (N) N->col(i) = M.leftCols<3>() * N->col(i);
    }
    if (N) normalizeColumns(*N);
}

}  // namespace

Status evaluateInstance(const std::string& file, const tinygltf::Model& m, const Instance& inst,
                        const std::vector<ClipPlan>& plans, Evaluator& ev, AnimatedMesh& am) {
    std::vector<double> w;
    Eigen::Matrix3Xd P;  // 3 x V positions, world space
    const PrimitiveData& d = *inst.data;
    const Eigen::Index V = d.base.cols();
    am = AnimatedMesh();
    am.label = inst.label;
    am.node = inst.node;
    am.mesh = inst.mesh;
    am.primitive = inst.primitive;
    am.triangles = d.triangles;
    am.morph_target_bytes = d.morph_target_bytes;
    am.instanced = m.nodes[size_t(inst.node)].extensions.count("EXT_mesh_gpu_instancing") > 0;
    am.skinned = inst.skinned;
    am.morph_animated = false;  // set below where a clip changes the morph weights
    {
        const int mode = m.meshes[size_t(inst.mesh)].primitives[size_t(inst.primitive)].mode;
        am.points_or_lines = mode >= TINYGLTF_MODE_POINTS && mode <= TINYGLTF_MODE_LINE_STRIP;
    }
    ev.pose(-1, 0, inst.pose_nodes);
    am.bind = inst.skinned ? Eigen::Matrix4d::Identity() : ev.world(inst.node);
    if (am.bind.isIdentity(0))
        am.rest = d.base;
    else
        am.rest =
            ((am.bind.topLeftCorner<3, 3>() * d.base.cast<double>()).colwise() + am.bind.topRightCorner<3, 1>())
                .cast<float>();
    if (!am.rest.allFinite())
        return Status::error(file + ": " + inst.label + ": rest positions are not finite in single precision");
    // What a viewer shows without animation: the default morph weights (and, skinned, the joints' rest).
    ev.morphWeights(-1, 0.0, inst.node, w);
    const std::vector<double> still_weights = w;
    evaluatePositions(inst, ev, w, P);
    const Eigen::Matrix3Xf still = P.cast<float>();
    if (still.allFinite() && V > 0 &&
        (still - am.rest).cwiseAbs().maxCoeff() > 1e-7 * boundingDiagonal(am.rest))
        am.still = still;
    int F = 0;
    for (const ClipPlan& plan : plans) F += int(plan.times.size());
    const bool normals = d.normals.cols() == V && V > 0 && F > 0;
    if (normals) {
        Eigen::Matrix3Xd rest_normals = d.normals.cast<double>();
        turnNormals(am.bind.topLeftCorner<3, 3>(), rest_normals);
        am.rest_normals = rest_normals.cast<float>();
        am.frame_normals.resize(3 * Eigen::Index(F), V);
    }
    am.frames.resize(3 * Eigen::Index(F), V);
    am.times.resize(F);
    int f = 0;
    Eigen::Matrix3Xd shown_normals;
    for (const ClipPlan& plan : plans) {
        ClipRange clip = plan.clip;
        clip.first_frame = f;
        clip.frame_count = int(plan.times.size());
        for (float t : plan.times) {
            ev.pose(clip.animation, double(t), inst.pose_nodes);
            ev.morphWeights(clip.animation, double(t), inst.node, w);
            if (!d.targets.empty() && w != still_weights) am.morph_animated = true;
            evaluatePositions(inst, ev, w, P, normals ? &shown_normals : nullptr);
            if (normals) am.frame_normals.middleRows(3 * Eigen::Index(f), 3) = shown_normals.cast<float>();
            // Checked after the cast: a finite double beyond the float range becomes infinite.
            am.frames.middleRows(3 * Eigen::Index(f), 3) = P.cast<float>();
            if (!am.frames.middleRows(3 * Eigen::Index(f), 3).allFinite())
                return Status::error(file + ": " + inst.label + ": positions at time " + std::to_string(t) +
                                     " of " + animationName(m, clip.animation) +
                                     " are not finite in single precision");
            am.times(f) = t;
            ++f;
        }
        am.clips.push_back(clip);
    }
    am.animated = false;
    if (F > 0 && V > 0) {
        const double diagonal = boundingDiagonal(am.rest);
        const double tolerance = 1e-7 * diagonal;
        for (int j = 0; j < F && !am.animated; ++j)
            if ((am.frames.middleRows(3 * Eigen::Index(j), 3) - am.rest).cwiseAbs().maxCoeff() > tolerance)
                am.animated = true;
    }
    return {};
}

}  // namespace hyperskin
