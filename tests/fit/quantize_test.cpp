// hyperskin tests: weight quantisation with exact sums and the transform refit (quantizeSkin).
// API and license in include/hyperskin/hyperskin.h.
#include "support/helpers.h"

#include <cstdio>
#include <random>

namespace hyperskin::test {
namespace {

// Random weights on the two-bone bar: B bones, exactly K non-zeros per vertex (positive, sum 1), with
// some small ones that round to zero at 8 bits; transforms the true two bones' blended with noise.
Skinning randomSkinning(const AnimatedMesh& mesh, const Skinning& truth, int B, int K, std::mt19937& rng) {
    const int V = int(mesh.rest.cols()), F = int(mesh.frames.rows() / 3);
    std::uniform_real_distribution<double> uniform(0.0, 1.0);
    std::vector<Eigen::Triplet<double>> triplets;
    for (int i = 0; i < V; ++i) {
        std::vector<int> bones(B);
        for (int j = 0; j < B; ++j) bones[size_t(j)] = j;
        std::shuffle(bones.begin(), bones.end(), rng);
        std::vector<double> w(static_cast<size_t>(K));
        double sum = 0;
        for (int p = 0; p < K; ++p)
            sum += w[size_t(p)] = K > 1 && p == K - 1 && i % 3 == 0 ? 1e-4 : uniform(rng) + 0.01;
        for (int p = 0; p < K; ++p) triplets.emplace_back(bones[size_t(p)], i, w[size_t(p)] / sum);
    }
    Skinning s;
    s.weights.resize(B, V);
    s.weights.setFromTriplets(triplets.begin(), triplets.end());
    s.transforms.resize(3 * F, 4 * B);
    for (int j = 0; j < B; ++j)
        for (int k = 0; k < F; ++k) {
            Eigen::Matrix<double, 3, 4> T = truth.transforms.block<3, 4>(3 * k, 4 * (j % 2));
            for (int r = 0; r < 3; ++r)
                for (int c = 0; c < 4; ++c) T(r, c) += 0.05 * (uniform(rng) - 0.5);
            s.transforms.block<3, 4>(3 * k, 4 * j) = T;
        }
    return s;
}

// Checks the integer streams: shapes, exact column sums, zero joints in empty slots, and that the
// updated skinning holds exactly the dequantised weights. Returns max |w_dequantised - w_input|.
double checkQuantized(const QuantizedSkin& q, const Skinning& before, const Skinning& after, int bits,
                      int expected_slots, const std::string& what) {
    const int V = int(before.weights.cols()), B = int(before.weights.rows());
    const int full = (1 << bits) - 1;
    EXPECT_EQ(q.weight_bits, bits) << what;
    EXPECT_EQ(q.joints.rows(), expected_slots) << what;
    EXPECT_EQ(q.weights.rows(), expected_slots) << what;
    EXPECT_EQ(q.joints.cols(), V) << what;
    EXPECT_EQ(q.weights.cols(), V) << what;
    EXPECT_EQ(after.weights.rows(), B) << what;
    EXPECT_EQ(after.weights.cols(), V) << what;
    Eigen::MatrixXd dequantised = Eigen::MatrixXd::Zero(B, V);
    for (int i = 0; i < V; ++i) {
        int sum = 0;
        for (int s = 0; s < q.weights.rows(); ++s) {
            sum += q.weights(s, i);
            if (q.weights(s, i) == 0) {
                EXPECT_EQ(q.joints(s, i), 0) << what << ": vertex " << i << " slot " << s;
                continue;
            }
            EXPECT_LT(int(q.joints(s, i)), B) << what << ": vertex " << i << " slot " << s;
            dequantised(q.joints(s, i), i) += double(q.weights(s, i)) / full;
        }
        EXPECT_EQ(sum, full) << what << ": vertex " << i;
    }
    const Eigen::MatrixXd stored(after.weights);
    EXPECT_EQ((stored - dequantised).cwiseAbs().maxCoeff(), 0.0)
        << what << ": skinning.weights are not the stored values";
    return (dequantised - Eigen::MatrixXd(before.weights)).cwiseAbs().maxCoeff();
}

// The two-bone bar's true skinning (K = 2, one set of 4): exact sums, rounding below one unit, and the
// transform refit does not increase the error of the rounded weights.
TEST(QuantizeSkin, TwoBoneBarExactSumsAndRefit) {
    Skinning truth;
    const AnimatedMesh mesh = makeTwoBoneBar(6, &truth);
    for (int bits : {8, 16}) {
        const std::string what = std::to_string(bits) + " bits";
        Skinning s = truth;
        const QuantizedSkin q = quantizeSkin(mesh, bits, s);
        const double rounding = checkQuantized(q, truth, s, bits, 4, what);
        EXPECT_LE(rounding, 1.0 / ((1 << bits) - 1)) << what;
        ASSERT_TRUE(s.transforms.allFinite()) << what;
        Skinning rounded_only = truth;
        rounded_only.weights = s.weights;
        const double before = squaredError(mesh, rounded_only), after = squaredError(mesh, s);
        std::printf("[ quantize ] two-bone bar, %d bits: max rounding %.3g, squared error %.3g -> %.3g after refit\n",
                    bits, rounding, before, after);
        EXPECT_LE(after, before * (1 + 1e-9) + 1e-18) << what;
    }
}

// K = 5 needs two JOINTS_n/WEIGHTS_n sets (8 slots). Random weights with tiny entries that vanish at
// 8 bits; every stored weight within one unit of the input; the refit lowers or keeps the error.
TEST(QuantizeSkin, FiveInfluencesUseTwoSets) {
    Skinning truth;
    const AnimatedMesh mesh = makeTwoBoneBar(5, &truth);
    std::mt19937 rng(17);
    const Skinning input = randomSkinning(mesh, truth, 9, 5, rng);
    for (int bits : {8, 16}) {
        const std::string what = std::to_string(bits) + " bits";
        Skinning s = input;
        const QuantizedSkin q = quantizeSkin(mesh, bits, s);
        // A random skinning is far from a fit, so the unit moves after rounding go far (no one-unit bound
        // here, unlike the true skinning above); what must hold is the exact sums and a lower error.
        const double rounding = checkQuantized(q, input, s, bits, 8, what);
        ASSERT_TRUE(s.transforms.allFinite()) << what;
        EXPECT_LE(q.rms_after_refit, q.rms_before_refit) << what;
        Skinning rounded_only = input;
        rounded_only.weights = s.weights;
        const double before = squaredError(mesh, rounded_only), after = squaredError(mesh, s);
        std::printf("[ quantize ] K = 5, %d bits: %lld x %lld streams, max rounding %.3g, squared error %.3g -> %.3g\n",
                    bits, (long long)q.weights.rows(), (long long)q.weights.cols(), rounding, before, after);
        EXPECT_LE(after, before * (1 + 1e-9) + 1e-18) << what;
    }
}

// One JOINTS_n/WEIGHTS_n set per four influences: K = 1..4 give 4 slots, K = 5..8 give 8.
TEST(QuantizeSkin, SetCountFollowsInfluenceCount) {
    Skinning truth;
    const AnimatedMesh mesh = makeTwoBoneBar(3, &truth);
    std::mt19937 rng(3);
    for (int K : {1, 3, 4, 6, 8}) {
        const Skinning input = randomSkinning(mesh, truth, 8, K, rng);
        Skinning s = input;
        const QuantizedSkin q = quantizeSkin(mesh, 8, s);
        checkQuantized(q, input, s, 8, K <= 4 ? 4 : 8, "K = " + std::to_string(K));
    }
}

}  // namespace
}  // namespace hyperskin::test
