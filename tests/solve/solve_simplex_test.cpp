// hyperskin tests: step 3, the minimum-volume enclosing simplex (solveEnclosingSimplex).
// API and license in include/hyperskin/hyperskin.h.
#include "support/helpers.h"

#include <Eigen/LU>

#include <cstdio>
#include <random>
#include <vector>

namespace hyperskin::test {
namespace {

// Points with known barycentric coordinates in a known simplex, given by their flat coordinates.
struct SimplexCase {
    Eigen::MatrixXd barycentric;  // B x V, >= 0, columns sum to 1; the first B columns are the corners
    Eigen::MatrixXd flat_weights; // B x V, X_true^-1 * barycentric (any sign, sum 1)
    Eigen::MatrixXd transforms;   // 3F x 4B, the flat's points as bone transforms (arbitrary)
    Eigen::MatrixXd bones;        // 3F x 4B, the true simplex vertices: bone j = sum_l (X_true^-1)(l, j) T_l
};

SimplexCase makeSimplexCase(int B, int V, int F, unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> uniform(-1.0, 1.0);
    std::exponential_distribution<double> exponential(1.0);
    // X_true: columns sum to one (it maps points with sum 1 to points with sum 1), invertible.
    Eigen::MatrixXd X(B, B);
    for (int r = 0; r < B; ++r)
        for (int c = 0; c < B; ++c) X(r, c) = (r == c ? 1.0 : 0.0) + 0.4 * uniform(rng);
    const Eigen::RowVectorXd excess = X.colwise().sum().array() - 1.0;
    X -= Eigen::VectorXd::Constant(B, 1.0 / B) * excess;
    SimplexCase s;
    s.barycentric.resize(B, V);
    for (int i = 0; i < V; ++i) {
        if (i < B) {
            s.barycentric.col(i) = Eigen::VectorXd::Unit(B, i);
            continue;
        }
        for (int j = 0; j < B; ++j) s.barycentric(j, i) = exponential(rng);  // uniform in the simplex
        s.barycentric.col(i) /= s.barycentric.col(i).sum();
    }
    const Eigen::MatrixXd Xinv = X.inverse();
    s.flat_weights = Xinv * s.barycentric;
    s.transforms.resize(3 * F, 4 * B);
    for (int r = 0; r < s.transforms.rows(); ++r)
        for (int c = 0; c < s.transforms.cols(); ++c) s.transforms(r, c) = uniform(rng);
    s.bones = Eigen::MatrixXd::Zero(3 * F, 4 * B);
    for (int j = 0; j < B; ++j)
        for (int l = 0; l < B; ++l) s.bones.middleCols<4>(4 * j) += Xinv(l, j) * s.transforms.middleCols<4>(4 * l);
    return s;
}

// Per vertex the blended transform sum_j w_ij T_j (3F x 4), all vertices side by side: 3F x 4V.
Eigen::MatrixXd blended(const Eigen::MatrixXd& transforms, const Eigen::MatrixXd& weights) {
    const int B = int(weights.rows()), V = int(weights.cols());
    Eigen::MatrixXd out = Eigen::MatrixXd::Zero(transforms.rows(), 4 * V);
    for (int i = 0; i < V; ++i)
        for (int j = 0; j < B; ++j) out.middleCols<4>(4 * i) += weights(j, i) * transforms.middleCols<4>(4 * j);
    return out;
}

// Greedy bone matching: repeatedly pair the recovered and true bones whose weight rows differ least.
// Returns match[recovered] = true bone.
std::vector<int> matchBones(const Eigen::MatrixXd& recovered, const Eigen::MatrixXd& truth) {
    const int B = int(truth.rows());
    Eigen::MatrixXd cost(B, B);
    for (int a = 0; a < B; ++a)
        for (int b = 0; b < B; ++b) cost(a, b) = (recovered.row(a) - truth.row(b)).cwiseAbs().mean();
    std::vector<int> match(B, -1);
    std::vector<char> used(B, 0);
    for (int round = 0; round < B; ++round) {
        double best = std::numeric_limits<double>::infinity();
        int ba = -1, bb = -1;
        for (int a = 0; a < B; ++a)
            for (int b = 0; b < B; ++b)
                if (match[a] < 0 && !used[b] && cost(a, b) < best) best = cost(a, b), ba = a, bb = b;
        match[ba] = bb;
        used[bb] = 1;
    }
    return match;
}

// The corners are among the points, so the true simplex is the smallest that encloses them: the weights
// are the true barycentric coordinates (up to the bones' order) and the bones the true simplex vertices.
// The barrier's last mu leaves the points a little inside the faces: measured worst weight error 3.8e-10
// (B = 2), 4.2e-10 (B = 4), 1.6e-9 (B = 8), bones the same relative to their size; bound 1e-4.
// The reconstruction sum_j w_ij T_j only changes by round-off: measured 1.1e-15; bound 1e-9.
TEST(SolveEnclosingSimplex, RecoversKnownSimplexFromFlatCoordinates) {
    for (int B : {2, 4, 8}) {
        const int V = 400, F = 3;
        const SimplexCase c = makeSimplexCase(B, V, F, 7u + unsigned(B));
        Eigen::MatrixXd transforms = c.transforms, weights = c.flat_weights;
        ASSERT_LT(c.flat_weights.minCoeff(), -0.01) << "the flat coordinates should not already be barycentric";
        solveEnclosingSimplex(transforms, weights);
        ASSERT_EQ(weights.rows(), B);
        ASSERT_EQ(weights.cols(), V);
        ASSERT_EQ(transforms.rows(), 3 * F);
        ASSERT_EQ(transforms.cols(), 4 * B);
        ASSERT_TRUE(weights.allFinite());
        ASSERT_TRUE(transforms.allFinite());
        EXPECT_GE(weights.minCoeff(), 0.0) << "B = " << B;
        const Eigen::VectorXd sums = weights.colwise().sum().transpose();
        EXPECT_LE((sums.array() - 1.0).abs().maxCoeff(), 1e-12) << "B = " << B;

        const double reconstruction =
            (blended(transforms, weights) - blended(c.transforms, c.flat_weights)).cwiseAbs().maxCoeff();
        EXPECT_LE(reconstruction, 1e-9) << "B = " << B;

        const std::vector<int> match = matchBones(weights, c.barycentric);
        Eigen::MatrixXd permuted(B, V), bones(3 * F, 4 * B);
        for (int a = 0; a < B; ++a) {
            permuted.row(match[size_t(a)]) = weights.row(a);
            bones.middleCols<4>(4 * match[size_t(a)]) = transforms.middleCols<4>(4 * a);
        }
        const double weight_error = (permuted - c.barycentric).cwiseAbs().maxCoeff();
        const double bone_error =
            (bones - c.bones).cwiseAbs().maxCoeff() / c.bones.cwiseAbs().maxCoeff();
        std::printf("[ simplex  ] B = %d: weight error %.3g, bone error %.3g relative, reconstruction %.3g\n", B,
                    weight_error, bone_error, reconstruction);
        RecordProperty("weight_error_B" + std::to_string(B), std::to_string(weight_error));
        expectMatrixNear(permuted, c.barycentric, 1e-4, "weights, B = " + std::to_string(B));
        EXPECT_LE(bone_error, 1e-4) << "B = " << B;
    }
}

// Points already barycentric in the unit simplex (flat coordinates >= 0, corners included): the identity
// is optimal and nothing moves beyond the barrier's margin.
TEST(SolveEnclosingSimplex, BarycentricInputStaysPut) {
    const int B = 3, V = 200;
    SimplexCase c = makeSimplexCase(B, V, 2, 3u);
    Eigen::MatrixXd transforms = c.transforms, weights = c.barycentric;
    solveEnclosingSimplex(transforms, weights);
    const std::vector<int> match = matchBones(weights, c.barycentric);
    Eigen::MatrixXd permuted(B, V);
    for (int a = 0; a < B; ++a) permuted.row(match[size_t(a)]) = weights.row(a);
    expectMatrixNear(permuted, c.barycentric, 1e-4, "weights");
}

// One bone: the simplex is a point and every weight is 1; the transforms are unchanged.
TEST(SolveEnclosingSimplex, OneBoneGivesUnitWeights) {
    const SimplexCase c = makeSimplexCase(1, 10, 2, 1u);
    Eigen::MatrixXd transforms = c.transforms, weights = c.flat_weights;
    solveEnclosingSimplex(transforms, weights);
    ASSERT_EQ(weights.rows(), 1);
    EXPECT_LE((weights.array() - 1.0).abs().maxCoeff(), 0.0);
    expectMatrixNear(transforms, c.transforms, 1e-12, "transforms");
}

}  // namespace
}  // namespace hyperskin::test
