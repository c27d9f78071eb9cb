// hyperskin tests: step 2, the handle flat (solveHandleFlat), and the transform solve (solveTransforms).
// API and license in include/hyperskin/hyperskin.h.
#include "support/helpers.h"
#include "gltf/codecs.h"
#include "gltf/document.h"
#include "solve/solve_internal.h"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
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

// Largest angle (degrees) between the normals engines skin (the blended 3x3 part times the rest normal, normalised)
// and the surface's own normals at every frame, over the vertices that have both.
// Largest angle between a skinned normal (the blended 3x3 part times the rest normal, as engines skin normals) and
// the input's own normal at that frame where the mesh has them (hasFrameNormals), else the surface's.
double largestNormalAngle(const AnimatedMesh& mesh, const Skinning& skinning) {
    SurfaceNormals surface;
    if (hasFrameNormals(mesh))
        surface.rest = mesh.rest_normals, surface.frames = mesh.frame_normals;
    else
        surface = surfaceNormals(mesh);
    const int F = int(mesh.frames.rows() / 3);
    double worst = 0;
    for (int i = 0; i < skinning.weights.outerSize(); ++i) {
        const Eigen::Vector3d rest = surface.rest.col(i).cast<double>();
        if (rest.squaredNorm() == 0) continue;
        for (int k = 0; k < F; ++k) {
            Eigen::Vector3d skinned = Eigen::Vector3d::Zero();
            for (Eigen::SparseMatrix<double>::InnerIterator it(skinning.weights, i); it; ++it)
                skinned += it.value() * (skinning.transforms.block<3, 3>(3 * k, 4 * int(it.row())) * rest);
            const Eigen::Vector3d want = surface.frames.block<3, 1>(3 * k, i).cast<double>();
            if (want.squaredNorm() == 0 || skinned.squaredNorm() == 0) continue;
            worst = std::max(worst, angleDegrees(skinned, want));
        }
    }
    return worst;
}

// An n x n grid of spacing 0.2 in the plane z = 0, two triangles per cell; no frames.
AnimatedMesh flatGrid(int n) {
    AnimatedMesh mesh;
    mesh.rest.resize(3, n * n);
    for (int y = 0; y < n; ++y)
        for (int x = 0; x < n; ++x) mesh.rest.col(y * n + x) = Eigen::Vector3f(0.2f * x, 0.2f * y, 0.0f);
    mesh.triangles.resize(3, 2 * (n - 1) * (n - 1));
    for (int y = 0, t = 0; y + 1 < n; ++y)
        for (int x = 0; x + 1 < n; ++x) {
            const int a = y * n + x;
            mesh.triangles.col(t++) = Eigen::Vector3i(a, a + 1, a + n + 1);
            mesh.triangles.col(t++) = Eigen::Vector3i(a, a + n + 1, a + n);
        }
    return mesh;
}

// One affine bone for the mesh, which one bone moves exactly (checked: RMS below 1e-5 D); its largestNormalAngle.
double oneBoneNormalAngle(const AnimatedMesh& mesh) {
    SolveSettings settings;
    settings.bones = 1;
    Skinning skinning;
    const Status st = solveSkinning(mesh, settings, skinning, nullptr, nullptr);
    EXPECT_TRUE(st.ok) << st.message;
    if (!st.ok) return 180;
    const double count = double(mesh.rest.cols()) * double(mesh.frames.rows() / 3);
    EXPECT_LT(std::sqrt(squaredError(mesh, weightColumns(skinning.weights), skinning.transforms) / count),
              1e-5 * diagonal(mesh));
    return largestNormalAngle(mesh, skinning);
}

