// hyperskin: bones as joint nodes: pivots, A = R1 diag(s) R2 over frames, TRS keys. API and license in hyperskin.h.
#include "export/export_internal.h"

#include "util/util.h"

#include <Eigen/Dense>
#include <Eigen/SVD>

#include <algorithm>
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

// keyPieces: the steps per piece at which the two interpolations are compared (the nlerp - slerp gap of a rotation
// goes as u (1 - u) (1 - 2u), whose top at 0.21 and 0.79 is within 3 % of its value at 1/4 and 3/4), and the most
// pieces an interval is cut into.
constexpr int kGapSamples = 8;
constexpr int kMaxPieces = 64;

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

// Per bone, the largest distance from its pivot of a rest vertex it drives (with a positive weight).
std::vector<double> reaches(const AnimatedMesh& mesh, const Skinning& skinning, const std::vector<Vector3d>& pivot) {
    std::vector<double> reach(pivot.size(), 0.0);
    for (int i = 0; i < int(mesh.rest.cols()); ++i)
        for (Eigen::SparseMatrix<double>::InnerIterator it(skinning.weights, i); it; ++it)
            if (it.value() > 0)
                reach[size_t(it.row())] = std::max(
                    reach[size_t(it.row())], (mesh.rest.col(i).cast<double>() - pivot[size_t(it.row())]).norm());
    return reach;
}

// Blender's nlerp of two keys' quaternions (its importer flips a key whose dot with the one before is negative).
Quaterniond nlerp(const Quaterniond& a, const Quaterniond& b, double u) {
    const double sign = a.coeffs().dot(b.coeffs()) < 0 ? -1.0 : 1.0;
    Quaterniond q;
    q.coeffs() = (1 - u) * a.coeffs() + u * sign * b.coeffs();
    return q.normalized();
}

// How Blender's linear part R1 diag(s) R2 of a bone differs from three.js's at u between samples a and b: Blender's
// importer makes each rotation channel four fcurves, which Blender interpolates component by component and
// normalises (nlerp), where three.js slerps; translation and scale are linear in both, so the gap is all here.
Matrix3d linearGap(const BoneSample& a, const BoneSample& b, double u) {
    const Eigen::DiagonalMatrix<double, 3> scale((1 - u) * a.scale + u * b.scale);
    const Matrix3d three = a.rotation.slerp(u, b.rotation).toRotationMatrix() * scale *
                           a.joint_rotation.slerp(u, b.joint_rotation).toRotationMatrix();
    const Matrix3d blender = nlerp(a.rotation, b.rotation, u).toRotationMatrix() * scale *
                             nlerp(a.joint_rotation, b.joint_rotation, u).toRotationMatrix();
    return three - blender;
}

// The bones' samples over key k's interval cut into n equal pieces: samples[j][i] starts piece i of bone j.
std::vector<std::vector<BoneSample>> pieceSamples(const std::vector<BoneKeys>& bones, size_t k, int n) {
    std::vector<std::vector<BoneSample>> samples(bones.size());
    for (size_t j = 0; j < bones.size(); ++j)
        for (int i = 0; i <= n; ++i) samples[j].push_back(sampleBone(bones[j], k, double(i) / n));
    return samples;
}

// Per bone, a bound on how far a point within its reach of its pivot strays from where three.js shows it on the
// pieces: the gap's Frobenius norm times the reach.
std::vector<double> reachGaps(const std::vector<BoneKeys>& bones, const std::vector<std::vector<BoneSample>>& samples) {
    std::vector<double> gaps(bones.size(), 0.0);
    for (size_t j = 0; j < bones.size(); ++j)
        for (size_t i = 0; i + 1 < samples[j].size(); ++i)
            for (int g = 1; g < kGapSamples; ++g) {
                const Matrix3d gap = linearGap(samples[j][i], samples[j][i + 1], double(g) / kGapSamples);
                gaps[j] = std::max(gaps[j], gap.norm() * bones[j].reach);
            }
    return gaps;
}

