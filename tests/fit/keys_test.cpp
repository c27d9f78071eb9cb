// hyperskin tests: src/fit/keys.cpp: the instants between keys, the per-frame errors, where keys are added, and a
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

// The samples between keys k and k + 1 of `times` (betweenKeyTimes), in increasing order.
std::vector<float> samplesIn(const Eigen::VectorXf& samples, float a, float b) {
    std::vector<float> in;
    for (Eigen::Index i = 0; i < samples.size(); ++i)
        if (samples[i] > a && samples[i] < b) in.push_back(samples[i]);
    return in;
}

TEST(Keys, SamplesBetweenEveryTwoKeysOfEachClip) {
    const Scene scene = twoClipScene(6, 4, nullptr);
    const SampleTimes between = betweenKeyTimes(scene);
    ASSERT_EQ(between.times_per_mesh.size(), 2u);
    const Eigen::VectorXf& t = scene.meshes[0].times;
    const Eigen::VectorXf& s = between.times_per_mesh[0];
    // Clip "walk" (keys 0..3): samples in its three intervals only, strictly inside and increasing, the midpoint
    // and every 1/240 s among them; the STEP clip: none (a step holds its value, nothing between).
    for (Eigen::Index i = 0; i < s.size(); ++i) {
        EXPECT_GT(s[i], t[0]);
        EXPECT_LT(s[i], t[3]);
        for (int k = 0; k < 4; ++k) EXPECT_NE(s[i], t[k]);
        if (i > 0) EXPECT_LT(s[i - 1], s[i]);
    }
    for (int k = 0; k < 3; ++k) {
        const std::vector<float> in = samplesIn(s, t[k], t[k + 1]);
        EXPECT_GE(in.size(), 7u) << k;
        EXPECT_NE(std::find(in.begin(), in.end(), 0.5f * (t[k] + t[k + 1])), in.end()) << k;
        for (int g = 8 * k + 1; g < 8 * k + 8; ++g) {  // keys 1/30 s apart: 7 instants of the 240 Hz grid between
            const float at = float(g / 240.0);
            if (at > t[k] && at < t[k + 1]) EXPECT_NE(std::find(in.begin(), in.end(), at), in.end()) << g;
        }
    }
    ASSERT_EQ(between.clips_per_mesh[0].size(), 2u);
    EXPECT_EQ(between.clips_per_mesh[0][0].first_frame, 0);
    EXPECT_EQ(between.clips_per_mesh[0][0].frame_count, s.size());
    EXPECT_EQ(between.clips_per_mesh[0][0].animation, 0);
    EXPECT_EQ(between.clips_per_mesh[0][1].frame_count, 0);
    EXPECT_EQ(between.clips_per_mesh[0][1].animation, 1);
    EXPECT_EQ(between.times_per_mesh[1].size(), 0);
    EXPECT_TRUE(between.clips_per_mesh[1].empty());
    // Keys a second apart: 240 instants of the grid between them, more than the evenly spaced ones.
    Scene slow = scene;
    slow.meshes[0].times *= 30.0f;
    EXPECT_GE(samplesIn(betweenKeyTimes(slow).times_per_mesh[0], 0.0f, 1.0f).size(), 239u);
}

// With another file's keys (the written one, with keys added between the input's), the samples are those between
// both files' keys of the same animation, within each clip's span, and the other file's own keys; a STEP clip still
// gets none.
TEST(Keys, SamplesBetweenBothFilesKeys) {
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
    const SampleTimes between = betweenKeyTimes(scene, &other);
    const Eigen::VectorXf& s = between.times_per_mesh[0];
    // A key of the other file only is an instant between the scene's keys, sampled once.
    EXPECT_EQ(std::count(s.data(), s.data() + s.size(), added), 1);
    for (Eigen::Index i = 1; i < s.size(); ++i) EXPECT_LT(s[i - 1], s[i]);
    EXPECT_GE(samplesIn(s, t[1], added).size(), 7u);
    EXPECT_GE(samplesIn(s, added, t[2]).size(), 7u);
    EXPECT_NE(std::find(s.data(), s.data() + s.size(), 0.5f * (t[1] + added)), s.data() + s.size());
    ASSERT_EQ(between.clips_per_mesh[0].size(), 2u);
    EXPECT_EQ(between.clips_per_mesh[0][1].frame_count, 0);  // STEP: nothing between
    const Eigen::Index own = betweenKeyTimes(scene).times_per_mesh[0].size();
    EXPECT_GT(s.size(), own);
    // Keys of another animation, or outside the clip's span, add nothing.
    theirs.clips = {ClipRange{7, "walk", 0, 5, false}, ClipRange{1, "snap", 5, 3, true}};
    EXPECT_EQ(betweenKeyTimes(scene, &other).times_per_mesh[0].size(), own);
    theirs.times << t[0] - 1.0f, t[1], t[2], t[2], t[3], t[4], t[5], later;
    theirs.clips = {ClipRange{0, "walk", 0, 5, false}, ClipRange{1, "snap", 5, 3, true}};
    EXPECT_EQ(betweenKeyTimes(scene, &other).times_per_mesh[0].size(), own);  // t[2] twice counts once
}

