// hyperskin tests: the rigid-bone transform solve and the rigid solve end to end. API and license in
// include/hyperskin/hyperskin.h.
#include "support/helpers.h"
#include "gltf/codecs.h"
#include "gltf/document.h"
#include "solve/solve_internal.h"

#include <Eigen/LU>

using namespace hyperskin;
using namespace hyperskin::test;

namespace {

// Largest deviation of any 3x3 block from a proper rotation (|A^T A - I| and |det A - 1|).
double rotationDefect(const Eigen::MatrixXd& transforms) {
    double worst = 0;
    for (int r = 0; r < transforms.rows(); r += 3)
        for (int c = 0; c < transforms.cols(); c += 4) {
            const Eigen::Matrix3d A = transforms.block<3, 3>(r, c);
            worst = std::max(worst, (A.transpose() * A - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff());
            worst = std::max(worst, std::abs(A.determinant() - 1));
        }
    return worst;
}

}  // namespace

// Given the true blended weights, the Procrustes sweeps recover the true rigid transforms from the
// identity start. The bar's two bones overlap over a third of its length, so this needs the
// alternation between bones, not one Kabsch per bone. Measured 6.1e-9; bound 1e-6.
TEST(SolveRigidTransforms, RecoversTrueTransformsFromBlendedWeights) {
    Skinning truth;
    const AnimatedMesh mesh = makeTwoBoneBar(6, &truth);
    Eigen::MatrixXd transforms;  // empty: starts at identity
    solveRigidTransformsFromColumns(mesh, weightColumns(truth.weights), 2, transforms, 60);
    EXPECT_LE(rotationDefect(transforms), 1e-12);
    const double deviation = (transforms - truth.transforms).cwiseAbs().maxCoeff();
    std::printf("[ rigid    ] two-bone bar, true weights: max transform deviation %.3g\n", deviation);
    EXPECT_LE(deviation, 1e-6);
}

// One bone per vertex group (one-hot weights): each bone is a plain Kabsch fit, exact after one sweep.
TEST(SolveRigidTransforms, OneHotWeightsAreExactAfterOneSweep) {
    AnimatedMesh mesh = makeTwoBoneBar(3, nullptr);
    const int V = int(mesh.rest.cols());
    std::vector<std::vector<std::pair<int, double>>> columns(V);
    Skinning truth;
    truth.transforms.resize(9, 8);
    for (int k = 0; k < 3; ++k) {
        truth.transforms.block<3, 4>(3 * k, 0) = rigid({1, 2, 3}, 0.3 * k, {0.1, -0.2 * k, 0.3});
        truth.transforms.block<3, 4>(3 * k, 4) = rigid({0, 1, 0}, -0.5 * k, {0.0, 0.4, 0.1 * k});
    }
    for (int i = 0; i < V; ++i) columns[i] = {{mesh.rest(0, i) < 0 ? 0 : 1, 1.0}};
    truth.weights = weightMatrix(columns, 2);
    mesh.frames = skinVertices(mesh, truth).cast<float>();
    Eigen::MatrixXd transforms;
    solveRigidTransformsFromColumns(mesh, columns, 2, transforms, 1);
    EXPECT_LE((transforms - truth.transforms).cwiseAbs().maxCoeff(), 1e-5);
}

// A general matrix maps to the nearest rotation: orthonormal, det +1, and a rotation stays itself.
TEST(SolveRigidTransforms, ProjectToRotation) {
    const Eigen::Matrix3d R = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, -1, 2).normalized()).toRotationMatrix();
    EXPECT_LE((projectToRotation(R) - R).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_LE((projectToRotation(2.5 * R) - R).cwiseAbs().maxCoeff(), 1e-12);
    Eigen::Matrix3d reflection = R;
    reflection.col(0) *= -1;  // det -1: the nearest proper rotation flips the weakest axis back
    const Eigen::Matrix3d P = projectToRotation(reflection);
    EXPECT_NEAR(P.determinant(), 1.0, 1e-12);
    EXPECT_LE((P.transpose() * P - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-12);
}

// The whole solve with rigid bones: the bar is exact LBS of two rigid bones, so it is reproduced, every
// bone is a rotation at every frame, and the weights are the true ones. The weight / Procrustes
// alternation converges linearly (as in Le & Deng 2012): after its 100 iterations measured 9.5e-6 D and
// weight error 1.7e-4; bounds 1e-4 D and 1e-3.
TEST(SolveSkinning, RigidBonesReproduceRigidRig) {
    Skinning truth;
    const AnimatedMesh mesh = makeTwoBoneBar(8, &truth);
    SolveSettings settings;
    settings.bones = 2;
    settings.influences = 2;
    settings.rigid = true;
    Skinning s;
    std::vector<std::string> warnings;
    ASSERT_TRUE(solveSkinning(mesh, settings, s, nullptr, &warnings).ok);
    EXPECT_TRUE(s.rigid);
    EXPECT_LE(rotationDefect(s.transforms), 1e-9);
    const double error = maxVertexError(mesh, s) / diagonal(mesh);
    // Bones may come out in either order: match them by the first frame's transforms.
    Eigen::MatrixXd w(s.weights), w_true(truth.weights);
    const double straight = (s.transforms.leftCols<4>() - truth.transforms.leftCols<4>()).norm();
    const double swapped = (s.transforms.leftCols<4>() - truth.transforms.rightCols<4>()).norm();
    if (swapped < straight) w.row(0).swap(w.row(1));
    const double weight_error = (w - w_true).cwiseAbs().maxCoeff();
    std::printf("[ rigid    ] two-bone bar, B = 2, K = 2 rigid: max error %.3g D, weight error %.3g\n", error,
                weight_error);
    EXPECT_LE(error, 1e-4);
    EXPECT_LE(weight_error, 1e-3);
}

// Quantisation keeps rigid bones rigid (its transform refit is the rigid one).
TEST(SolveSkinning, RigidBonesStayRigidAfterQuantisation) {
    const AnimatedMesh mesh = makeTwoBoneBar(5, nullptr);
    SolveSettings settings;
    settings.bones = 3;
    settings.influences = 2;
    settings.rigid = true;
    Skinning s;
    ASSERT_TRUE(solveSkinning(mesh, settings, s, nullptr, nullptr).ok);
    quantizeSkin(mesh, 8, s);
    EXPECT_LE(rotationDefect(s.transforms), 1e-9);
    EXPECT_LE(maxVertexError(mesh, s) / diagonal(mesh), 1e-2);
}
