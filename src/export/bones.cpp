// hyperskin: bones as joint nodes: pivots, A = R1 diag(s) R2 over frames, TRS keys. API and license in hyperskin.h.
#include "export/export_internal.h"

#include "util/util.h"

#include <Eigen/Dense>
#include <Eigen/SVD>

#include <cmath>
#include <cstdio>
#include <limits>

namespace hyperskin {
namespace {

using Eigen::Matrix3d;
using Eigen::Quaterniond;
using Eigen::Vector3d;

// Singular values closer than this (relative to the largest) are treated as equal, so that the free
// rotation inside their subspace follows the previous frame instead of the SVD's arbitrary choice.
// Far below float precision of the stored keys' effect on positions (1e-6 of the bone's extent).
constexpr double kEqualSingularValues = 1e-6;

// Rigid bones (ExportSettings::rigid): a transform whose 3x3 part differs from its nearest rotation by
// more than this (max entry) is written as that rotation, with a warning.
constexpr double kRigidTolerance = 1e-4;

struct Decomposition {
    Matrix3d R1 = Matrix3d::Identity();
    Vector3d s = Vector3d::Ones();
    Matrix3d R2 = Matrix3d::Identity();
};

// SVD A = U S V^T with proper U and V, among its 6 x 4 x 4 equivalent forms (axis permutations, sign
// flips of column pairs) the one nearest `previous`; singular values that coincide get the rotation
// inside their subspace from `previous` as well. Without `previous`: prefer positive scales, R2 = I.
Decomposition decomposeAffine(const Matrix3d& A, const Decomposition* previous) {
    Eigen::JacobiSVD<Matrix3d> svd(A, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Matrix3d U = svd.matrixU(), V = svd.matrixV();
    Vector3d sigma = svd.singularValues();
    if (U.determinant() < 0) {
        U.col(2) *= -1;
        sigma(2) = -sigma(2);
    }
    if (V.determinant() < 0) {
        V.col(2) *= -1;
        sigma(2) = -sigma(2);
    }
    const Decomposition reference;  // identity rotations, unit scale
    const Decomposition& ref = previous ? *previous : reference;
    const double scale_norm = std::max(ref.s.squaredNorm() / 3.0, 1e-300);

    static const int kPermutations[6][3] = {{0, 1, 2}, {1, 2, 0}, {2, 0, 1}, {0, 2, 1}, {2, 1, 0}, {1, 0, 2}};
    static const int kPermutationSign[6] = {1, 1, 1, -1, -1, -1};
    double best_cost = std::numeric_limits<double>::infinity();
    Decomposition best;
    for (int p = 0; p < 6; ++p)
        for (int d1 = 0; d1 < 8; ++d1)
            for (int d2 = 0; d2 < 8; ++d2) {
                Vector3d sign1, sign2;
                for (int a = 0; a < 3; ++a) {
                    sign1(a) = (d1 >> a) & 1 ? -1.0 : 1.0;
                    sign2(a) = (d2 >> a) & 1 ? -1.0 : 1.0;
                }
                if (kPermutationSign[p] * sign1.prod() < 0 || kPermutationSign[p] * sign2.prod() < 0) continue;
                Decomposition c;
                Matrix3d Vc;
                for (int a = 0; a < 3; ++a) {
                    c.R1.col(a) = sign1(a) * U.col(kPermutations[p][a]);
                    Vc.col(a) = sign2(a) * V.col(kPermutations[p][a]);
                    c.s(a) = sign1(a) * sign2(a) * sigma(kPermutations[p][a]);
                }
                c.R2 = Vc.transpose();
                double cost;
                if (previous) {
                    cost = (c.R1 - ref.R1).squaredNorm() + (c.R2 - ref.R2).squaredNorm() +
                           (c.s - ref.s).squaredNorm() / scale_norm;
                } else {
                    cost = 10.0 * double((c.s.array() < 0).count()) + (c.R2 - ref.R2).squaredNorm() +
                           1e-3 * (c.R1 - ref.R1).squaredNorm();
                }
                if (cost < best_cost) {
                    best_cost = cost;
                    best = c;
                }
            }

    // Coinciding singular values: the SVD's rotation inside their subspace is arbitrary.
    const double tolerance = kEqualSingularValues * std::max(best.s.cwiseAbs().maxCoeff(), 1e-300);
    auto same = [&](int a, int b) { return std::abs(best.s(a) - best.s(b)) <= tolerance; };
    if (same(0, 1) && same(1, 2) && same(0, 2)) {
        const double mean = best.s.mean();
        best.s.setConstant(mean);
        best.R2 = ref.R2;
        if (mean != 0) best.R1 = projectToRotation(A * ref.R2.transpose() / mean);
    } else {
        for (int a = 0; a < 3; ++a)
            for (int b = a + 1; b < 3; ++b) {
                if (!same(a, b)) continue;
                const double mean = 0.5 * (best.s(a) + best.s(b));
                best.s(a) = best.s(b) = mean;
                // Rotate columns a, b of R1 and of V = R2^T by the same plane rotation Q (keeps the
                // product), maximising tr(Q^T M) for the match to the reference.
                Eigen::Matrix<double, 3, 2> U2, V2, RU, RV;
                U2 << best.R1.col(a), best.R1.col(b);
                V2 << best.R2.row(a).transpose(), best.R2.row(b).transpose();
                RU << ref.R1.col(a), ref.R1.col(b);
                RV << ref.R2.row(a).transpose(), ref.R2.row(b).transpose();
                const Eigen::Matrix2d M = U2.transpose() * RU + V2.transpose() * RV;
                const double angle = std::atan2(M(1, 0) - M(0, 1), M(0, 0) + M(1, 1));
                Eigen::Matrix2d Q;
                Q << std::cos(angle), -std::sin(angle), std::sin(angle), std::cos(angle);
                U2 = U2 * Q;
                V2 = V2 * Q;
                best.R1.col(a) = U2.col(0);
                best.R1.col(b) = U2.col(1);
                best.R2.row(a) = V2.col(0).transpose();
                best.R2.row(b) = V2.col(1).transpose();
            }
    }
    return best;
}

Quaterniond toQuaternion(const Matrix3d& R, const Quaterniond* previous) {
    Quaterniond q(R);
    q.normalize();
    const double dot = previous ? previous->coeffs().dot(q.coeffs()) : q.w();
    if (dot < 0) q.coeffs() = -q.coeffs();
    return q;
}

// One key of a bone (or its still pose) as its nodes store it: T = A c + t at the pivot c, R1, s and R2, each
// continuous with `previous` (the bone's key before; null: none).
struct BonePose {
    Decomposition d;
    Vector3d translation = Vector3d::Zero();
    Quaterniond rotation = Quaterniond::Identity(), joint_rotation = Quaterniond::Identity();
    bool finite() const {
        return translation.allFinite() && d.s.allFinite() && rotation.coeffs().allFinite() &&
               joint_rotation.coeffs().allFinite();
    }
};

BonePose bonePose(const Eigen::Matrix<double, 3, 4>& T, const Vector3d& pivot, bool rigid, const BonePose* previous) {
    BonePose pose;
    const Matrix3d A = T.leftCols<3>();
    if (rigid)
        pose.d.R1 = projectToRotation(A);
    else
        pose.d = decomposeAffine(A, previous ? &previous->d : nullptr);
    pose.translation = A * pivot + T.col(3);
    pose.rotation = toQuaternion(pose.d.R1, previous ? &previous->rotation : nullptr);
    pose.joint_rotation = toQuaternion(pose.d.R2, previous ? &previous->joint_rotation : nullptr);
    return pose;
}

// Bone j's pivot c_j: the weighted centroid of the rest vertices it drives (the mesh's centroid for a bone that
// drives none), where its node rests.
std::vector<Vector3d> pivots(const AnimatedMesh& mesh, const Skinning& skinning) {
    const int B = int(skinning.weights.rows());
    const int V = int(mesh.rest.cols());
    Vector3d centroid = mesh.rest.cast<double>().rowwise().mean();
    std::vector<Vector3d> sum(size_t(B), Vector3d::Zero());
    std::vector<double> total(size_t(B), 0.0);
    for (int i = 0; i < V; ++i)
        for (Eigen::SparseMatrix<double>::InnerIterator it(skinning.weights, i); it; ++it) {
            sum[size_t(it.row())] += it.value() * mesh.rest.col(i).cast<double>();
            total[size_t(it.row())] += it.value();
        }
    std::vector<Vector3d> pivot(static_cast<size_t>(B));
    for (int j = 0; j < B; ++j)
        pivot[size_t(j)] = total[size_t(j)] > 1e-12 ? Vector3d(sum[size_t(j)] / total[size_t(j)]) : centroid;
    return pivot;
}

}  // namespace

Status boneKeys(const AnimatedMesh& mesh, const Skinning& skinning, bool rigid, std::vector<BoneKeys>& bones,
                std::vector<std::string>* warnings) {
    const int B = int(skinning.weights.rows());
    const int F = int(mesh.times.size());
    const std::vector<Vector3d> pivot = pivots(mesh, skinning);
    bones.assign(size_t(B), BoneKeys());
    double rigid_deviation = 0;  // rigid: largest |A - nearest rotation| over bones and frames
    std::string rigid_worst;
    for (int j = 0; j < B; ++j) {
        BoneKeys& bone = bones[size_t(j)];
        bone.pivot = pivot[size_t(j)];
        bone.rest_translation = bone.pivot;
        if (skinning.still.cols() == skinning.transforms.cols() && skinning.still.rows() == 3) {
            // A mesh whose default morph weights are not zero: the joints rest where they show that pose.
            const BonePose still = bonePose(skinning.still.block<3, 4>(0, 4 * j), bone.pivot, rigid, nullptr);
            if (!still.finite())
                return Status::error(mesh.label + ": bone " + std::to_string(j) + ": still pose is not finite");
            bone.rest_translation = still.translation;
            bone.rest_rotation = still.rotation;
            bone.rest_scale = still.d.s;
            bone.rest_joint_rotation = still.joint_rotation;
        }
        BonePose previous;
        for (int k = 0; k < F; ++k) {
            const Eigen::Matrix<double, 3, 4> T = skinning.transforms.block<3, 4>(3 * k, 4 * j);
            const BonePose pose = bonePose(T, bone.pivot, rigid, k > 0 ? &previous : nullptr);
            if (rigid) {
                const double deviation = (T.leftCols<3>() - pose.d.R1).cwiseAbs().maxCoeff();
                if (!(deviation <= rigid_deviation)) {
                    rigid_deviation = deviation;
                    rigid_worst = "bone " + std::to_string(j) + " frame " + std::to_string(k);
                }
            }
            if (!pose.finite())
                return Status::error(mesh.label + ": bone " + std::to_string(j) + " frame " + std::to_string(k) +
                                     ": transform is not finite");
            bone.translation.push_back(pose.translation);
            bone.scale.push_back(pose.d.s);
            bone.rotation.push_back(pose.rotation);
            bone.joint_rotation.push_back(pose.joint_rotation);
            previous = pose;
        }
    }
    if (rigid && rigid_deviation > kRigidTolerance) {
        char text[64];
        std::snprintf(text, sizeof text, "%.3g", rigid_deviation);
        warn(warnings, mesh.label + ": rigid transforms (ExportSettings::rigid), but " + rigid_worst +
                           " is not a rotation (largest difference " + text + "); the nearest rotation is written");
    }
    return Status{};
}

// Nodes: hs_bone_j (T R1 S, default = rest pose at the pivot) -> hs_joint_j (R2); a rigid bone is hs_bone_j alone
// (T R), which is also its joint.
BoneNodes addBoneNodes(tinygltf::Model& model, const std::vector<BoneKeys>& bones, bool rigid, int skeleton,
                       int& bone_counter) {
    BoneNodes nodes;
    nodes.bone.resize(bones.size());
    nodes.joint.resize(bones.size());
    for (size_t j = 0; j < bones.size(); ++j) {
        const BoneKeys& bone = bones[j];
        tinygltf::Node bone_node, joint_node;
        bone_node.name = "hs_bone_" + std::to_string(bone_counter);
        joint_node.name = "hs_joint_" + std::to_string(bone_counter);
        ++bone_counter;
        bone_node.translation = {bone.rest_translation.x(), bone.rest_translation.y(), bone.rest_translation.z()};
        if (bone.rest_rotation.coeffs() != Quaterniond::Identity().coeffs()) {
            const Eigen::Vector4d q = bone.rest_rotation.coeffs();  // x y z w
            bone_node.rotation = {q.x(), q.y(), q.z(), q.w()};
        }
        if (bone.rest_scale != Vector3d::Ones() && !rigid)
            bone_node.scale = {bone.rest_scale.x(), bone.rest_scale.y(), bone.rest_scale.z()};
        if (bone.rest_joint_rotation.coeffs() != Quaterniond::Identity().coeffs() && !rigid) {
            const Eigen::Vector4d q = bone.rest_joint_rotation.coeffs();
            joint_node.rotation = {q.x(), q.y(), q.z(), q.w()};
        }
        if (rigid) {
            model.nodes.push_back(bone_node);
            nodes.bone[j] = nodes.joint[j] = int(model.nodes.size()) - 1;
        } else {
            model.nodes.push_back(joint_node);
            nodes.joint[j] = int(model.nodes.size()) - 1;
            bone_node.children.push_back(nodes.joint[j]);
            model.nodes.push_back(bone_node);
            nodes.bone[j] = int(model.nodes.size()) - 1;
        }
        model.nodes[size_t(skeleton)].children.push_back(nodes.bone[j]);
    }
    return nodes;
}

}  // namespace hyperskin