// Parts of about the asked size, every clip in each, whose times concatenate to the whole.
TEST(Keys, SplitSampleTimesKeepsEveryInstantOnce) {
    const Scene scene = twoClipScene(6, 4, nullptr);
    const SampleTimes between = betweenKeyTimes(scene);
    const Eigen::Index n = between.times_per_mesh[0].size(), V = scene.meshes[0].rest.cols();
    const std::vector<SampleTimes> parts = splitSampleTimes(between, {V, V}, 5 * V);
    ASSERT_EQ(parts.size(), size_t((n + 4) / 5));
    std::vector<float> joined;
    for (const SampleTimes& part : parts) {
        ASSERT_EQ(part.times_per_mesh.size(), 2u);
        const Eigen::VectorXf& s = part.times_per_mesh[0];
        EXPECT_LE(s.size(), 5);
        ASSERT_EQ(part.clips_per_mesh[0].size(), 2u);
        EXPECT_EQ(part.clips_per_mesh[0][0].first_frame, 0);
        EXPECT_EQ(part.clips_per_mesh[0][0].frame_count, s.size());
        EXPECT_EQ(part.clips_per_mesh[0][1].frame_count, 0);
        EXPECT_EQ(part.clips_per_mesh[0][1].animation, 1);
        joined.insert(joined.end(), s.data(), s.data() + s.size());
    }
    ASSERT_EQ(joined.size(), size_t(n));
    for (Eigen::Index i = 0; i < n; ++i) EXPECT_EQ(joined[size_t(i)], between.times_per_mesh[0][i]);
    EXPECT_EQ(splitSampleTimes(between, {V, V}, int64_t(1) << 40).size(), 1u);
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

TEST(Keys, AddsTheWorstInstantWhereTheSkinStrays) {
    const Scene scene = twoClipScene(6, 4, nullptr);
    const SampleTimes between = betweenKeyTimes(scene);
    const Eigen::VectorXf& s = between.times_per_mesh[0];
    const Eigen::VectorXf& t = scene.meshes[0].times;
    const double D = diagonal(scene.meshes[0]);
    std::vector<Eigen::VectorXd> key_errors = {Eigen::VectorXd::Constant(6, 1e-4 * D), Eigen::VectorXd()};
    key_errors[0][3] = 0.004 * D;
    // Interval 0 strays at one instant (0.01 D: over the tolerance and the largest error at a key, 0.004 D);
    // interval 1 is under the tolerance of 1e-3 D; interval 2 is over the tolerance but under that largest error.
    std::vector<Eigen::VectorXd> between_errors = {Eigen::VectorXd::Constant(s.size(), 5e-4 * D), Eigen::VectorXd()};
    Eigen::Index worst = -1;
    for (Eigen::Index i = 0; i < s.size(); ++i) {
        if (s[i] > t[0] && s[i] < t[1] && worst < 0 && s[i] > 0.6f * t[1]) worst = i;
        if (s[i] > t[0] && s[i] < t[1] && s[i] < 0.6f * t[1]) between_errors[0][i] = 0.008 * D;
        if (s[i] > t[2] && s[i] < t[3]) between_errors[0][i] = 0.003 * D;
    }
    ASSERT_GE(worst, 0);
    between_errors[0][worst] = 0.01 * D;
    SampleTimes times;
    EXPECT_EQ(addKeysBetween(scene, between, key_errors, between_errors, 1e-3, times), 1);
    ASSERT_EQ(times.times_per_mesh.size(), 2u);
    ASSERT_EQ(times.times_per_mesh[0].size(), 7);
    EXPECT_EQ(times.times_per_mesh[0][0], t[0]);
    EXPECT_EQ(times.times_per_mesh[0][1], s[worst]);  // the worst instant, not the midpoint
    for (int k = 1; k < 6; ++k) EXPECT_EQ(times.times_per_mesh[0][k + 1], t[k]);
    ASSERT_EQ(times.clips_per_mesh[0].size(), 2u);
    EXPECT_EQ(times.clips_per_mesh[0][0].frame_count, 5);
    EXPECT_EQ(times.clips_per_mesh[0][1].first_frame, 5);
    EXPECT_EQ(times.clips_per_mesh[0][1].frame_count, 2);
    EXPECT_TRUE(times.clips_per_mesh[0][1].step);
    EXPECT_EQ(times.times_per_mesh[1].size(), 0);
    // With a tolerance above every error nothing is added.
    EXPECT_EQ(addKeysBetween(scene, between, key_errors, between_errors, 0.5, times), 0);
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