// A flat grid that turns about an axis in its plane: its positions fix the bone's 3x3 part only in the plane, and
// the normal rows set the rest as the surface turns, so the skinned normal is the turned one (without them the
// part along the normal stays as the start left it, and the normals do not turn: 74.5 degrees, about the largest
// turn, 75). Measured 0.0015 degrees (bound 0.1).
TEST(TransformSolve, SkinnedNormalsOfAFlatSurfaceTurnWithIt) {
    const int n = 6, F = 6;
    AnimatedMesh mesh = flatGrid(n);
    mesh.frames.resize(3 * F, n * n);
    mesh.times.resize(F);
    for (int k = 0; k < F; ++k) {
        const Eigen::Matrix3f turn = Eigen::AngleAxisf(0.26f * float(k), Eigen::Vector3f::UnitX()).toRotationMatrix();
        mesh.frames.middleRows<3>(3 * k) = (turn * mesh.rest).colwise() + Eigen::Vector3f(0.1f * float(k), 0, 0);
        mesh.times(k) = float(k) / 30;
    }
    mesh.clips = {ClipRange{0, "turn", 0, F, false}};
    const double angle = oneBoneNormalAngle(mesh);
    std::printf("[ normals  ] flat grid turning 75 degrees, 1 bone: largest angle %.3g degrees\n", angle);
    EXPECT_LT(angle, 0.1);
}

// The input's own normals where it has them (NORMAL targets): a flat grid that slides while its normals tilt, as an
// artist's normal targets may. Positions leave the bone's 3x3 part free along the normal, and the normal solve sets
// it to turn the rest NORMAL into the input's: measured 0.00077 degrees (bound 0.1); fitting the surface's normals
// instead (they do not turn), 28.6, the largest tilt.
TEST(TransformSolve, SkinnedNormalsFollowTheInputsNormals) {
    const int n = 6, F = 6;
    AnimatedMesh mesh = flatGrid(n);
    mesh.rest_normals = Eigen::Matrix3Xf::Zero(3, n * n);
    mesh.rest_normals.row(2).setOnes();
    mesh.frames.resize(3 * F, n * n);
    mesh.frame_normals.resize(3 * F, n * n);
    mesh.times.resize(F);
    for (int k = 0; k < F; ++k) {
        const Eigen::Matrix3f tilt = Eigen::AngleAxisf(0.1f * float(k), Eigen::Vector3f::UnitX()).toRotationMatrix();
        mesh.frames.middleRows<3>(3 * k) = mesh.rest.colwise() + Eigen::Vector3f(0.1f * float(k), 0, 0);
        mesh.frame_normals.middleRows<3>(3 * k) = tilt * mesh.rest_normals;
        mesh.times(k) = float(k) / 30;
    }
    mesh.clips = {ClipRange{0, "slide", 0, F, false}};
    ASSERT_TRUE(hasFrameNormals(mesh));
    const double angle = oneBoneNormalAngle(mesh);
    std::printf("[ normals  ] flat grid sliding, its NORMAL tilting 28.6 degrees, 1 bone: largest angle %.3g degrees\n",
                angle);
    EXPECT_LT(angle, 0.1);
}

// The Khronos AnimatedMorphCube (24 vertices, four per flat face): without the normal rows, what positions leave
// free turns the skinned normals up to 176 degrees from the surface's. With them about 48 degrees, also after the
// 8-bit weight rounding and its refit (bound 60). What remains is LBS itself: engines turn a
// normal by the blended 3x3 part, not by its inverse transpose, so a face that the bones shear tilts its normal.
TEST(TransformSolve, SkinnedNormalsOfTheMorphCube) {
    Scene scene;
    ImportSettings import_settings;
    import_settings.normals = true;
    Status st = importGltf(dataDir() + "/gltf-samples/AnimatedMorphCube/AnimatedMorphCube.gltf", import_settings, scene,
                           nullptr);
    ASSERT_TRUE(st.ok) << st.message;
    ASSERT_EQ(scene.meshes.size(), 1u);
    const AnimatedMesh& mesh = scene.meshes[0];
    SolveSettings settings;
    settings.bones = 4;
    Skinning skinning;
    st = solveSkinning(mesh, settings, skinning, nullptr, nullptr);
    ASSERT_TRUE(st.ok) << st.message;
    const double solved = largestNormalAngle(mesh, skinning);
    quantizeSkin(mesh, 8, skinning);
    const double rounded = largestNormalAngle(mesh, skinning);
    std::printf("[ normals  ] AnimatedMorphCube, 4 bones: largest angle %.3g degrees solved, %.3g after rounding\n",
                solved, rounded);
    EXPECT_LT(solved, 60.0);
    EXPECT_LT(rounded, 60.0);
}

}  // namespace
}  // namespace hyperskin::test
