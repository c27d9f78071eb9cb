// hyperskin tests: src/fit/keys.cpp: the midpoints between keys, the per-frame errors, where keys are added, and a
// skinning extended to the added keys. API and license in include/hyperskin/hyperskin.h.
#include "support/helpers.h"

#include <gtest/gtest.h>

namespace hyperskin {
namespace {
using namespace test;

// The two-bone bar of helpers.h with its F frames in two clips: frames [0, split) and a STEP clip after.
Scene twoClipScene(int frames, int split, Skinning* truth) {
    AnimatedMesh mesh = makeTwoBoneBar(frames, truth);
    mesh.clips = {ClipRange{0, "walk", 0, split, false}, ClipRange{1, "snap", split, frames - split, true}};
    Scene scene;
    scene.meshes.push_back(mesh);
    AnimatedMesh still = mesh;  // a static instance: no frames, no midpoints
    still.frames.resize(0, still.rest.cols());
    still.animated = false;
    still.times.resize(0);
    still.clips.clear();
    scene.meshes.push_back(still);
    return scene;
}

TEST(Keys, MidpointsOfEveryTwoKeysOfEachClip) {
    const Scene scene = twoClipScene(6, 4, nullptr);
    const SampleTimes mid = midpointTimes(scene);
    ASSERT_EQ(mid.times_per_mesh.size(), 2u);
    const Eigen::VectorXf& t = scene.meshes[0].times;
    // Clip "walk" (keys 0..3): three midpoints; the STEP clip: none (a step holds its value, nothing between).
    ASSERT_EQ(mid.times_per_mesh[0].size(), 3);
    for (int n = 0; n < 3; ++n) EXPECT_FLOAT_EQ(mid.times_per_mesh[0][n], 0.5f * (t[n] + t[n + 1]));
    ASSERT_EQ(mid.clips_per_mesh[0].size(), 2u);
    EXPECT_EQ(mid.clips_per_mesh[0][0].first_frame, 0);
    EXPECT_EQ(mid.clips_per_mesh[0][0].frame_count, 3);
    EXPECT_EQ(mid.clips_per_mesh[0][0].animation, 0);
    EXPECT_EQ(mid.clips_per_mesh[0][1].frame_count, 0);
    EXPECT_EQ(mid.clips_per_mesh[0][1].animation, 1);
    EXPECT_EQ(mid.times_per_mesh[1].size(), 0);
    EXPECT_TRUE(mid.clips_per_mesh[1].empty());
}

// With another file's keys (the written one, with keys added between the input's), the midpoints are those of
// both files' keys of the same animation, within each clip's span; a STEP clip still gets none.
TEST(Keys, MidpointsOfBothFilesKeys) {
    const Scene scene = twoClipScene(6, 4, nullptr);
    Scene other = scene;
    AnimatedMesh& theirs = other.meshes[0];
    const Eigen::VectorXf t = scene.meshes[0].times;
    // Clip "walk" (animation 0): one key between keys 1 and 2 and one shared with key 3; "snap": one more key.
    const float added = 0.5f * (t[1] + t[2]), later = t[5] + 1.0f;
    theirs.times.resize(8);
    theirs.times << t[0], t[1], added, t[2], t[3], t[4], t[5], later;
    theirs.frames.resize(3 * 8, theirs.frames.cols());
    theirs.clips = {ClipRange{0, "walk", 0, 5, false}, ClipRange{1, "snap", 5, 3, true}};
    const SampleTimes mid = midpointTimes(scene, &other);
    ASSERT_EQ(mid.times_per_mesh[0].size(), 4);
    const float expected[4] = {0.5f * (t[0] + t[1]), 0.5f * (t[1] + added), 0.5f * (added + t[2]), 0.5f * (t[2] + t[3])};
    for (int n = 0; n < 4; ++n) EXPECT_EQ(mid.times_per_mesh[0][n], expected[n]) << n;
    ASSERT_EQ(mid.clips_per_mesh[0].size(), 2u);
    EXPECT_EQ(mid.clips_per_mesh[0][0].frame_count, 4);
    EXPECT_EQ(mid.clips_per_mesh[0][1].frame_count, 0);  // STEP: nothing between
    // Keys of another animation, or outside the clip's span, add nothing.
    theirs.clips = {ClipRange{7, "walk", 0, 5, false}, ClipRange{1, "snap", 5, 3, true}};
    EXPECT_EQ(midpointTimes(scene, &other).times_per_mesh[0].size(), 3);
    theirs.times << t[0] - 1.0f, t[1], t[2], t[2], t[3], t[4], t[5], later;
    theirs.clips = {ClipRange{0, "walk", 0, 5, false}, ClipRange{1, "snap", 5, 3, true}};
    EXPECT_EQ(midpointTimes(scene, &other).times_per_mesh[0].size(), 3);  // t[2] twice counts once
}

TEST(Keys, FrameErrorsAreTheLargestVertexDistancePerFrame) {
    Scene reference = twoClipScene(4, 4, nullptr), candidate = reference;
    candidate.meshes[0].frames(3 * 2 + 1, 7) += 0.25f;  // frame 2, vertex 7, y
    candidate.meshes[0].frames(3 * 3 + 0, 9) -= 0.5f;   // frame 3, vertex 9, x
    std::vector<Eigen::VectorXd> errors;
    ASSERT_TRUE(frameErrors(reference, candidate, errors).ok);
    ASSERT_EQ(errors.size(), 2u);
    ASSERT_EQ(errors[0].size(), 4);
    EXPECT_EQ(errors[0][0], 0);
    EXPECT_EQ(errors[0][1], 0);
    EXPECT_NEAR(errors[0][2], 0.25, 1e-6);
    EXPECT_NEAR(errors[0][3], 0.5, 1e-6);
    EXPECT_EQ(errors[1].size(), 0);  // the static reference instance
    candidate.meshes[0].frames.conservativeResize(9, Eigen::NoChange);
    const Status status = frameErrors(reference, candidate, errors);
    EXPECT_FALSE(status.ok);
    EXPECT_NE(status.message.find("two-bone bar"), std::string::npos) << status.message;
}

// A static candidate instance counts as what a viewer shows of it: its still pose where it has one. The two-bone
// bar's candidate keeps no frames and shows frame 2 without animation: frame 2 matches, the others do not.
TEST(Keys, StaticCandidateCountsAsItsStillPose) {
    const Scene reference = twoClipScene(4, 4, nullptr);
    Scene candidate = reference;
    AnimatedMesh& cand = candidate.meshes[0];
    cand.still = cand.frames.middleRows(3 * 2, 3);
    cand.frames.resize(0, cand.rest.cols());
    std::vector<Eigen::VectorXd> errors;
    ASSERT_TRUE(frameErrors(reference, candidate, errors).ok);
    ASSERT_EQ(errors[0].size(), 4);
    EXPECT_EQ(errors[0][2], 0);
    EXPECT_GT(errors[0][0], 0.01);
    Report report;
    ASSERT_TRUE(compareScenes(reference, candidate, report).ok);
    EXPECT_GT(report.max_error, 0.01);
    cand.still.resize(3, 0);  // no still pose: the rest, frame 0 of the bar
    ASSERT_TRUE(frameErrors(reference, candidate, errors).ok);
    EXPECT_GT(errors[0][2], 0.01);
}

TEST(Keys, AddsOnlyTheMidpointsThatStray) {
    const Scene scene = twoClipScene(6, 4, nullptr);
    const SampleTimes mid = midpointTimes(scene);
    const double D = diagonal(scene.meshes[0]);
    std::vector<Eigen::VectorXd> key_errors = {Eigen::VectorXd::Constant(6, 1e-4 * D), Eigen::VectorXd()};
    key_errors[0][3] = 0.004 * D;
    // Midpoint 0 strays (0.01 D: over the tolerance and twice the largest error at a key, 0.008 D); midpoint 1
    // is under the tolerance of 1e-3 D; midpoint 2 is over the tolerance but under twice that largest error.
    std::vector<Eigen::VectorXd> mid_errors = {Eigen::Vector3d(0.01 * D, 5e-4 * D, 0.006 * D), Eigen::VectorXd()};
    SampleTimes times;
    EXPECT_EQ(addKeysBetween(scene, mid, key_errors, mid_errors, 1e-3, times), 1);
    ASSERT_EQ(times.times_per_mesh.size(), 2u);
    const Eigen::VectorXf& t = scene.meshes[0].times;
    ASSERT_EQ(times.times_per_mesh[0].size(), 7);
    EXPECT_EQ(times.times_per_mesh[0][0], t[0]);
    EXPECT_EQ(times.times_per_mesh[0][1], mid.times_per_mesh[0][0]);
    for (int k = 1; k < 6; ++k) EXPECT_EQ(times.times_per_mesh[0][k + 1], t[k]);
    ASSERT_EQ(times.clips_per_mesh[0].size(), 2u);
    EXPECT_EQ(times.clips_per_mesh[0][0].frame_count, 5);
    EXPECT_EQ(times.clips_per_mesh[0][1].first_frame, 5);
    EXPECT_EQ(times.clips_per_mesh[0][1].frame_count, 2);
    EXPECT_TRUE(times.clips_per_mesh[0][1].step);
    EXPECT_EQ(times.times_per_mesh[1].size(), 0);
    // With a tolerance above every error nothing is added.
    EXPECT_EQ(addKeysBetween(scene, mid, key_errors, mid_errors, 0.5, times), 0);
}

TEST(Keys, FramesAtTheInputsKeys) {
    // Keys 0, 1/30, 2/30 in clip 0 and 3/30, 4/30 in clip 1; the denser instance adds 0.5/30 and 3.5/30, and has
    // 3/30 in clip 0 too, which is no key of clip 0.
    AnimatedMesh keys, dense;
    keys.times.resize(5);
    keys.times << 0.f, 1 / 30.f, 2 / 30.f, 3 / 30.f, 4 / 30.f;
    keys.clips = {ClipRange{0, "a", 0, 3, false}, ClipRange{1, "b", 3, 2, false}};
    dense.times.resize(8);
    dense.times << 0.f, 0.5f / 30, 1 / 30.f, 2 / 30.f, 3 / 30.f, 3 / 30.f, 3.5f / 30, 4 / 30.f;
    dense.clips = {ClipRange{0, "a", 0, 5, false}, ClipRange{1, "b", 5, 3, false}};
    EXPECT_EQ(framesAtKeys(dense, keys), (std::vector<bool>{true, false, true, true, false, true, false, true}));
    EXPECT_EQ(framesAtKeys(keys, keys), std::vector<bool>(5, true));
}

// The bar at 9 frames is the truth (dense); `keys` holds its even frames, `solved` the truth's transforms there plus
// `offset`.
struct EvenKeysCase {
    Skinning truth;
    AnimatedMesh dense, keys;
    Skinning solved;
    explicit EvenKeysCase(double offset) {
        dense = makeTwoBoneBar(9, &truth);
        keys = dense;
        keys.frames.resize(3 * 5, dense.frames.cols());
        keys.times.resize(5);
        solved.weights = truth.weights;
        solved.transforms.resize(3 * 5, truth.transforms.cols());
        for (int k = 0; k < 5; ++k) {
            keys.frames.middleRows(3 * k, 3) = dense.frames.middleRows(3 * 2 * k, 3);
            keys.times[k] = dense.times[2 * k];
            solved.transforms.middleRows(3 * k, 3) = truth.transforms.middleRows(3 * 2 * k, 3).array() + offset;
        }
        keys.clips = {ClipRange{0, "bend", 0, 5, false}};
    }
};

TEST(Keys, ExtendedSkinningKeepsTheOldKeysAndFitsTheNewOnes) {
    // Old keys a little off the truth: extendKeys must keep them as they are, not refit them.
    EvenKeysCase c(1e-3);
    ASSERT_TRUE(extendKeys(c.dense, c.keys, c.solved).ok);
    ASSERT_EQ(c.solved.transforms.rows(), 3 * 9);
    for (int k = 0; k < 9; ++k) {
        const Eigen::MatrixXd expected = k % 2 == 0 ? Eigen::MatrixXd(c.truth.transforms.middleRows(3 * k, 3).array() + 1e-3)
                                                    : Eigen::MatrixXd(c.truth.transforms.middleRows(3 * k, 3));
        const double difference = (c.solved.transforms.middleRows(3 * k, 3) - expected).cwiseAbs().maxCoeff();
        if (k % 2 == 0)
            EXPECT_EQ(difference, 0.0) << "frame " << k;  // kept bit for bit
        else
            EXPECT_LT(difference, 1e-6) << "frame " << k;  // fitted: the truth (the frames are exact LBS of it)
    }
    // A skinning of another frame count is refused.
    Skinning wrong = c.solved;
    const Status status = extendKeys(c.dense, c.keys, wrong);
    EXPECT_FALSE(status.ok);
}

// The identity bone (fallBackToIdentity) stays at the identity at the new keys: a fit would move it to whatever
// carries its vertices' frames, which morph targets carry.
TEST(Keys, ExtendedSkinningKeepsTheIdentityBone) {
    EvenKeysCase c(0);
    QuantizedSkin none;
    ASSERT_EQ(fallBackToIdentity({0, 1, 2}, c.solved, none), 3);
    const int bone = c.solved.identity_bone;
    ASSERT_EQ(bone, int(c.truth.weights.rows()));
    ASSERT_TRUE(extendKeys(c.dense, c.keys, c.solved).ok);
    ASSERT_EQ(c.solved.transforms.rows(), 3 * 9);
    for (int k = 0; k < 9; ++k)
        EXPECT_TRUE((c.solved.transforms.block<3, 4>(3 * k, 4 * bone).isIdentity(0))) << "frame " << k;
}

}  // namespace
}  // namespace hyperskin
