// hyperskin tests: the whole solve (solveSkinning, skinVertices) on rigs with known answers.
// API and license in include/hyperskin/hyperskin.h.
#include "support/helpers.h"

#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>

namespace hyperskin::test {
namespace {

// The documented invariants of Skinning: shapes, <= K non-zeros per column, all > 0, sum 1, finite.
void expectValidSkinning(const Skinning& s, int B, int V, int F, int K) {
    ASSERT_EQ(s.weights.rows(), B);
    ASSERT_EQ(s.weights.cols(), V);
    ASSERT_EQ(s.transforms.rows(), 3 * F);
    ASSERT_EQ(s.transforms.cols(), 4 * B);
    ASSERT_TRUE(s.transforms.allFinite());
    for (int i = 0; i < V; ++i) {
        int nonzero = 0;
        double sum = 0;
        for (Eigen::SparseMatrix<double>::InnerIterator it(s.weights, i); it; ++it) {
            ASSERT_TRUE(std::isfinite(it.value())) << "vertex " << i;
            ASSERT_GE(it.value(), 0.0) << "vertex " << i;
            nonzero += it.value() != 0;
            sum += it.value();
        }
        ASSERT_LE(nonzero, K) << "vertex " << i;
        ASSERT_NEAR(sum, 1.0, 1e-9) << "vertex " << i;
    }
}

double secondsSince(std::chrono::steady_clock::time_point start) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// ---------------------------------------------------------------------------------------------
// Synthetic rigs
// ---------------------------------------------------------------------------------------------

// Exact LBS with two bones and at most two influences: reproduced to round-off. Measured 2.7e-8 D; bound
// 1e-5 D.
TEST(SolveSkinning, TwoBoneBarReproducesFrames) {
    const int F = 8;
    const AnimatedMesh mesh = makeTwoBoneBar(F, nullptr);
    SolveSettings settings;
    settings.bones = 2;
    settings.influences = 2;
    Skinning s;
    SolveTimings timings;
    std::vector<std::string> warnings;
    const Status st = solveSkinning(mesh, settings, s, &timings, &warnings);
    ASSERT_TRUE(st.ok) << st.message;
    expectValidSkinning(s, 2, int(mesh.rest.cols()), F, 2);
    const double error = maxVertexError(mesh, s) / diagonal(mesh);
    std::printf("[ solve    ] two-bone bar, B = 2, K = 2: max error %.3g D\n", error);
    RecordProperty("max_error_D", std::to_string(error));
    EXPECT_LE(error, 1e-5);
    EXPECT_GE(timings.vertex, 0.0);
    EXPECT_GE(timings.flat, 0.0);
    EXPECT_GE(timings.simplex, 0.0);
    EXPECT_GE(timings.refit, 0.0);
}

// The sparse path (K < B): three bones asked, two influences, still exact LBS of two bones. Measured
// 2.3e-5 D (8.6e-7 D with a later refit); bound 1e-4 D.
TEST(SolveSkinning, MoreBonesThanNeededStillReproduce) {
    const int F = 6;
    const AnimatedMesh mesh = makeTwoBoneBar(F, nullptr);
    SolveSettings settings;
    settings.bones = 3;
    settings.influences = 2;
    Skinning s;
    std::vector<std::string> warnings;
    ASSERT_TRUE(solveSkinning(mesh, settings, s, nullptr, &warnings).ok);
    expectValidSkinning(s, 3, int(mesh.rest.cols()), F, 2);
    const double error = maxVertexError(mesh, s) / diagonal(mesh);
    std::printf("[ solve    ] two-bone bar, B = 3, K = 2: max error %.3g D\n", error);
    EXPECT_LE(error, 1e-4);
}

// Same input and settings give bit-identical transforms and weights with 1 and 2 threads.
TEST(SolveSkinning, DeterministicAcrossThreadCounts) {
    const AnimatedMesh mesh = makeTwoBoneBar(5, nullptr, 41, 12);
    Skinning runs[2];
    for (int t = 0; t < 2; ++t) {
        SolveSettings settings;
        settings.bones = 4;
        settings.influences = 2;
        settings.threads = t + 1;
        std::vector<std::string> warnings;
        ASSERT_TRUE(solveSkinning(mesh, settings, runs[t], nullptr, &warnings).ok);
    }
    ASSERT_EQ(runs[0].transforms.rows(), runs[1].transforms.rows());
    ASSERT_EQ(runs[0].transforms.cols(), runs[1].transforms.cols());
    EXPECT_EQ(std::memcmp(runs[0].transforms.data(), runs[1].transforms.data(),
                          sizeof(double) * size_t(runs[0].transforms.size())),
              0)
        << "transforms differ: max " << (runs[0].transforms - runs[1].transforms).cwiseAbs().maxCoeff();
    const Eigen::MatrixXd w0(runs[0].weights), w1(runs[1].weights);
    ASSERT_EQ(w0.rows(), w1.rows());
    ASSERT_EQ(w0.cols(), w1.cols());
    EXPECT_EQ(std::memcmp(w0.data(), w1.data(), sizeof(double) * size_t(w0.size())), 0)
        << "weights differ: max " << (w0 - w1).cwiseAbs().maxCoeff();
}

// One frame: a valid skinning of the right shapes that reproduces it. Measured 2.7e-8 D; bound 1e-5 D.
// Frames far beyond the mesh's own scale (finite in float, but their squares overflow the float stages) and a
// rest pose too small for float are refused with a message, not solved into NaN (which crashed the quantizer).
TEST(SolveSkinning, AbsurdScalesAreRefused) {
    SolveSettings settings;
    settings.bones = 2;
    settings.influences = 2;
    Skinning skinning;
    AnimatedMesh far = makeTwoBoneBar(3, nullptr);
    far.frames.middleRows(3, 3) *= 1e30f;
    Status status = solveSkinning(far, settings, skinning, nullptr, nullptr);
    ASSERT_FALSE(status.ok);
    EXPECT_NE(status.message.find("rest-pose diagonals from the rest pose's centre; expected at most 1e8"),
              std::string::npos) << status.message;
    AnimatedMesh tiny = makeTwoBoneBar(3, nullptr);
    tiny.rest *= 1e-35f;
    tiny.frames *= 1e-35f;
    status = solveSkinning(tiny, settings, skinning, nullptr, nullptr);
    ASSERT_FALSE(status.ok);
    EXPECT_NE(status.message.find("bounding-box diagonal is"), std::string::npos) << status.message;
    // A large but sane motion (a small prop thrown 1e4 diagonals away) still solves.
    AnimatedMesh thrown = makeTwoBoneBar(3, nullptr);
    thrown.frames.middleRows(6, 3).row(0).array() += 2e4f;
    EXPECT_TRUE(solveSkinning(thrown, settings, skinning, nullptr, nullptr).ok);
}

TEST(SolveSkinning, SingleFrameInput) {
    const AnimatedMesh mesh = makeTwoBoneBar(1, nullptr);
    SolveSettings settings;
    settings.bones = 2;
    settings.influences = 2;
    Skinning s;
    std::vector<std::string> warnings;
    const Status st = solveSkinning(mesh, settings, s, nullptr, &warnings);
    ASSERT_TRUE(st.ok) << st.message;
    expectValidSkinning(s, 2, int(mesh.rest.cols()), 1, 2);
    const double error = maxVertexError(mesh, s) / diagonal(mesh);
    std::printf("[ solve    ] two-bone bar, one frame: max error %.3g D\n", error);
    EXPECT_LE(error, 1e-5);
}

// More bones than vertices: clamped to V, with a warning naming both counts.
TEST(SolveSkinning, BonesAboveVertexCountAreClampedWithWarning) {
    AnimatedMesh mesh;
    mesh.label = "triangle";
    mesh.rest.resize(3, 3);
    mesh.rest << 0, 1, 0, 0, 0, 1, 0, 0, 0;
    mesh.triangles.resize(3, 1);
    mesh.triangles << 0, 1, 2;
    mesh.frames.resize(6, 3);
    mesh.frames.topRows<3>() = mesh.rest.colwise() + Eigen::Vector3f(0.1f, 0, 0);
    mesh.frames.bottomRows<3>() = mesh.rest.colwise() + Eigen::Vector3f(0, 0.2f, 0.3f);
    mesh.times.resize(2);
    mesh.times << 0.0f, 1 / 30.0f;
    SolveSettings settings;
    settings.bones = 5;
    settings.influences = 4;
    Skinning s;
    std::vector<std::string> warnings;
    const Status st = solveSkinning(mesh, settings, s, nullptr, &warnings);
    ASSERT_TRUE(st.ok) << st.message;
    expectValidSkinning(s, 3, 3, 2, 3);
    bool warned = false;
    for (const std::string& w : warnings)
        warned = warned || (w.find("triangle") != std::string::npos && w.find('5') != std::string::npos &&
                            w.find('3') != std::string::npos);
    EXPECT_TRUE(warned) << "no warning naming the mesh, 5 bones and 3 vertices";
    EXPECT_LE(maxVertexError(mesh, s), 1e-5);
}

// Non-finite positions are refused with a message naming the mesh; so are empty inputs.
// --max-error: the fewest bones whose rounded result meets the budget. The bar is exact LBS of two
// bones, so a tight budget needs two (one bone cannot bend it) and no more.
TEST(SolveSkinning, MaxErrorFindsTheBoneCountOfAnExactRig) {
    const AnimatedMesh mesh = makeTwoBoneBar(6, nullptr);
    SolveSettings settings;
    settings.bones = 32;  // the most the search may use
    settings.influences = 2;
    settings.rms_error = 2e-3;
    Skinning s;
    std::vector<std::string> warnings;
    ASSERT_TRUE(solveSkinning(mesh, settings, s, nullptr, &warnings).ok);
    const int bones = int(s.transforms.cols() / 4);
    Skinning rounded = s;
    quantizeSkin(mesh, settings.weight_bits, rounded);
    const double rms = std::sqrt((skinVertices(mesh, rounded) - mesh.frames.cast<double>()).squaredNorm() /
                                 double(mesh.rest.cols() * (mesh.frames.rows() / 3))) / diagonal(mesh);
    std::printf("[ solve    ] two-bone bar, --max-error 2e-3: %d bones, RMS %.3g D\n", bones, rms);
    EXPECT_EQ(bones, 2);
    EXPECT_LE(rms, settings.rms_error);
    EXPECT_TRUE(warnings.empty());
}

// The budget is met, and one bone fewer (solved from scratch) would not meet it: the search stops at the
// first count that does. On the tentacle sample (a smooth bend, no exact bone count).
TEST(SolveSkinning, MaxErrorIsTheSmallestCountThatMeetsTheBudget) {
    Scene scene;
    ImportSettings import_settings;
    ASSERT_TRUE(importGltf(samplesDir() + "/tentacle.glb", import_settings, scene, nullptr).ok);
    const AnimatedMesh& mesh = scene.meshes.at(0);
    auto rms = [&](Skinning s) {
        quantizeSkin(mesh, 8, s);
        return std::sqrt((skinVertices(mesh, s) - mesh.frames.cast<double>()).squaredNorm() /
                         double(mesh.rest.cols() * (mesh.frames.rows() / 3))) / diagonal(mesh);
    };
    SolveSettings settings;
    settings.bones = 64;
    settings.rms_error = 1e-3;
    Skinning s;
    ASSERT_TRUE(solveSkinning(mesh, settings, s, nullptr, nullptr).ok);
    const int bones = int(s.transforms.cols() / 4);
    SolveSettings fewer;
    fewer.bones = bones - 1;
    Skinning t;
    ASSERT_TRUE(solveSkinning(mesh, fewer, t, nullptr, nullptr).ok);
    std::printf("[ solve    ] tentacle, --max-error 1e-3: %d bones, RMS %.3g D; %d bones: RMS %.3g D\n", bones,
                rms(s), bones - 1, rms(t));
    EXPECT_GT(bones, 1);
    EXPECT_LT(bones, 64);
    EXPECT_LE(rms(s), settings.rms_error);
    EXPECT_GT(rms(t), settings.rms_error);
}

// A budget no bone count reaches: the largest count allowed, with a warning that says so.
TEST(SolveSkinning, MaxErrorOutOfReachWarnsAndUsesTheLimit) {
    const AnimatedMesh mesh = makeTwoBoneBar(4, nullptr, 11, 6);
    SolveSettings settings;
    settings.bones = 3;
    settings.influences = 1;  // one rigid-ish bone per vertex cannot follow the smooth blend exactly
    settings.rms_error = 1e-9;
    Skinning s;
    std::vector<std::string> warnings;
    ASSERT_TRUE(solveSkinning(mesh, settings, s, nullptr, &warnings).ok);
    EXPECT_EQ(s.transforms.cols(), 12);
    bool said = false;
    for (const auto& w : warnings) said |= w.find("above the budget") != std::string::npos;
    EXPECT_TRUE(said);
}

TEST(SolveSkinning, NonFiniteOrEmptyInputIsRefused) {
    AnimatedMesh mesh = makeTwoBoneBar(3, nullptr);
    mesh.frames(4, 17) = std::numeric_limits<float>::quiet_NaN();
    SolveSettings settings;
    settings.bones = 2;
    Skinning s;
    std::vector<std::string> warnings;
    Status st = solveSkinning(mesh, settings, s, nullptr, &warnings);
    EXPECT_FALSE(st.ok);
    EXPECT_NE(st.message.find("two-bone bar"), std::string::npos) << st.message;

    mesh = makeTwoBoneBar(3, nullptr);
    mesh.rest(1, 5) = std::numeric_limits<float>::infinity();
    EXPECT_FALSE(solveSkinning(mesh, settings, s, nullptr, &warnings).ok);

    AnimatedMesh empty;
    empty.label = "empty";
    empty.rest.resize(3, 0);
    empty.frames.resize(0, 0);
    st = solveSkinning(empty, settings, s, nullptr, &warnings);
    EXPECT_FALSE(st.ok);
    EXPECT_NE(st.message.find("empty"), std::string::npos) << st.message;
}

// The progress callback sees the stages in order, and returning false stops early with a valid result.
TEST(SolveSkinning, ProgressCanStopEarly) {
    const AnimatedMesh mesh = makeTwoBoneBar(4, nullptr);
    SolveSettings settings;
    settings.bones = 3;
    settings.influences = 2;
    std::vector<std::string> stages;
    settings.progress = [&](const SolveProgress& p) {
        if (stages.empty() || stages.back() != p.stage) stages.push_back(p.stage);
        EXPECT_TRUE(std::isfinite(p.rms)) << p.stage;
        return p.stage == "vertex";  // stop right after step 1
    };
    Skinning s;
    std::vector<std::string> warnings;
    ASSERT_TRUE(solveSkinning(mesh, settings, s, nullptr, &warnings).ok);
    ASSERT_FALSE(stages.empty());
    EXPECT_EQ(stages.front(), "vertex");
    expectValidSkinning(s, 3, int(mesh.rest.cols()), 4, 2);
}

// ---------------------------------------------------------------------------------------------
// Ground-truth sets of Liu et al. 2020 (tests/data/groundtruth, see tests/data/README.md)
// ---------------------------------------------------------------------------------------------

struct GroundTruth {
    AnimatedMesh mesh;
    Eigen::MatrixXd weights;     // h x V
    Eigen::MatrixXd transforms;  // 3F x 4h
};

GroundTruth loadGroundTruth(const std::string& set, int poses, int h) {
    const std::string dir = dataDir() + "/groundtruth/";
    const std::string name = set + "-poses-" + std::to_string(poses);
    GroundTruth gt;
    Scene scene;
    std::vector<std::string> warnings;
    const Status st = importGltf(dir + name + ".glb", ImportSettings{}, scene, &warnings);
    EXPECT_TRUE(st.ok) << st.message;
    if (!st.ok || scene.meshes.size() != 1) return gt;
    gt.mesh = scene.meshes[0];
    const int V = int(gt.mesh.rest.cols()), F = int(gt.mesh.frames.rows() / 3);
    Skinning truth;
    const Status read = readGroundTruth(dir + set + ".gtw.bin", dir + name + ".gtt.bin", V, F, truth);
    EXPECT_TRUE(read.ok) << read.message;
    EXPECT_EQ(truth.weights.rows(), h) << set;
    if (!read.ok || truth.weights.rows() != h) return gt;
    gt.weights = Eigen::MatrixXd(truth.weights);
    gt.transforms = truth.transforms;
    return gt;
}

struct GroundTruthResult {
    double max_error = 0;     // / D
    double e_rms = 0;         // 1000 * ||A - A'|| / sqrt(3FV) * 2 / D (docs/algorithm.md section 5)
    double truth_error = 0;   // / D, LBS of the stored (float32) ground truth
    double weight_error = 0;  // mean |w - w_true| after bone matching
    double seconds = 0;
};

// Solves a ground-truth set with bones = influences = h and records the errors and time.
GroundTruthResult solveGroundTruth(const std::string& set, int poses, int h) {
    GroundTruthResult result;
    const GroundTruth gt = loadGroundTruth(set, poses, h);
    if (gt.weights.size() == 0) {
        ADD_FAILURE() << set << "-poses-" << poses << ": not loaded";
        return result;
    }
    const AnimatedMesh& mesh = gt.mesh;
    const int V = int(mesh.rest.cols()), F = int(mesh.frames.rows() / 3);
    const double D = diagonal(mesh);
    Skinning truth;
    truth.weights = gt.weights.sparseView(0.0, 0.0);
    truth.transforms = gt.transforms;
    result.truth_error = maxVertexError(mesh, truth) / D;

    SolveSettings settings;
    settings.bones = h;
    settings.influences = h;
    settings.weight_bits = 0;  // float weights: the reconstruction is measured before storage rounding
    Skinning s;
    std::vector<std::string> warnings;
    SolveTimings timings;
    const auto start = std::chrono::steady_clock::now();
    const Status st = solveSkinning(mesh, settings, s, &timings, &warnings);
    result.seconds = secondsSince(start);
    EXPECT_TRUE(st.ok) << st.message;
    if (!st.ok) return result;
    expectValidSkinning(s, h, V, F, h);
    result.max_error = maxVertexError(mesh, s) / D;
    result.e_rms = 1000 * (skinVertices(mesh, s) - mesh.frames.cast<double>()).norm() / std::sqrt(3.0 * F * V) * 2 / D;
    result.weight_error = matchedWeightError(Eigen::MatrixXd(s.weights), gt.weights);
    const std::string name = set + "-poses-" + std::to_string(poses);
    std::printf("[ solve    ] %s (V %d, F %d, h %d): max error %.3g D (ground truth's own %.3g D), E_RMS %.3g, "
                "mean weight error %.3g, %.2f s (vertex %.2f, flat %.2f, simplex %.2f, refit %.2f)\n",
                name.c_str(), V, F, h, result.max_error, result.truth_error, result.e_rms, result.weight_error,
                result.seconds, timings.vertex, timings.flat, timings.simplex, timings.refit);
    ::testing::Test::RecordProperty("max_error_D", std::to_string(result.max_error));
    ::testing::Test::RecordProperty("e_rms", std::to_string(result.e_rms));
    ::testing::Test::RecordProperty("mean_weight_error", std::to_string(result.weight_error));
    ::testing::Test::RecordProperty("seconds", std::to_string(result.seconds));
    return result;
}

// Exact LBS sets with the right bone count are reproduced to the float round-off of their frames. Each
// bound is set a little above the measured value; the ground truth's own LBS error (float32 weights and
// transforms) is given for scale. The weight error (mean |w - w_true| after bone matching) is recorded,
// not bounded: few poses do not pin the weights down (the true simplex need not be the smallest one).
// The tests run with OMP_WAIT_POLICY=passive (tests/CMakeLists.txt): the default spinning wait policy makes the
// small sets many times slower on a loaded machine.

// Measured 1.7e-7 D (truth's own 4.7e-7 D), E_RMS 5.2e-5, mean weight error 2.5e-3.
TEST(SolveSkinning, GroundTruthCylinderPoses1) {
    const GroundTruthResult r = solveGroundTruth("cylinder", 1, 4);
    EXPECT_LE(r.max_error, 1e-6);
}

// Measured 1.7e-7 D (truth's own 5.8e-7 D), E_RMS 4.4e-5, mean weight error 6e-4.
TEST(SolveSkinning, GroundTruthCylinderPoses2) {
    const GroundTruthResult r = solveGroundTruth("cylinder", 2, 4);
    EXPECT_LE(r.max_error, 1e-6);
}

// One pose: measured 3.0e-6 D (truth's own 2.5e-6 D), E_RMS 8.9e-5, mean weight error 0.33 (one pose
// leaves the weights free).
TEST(SolveSkinning, GroundTruthCubePoses2) {
    const GroundTruthResult r = solveGroundTruth("cube", 2, 4);
    EXPECT_LE(r.max_error, 1e-5);
}

// Measured 1.7e-7 D (truth's own 7.5e-7 D), E_RMS 9.1e-6, mean weight error 0.084.
TEST(SolveSkinning, GroundTruthWolfPoses1) {
    const GroundTruthResult r = solveGroundTruth("wolf", 1, 21);
    EXPECT_LE(r.max_error, 1e-6);
}

// Measured 3.4e-8 D (truth's own 7.8e-5 D: the solve fits the float frames better than the stored float32
// ground truth), E_RMS 9.5e-6, mean weight error 0.105.
TEST(SolveSkinning, GroundTruthCowPoses1) {
    const GroundTruthResult r = solveGroundTruth("cow", 1, 15);
    EXPECT_LE(r.max_error, 1e-6);
}

// The flat step ends in a local minimum on cube-poses-1 (flat RMS 0.016 against the step-1 fit's 0.015);
// the cluster start, refined with Anderson-mixed dense alternation, reproduces the set. Measured 5.7e-7 D
// (truth's own 2.5e-6 D), E_RMS 6.2e-5, mean weight error 0.0046 (the flat alone leaves about 1.6e-2 D).
TEST(SolveSkinning, GroundTruthCubePoses1) {
    const GroundTruthResult r = solveGroundTruth("cube", 1, 4);
    EXPECT_LE(r.max_error, 1e-5);
    EXPECT_LT(r.weight_error, 0.02);
}

// Known gap (issue 3): cheburashka-poses-3 is not yet reproduced to round-off. Measured 2.8e-4 D (the
// ground truth's own LBS error is 9.7e-5 D), E_RMS 0.031, mean weight error 0.072; the result moves with the
// solver's rounding, hence the bound's margin. The sets with more poses are further off
// (`hyperskin-bench FOLDER --ground-truth`).
TEST(SolveSkinning, Issue3CheburashkaPoses3KnownGap) {
    const GroundTruthResult r = solveGroundTruth("cheburashka", 3, 11);
    EXPECT_LE(r.max_error, 5e-4);
}

// readGroundTruth reads the sets' float32 layouts (weights vertex by vertex, transforms frame by frame and
// bone by bone, row-major 3x4) and refuses files whose sizes do not fit; matchedWeightError pairs bones by
// correlation, so a permutation of the true bones costs nothing.
TEST(GroundTruthFiles, ReadBackAndMatchBones) {
    const int V = 3, F = 2, h = 2;
    const std::string dir = (std::filesystem::temp_directory_path() / "hyperskin_solve_test_gt").string();
    std::filesystem::create_directories(dir);
    const std::vector<float> w = {1, 0, 0.25f, 0.75f, 0, 1};  // V x h
    std::vector<float> t(size_t(F) * h * 12);
    for (size_t n = 0; n < t.size(); ++n) t[n] = float(n);
    auto write = [](const std::string& path, const std::vector<float>& values, size_t count) {
        std::ofstream out(path, std::ios::binary);
        out.write(reinterpret_cast<const char*>(values.data()), std::streamsize(count * 4));
    };
    write(dir + "/set.gtw.bin", w, w.size());
    write(dir + "/set-poses-1.gtt.bin", t, t.size());
    write(dir + "/short.gtt.bin", t, t.size() - 1);
    Skinning truth;
    const Status st = readGroundTruth(dir + "/set.gtw.bin", dir + "/set-poses-1.gtt.bin", V, F, truth);
    ASSERT_TRUE(st.ok) << st.message;
    const Eigen::MatrixXd W(truth.weights);
    ASSERT_EQ(W.rows(), h);
    ASSERT_EQ(W.cols(), V);
    EXPECT_EQ(W(0, 1), 0.25);
    EXPECT_EQ(W(1, 1), 0.75);
    ASSERT_EQ(truth.transforms.rows(), 3 * F);
    ASSERT_EQ(truth.transforms.cols(), 4 * h);
    EXPECT_EQ(truth.transforms(0, 0), 0);        // frame 0, bone 0, row 0, column 0
    EXPECT_EQ(truth.transforms(1, 3), 7);        // row 1, column 3: float 1 * 4 + 3
    EXPECT_EQ(truth.transforms(3, 4), 36);       // frame 1, bone 1: ((1 * 2 + 1) * 3 + 0) * 4
    EXPECT_EQ(truth.transforms(5, 7), 47);       // the last float
    const Status wrong_frames = readGroundTruth(dir + "/set.gtw.bin", dir + "/short.gtt.bin", V, F, truth);
    EXPECT_FALSE(wrong_frames.ok);
    EXPECT_NE(wrong_frames.message.find("short.gtt.bin"), std::string::npos) << wrong_frames.message;
    EXPECT_FALSE(readGroundTruth(dir + "/set.gtw.bin", dir + "/set-poses-1.gtt.bin", 4, F, truth).ok);  // 6 % 4
    EXPECT_FALSE(readGroundTruth(dir + "/missing.gtw.bin", dir + "/set-poses-1.gtt.bin", V, F, truth).ok);

    Eigen::MatrixXd swapped(h, V);
    swapped << W.row(1), W.row(0);
    EXPECT_EQ(matchedWeightError(swapped, W), 0.0);
    Eigen::MatrixXd off = swapped;
    off(0, 0) += 0.3;  // one entry of six off by 0.3
    EXPECT_NEAR(matchedWeightError(off, W), 0.3 / 6, 1e-12);
}

}  // namespace
}  // namespace hyperskin::test
