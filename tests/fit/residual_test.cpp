// hyperskin tests: src/fit/residual.cpp: residual morph targets for what the bones miss, key corrections.
// API and license in include/hyperskin/hyperskin.h.
#include <hyperskin/stages.h>
#include "support/helpers.h"

#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <cmath>

namespace hyperskin::test {
namespace {

// The bones and weights of a skinning, without its targets.
Skinning bonesOf(const Skinning& truth) {
    Skinning skinning;
    skinning.weights = truth.weights;
    skinning.transforms = truth.transforms;
    return skinning;
}

// The two-bone bar (exact LBS of its truth) plus two rest-space displacement fields, a bulge and a twist, that
// the skin carries with weights that vary per frame independently of the bend: frame k shows
// skin(rest + a_k bulge + b_k twist). Two targets reproduce it exactly; one leaves the smaller field.
struct BulgeCase {
    AnimatedMesh mesh;
    Skinning truth;
    static constexpr int F = 12;
    BulgeCase() {
        mesh = makeTwoBoneBar(F, &truth);
        const int V = int(mesh.rest.cols());
        truth.targets = Eigen::MatrixXf::Zero(6, V);
        for (int i = 0; i < V; ++i) {
            const Eigen::Vector3f p = mesh.rest.col(i);
            truth.targets.block<3, 1>(0, i) = 0.05f * std::exp(-4 * p.x() * p.x()) * Eigen::Vector3f(0, p.y(), p.z());
            truth.targets.block<3, 1>(3, i) = 0.02f * p.x() * Eigen::Vector3f(0, -p.z(), p.y());
        }
        truth.target_weights.resize(F, 2);
        for (int k = 0; k < F; ++k) truth.target_weights.row(k) << std::sin(0.7 * k), 0.5 * std::cos(1.3 * k);
        mesh.frames = skinVertices(mesh, truth).cast<float>();
    }
    double rms(const Skinning& skinning) const {
        const Eigen::MatrixXd e = skinVertices(mesh, skinning) - mesh.frames.cast<double>();
        return std::sqrt(e.squaredNorm() / double(e.size() / 3));
    }
    Skinning bones() const { return bonesOf(truth); }
};

TEST(ResidualTargets, TwoTargetsReproduceTwoFields) {
    const BulgeCase c;
    Skinning skinning = c.bones();
    const double skin_only = c.rms(skinning);
    ASSERT_GT(skin_only, 1e-3 * diagonal(c.mesh));  // the fields are there to mend
    fitResidualTargets(c.mesh, 2, TargetGrid{}, skinning);
    ASSERT_EQ(skinning.target_weights.rows(), BulgeCase::F);
    // The truth's weights change sign: two targets with weights in [0, 1] and an offset target at weight 1.
    const Eigen::Index R = skinning.target_weights.cols();
    ASSERT_EQ(R, 3);
    ASSERT_EQ(skinning.targets.rows(), 3 * R);
    EXPECT_LT(c.rms(skinning), 1e-6 * diagonal(c.mesh));
    EXPECT_GE(skinning.target_weights.minCoeff(), 0.0);
    EXPECT_LE(skinning.target_weights.maxCoeff(), 1.0);
    EXPECT_TRUE((skinning.target_weights.col(R - 1).array() == 1.0).all());
    // The bones and weights are left as they were.
    EXPECT_EQ((skinning.transforms - c.truth.transforms).cwiseAbs().maxCoeff(), 0.0);
}

TEST(ResidualTargets, OneTargetMendsTheLargerField) {
    const BulgeCase c;
    Skinning skinning = c.bones();
    const double skin_only = c.rms(skinning);
    fitResidualTargets(c.mesh, 1, TargetGrid{}, skinning);
    ASSERT_GE(skinning.target_weights.cols(), 1);
    ASSERT_LE(skinning.target_weights.cols(), 2);  // with the offset target
    const double one = c.rms(skinning);
    EXPECT_LT(one, 0.8 * skin_only);
    EXPECT_GT(one, 1e-4 * diagonal(c.mesh));  // the twist is left
}

TEST(ResidualTargets, StoredOnTheStepWithWeightsRefitted) {
    const BulgeCase c;
    Skinning skinning = c.bones();
    const double step = std::ldexp(1.0, -12);
    fitResidualTargets(c.mesh, 2, TargetGrid{Eigen::Matrix3d::Identity(), step}, skinning);
    ASSERT_GE(skinning.target_weights.cols(), 2);
    EXPECT_GE(skinning.target_weights.minCoeff(), 0.0);
    EXPECT_LE(skinning.target_weights.maxCoeff(), 1.0);
    for (Eigen::Index e = 0; e < skinning.targets.size(); ++e) {
        const double steps = double(skinning.targets(e)) / step;
        ASSERT_EQ(steps, std::round(steps)) << "entry " << e;
    }
    // The rounding costs at most about its own size.
    EXPECT_LT(c.rms(skinning), step);
}

TEST(ResidualTargets, StoredOnTheGridOfThePrimitivesUnits) {
    // The file stores to_world^-1 t (a primitive turned and scaled, or a quantized POSITION's units): the targets
    // lie on its grid there, not on a world-axis one.
    const BulgeCase c;
    Skinning skinning = c.bones();
    TargetGrid grid;
    grid.to_world = 3e-4 * Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
    grid.step = 1.0;
    fitResidualTargets(c.mesh, 2, grid, skinning);
    ASSERT_GE(skinning.target_weights.cols(), 2);
    const Eigen::Matrix3d to_stored = grid.to_world.inverse();
    for (Eigen::Index i = 0; i < skinning.targets.cols(); ++i)
        for (Eigen::Index r = 0; r < skinning.target_weights.cols(); ++r) {
            const Eigen::Vector3d stored = to_stored * skinning.targets.block<3, 1>(3 * r, i).cast<double>();
            for (int a = 0; a < 3; ++a) ASSERT_NEAR(stored(a), std::round(stored(a)), 1e-3) << "vertex " << i;
        }
    EXPECT_LT(c.rms(skinning), 3e-4);
}

TEST(ResidualTargets, RoundingsOffsetEachOther) {
    // On a coarse grid the rounding of one target is partly made up by the others (and the offset target), so the
    // error is below that of the same float targets rounded each to the nearest step (0.92 of it here, with three
    // targets; rounding each to nearest in the fit gives 0.99).
    const BulgeCase c;
    const double step = std::ldexp(1.0, -9);
    Skinning nearest = c.bones();
    fitResidualTargets(c.mesh, 2, TargetGrid{}, nearest);
    for (Eigen::Index e = 0; e < nearest.targets.size(); ++e)
        nearest.targets(e) = float(std::round(double(nearest.targets(e)) / step) * step);
    Skinning fed_back = c.bones();
    fitResidualTargets(c.mesh, 2, TargetGrid{Eigen::Matrix3d::Identity(), step}, fed_back);
    ASSERT_EQ(fed_back.target_weights.cols(), nearest.target_weights.cols());
    EXPECT_LT(c.rms(fed_back), 0.95 * c.rms(nearest));
}

TEST(ResidualTargets, NoneWhereTheyWouldNotHelp) {
    // Exact LBS: nothing to mend, and targets rounded to a coarse step would only add error.
    Skinning truth;
    const AnimatedMesh mesh = makeTwoBoneBar(8, &truth);
    Skinning skinning = bonesOf(truth);
    fitResidualTargets(mesh, 3, TargetGrid{Eigen::Matrix3d::Identity(), 0.01}, skinning);
    EXPECT_EQ(skinning.targets.size(), 0);
    EXPECT_EQ(skinning.target_weights.size(), 0);
    // Count 0 clears what was there.
    const BulgeCase c;
    Skinning with = c.bones();
    fitResidualTargets(c.mesh, 2, TargetGrid{}, with);
    ASSERT_GT(with.targets.size(), 0);
    fitResidualTargets(c.mesh, 0, TargetGrid{}, with);
    EXPECT_EQ(with.targets.size(), 0);
}

TEST(ResidualTargets, FittedToTheGivenFramesOnly) {
    // The last frame shows a third field besides the two; with it left out of target_frames the two targets still
    // reproduce every other frame, and the last one gets weights of its own.
    BulgeCase c;
    const int V = int(c.mesh.rest.cols()), last = BulgeCase::F - 1;
    for (int i = 0; i < V; ++i) c.mesh.frames(3 * last + 1, i) += 0.03f * std::sin(9.0f * c.mesh.rest(0, i));
    Skinning skinning = c.bones();
    std::vector<bool> frames(size_t(BulgeCase::F), true);
    frames[size_t(last)] = false;
    fitResidualTargets(c.mesh, 2, TargetGrid{}, skinning, frames);
    ASSERT_EQ(skinning.target_weights.rows(), BulgeCase::F);
    ASSERT_GE(skinning.target_weights.cols(), 2);
    const Eigen::MatrixXd e = skinVertices(c.mesh, skinning) - c.mesh.frames.cast<double>();
    EXPECT_LT(std::sqrt(e.topRows(3 * last).squaredNorm() / double(V * last)), 1e-6 * diagonal(c.mesh));
    // With every frame, the two targets share the third field and miss the others.
    Skinning all = c.bones();
    fitResidualTargets(c.mesh, 2, TargetGrid{}, all);
    const Eigen::MatrixXd f = skinVertices(c.mesh, all) - c.mesh.frames.cast<double>();
    EXPECT_GT(std::sqrt(f.topRows(3 * last).squaredNorm() / double(V * last)), 1e-5 * diagonal(c.mesh));
}

// fit(skinning) on the bones of c with 1 and with 2 threads: the same targets and weights, bit for bit.
template <typename Fit>
void expectSameAtOneAndTwoThreads(const BulgeCase& c, Fit fit) {
    Skinning one = c.bones(), two = c.bones();
    const int threads = omp_get_max_threads();
    omp_set_num_threads(1);
    fit(one);
    omp_set_num_threads(2);
    fit(two);
    omp_set_num_threads(threads);
    ASSERT_GT(one.targets.size(), 0);
    EXPECT_TRUE(one.targets == two.targets);
    EXPECT_TRUE(one.target_weights == two.target_weights);
}

TEST(ResidualTargets, SameAtAnyThreadCount) {
    const BulgeCase c;
    expectSameAtOneAndTwoThreads(c, [&](Skinning& s) { fitResidualTargets(c.mesh, 2, TargetGrid{}, s); });
    // And on a grid (the roundings offset per vertex).
    const TargetGrid grid{Eigen::Matrix3d::Identity(), std::ldexp(1.0, -10)};
    expectSameAtOneAndTwoThreads(c, [&](Skinning& s) { fitResidualTargets(c.mesh, 2, grid, s); });
}

// Largest vertex distance of the skin (with its targets) to the frames, over the frames where `at` is true (empty:
// every frame).
double largestError(const AnimatedMesh& mesh, const Skinning& skinning, const std::vector<bool>& at = {}) {
    const Eigen::MatrixXd e = skinVertices(mesh, skinning) - mesh.frames.cast<double>();
    double largest = 0;
    for (Eigen::Index k = 0; k < e.rows() / 3; ++k)
        if (at.empty() || at[size_t(k)]) largest = std::max(largest, e.middleRows(3 * k, 3).colwise().norm().maxCoeff());
    return largest;
}

TEST(KeyCorrections, BoundTheLargestErrorAtEveryKey) {
    const BulgeCase c;
    Skinning skinning = c.bones();
    const double D = diagonal(c.mesh), tolerance = 1e-3;
    ASSERT_GT(largestError(c.mesh, skinning), 4 * tolerance * D);  // the fields are there to mend
    const Skinning before = skinning;
    Eigen::VectorXd uncorrected;
    const int64_t corrected = addKeyCorrections(c.mesh, tolerance, TargetGrid{}, skinning, &uncorrected);
    EXPECT_LE(largestError(c.mesh, skinning), tolerance * D * (1 + 1e-6));
    // Per key, the largest error before the corrections, as the key rounds judge the skin.
    ASSERT_EQ(uncorrected.size(), BulgeCase::F);
    for (int k = 0; k < BulgeCase::F; ++k) {
        std::vector<bool> at(size_t(BulgeCase::F), false);
        at[size_t(k)] = true;
        EXPECT_NEAR(uncorrected(k), largestError(c.mesh, before, at), 1e-12 * D) << "key " << k;
    }
    // One target per key that needed one, at weight 1 there and 0 at every other key; only the vertices that were
    // farther than the tolerance move.
    const Eigen::Index C = skinning.target_weights.cols();
    ASSERT_GT(C, 0);
    ASSERT_LE(C, BulgeCase::F);
    ASSERT_EQ(skinning.targets.rows(), 3 * C);
    EXPECT_EQ(((skinning.target_weights.array() != 0) && (skinning.target_weights.array() != 1)).count(), 0);
    EXPECT_TRUE((skinning.target_weights.colwise().sum().array() == 1).all());
    Eigen::Index moved = 0;
    for (Eigen::Index r = 0; r < C; ++r)
        for (Eigen::Index i = 0; i < skinning.targets.cols(); ++i) moved += !skinning.targets.block<3, 1>(3 * r, i).isZero(0);
    EXPECT_EQ(moved, corrected);
    EXPECT_LT(moved, C * skinning.targets.cols());  // sparse: some vertices were near enough already
    // The bones are left as they were.
    EXPECT_EQ((skinning.transforms - c.truth.transforms).cwiseAbs().maxCoeff(), 0.0);
}

TEST(KeyCorrections, AfterTheResidualTargetsWhichStay) {
    const BulgeCase c;
    Skinning skinning = c.bones();
    fitResidualTargets(c.mesh, 1, TargetGrid{}, skinning);  // leaves the twist
    const Skinning targets_only = skinning;
    const Eigen::Index R = targets_only.target_weights.cols();
    const double D = diagonal(c.mesh), tolerance = 2e-4;
    ASSERT_GT(largestError(c.mesh, skinning), 2 * tolerance * D);
    addKeyCorrections(c.mesh, tolerance, TargetGrid{}, skinning);
    ASSERT_GT(skinning.target_weights.cols(), R);
    EXPECT_TRUE(skinning.targets.topRows(3 * R) == targets_only.targets);
    EXPECT_TRUE(skinning.target_weights.leftCols(R) == targets_only.target_weights);
    EXPECT_LE(largestError(c.mesh, skinning), tolerance * D * (1 + 1e-6));
}

TEST(KeyCorrections, OnTheGridWithinItsRounding) {
    // Stored on a coarse grid the corrections leave at most the rounding of one step per coordinate (the bones are
    // rigid here, so M does not scale it), and each is a whole number of steps.
    const BulgeCase c;
    Skinning skinning = c.bones();
    const double D = diagonal(c.mesh), tolerance = 1e-3, step = std::ldexp(1.0, -11);
    addKeyCorrections(c.mesh, tolerance, TargetGrid{Eigen::Matrix3d::Identity(), step}, skinning);
    ASSERT_GT(skinning.targets.size(), 0);
    EXPECT_LE(largestError(c.mesh, skinning), std::max(tolerance * D, std::sqrt(3.0) / 2 * step) * (1 + 1e-6));
    for (Eigen::Index e = 0; e < skinning.targets.size(); ++e) {
        const double units = double(skinning.targets(e)) / step;
        EXPECT_EQ(units, std::round(units)) << e;
    }
}

// Vertex i's blended 3x3 part at frame k.
Eigen::Matrix3d blended(const Skinning& skinning, int k, Eigen::Index i) {
    Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
    for (Eigen::SparseMatrix<double>::InnerIterator it(skinning.weights, i); it; ++it)
        M += it.value() * skinning.transforms.block<3, 3>(3 * k, 4 * it.row());
    return M;
}

TEST(KeyCorrections, SpikesMidwayStayWithinEightTimesTheErrorAndSixtyFourTimesTheBound) {
    // At frame 0 every bone flattens y to a millionth, at frame 1 not: what frame 0 shows off the plane would take
    // rest-space displacements of a million times the error, which frame 1's bones turn into a spike midway. What a
    // correction shows there beyond the blend of its error, (M_1 - M_0) c / 4, stays within 8 times its error and
    // 64 times the bound (and the correction is not left out: it goes to that limit); the other frames are bounded
    // as usual.
    // With a bound of 0.1 % of D the errors are beyond 8 times it, with 1 % some are not: both limits are reached.
    Eigen::Index limited = 0, by_error = 0;  // near the limit; of them, where it is 8 times the error
    for (const double tolerance : {1e-3, 1e-2}) {
        BulgeCase c;
        Skinning skinning = c.bones();
        for (Eigen::Index j = 0; j < skinning.transforms.cols() / 4; ++j)
            skinning.transforms.block<3, 1>(0, 4 * j + 1) *= 1e-6;
        const Eigen::MatrixXd before = skinVertices(c.mesh, skinning) - c.mesh.frames.cast<double>();
        const double D = diagonal(c.mesh);
        addKeyCorrections(c.mesh, tolerance, TargetGrid{}, skinning);
        ASSERT_GT(skinning.target_weights.cols(), 0);
        ASSERT_EQ(skinning.target_weights(0, 0), 1.0);  // the first target is frame 0's
        for (Eigen::Index i = 0; i < skinning.targets.cols(); ++i) {
            const Eigen::Vector3d correction = skinning.targets.block<3, 1>(0, i).cast<double>();
            const double error = before.block<3, 1>(0, i).norm(), limit = std::min(8 * error, 64 * tolerance * D);
            const double excess = ((blended(skinning, 1, i) - blended(skinning, 0, i)) * correction).norm() / 4;
            EXPECT_LE(excess, limit * (1 + 1e-5)) << "vertex " << i << ", bound " << tolerance;
            limited += excess > limit / 2;
            by_error += excess > limit / 2 && 8 * error < 64 * tolerance * D;
        }
        std::vector<bool> later(size_t(BulgeCase::F), true);
        later[0] = false;
        EXPECT_LE(largestError(c.mesh, skinning, later), tolerance * D * (1 + 1e-6));
    }
    EXPECT_GT(by_error, 0);
    EXPECT_GT(limited, by_error);  // and some at 64 times the bound
}

// The spike case above with frame 0 in a clip of its own, or every clip STEP: engines blend no key with frame 0,
// so its corrections are exact (within the bound), not limited by what frame 1's bones would show midway.
TEST(KeyCorrections, NoNeighbourAcrossClipsOrInStepClips) {
    for (const bool step : {false, true}) {
        BulgeCase c;
        c.mesh.clips = step ? std::vector<ClipRange>{{0, "step", 0, BulgeCase::F, true}}
                            : std::vector<ClipRange>{{0, "first", 0, 1, false}, {1, "rest", 1, BulgeCase::F - 1, false}};
        Skinning skinning = c.bones();
        for (Eigen::Index j = 0; j < skinning.transforms.cols() / 4; ++j)
            skinning.transforms.block<3, 1>(0, 4 * j + 1) *= 1e-4;
        const double D = diagonal(c.mesh), tolerance = 1e-3;
        std::vector<bool> first(size_t(BulgeCase::F), false);
        first[0] = true;
        ASSERT_GT(largestError(c.mesh, skinning, first), 4 * tolerance * D);
        addKeyCorrections(c.mesh, tolerance, TargetGrid{}, skinning);
        EXPECT_LE(largestError(c.mesh, skinning), tolerance * D * (1 + 1e-6)) << (step ? "STEP" : "two clips");
    }
    // In one LINEAR clip, frame 1 is its neighbour and some of frame 0's corrections are limited.
    BulgeCase c;
    Skinning skinning = c.bones();
    for (Eigen::Index j = 0; j < skinning.transforms.cols() / 4; ++j) skinning.transforms.block<3, 1>(0, 4 * j + 1) *= 1e-4;
    addKeyCorrections(c.mesh, 1e-3, TargetGrid{}, skinning);
    EXPECT_GT(largestError(c.mesh, skinning), 1e-3 * diagonal(c.mesh) * 1.01);
}

TEST(KeyCorrections, ExactWhereEveryKeyCollapsesTheVertexAlike) {
    // Every bone flattens y to 1e-4 at every frame: the corrections are up to 1e4 times their errors, but the
    // neighbouring keys' bones flatten them alike, so nothing spikes midway and every key is within the bound.
    BulgeCase c;
    Skinning skinning = c.bones();
    for (int k = 0; k < BulgeCase::F; ++k)
        for (Eigen::Index j = 0; j < skinning.transforms.cols() / 4; ++j)
            skinning.transforms.block<3, 1>(3 * k, 4 * j + 1) *= 1e-4;
    const double D = diagonal(c.mesh), tolerance = 1e-3;
    ASSERT_GT(largestError(c.mesh, skinning), 4 * tolerance * D);
    addKeyCorrections(c.mesh, tolerance, TargetGrid{}, skinning);
    EXPECT_LE(largestError(c.mesh, skinning), tolerance * D * (1 + 1e-6));
    EXPECT_GT(skinning.targets.cwiseAbs().maxCoeff(), 10 * D);
}

// The spike case (every bone flattens y to 1e-4 at frame 0, not at frame 1, one LINEAR clip): corrections through the
// bones cannot reach the bound at frame 0 without a spike midway, so addKeyCorrections holds those vertices back.
struct CollapseCase {
    BulgeCase c;
    Skinning skinning = c.bones();
    QuantizedSkin quantized;
    CollapseCase() {
        for (Eigen::Index j = 0; j < skinning.transforms.cols() / 4; ++j)
            skinning.transforms.block<3, 1>(0, 4 * j + 1) *= 1e-4;
        // The stored streams of these weights: joints by weight, in units of 255 (the bar's weights are multiples).
        const Eigen::Index V = skinning.weights.cols();
        quantized.joints.setZero(4, V);
        quantized.weights.setZero(4, V);
        for (Eigen::Index i = 0; i < V; ++i) {
            int slot = 0;
            for (Eigen::SparseMatrix<double>::InnerIterator it(skinning.weights, i); it; ++it, ++slot) {
                quantized.joints(slot, i) = uint16_t(it.row());
                quantized.weights(slot, i) = uint16_t(std::lround(255 * it.value()));
            }
        }
    }
};

TEST(KeyCorrectionFallback, HeldBackWhereTheBonesCannotCarryACorrection) {
    CollapseCase f;
    const double D = diagonal(f.c.mesh), tolerance = 1e-3;
    std::vector<int> held_back;
    addKeyCorrections(f.c.mesh, tolerance, TargetGrid{}, f.skinning, nullptr, &held_back);
    ASSERT_FALSE(held_back.empty());
    EXPECT_LT(held_back.size(), size_t(f.c.mesh.rest.cols()));
    EXPECT_TRUE(std::is_sorted(held_back.begin(), held_back.end()));
    // Each is beyond the bound at frame 0 with its correction; every vertex within it at every frame is not held.
    const Eigen::MatrixXd e = skinVertices(f.c.mesh, f.skinning) - f.c.mesh.frames.cast<double>();
    for (int i : held_back) EXPECT_GT((e.block<3, 1>(0, i).norm()), tolerance * D) << "vertex " << i;
    for (Eigen::Index i = 0; i < e.cols(); ++i) {
        if (std::binary_search(held_back.begin(), held_back.end(), int(i))) continue;
        for (int k = 0; k < BulgeCase::F; ++k)
            EXPECT_LE((e.block<3, 1>(3 * k, i).norm()), tolerance * D * (1 + 1e-6)) << "vertex " << i << " frame " << k;
    }
}

TEST(KeyCorrectionFallback, IdentityBoneReachesTheBoundWithoutASpike) {
    CollapseCase f;
    const Eigen::Index V = f.c.mesh.rest.cols(), B = f.skinning.weights.rows();
    const Skinning bones = f.skinning;
    const double D = diagonal(f.c.mesh), tolerance = 1e-3;
    TargetSettings settings;
    settings.max_vertex_error = tolerance;
    const TargetFit fit = fitTargets(f.c.mesh, TargetGrid{}, settings, {}, f.skinning, f.quantized);
    ASSERT_GT(fit.fallback_vertices, 0);
    EXPECT_LT(fit.fallback_vertices, V);
    EXPECT_EQ(fit.residual_targets, 0);
    EXPECT_EQ(fit.correction_targets, f.skinning.target_weights.cols());
    EXPECT_LE(largestError(f.c.mesh, f.skinning), tolerance * D * (1 + 1e-6));  // every key, frame 0 too
    // One bone more, at the identity at every frame; the others as they were.
    ASSERT_EQ(f.skinning.identity_bone, int(B));
    ASSERT_EQ(f.skinning.transforms.cols(), 4 * (B + 1));
    EXPECT_TRUE(f.skinning.transforms.leftCols(4 * B) == bones.transforms);
    for (int k = 0; k < BulgeCase::F; ++k)
        EXPECT_TRUE((f.skinning.transforms.block<3, 4>(3 * k, 4 * B).isIdentity(0))) << "frame " << k;
    // The fallback vertices weigh 1 on it, as stored too; the others keep their weights and streams.
    int at_identity = 0;
    for (Eigen::Index i = 0; i < V; ++i) {
        const bool moved = f.skinning.weights.coeff(B, i) == 1.0;
        at_identity += moved;
        if (moved) {
            EXPECT_EQ(f.skinning.weights.col(i).nonZeros(), 1) << i;
            EXPECT_EQ(f.quantized.joints(0, i), B) << i;
            EXPECT_EQ(f.quantized.weights(0, i), 255) << i;
            EXPECT_EQ(f.quantized.weights.col(i).sum(), 255) << i;
        } else {
            EXPECT_EQ((Eigen::VectorXd(f.skinning.weights.col(i).topRows(B)) - Eigen::VectorXd(bones.weights.col(i))).norm(), 0.0) << i;
        }
    }
    EXPECT_EQ(at_identity, fit.fallback_vertices);
    // Midway between frames 0 and 1 engines weight both keys' targets 1/2 and blend the bones (here the identity):
    // a fallback vertex shows the mean of its two frames within the bound, where a correction through the
    // collapsing bones would spike.
    for (Eigen::Index i = 0; i < V; ++i) {
        if (f.skinning.weights.coeff(B, i) != 1.0) continue;
        Eigen::Vector3d shown = f.c.mesh.rest.col(i).cast<double>();
        for (Eigen::Index r = 0; r < f.skinning.target_weights.cols(); ++r) {
            const double u = (f.skinning.target_weights(0, r) + f.skinning.target_weights(1, r)) / 2;
            shown += u * f.skinning.targets.block<3, 1>(3 * r, i).cast<double>();
        }
        const Eigen::Vector3d mean = (f.c.mesh.frames.block<3, 1>(0, i) + f.c.mesh.frames.block<3, 1>(3, i)).cast<double>() / 2;
        EXPECT_LE((shown - mean).norm(), tolerance * D * (1 + 1e-6)) << "vertex " << i;
    }
}

// Stored as BYTE / SHORT units (TargetGrid::small_types, --quantize-mesh): a few vertices at the identity bone, whose
// corrections are whole displacements (hundreds of units), would widen a key's target from BYTE to SHORT for every
// vertex it corrects; where that costs more than a target (many corrected vertices), they get a target of their own
// at that key. On a grid without small types one target per key holds both.
TEST(KeyCorrectionFallback, OwnTargetWhereTheyWouldWidenTheOthers) {
    for (const bool small_types : {true, false}) {
        SCOPED_TRACE(small_types ? "BYTE / SHORT units" : "fixed point");
        const BulgeCase c;
        Skinning skinning = c.bones();
        QuantizedSkin none;
        ASSERT_EQ(fallBackToIdentity({0, 1, 2}, skinning, none), 3);
        const int B = skinning.identity_bone;
        const double D = diagonal(c.mesh), tolerance = 1e-4;
        TargetGrid grid{Eigen::Matrix3d::Identity(), 1e-4 * D};
        grid.small_types = small_types;
        addKeyCorrections(c.mesh, tolerance, grid, skinning);
        int split_keys = 0;
        for (int k = 0; k < BulgeCase::F; ++k) {
            int at_key = 0, only_fallback = 0;
            double largest_skinned = 0;  // in units, of a target with no fallback vertex
            for (Eigen::Index r = 0; r < skinning.target_weights.cols(); ++r) {
                if (skinning.target_weights(k, r) != 1.0) continue;
                ++at_key;
                int fallback = 0, skinned = 0;
                double units = 0;
                for (Eigen::Index i = 0; i < skinning.targets.cols(); ++i) {
                    const Eigen::Vector3f t = skinning.targets.block<3, 1>(3 * r, i);
                    if (t.isZero(0)) continue;
                    ++(skinning.weights.coeff(B, i) == 1.0 ? fallback : skinned);
                    units = std::max(units, double(t.cwiseAbs().maxCoeff()) / grid.step);
                }
                only_fallback += fallback > 0 && skinned == 0;
                if (fallback == 0) largest_skinned = std::max(largest_skinned, units);
            }
            EXPECT_LE(at_key, small_types ? 2 : 1) << "key " << k;
            if (at_key == 2) {
                ++split_keys;
                EXPECT_EQ(only_fallback, 1) << "key " << k;
                EXPECT_LE(largest_skinned, 127.0) << "key " << k;  // BYTE
            }
        }
        EXPECT_EQ(split_keys > 0, small_types);
    }
}

// A grid too coarse for the bound leaves a vertex beyond it at the identity bone too: nothing falls back for it.
TEST(KeyCorrectionFallback, NotWhereTheGridLeavesTheVertexBeyondTheBoundAnyway) {
    CollapseCase f;
    const double D = diagonal(f.c.mesh), tolerance = 1e-3;
    const TargetGrid coarse{Eigen::Matrix3d::Identity(), 20 * tolerance * D};
    std::vector<int> held_back = {7};
    addKeyCorrections(f.c.mesh, tolerance, coarse, f.skinning, nullptr, &held_back);
    EXPECT_TRUE(held_back.empty());
    TargetSettings settings;
    settings.max_vertex_error = tolerance;
    CollapseCase g;
    EXPECT_EQ(fitTargets(g.c.mesh, coarse, settings, {}, g.skinning, g.quantized).fallback_vertices, 0);
    EXPECT_EQ(g.skinning.identity_bone, -1);
}

// A still pose (shown where no clip plays) that the bones at Skinning::still miss: one more target, weight 0 at every
// key and default weight 1 (target_defaults), places it within the bound; the keys' own corrections stay as they are.
TEST(KeyCorrections, StillPoseGetsATargetAtDefaultWeightOne) {
    BulgeCase c;
    Skinning skinning = c.bones();
    const double D = diagonal(c.mesh), tolerance = 1e-3;
    c.mesh.still = c.mesh.rest;  // the rest bulged by the first field: the skin at the identity misses it
    for (Eigen::Index i = 0; i < c.mesh.rest.cols(); ++i) c.mesh.still.col(i) += 4.0f * c.truth.targets.block<3, 1>(0, i);
    skinning.still = Eigen::MatrixXd(3, skinning.transforms.cols());
    for (Eigen::Index j = 0; j < skinning.transforms.cols() / 4; ++j)
        skinning.still.block<3, 4>(0, 4 * j) = Eigen::Matrix<double, 3, 4>::Identity();
    double before = 0;
    for (Eigen::Index i = 0; i < c.mesh.rest.cols(); ++i) before = std::max(before, double((c.mesh.still.col(i) - c.mesh.rest.col(i)).norm()));
    ASSERT_GT(before, 4 * tolerance * D);
    Skinning keys_only = c.bones();
    AnimatedMesh without_still = c.mesh;
    without_still.still.resize(3, 0);
    addKeyCorrections(without_still, tolerance, TargetGrid{}, keys_only);
    addKeyCorrections(c.mesh, tolerance, TargetGrid{}, skinning);
    const Eigen::Index R = skinning.target_weights.cols(), K = keys_only.target_weights.cols();
    ASSERT_EQ(R, K + 1);
    EXPECT_TRUE(skinning.targets.topRows(3 * K) == keys_only.targets);
    EXPECT_TRUE(skinning.target_weights.col(R - 1).isZero(0));
    ASSERT_EQ(skinning.target_defaults.size(), R);
    EXPECT_EQ(skinning.target_defaults(R - 1), 1.0);
    EXPECT_TRUE(skinning.target_defaults.head(K).isZero(0));
    EXPECT_LE(largestError(c.mesh, skinning), tolerance * D * (1 + 1e-6));  // the keys: the still target is off there
    double after = 0;  // the still pose: the identity bones, the last target at weight 1
    for (Eigen::Index i = 0; i < c.mesh.rest.cols(); ++i) {
        const Eigen::Vector3f shown = c.mesh.rest.col(i) + skinning.targets.block<3, 1>(3 * (R - 1), i);
        after = std::max(after, double((c.mesh.still.col(i) - shown).norm()));
    }
    EXPECT_LE(after, tolerance * D * (1 + 1e-6));
    // The residual targets' fit starts over without defaults.
    fitResidualTargets(c.mesh, 1, TargetGrid{}, skinning);
    EXPECT_EQ(skinning.target_defaults.size(), 0);
}

TEST(KeyCorrections, NoneWithinTheTolerance) {
    Skinning truth;
    const AnimatedMesh mesh = makeTwoBoneBar(8, &truth);
    Skinning skinning = bonesOf(truth);
    EXPECT_EQ(addKeyCorrections(mesh, 1e-6, TargetGrid{}, skinning), 0);
    EXPECT_EQ(skinning.targets.size(), 0);
    EXPECT_EQ(skinning.target_weights.size(), 0);
}

TEST(KeyCorrections, SameAtAnyThreadCount) {
    const BulgeCase c;
    const TargetGrid grid{Eigen::Matrix3d::Identity(), std::ldexp(1.0, -12)};
    expectSameAtOneAndTwoThreads(c, [&](Skinning& s) { addKeyCorrections(c.mesh, 1e-4, grid, s); });
}

}  // namespace
}  // namespace hyperskin::test