// The largest distance of a vertex from where three.js shows it on the pieces, |sum_j w_ij gap_j (x_i - c_j)| (the
// translations agree), over the vertices that some bone with a bound above tolerance moves: the others are within
// tolerance (a weighted mean of bounds within it), which is all that keyPieces needs to know of them.
double vertexGap(const AnimatedMesh& mesh, const Skinning& skinning, const std::vector<BoneKeys>& bones,
                 const std::vector<std::vector<BoneSample>>& samples, const std::vector<double>& bounds,
                 double tolerance) {
    std::vector<int> suspects;
    for (int v = 0; v < int(mesh.rest.cols()); ++v)
        for (Eigen::SparseMatrix<double>::InnerIterator it(skinning.weights, v); it; ++it)
            if (bounds[size_t(it.row())] > tolerance) {
                suspects.push_back(v);
                break;
            }
    double largest = 0;
    std::vector<Matrix3d> gaps(bones.size());
    for (size_t i = 0; i + 1 < samples.front().size(); ++i)
        for (int g = 1; g < kGapSamples; ++g) {
            for (size_t j = 0; j < bones.size(); ++j)
                gaps[j] = linearGap(samples[j][i], samples[j][i + 1], double(g) / kGapSamples);
            for (int v : suspects) {
                Vector3d gap = Vector3d::Zero();
                for (Eigen::SparseMatrix<double>::InnerIterator it(skinning.weights, v); it; ++it)
                    gap += it.value() * gaps[size_t(it.row())] *
                           (mesh.rest.col(v).cast<double>() - bones[size_t(it.row())].pivot);
                largest = std::max(largest, gap.norm());
            }
        }
    return largest;
}

}  // namespace

