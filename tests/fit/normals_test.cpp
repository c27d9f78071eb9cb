// hyperskin tests: src/fit/normals.cpp and normal_targets.cpp: the rest normals stored so that the skin turns them to
// the input's, and the normal targets where it cannot.
// API and license in include/hyperskin/hyperskin.h.
#include <hyperskin/stages.h>
#include "gltf/codecs.h"
#include "gltf/document.h"
#include "solve/solve_internal.h"

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <utility>

namespace hyperskin {
namespace {

// Two vertices of a flat patch in the node's plane z' = 0, the node turned 90 degrees about x (bind). Bone 0
// mirrors the world's y (the plane's normal after the turn): the positions on the plane do not move, but an
// engine turns the stored NORMAL by that mirror, 180 degrees from the input's at every frame. Bone 1 is the
// identity. The input's normals stay up at every frame.
struct MirrorCase {
    AnimatedMesh mesh;
    Skinning skinning;
    static constexpr int F = 5;
    MirrorCase() {
        const Eigen::Matrix3d turn = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitX()).toRotationMatrix();
        mesh.bind.topLeftCorner<3, 3>() = turn;
        mesh.rest = Eigen::Matrix3Xf::Zero(3, 2);
        mesh.rest(0, 1) = 1;
        const Eigen::Vector3f up = (turn * Eigen::Vector3d::UnitZ()).cast<float>();  // (0, -1, 0)
        mesh.rest_normals = up.replicate(1, 2);
        mesh.frames.resize(3 * F, 2);
        mesh.frame_normals.resize(3 * F, 2);
        mesh.times.resize(F);
        for (int k = 0; k < F; ++k) {
            mesh.frames.middleRows<3>(3 * k) = mesh.rest;
            mesh.frame_normals.middleRows<3>(3 * k) = mesh.rest_normals;
            mesh.times(k) = float(k) / 30;
        }
        mesh.clips = {ClipRange{0, "still", 0, F, false}};
        skinning.weights.resize(2, 2);
        skinning.weights.insert(0, 0) = 1;
        skinning.weights.insert(1, 1) = 1;
        skinning.transforms = Eigen::MatrixXd::Zero(3 * F, 8);
        for (int k = 0; k < F; ++k) {
            skinning.transforms.block<3, 3>(3 * k, 0) = Eigen::Vector3d(1, -1, 1).asDiagonal();
            skinning.transforms.block<3, 3>(3 * k, 4) = Eigen::Matrix3d::Identity();
        }
    }
    // The normal an engine shows for vertex i at frame k: M bind3 N, normalised.
    Eigen::Vector3d shown(const Eigen::Matrix3Xf& stored, int i, int k) const {
        return skinning.transforms.block<3, 3>(3 * k, 4 * i) * mesh.bind.topLeftCorner<3, 3>() *
               stored.col(i).cast<double>();
    }
};

TEST(RestNormals, TurnBackWhatAMirroringBoneTurns) {
    const MirrorCase c;
    const Eigen::Matrix3Xf stored = fitRestNormals(c.mesh, c.skinning);
    ASSERT_EQ(stored.cols(), 2);
    // The input's NORMAL in the node's space is +z'; the mirror shows it 180 degrees off at every frame.
    const Eigen::Matrix3Xf input = Eigen::Vector3f::UnitZ().replicate(1, 2);
    for (int k = 0; k < MirrorCase::F; ++k) {
        const Eigen::Vector3d want = c.mesh.frame_normals.block<3, 1>(3 * k, 0).cast<double>();
        EXPECT_NEAR(angleDegrees(c.shown(input, 0, k), want), 180, 1e-6);
        EXPECT_LT(angleDegrees(c.shown(stored, 0, k), want), 1e-4) << "frame " << k;
        EXPECT_LT(angleDegrees(c.shown(stored, 1, k), want), 1e-4) << "frame " << k;  // the identity bone: as the input
    }
    // Stored unit, in the node's space: -z' for the mirrored vertex (at rest, with the joints at rest, it shows
    // turned: one pose against F frames), +z' for the other.
    EXPECT_LT((stored.col(0) - Eigen::Vector3f(0, 0, -1)).norm(), 1e-5);
    EXPECT_LT((stored.col(1) - Eigen::Vector3f(0, 0, 1)).norm(), 1e-5);
}

TEST(RestNormals, NoneWithoutTheInputsNormals) {
    MirrorCase c;
    c.mesh.frame_normals.resize(0, 0);
    EXPECT_EQ(fitRestNormals(c.mesh, c.skinning).cols(), 0);
    MirrorCase singular;
    singular.mesh.bind(2, 1) = singular.mesh.bind(2, 2) = 0;  // a node scaled to 0 along an axis
    singular.mesh.bind(1, 2) = 0;
    EXPECT_EQ(fitRestNormals(singular.mesh, singular.skinning).cols(), 0);
}

// A flat 3 x 3 patch in z = 0 on one bone that shears z by a_k x (a_k from 0 to 1 over the frames): the patch tilts,
// and its surface normal, the input's at every frame, is (-a_k, 0, 1) made unit; the skin turns the stored NORMAL +z
// by the bone's 3x3 part A_k, which keeps it +z, up to 45 degrees off. No one rest normal follows every frame, but one
// normal target does: A_k (z + v_k g) is parallel to (-a_k, 0, 1) for g = -x and v_k = a_k / (1 + a_k^2).
struct ShearCase {
    AnimatedMesh mesh;
    Skinning skinning;
    static constexpr int F = 6, V = 9;
    ShearCase() {
        mesh.rest.resize(3, V);
        for (int i = 0; i < V; ++i) mesh.rest.col(i) = Eigen::Vector3f(float(i % 3), float(i / 3), 0);
        mesh.rest_normals = Eigen::Vector3f::UnitZ().replicate(1, V);
        mesh.frames.resize(3 * F, V);
        mesh.frame_normals.resize(3 * F, V);
        mesh.times.resize(F);
        skinning.weights.resize(1, V);
        for (int i = 0; i < V; ++i) skinning.weights.insert(0, i) = 1;
        skinning.transforms = Eigen::MatrixXd::Zero(3 * F, 4);
        for (int k = 0; k < F; ++k) {
            Eigen::Matrix3d A = Eigen::Matrix3d::Identity();
            A(2, 0) = shear(k);
            skinning.transforms.block<3, 3>(3 * k, 0) = A;
            mesh.frames.middleRows<3>(3 * k) = (A.cast<float>() * mesh.rest);
            mesh.frame_normals.middleRows<3>(3 * k) =
                Eigen::Vector3f(-float(shear(k)), 0, 1).normalized().replicate(1, V);
            mesh.times(k) = float(k) / 30;
        }
        mesh.clips = {ClipRange{0, "shear", 0, F, false}};
    }
    static double shear(int k) { return double(k) / (F - 1); }
    // The normal an engine shows for vertex i at frame k: M (N + sum_s v_ks g_si), normalised (bind is the identity).
    Eigen::Vector3d shown(int i, int k) const {
        Eigen::Vector3d x = skinning.normals.col(i).cast<double>();
        for (Eigen::Index s = 0; s < skinning.normal_target_weights.cols(); ++s)
            x += skinning.normal_target_weights(k, s) * skinning.normal_targets.block<3, 1>(3 * s, i).cast<double>();
        return skinning.transforms.block<3, 3>(3 * k, 0) * x;
    }
    // Largest mean over one frame's vertices, and largest angle, in degrees.
    std::pair<double, double> angles() const {
        double frame_mean = 0, worst = 0;
        for (int k = 0; k < F; ++k) {
            double sum = 0;
            for (int i = 0; i < V; ++i) {
                const double angle = angleDegrees(shown(i, k), mesh.frame_normals.block<3, 1>(3 * k, i).cast<double>());
                sum += angle;
                worst = std::max(worst, angle);
            }
            frame_mean = std::max(frame_mean, sum / V);
        }
        return {frame_mean, worst};
    }
};

TEST(NormalTargets, CarryTheNormalsTheSkinCannotTurn) {
    for (const bool small_types : {false, true}) {
        ShearCase c;
        NormalTargetSettings settings;
        settings.small_types = small_types;
        const NormalFit fit = fitNormals(c.mesh, settings, c.skinning);
        EXPECT_GT(fit.frame_mean_before, 10);  // the rest normal alone: the best compromise is still far off
        ASSERT_GE(fit.targets, 1);
        EXPECT_EQ(fit.vertices, ShearCase::V);
        ASSERT_EQ(c.skinning.normal_targets.rows(), 3 * fit.targets);
        ASSERT_EQ(c.skinning.normal_targets.cols(), ShearCase::V);
        ASSERT_EQ(c.skinning.normal_target_weights.rows(), ShearCase::F);
        const auto [frame_mean, worst] = c.angles();
        EXPECT_LE(frame_mean, settings.tolerance) << "small_types " << small_types;
        EXPECT_LE(worst, settings.worst);
        EXPECT_NEAR(frame_mean, fit.frame_mean_after, 1e-6);
        EXPECT_NEAR(worst, fit.max_after, 1e-6);
        // As stored: within [-1, 1], on the normalized BYTE or SHORT grid with small_types.
        EXPECT_LE(c.skinning.normal_targets.cwiseAbs().maxCoeff(), 1.0f + 1e-6f);
        if (small_types) {
            auto offGrid = [&](float units) {
                const Eigen::ArrayXXf steps = c.skinning.normal_targets.array() * units;
                return (steps - steps.round()).abs().maxCoeff();
            };
            EXPECT_LT(std::min(offGrid(127), offGrid(32767)), 1e-2f);
        }
    }
}

TEST(NormalTargets, NoneWhereTheRestNormalsDo) {
    MirrorCase c;  // the fitted rest normal turns the mirror back at every frame
    const NormalFit fit = fitNormals(c.mesh, NormalTargetSettings(), c.skinning);
    EXPECT_EQ(fit.targets, 0);
    EXPECT_EQ(c.skinning.normals.cols(), 2);
    EXPECT_EQ(c.skinning.normal_targets.size(), 0);
    EXPECT_EQ(c.skinning.normal_target_weights.size(), 0);
    EXPECT_LT(fit.max_after, 1e-3);
}

TEST(NormalTargets, NoneWithoutTheInputsNormalsOrWhenOff) {
    ShearCase plain;
    plain.mesh.frame_normals.resize(0, 0);
    plain.skinning.normal_targets = Eigen::MatrixXf::Ones(3, ShearCase::V);  // an earlier round's: cleared
    plain.skinning.normal_target_weights = Eigen::MatrixXd::Ones(ShearCase::F, 1);
    const NormalFit none = fitNormals(plain.mesh, NormalTargetSettings(), plain.skinning);
    EXPECT_EQ(none.targets, 0);
    EXPECT_EQ(plain.skinning.normals.cols(), 0);
    EXPECT_EQ(plain.skinning.normal_targets.size(), 0);
    EXPECT_EQ(plain.skinning.normal_target_weights.size(), 0);

    ShearCase off;
    NormalTargetSettings settings;
    settings.tolerance = 0;  // the rest normals alone
    const NormalFit rest_only = fitNormals(off.mesh, settings, off.skinning);
    EXPECT_EQ(rest_only.targets, 0);
    EXPECT_EQ(off.skinning.normals.cols(), ShearCase::V);
    EXPECT_EQ(off.skinning.normal_targets.size(), 0);
    EXPECT_GT(rest_only.frame_mean_after, 10);
}

}  // namespace
}  // namespace hyperskin
