// hyperskin tests: step 2, the handle flat (solveHandleFlat), and the transform solve (solveTransforms).
// API and license in src/hyperskin.h.
#include "helpers.h"
#include "internal.h"

#include <cstdio>

namespace hyperskin::test {
namespace {

Skinning denseSkinning(const Eigen::MatrixXd& weights, const Eigen::MatrixXd& transforms) {
    Skinning s;
    s.weights = weights.sparseView(0.0, 0.0);
    s.transforms = transforms;
    return s;
}

// The two-bone bar is exact LBS with two bones: the flat {F w : sum w = 1} with B = 2 contains every
// vertex's animation, so the dense flat weights (any sign, summing to one) reproduce the frames. Measured
// 1.6e-8 D (float round-off of the frames); bound 1e-6 D.
TEST(SolveHandleFlat, TwoBoneBarReproducesFrames) {
    const int F = 6;
    const AnimatedMesh mesh = makeTwoBoneBar(F, nullptr);
    const double D = diagonal(mesh);
    Eigen::MatrixXf vertex_transforms;
    Eigen::MatrixXd transforms, flat_weights;
    Eigen::VectorXd fit_error;
    solveVertexTransforms(mesh, vertex_transforms, fit_error);
    SolveSettings settings;
    settings.bones = 2;
    settings.threads = 1;
    solveHandleFlat(mesh, vertex_transforms, fit_error, settings, transforms, flat_weights);
    ASSERT_EQ(transforms.rows(), 3 * F);
    ASSERT_EQ(transforms.cols(), 8);
    ASSERT_EQ(flat_weights.rows(), 2);
    ASSERT_EQ(flat_weights.cols(), mesh.rest.cols());
    ASSERT_TRUE(transforms.allFinite());
    ASSERT_TRUE(flat_weights.allFinite());
    const Eigen::VectorXd sums = flat_weights.colwise().sum().transpose();
    EXPECT_LE((sums.array() - 1.0).abs().maxCoeff(), 1e-12);
    const double error = maxVertexError(mesh, denseSkinning(flat_weights, transforms)) / D;
    std::printf("[ flat     ] two-bone bar, B = 2: max error %.3g D\n", error);
    RecordProperty("max_error_D", std::to_string(error));
    EXPECT_LE(error, 1e-6);
}

// The solver's flat reads step 1's transforms recomputed a block at a time (no 12F x V copy): the same
// flat as from the stored transforms, exactly, on a start with several trial starts (exact LBS bar).
TEST(SolveHandleFlat, RecomputedTransformsGiveTheSameFlat) {
    const int F = 6;
    const AnimatedMesh mesh = makeTwoBoneBar(F, nullptr);
    Eigen::MatrixXf vertex_transforms;
    Eigen::VectorXd fit_error;
    solveVertexTransforms(mesh, vertex_transforms, fit_error);
    SolveSettings settings;
    settings.bones = 3;
    Eigen::MatrixXd stored_transforms, stored_weights, transforms, weights;
    solveHandleFlat(mesh, vertex_transforms, fit_error, settings, stored_transforms, stored_weights);
    solveHandleFlat(mesh, VertexTransformFits(mesh), fit_error, settings, transforms, weights);
    ASSERT_EQ(transforms.cols(), 12);
    EXPECT_TRUE(transforms == stored_transforms);
    EXPECT_TRUE(weights == stored_weights);
}

// The flat step reports its progress as stage "flat" with a falling error, and stops when asked to.
TEST(SolveHandleFlat, ReportsProgressAndStopsWhenAsked) {
    const AnimatedMesh mesh = makeTwoBoneBar(4, nullptr);
    Eigen::MatrixXf vertex_transforms;
    Eigen::MatrixXd transforms, flat_weights;
    Eigen::VectorXd fit_error;
    solveVertexTransforms(mesh, vertex_transforms, fit_error);
    SolveSettings settings;
    settings.bones = 3;
    int calls = 0;
    settings.progress = [&](const SolveProgress& p) {
        EXPECT_EQ(p.stage, "flat");
        EXPECT_TRUE(std::isfinite(p.rms));
        ++calls;
        return false;
    };
    solveHandleFlat(mesh, vertex_transforms, fit_error, settings, transforms, flat_weights);
    EXPECT_LE(calls, 1);
    EXPECT_TRUE(transforms.allFinite());
    EXPECT_TRUE(flat_weights.allFinite());
    EXPECT_EQ(flat_weights.cols(), mesh.rest.cols());
}

// B = 1: the flat is one point, every weight is 1.
TEST(SolveHandleFlat, OneBoneHasUnitWeights) {
    const AnimatedMesh mesh = makeTwoBoneBar(3, nullptr);
    Eigen::MatrixXf vertex_transforms;
    Eigen::MatrixXd transforms, flat_weights;
    Eigen::VectorXd fit_error;
    solveVertexTransforms(mesh, vertex_transforms, fit_error);
    SolveSettings settings;
    settings.bones = 1;
    solveHandleFlat(mesh, vertex_transforms, fit_error, settings, transforms, flat_weights);
    ASSERT_EQ(transforms.cols(), 4);
    ASSERT_TRUE(transforms.allFinite());
    ASSERT_EQ(flat_weights.rows(), 1);
    EXPECT_LE((flat_weights.array() - 1.0).abs().maxCoeff(), 1e-12);
}

// With the true weights fixed, the least-squares transforms are the true ones. The frames are float, so
// the recovered numbers carry their round-off: measured 4.1e-8 worst entry (|T| ~ 1); bound 3e-7.
TEST(SolveTransforms, TrueWeightsRecoverTrueTransforms) {
    Skinning truth;
    const AnimatedMesh mesh = makeTwoBoneBar(6, &truth);
    Eigen::MatrixXd transforms;  // empty: no previous transforms
    solveTransforms(mesh, truth.weights, transforms);
    ASSERT_TRUE(transforms.allFinite());
    const double worst = (transforms - truth.transforms).cwiseAbs().maxCoeff();
    std::printf("[ global   ] true weights: transform error %.3g\n", worst);
    RecordProperty("transform_error", std::to_string(worst));
    expectMatrixNear(transforms, truth.transforms, 3e-7, "transforms");
}

// Frames that float stores exactly (bone 1 a quarter turn about the bar's axis): the transforms are
// recovered to 1e-8.
TEST(SolveTransforms, ExactFramesRecoverTransformsToRoundOff) {
    Skinning truth;
    AnimatedMesh mesh = makeTwoBoneBar(3, &truth);
    Eigen::Matrix<double, 3, 4> quarter = Eigen::Matrix<double, 3, 4>::Zero();
    quarter(0, 0) = 1;
    quarter(1, 2) = -1;
    quarter(2, 1) = 1;
    for (int k = 0; k < 3; ++k) {
        truth.transforms.block<3, 4>(3 * k, 0) = Eigen::Matrix<double, 3, 4>::Identity();
        truth.transforms.block<3, 4>(3 * k, 4) = quarter;
    }
    // Only the rigid vertices (weight 1) are exact in float; fit on those.
    std::vector<Eigen::Triplet<double>> pure;
    for (int i = 0; i < truth.weights.outerSize(); ++i)
        for (Eigen::SparseMatrix<double>::InnerIterator it(truth.weights, i); it; ++it)
            if (it.value() == 1.0) pure.emplace_back(int(it.row()), i, 1.0);
    truth.weights.setFromTriplets(pure.begin(), pure.end());
    mesh.frames = skinVertices(mesh, truth).cast<float>();
    Eigen::MatrixXd transforms;
    solveTransforms(mesh, truth.weights, transforms);
    expectMatrixNear(transforms, truth.transforms, 1e-8, "transforms");
}

// The solve normalises the rest pose: a mesh far from the origin and in other units gives the same
// reconstruction (relative to D). Measured 6.4e-8 D (the frames' float round-off: half an ulp is 6e-5 at
// 1000-2000); bound 1e-6 D.
TEST(SolveTransforms, OffsetAndScaledMeshStillFits) {
    Skinning truth;
    AnimatedMesh mesh = makeTwoBoneBar(4, &truth);
    const Eigen::Vector3f offset(1000.0f, -500.0f, 250.0f);
    const float scale = 1000.0f;
    mesh.rest = (mesh.rest * scale).colwise() + offset;
    for (int k = 0; k < 4; ++k)
        mesh.frames.middleRows<3>(3 * k) = (mesh.frames.middleRows<3>(3 * k) * scale).colwise() + offset;
    Skinning fit;
    fit.weights = truth.weights;
    solveTransforms(mesh, fit.weights, fit.transforms);
    ASSERT_TRUE(fit.transforms.allFinite());
    const double error = maxVertexError(mesh, fit) / diagonal(mesh);
    std::printf("[ global   ] offset and scaled bar: max error %.3g D\n", error);
    EXPECT_LE(error, 1e-6);
}

// A bone that no vertex uses keeps its previous transforms (the ridge pulls it there); the others are
// solved as usual.
TEST(SolveTransforms, UnusedBoneKeepsPreviousTransforms) {
    Skinning truth;
    const int F = 4;
    const AnimatedMesh mesh = makeTwoBoneBar(F, &truth);
    // Three bones: the true two plus bone 2 with no weight anywhere.
    Eigen::SparseMatrix<double> weights(3, truth.weights.cols());
    std::vector<Eigen::Triplet<double>> triplets;
    for (int i = 0; i < truth.weights.outerSize(); ++i)
        for (Eigen::SparseMatrix<double>::InnerIterator it(truth.weights, i); it; ++it)
            triplets.emplace_back(int(it.row()), i, it.value());
    weights.setFromTriplets(triplets.begin(), triplets.end());
    Eigen::MatrixXd previous(3 * F, 12);
    previous.leftCols(8).setZero();
    for (int k = 0; k < F; ++k)
        previous.block<3, 4>(3 * k, 8) = rigid({1, 1, 0}, 0.4 + 0.1 * k, {0.3, -0.2 * k, 1.5});
    Eigen::MatrixXd transforms = previous;
    solveTransforms(mesh, weights, transforms);
    ASSERT_TRUE(transforms.allFinite());
    expectMatrixNear(transforms.middleCols(8, 4), previous.middleCols(8, 4), 1e-9, "unused bone");
    expectMatrixNear(transforms.leftCols(8), truth.transforms, 3e-7, "used bones");
}

// With few weights per vertex against many bones the transform solve and the error accumulate vertex
// by vertex instead of through dense GEMMs; both paths give the same answer. The bar's two bones
// alone take the dense path; with 14 unused bones added, the sparse one.
TEST(SolveTransforms, SparseAndDensePathsAgree) {
    Skinning truth;
    const int F = 5;
    const AnimatedMesh mesh = makeTwoBoneBar(F, &truth);
    const auto columns = weightColumns(truth.weights);
    size_t nonzeros = 0;
    for (const auto& column : columns) nonzeros += column.size();
    ASSERT_GT(4 * nonzeros, 2 * columns.size()) << "two bones must take the dense path";
    ASSERT_LE(4 * nonzeros, 16 * columns.size()) << "sixteen bones must take the sparse path";
    Eigen::MatrixXd two, sixteen = Eigen::MatrixXd::Zero(3 * F, 4 * 16);
    solveTransformsFromColumns(mesh, columns, 2, two);
    solveTransformsFromColumns(mesh, columns, 16, sixteen);
    // Not bit-equal: the tiny ridge scales with the mean diagonal, which the unused bones lower.
    expectMatrixNear(sixteen.leftCols(8), two, 1e-9, "used bones, sparse against dense");
    expectMatrixNear(two, truth.transforms, 3e-7, "dense against truth");
    const double dense_error = squaredError(mesh, columns, two);
    const double sparse_error = squaredError(mesh, columns, sixteen);
    EXPECT_NEAR(sparse_error, dense_error, 1e-6 * dense_error + 1e-24);  // both at round-off
    // A wrong transform shows in both error sums alike.
    Eigen::MatrixXd moved = two;
    moved(0, 3) += 0.1;
    Eigen::MatrixXd moved_sixteen = sixteen;
    moved_sixteen(0, 3) += 0.1;
    EXPECT_GT(squaredError(mesh, columns, moved), 1e3 * (dense_error + 1e-20));
    EXPECT_NEAR(squaredError(mesh, columns, moved_sixteen), squaredError(mesh, columns, moved),
                1e-9 * squaredError(mesh, columns, moved));
}

}  // namespace
}  // namespace hyperskin::test