Status boneKeys(const AnimatedMesh& mesh, const Skinning& skinning, bool rigid, std::vector<BoneKeys>& bones,
                std::vector<std::string>* warnings) {
    const int B = int(skinning.weights.rows());
    const int F = int(mesh.times.size());
    const std::vector<Vector3d> pivot = pivots(mesh, skinning);
    const std::vector<double> reach = reaches(mesh, skinning, pivot);
    bones.assign(size_t(B), BoneKeys());
    double rigid_deviation = 0;  // rigid: largest |A - nearest rotation| over bones and frames
    std::string rigid_worst;
    for (int j = 0; j < B; ++j) {
        BoneKeys& bone = bones[size_t(j)];
        bone.pivot = pivot[size_t(j)];
        bone.reach = reach[size_t(j)];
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
            bone.still = true;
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
// (T R), which is also its joint, where its inverse bind matrix is rigid (rigid_bind; else it gets an unanimated
// hs_joint_j as an affine bone does: Blender's importer binds a joint whose parent is a joint, the skeleton
// counting as one, from the rigid part of its inverse bind matrix, and drops a quantization's or a scaled mesh node's
// scale there; below a node that is no joint it binds at the nodes' rest). Where a bone rests at a still pose, the vertices' joint is hs_bind_j, an
// unanimated child of hs_joint_j: Blender's importer binds a joint whose parent is no joint at the rigid part of its
// nodes' rest TRS (T R1 R2, the scale left out), which a still pose moves off the glTF's bind; with hs_joint_j no
// joint and hs_bone_j one (bindJoint), that bind is the pivot again.
BoneNodes addBoneNodes(tinygltf::Model& model, const std::vector<BoneKeys>& bones, bool rigid, bool rigid_bind,
                       int skeleton, int& bone_counter) {
    BoneNodes nodes;
    nodes.bone.resize(bones.size());
    nodes.twist.resize(bones.size());
    nodes.joint.resize(bones.size());
    auto add = [&](tinygltf::Node node) {
        model.nodes.push_back(std::move(node));
        return int(model.nodes.size()) - 1;
    };
    for (size_t j = 0; j < bones.size(); ++j) {
        const BoneKeys& bone = bones[j];
        const std::string number = std::to_string(bone_counter++);
        tinygltf::Node bone_node, joint_node;
        bone_node.name = "hs_bone_" + number;
        joint_node.name = "hs_joint_" + number;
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
        if (rigid && rigid_bind) {
            nodes.bone[j] = nodes.twist[j] = nodes.joint[j] = add(bone_node);
        } else {
            if (bone.still) {
                tinygltf::Node bind_node;
                bind_node.name = "hs_bind_" + number;
                nodes.joint[j] = add(bind_node);
                joint_node.children.push_back(nodes.joint[j]);
            }
            nodes.twist[j] = add(joint_node);
            if (!bone.still) nodes.joint[j] = nodes.twist[j];
            bone_node.children.push_back(nodes.twist[j]);
            nodes.bone[j] = add(bone_node);
        }
        model.nodes[size_t(skeleton)].children.push_back(nodes.bone[j]);
    }
    return nodes;
}

Eigen::Matrix4d bindJoint(const BoneKeys& bone) {
    // Blender takes hs_bone_j's bind from the inverse of this (its parent, the skin's skeleton, counts as the
    // identity): the pivot with R2^T of the rest pose, which hs_joint_j's rest R2 turns back, so that hs_bind_j binds
    // at the pivot without rotation, where its inverse bind matrix (untranslate * bind * dequantize) puts it.
    Eigen::Affine3d inverse_bind = Eigen::Affine3d::Identity();
    inverse_bind.rotate(bone.rest_joint_rotation);
    inverse_bind.translate(-bone.pivot);
    return inverse_bind.matrix();
}

BoneSample sampleBone(const BoneKeys& bone, size_t k, double u) {
    BoneSample sample{bone.translation[k], bone.scale[k], bone.rotation[k], bone.joint_rotation[k]};
    if (u == 0 || k + 1 >= bone.translation.size()) return sample;
    sample.translation = (1 - u) * bone.translation[k] + u * bone.translation[k + 1];
    sample.scale = (1 - u) * bone.scale[k] + u * bone.scale[k + 1];
    sample.rotation = bone.rotation[k].slerp(u, bone.rotation[k + 1]);
    sample.joint_rotation = bone.joint_rotation[k].slerp(u, bone.joint_rotation[k + 1]);
    return sample;
}

std::vector<int> keyPieces(const AnimatedMesh& mesh, const Skinning& skinning, const std::vector<BoneKeys>& bones,
                           size_t first, size_t count, double tolerance) {
    std::vector<int> pieces(count > 1 ? count - 1 : 0, 1);
    for (size_t k = first; k + 1 < first + count && !bones.empty(); ++k) {
        int& n = pieces[k - first];
        while (n < kMaxPieces) {
            // The bounds settle most intervals; the vertices are looked at where they do not.
            const std::vector<std::vector<BoneSample>> samples = pieceSamples(bones, k, n);
            const std::vector<double> bounds = reachGaps(bones, samples);
            double gap = *std::max_element(bounds.begin(), bounds.end());
            if (gap > tolerance) gap = vertexGap(mesh, skinning, bones, samples, bounds, tolerance);
            if (gap <= tolerance) break;
            // A piece's gap goes as the cube of its turn: the next try is where that would meet the tolerance.
            n = std::min(kMaxPieces, std::max(n + 1, int(std::ceil(n * std::cbrt(gap / tolerance)))));
        }
        // As many as float key times can tell apart (an input that jumps has keys an ulp apart).
        const double t0 = mesh.times(Eigen::Index(k)), t1 = mesh.times(Eigen::Index(k + 1));
        auto distinct = [&] {
            for (int i = 1; i <= n; ++i)
                if (!(float(t0 + (t1 - t0) * i / n) > float(t0 + (t1 - t0) * (i - 1) / n))) return false;
            return true;
        };
        while (n > 1 && !distinct()) --n;
    }
    return pieces;
}

}  // namespace hyperskin
