// hyperskin tests: src/fit/normals.cpp: the rest normals stored so that the skin turns them to the input's.
// API and license in include/hyperskin/hyperskin.h.
#include <hyperskin/stages.h>
#include "gltf/codecs.h"
#include "gltf/document.h"
#include "solve/solve_internal.h"

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include <cmath>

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

}  // namespace
}  // namespace hyperskin
