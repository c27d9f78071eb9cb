// hyperskin tests: the sparse weight fit (solveWeights). API and license in include/hyperskin/hyperskin.h.
#include "support/helpers.h"

#include <cstdio>
#include <random>

namespace hyperskin::test {
namespace {

// Sum of squared vertex distances between the frames and LBS of (weights, transforms).
double squaredError(const AnimatedMesh& mesh, const Eigen::SparseMatrix<double>& weights,
                    const Eigen::MatrixXd& transforms) {
    Skinning s;
    s.weights = weights;
    s.transforms = transforms;
    return hyperskin::test::squaredError(mesh, s);
}

// Checks the documented invariants of every column: <= K non-zeros, all > 0, sum 1.
void expectValidWeights(const Eigen::SparseMatrix<double>& weights, int B, int V, int K, const std::string& what) {
    ASSERT_EQ(weights.rows(), B) << what;
    ASSERT_EQ(weights.cols(), V) << what;
    for (int i = 0; i < V; ++i) {
        int nonzero = 0;
        double sum = 0;
        for (Eigen::SparseMatrix<double>::InnerIterator it(weights, i); it; ++it) {
            ASSERT_TRUE(std::isfinite(it.value())) << what << ": vertex " << i;
            ASSERT_GE(it.value(), 0.0) << what << ": vertex " << i;
            nonzero += it.value() != 0;
            sum += it.value();
        }
        ASSERT_GE(nonzero, 1) << what << ": vertex " << i;
        ASSERT_LE(nonzero, K) << what << ": vertex " << i;
        ASSERT_NEAR(sum, 1.0, 1e-12) << what << ": vertex " << i;
    }
}

// A random point cloud animated by nothing in particular, and random bone transforms.
AnimatedMesh randomMesh(int V, int F, std::mt19937& rng) {
    std::uniform_real_distribution<float> uniform(-1.0f, 1.0f);
    AnimatedMesh mesh;
    mesh.label = "random";
    mesh.rest.resize(3, V);
    mesh.frames.resize(3 * F, V);
    for (int i = 0; i < V; ++i) {
        for (int r = 0; r < 3; ++r) mesh.rest(r, i) = uniform(rng);
        for (int r = 0; r < 3 * F; ++r) mesh.frames(r, i) = mesh.rest(r % 3, i) + 0.3f * uniform(rng);
    }
    mesh.times = Eigen::VectorXf::LinSpaced(F, 0.0f, float(F - 1) / 30.0f);
    return mesh;
}

Eigen::MatrixXd randomTransforms(int F, int B, std::mt19937& rng) {
    std::uniform_real_distribution<double> uniform(-1.0, 1.0);
    Eigen::MatrixXd T(3 * F, 4 * B);
    for (int k = 0; k < F; ++k)
        for (int j = 0; j < B; ++j)
            T.block<3, 4>(3 * k, 4 * j) = rigid({uniform(rng), uniform(rng), uniform(rng)}, uniform(rng),
                                                {0.2 * uniform(rng), 0.2 * uniform(rng), 0.2 * uniform(rng)});
    return T;
}

// With the true transforms the true weights are the unique least-squares fit: recovered to the float
// round-off of the frames divided by how far the two bones move a vertex apart. Measured 4.9e-8 worst
// weight (blend zone, where the bones differ least); bound 1e-6.
TEST(SolveWeights, RecoversTwoBoneBlend) {
    Skinning truth;
    const AnimatedMesh mesh = makeTwoBoneBar(6, &truth);
    Eigen::SparseMatrix<double> weights;  // empty: no previous support
    solveWeights(mesh, truth.transforms, 2, weights);
    expectValidWeights(weights, 2, int(mesh.rest.cols()), 2, "K = 2");
    const Eigen::MatrixXd recovered(weights), expected(truth.weights);
    const double worst = (recovered - expected).cwiseAbs().maxCoeff();
    std::printf("[ weights  ] two-bone bar, true transforms, K = 2: weight error %.3g\n", worst);
    RecordProperty("weight_error", std::to_string(worst));
    expectMatrixNear(recovered, expected, 1e-6, "weights");
    EXPECT_LE(squaredError(mesh, weights, truth.transforms),
              squaredError(mesh, truth.weights, truth.transforms) * (1 + 1e-9) + 1e-18);
}

// K = 1: every vertex has exactly one weight, exactly 1, and the rigid vertices keep their bone.
TEST(SolveWeights, OneInfluenceIsOneHot) {
    Skinning truth;
    const AnimatedMesh mesh = makeTwoBoneBar(6, &truth);
    Eigen::SparseMatrix<double> weights;
    solveWeights(mesh, truth.transforms, 1, weights);
    const int V = int(mesh.rest.cols());
    expectValidWeights(weights, 2, V, 1, "K = 1");
    int rigid_checked = 0;
    for (int i = 0; i < V; ++i) {
        int count = 0, bone = -1;
        for (Eigen::SparseMatrix<double>::InnerIterator it(weights, i); it; ++it) {
            EXPECT_EQ(it.value(), 1.0) << "vertex " << i;
            ++count;
            bone = int(it.row());
        }
        EXPECT_EQ(count, 1) << "vertex " << i;
        for (int j = 0; j < 2; ++j)
            if (truth.weights.coeff(j, i) == 1.0) {
                EXPECT_EQ(bone, j) << "rigid vertex " << i;
                ++rigid_checked;
            }
    }
    EXPECT_GT(rigid_checked, V / 2);
}

// Random meshes and transforms (no exact answer): the invariants hold for every K, with and without a
// previous support, including K > B (clamped to B).
TEST(SolveWeights, InvariantsOnRandomInput) {
    std::mt19937 rng(2024);
    const int V = 300, F = 4;
    for (int B : {1, 3, 7, 12}) {
        const AnimatedMesh mesh = randomMesh(V, F, rng);
        const Eigen::MatrixXd transforms = randomTransforms(F, B, rng);
        for (int K : {1, 2, 4, 8}) {
            const std::string what = "B = " + std::to_string(B) + ", K = " + std::to_string(K);
            Eigen::SparseMatrix<double> weights;
            solveWeights(mesh, transforms, K, weights);
            expectValidWeights(weights, B, V, std::min(K, B), what + ", cold");
            // Warm start from the previous support, for other transforms and then the same ones again.
            const Eigen::MatrixXd other = randomTransforms(F, B, rng);
            solveWeights(mesh, other, K, weights);
            expectValidWeights(weights, B, V, std::min(K, B), what + ", warm (other transforms)");
            solveWeights(mesh, transforms, K, weights);
            expectValidWeights(weights, B, V, std::min(K, B), what + ", warm");
        }
    }
}

// K = B (no sparsity limit) is the non-negative, sum-to-one least squares itself: no convex combination
// of the bones does better. Checked against random feasible weights for every vertex of a random mesh.
TEST(SolveWeights, DenseFitIsNoWorseThanRandomFeasibleWeights) {
    std::mt19937 rng(99);
    const int V = 200, F = 3, B = 5;
    const AnimatedMesh mesh = randomMesh(V, F, rng);
    const Eigen::MatrixXd transforms = randomTransforms(F, B, rng);
    Eigen::SparseMatrix<double> weights;
    solveWeights(mesh, transforms, B, weights);
    expectValidWeights(weights, B, V, B, "K = B");
    std::exponential_distribution<double> exponential(1.0);
    for (int i = 0; i < V; ++i) {
        const Eigen::Vector4d vt(mesh.rest(0, i), mesh.rest(1, i), mesh.rest(2, i), 1.0);
        auto error = [&](const Eigen::VectorXd& w) {
            Eigen::VectorXd p = Eigen::VectorXd::Zero(3 * F);
            for (int j = 0; j < B; ++j) p += w(j) * (transforms.middleCols<4>(4 * j) * vt);
            return (p - mesh.frames.col(i).cast<double>()).squaredNorm();
        };
        const double fitted = error(Eigen::VectorXd(weights.col(i)));
        for (int trial = 0; trial < 20; ++trial) {
            Eigen::VectorXd w(B);
            for (int j = 0; j < B; ++j) w(j) = trial < B ? double(j == trial) : exponential(rng);
            w /= w.sum();
            ASSERT_LE(fitted, error(w) * (1 + 1e-9) + 1e-15) << "vertex " << i << " trial " << trial;
        }
    }
}

// Vertices of `weights` whose error exceeds that of their best single bone; the worst ratio in `ratio`.
int worseThanBestSingleBone(const AnimatedMesh& mesh, const Eigen::MatrixXd& transforms,
                            const Eigen::SparseMatrix<double>& weights, double* ratio) {
    const int V = int(mesh.rest.cols()), F = int(mesh.frames.rows() / 3), B = int(transforms.cols() / 4);
    int worse = 0;
    *ratio = 1;
    for (int i = 0; i < V; ++i) {
        const Eigen::Vector4d vt(mesh.rest(0, i), mesh.rest(1, i), mesh.rest(2, i), 1.0);
        const Eigen::VectorXd a = mesh.frames.col(i).cast<double>();
        Eigen::VectorXd p = Eigen::VectorXd::Zero(3 * F);
        for (Eigen::SparseMatrix<double>::InnerIterator it(weights, i); it; ++it)
            p += it.value() * (transforms.middleCols<4>(4 * int(it.row())) * vt);
        const double fitted = (p - a).squaredNorm();
        double single = std::numeric_limits<double>::infinity();
        for (int j = 0; j < B; ++j) single = std::min(single, (transforms.middleCols<4>(4 * j) * vt - a).squaredNorm());
        if (fitted > single * (1 + 1e-9) + 1e-15) ++worse, *ratio = std::max(*ratio, fitted / single);
    }
    return worse;
}

// A sparse fit is never worse at a vertex than that vertex's best single bone (a single bone is a
// feasible support for every K), on random input with many bones and few influences.
TEST(SolveWeights, SparseFitIsNoWorseThanBestSingleBone) {
    std::mt19937 rng(5);
    const int V = 400, F = 4;
    for (int B : {6, 16}) {
        const AnimatedMesh mesh = randomMesh(V, F, rng);
        const Eigen::MatrixXd transforms = randomTransforms(F, B, rng);
        for (int K : {2, 4}) {
            Eigen::SparseMatrix<double> weights;
            solveWeights(mesh, transforms, K, weights);
            double ratio = 1;
            EXPECT_EQ(worseThanBestSingleBone(mesh, transforms, weights, &ratio), 0)
                << "B = " << B << ", K = " << K << ": worst ratio " << ratio;
        }
    }
}

// With K = 1 the optimum is the best single bone, not the bone with the largest NNLS weight (an NNLS-then-cut
// path keeps that one, worse on about a fifth of the vertices here).
TEST(SolveWeights, OneInfluenceIsBestSingleBone) {
    std::mt19937 rng(5);
    const int V = 400, F = 4;
    for (int B : {6, 16}) {
        const AnimatedMesh mesh = randomMesh(V, F, rng);
        const Eigen::MatrixXd transforms = randomTransforms(F, B, rng);
        Eigen::SparseMatrix<double> weights;
        solveWeights(mesh, transforms, 1, weights);
        double ratio = 1;
        EXPECT_EQ(worseThanBestSingleBone(mesh, transforms, weights, &ratio), 0)
            << "B = " << B << ": worst ratio " << ratio;
    }
}

}  // namespace
}  // namespace hyperskin::test
