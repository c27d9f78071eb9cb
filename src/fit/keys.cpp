// hyperskin: key times between which the written skin strays from the input. API and license in hyperskin.h.
// An engine interpolates a skin's joints between keys (lerp, slerp), the input its morph weights or node
// transforms: the two agree at the keys, but a large motion between two keys (a blend shape ramped from 0 to 1
// by two keys) can follow a different path in between.
#include "solve/solve_internal.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

namespace hyperskin {

namespace {

// Skinning::identity_bone back at the identity in every frame of `transforms` (3F x 4B) after a refit.
void keepIdentityBone(const Skinning& skinning, Eigen::MatrixXd& transforms) {
    const int j = skinning.identity_bone;
    if (j < 0 || 4 * Eigen::Index(j) + 4 > transforms.cols()) return;
    for (Eigen::Index k = 0; k < transforms.rows() / 3; ++k)
        transforms.block<3, 4>(3 * k, 4 * j) = Eigen::Matrix<double, 3, 4>::Identity();
}

// Rigid bones' transforms for a few frames with the weights fixed: Procrustes sweeps until a sweep gains less
// than 1e-6 (at most this many), not the refit's 20. Block coordinate descent moves slowly, and these fits
// start from another pose (the nearest key, or the identity), where 20 sweeps can leave a pose many times
// farther off than the converged fit.
constexpr int kRigidFitSweeps = 2000;

// Between two keys the error is sampled at this many evenly spaced instants and on this grid (Hz).
constexpr int kEvenSamples = 7;
constexpr double kBetweenKeysRate = 240.0;

// errorsAtTimes evaluates both scenes at most this many vertex-instants at a time (48 MB of float positions each).
constexpr int64_t kMaxVertexSamples = int64_t(1) << 22;

void fitFrames(const AnimatedMesh& frames, const Eigen::SparseMatrix<double>& weights, Eigen::MatrixXd& transforms,
               bool rigid) {
    if (rigid)
        solveRigidTransformsFromColumns(frames, weightColumns(weights), int(weights.rows()), transforms,
                                        kRigidFitSweeps);
    else
        solveTransforms(frames, weights, transforms, false);
}

}  // namespace

namespace {

// The instants strictly between two key times a < b that the error is measured at: kEvenSamples evenly spaced ones
// (the midpoint among them) and every multiple of 1 / kBetweenKeysRate, the grid at which a viewer resamples an
// animation densely (three.js's mixer at 240 Hz from time 0). Appended to `times` in increasing order.
void samplesBetween(float a, float b, std::vector<float>& times) {
    std::vector<float> between;
    for (int i = 1; i <= kEvenSamples; ++i)
        between.push_back(float(double(a) + (double(b) - double(a)) * i / (kEvenSamples + 1)));
    for (double g = std::ceil(double(a) * kBetweenKeysRate); g / kBetweenKeysRate < double(b); g += 1.0)
        between.push_back(float(g / kBetweenKeysRate));
    std::sort(between.begin(), between.end());
    between.erase(std::unique(between.begin(), between.end()), between.end());
    for (float t : between)
        if (t > a && t < b) times.push_back(t);  // keys one float apart: no time between
}

}  // namespace

SampleTimes betweenKeyTimes(const Scene& scene, const Scene* other) {
    SampleTimes between_keys;
    for (size_t m = 0; m < scene.meshes.size(); ++m) {
        const AnimatedMesh& mesh = scene.meshes[m];
        const AnimatedMesh* partner = other && m < other->meshes.size() && other->meshes[m].animated &&
                                              other->meshes[m].frames.rows() > 0
                                          ? &other->meshes[m]
                                          : nullptr;
        std::vector<float> times;
        std::vector<ClipRange> clips;
        if (mesh.animated && mesh.frames.rows() > 0)
            for (const ClipRange& clip : mesh.clips) {
                ClipRange between = clip;
                between.first_frame = int(times.size());
                if (!clip.step && clip.frame_count > 1) {
                    std::vector<float> keys(mesh.times.data() + clip.first_frame,
                                            mesh.times.data() + clip.first_frame + clip.frame_count);
                    const float first = keys.front(), last = keys.back();
                    // The other file's keys of the same animation inside this clip's span.
                    if (partner)
                        for (const ClipRange& theirs : partner->clips)
                            if (theirs.animation == clip.animation)
                                for (int k = theirs.first_frame; k < theirs.first_frame + theirs.frame_count; ++k)
                                    if (partner->times[k] > first && partner->times[k] < last)
                                        keys.push_back(partner->times[k]);
                    std::sort(keys.begin(), keys.end());
                    keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
                    // The other file's own keys are instants between scene's keys as well.
                    const float* own = mesh.times.data() + clip.first_frame;
                    for (size_t k = 0; k + 1 < keys.size(); ++k) {
                        if (k > 0 && !std::binary_search(own, own + clip.frame_count, keys[k])) times.push_back(keys[k]);
                        samplesBetween(keys[k], keys[k + 1], times);
                    }
                }
                between.frame_count = int(times.size()) - between.first_frame;
                clips.push_back(between);
            }
        between_keys.times_per_mesh.push_back(
            Eigen::Map<const Eigen::VectorXf>(times.data(), Eigen::Index(times.size())));
        between_keys.clips_per_mesh.push_back(std::move(clips));
    }
    return between_keys;
}

std::vector<SampleTimes> splitSampleTimes(const SampleTimes& times, const std::vector<Eigen::Index>& vertices,
                                          int64_t max_vertex_samples) {
    int64_t total = 0;
    for (size_t m = 0; m < times.times_per_mesh.size(); ++m)
        total += int64_t(times.times_per_mesh[m].size()) * int64_t(m < vertices.size() ? vertices[m] : 1);
    const int64_t parts = std::max<int64_t>(1, (total + max_vertex_samples - 1) / std::max<int64_t>(1, max_vertex_samples));
    std::vector<SampleTimes> chunks(static_cast<size_t>(parts));
    for (int64_t p = 0; p < parts; ++p)
        for (size_t m = 0; m < times.times_per_mesh.size(); ++m) {
            const Eigen::Index n = times.times_per_mesh[m].size();
            const Eigen::Index begin = Eigen::Index(int64_t(n) * p / parts), end = Eigen::Index(int64_t(n) * (p + 1) / parts);
            chunks[size_t(p)].times_per_mesh.push_back(times.times_per_mesh[m].segment(begin, end - begin));
            std::vector<ClipRange> clips;
            for (ClipRange clip : times.clips_per_mesh[m]) {
                const Eigen::Index first = std::clamp<Eigen::Index>(clip.first_frame, begin, end);
                const Eigen::Index last = std::clamp<Eigen::Index>(clip.first_frame + clip.frame_count, begin, end);
                clip.first_frame = int(first - begin);
                clip.frame_count = int(last - first);
                clips.push_back(clip);
            }
            chunks[size_t(p)].clips_per_mesh.push_back(std::move(clips));
        }
    return chunks;
}

Status errorsAtTimes(const Scene& scene, const SampleTimes& times, const EvaluateAt& reference,
                     const EvaluateAt& candidate, std::vector<Eigen::VectorXd>& errors) {
    errors.assign(times.times_per_mesh.size(), Eigen::VectorXd());
    std::vector<Eigen::Index> vertices;
    for (const AnimatedMesh& mesh : scene.meshes) vertices.push_back(mesh.rest.cols());
    std::vector<Eigen::Index> filled(times.times_per_mesh.size(), 0);
    for (const SampleTimes& chunk : splitSampleTimes(times, vertices, kMaxVertexSamples)) {
        if (!anyTimes(chunk)) continue;
        Scene at_reference, at_candidate;
        Status status = reference(chunk, at_reference);
        if (status.ok) status = candidate(chunk, at_candidate);
        std::vector<Eigen::VectorXd> part;
        if (status.ok) status = frameErrors(at_reference, at_candidate, part);
        if (!status.ok) return status;
        for (size_t m = 0; m < errors.size() && m < part.size(); ++m) {
            if (part[m].size() == 0) continue;
            errors[m].conservativeResize(filled[m] + part[m].size());
            errors[m].segment(filled[m], part[m].size()) = part[m];
            filled[m] += part[m].size();
        }
    }
    return {};
}

bool anyTimes(const SampleTimes& times) {
    for (const Eigen::VectorXf& t : times.times_per_mesh)
        if (t.size() > 0) return true;
    return false;
}

void setErrorBetweenKeys(const std::vector<Eigen::VectorXd>& between_errors, Report& report) {
    report.max_error_between_keys = -1;
    for (const Eigen::VectorXd& e : between_errors)
        if (e.size() > 0) report.max_error_between_keys = std::max(report.max_error_between_keys, e.maxCoeff());
    report.max_error_between_keys_relative =
        report.max_error_between_keys >= 0 && report.diagonal > 0 ? report.max_error_between_keys / report.diagonal : 0;
}

Status frameErrors(const Scene& reference, const Scene& candidate, std::vector<Eigen::VectorXd>& per_mesh) {
    per_mesh.assign(reference.meshes.size(), Eigen::VectorXd());
    for (size_t m = 0; m < reference.meshes.size(); ++m) {
        const AnimatedMesh& ref = reference.meshes[m];
        if (ref.frames.rows() == 0) continue;
        const Eigen::Index V = ref.frames.cols(), F = ref.frames.rows() / 3;
        if (m >= candidate.meshes.size())
            return Status::error(ref.label + ": candidate has " + std::to_string(candidate.meshes.size()) +
                                 " mesh instances, expected at least " + std::to_string(m + 1));
        const AnimatedMesh& cand = candidate.meshes[m];
        const bool cand_static = cand.frames.rows() == 0;
        if ((cand_static ? cand.rest.cols() : cand.frames.cols()) != V ||
            (!cand_static && cand.frames.rows() != ref.frames.rows()))
            return Status::error(ref.label + ": candidate has other shapes than the reference (" +
                                 std::to_string(cand.frames.rows() / 3) + " frames of " +
                                 std::to_string(cand_static ? cand.rest.cols() : cand.frames.cols()) +
                                 " vertices, expected " + std::to_string(F) + " of " + std::to_string(V) + ")");
        per_mesh[m].resize(F);
        for (Eigen::Index k = 0; k < F; ++k) {
            const Eigen::Matrix3Xd a = ref.frames.middleRows(3 * k, 3).cast<double>();
            const Eigen::Matrix3Xd b = cand_static ? Eigen::Matrix3Xd(stillPose(cand).cast<double>())
                                                   : Eigen::Matrix3Xd(cand.frames.middleRows(3 * k, 3).cast<double>());
            per_mesh[m][k] = V > 0 ? std::sqrt((a - b).colwise().squaredNorm().maxCoeff()) : 0.0;
        }
    }
    return {};
}

int addKeysBetween(const Scene& scene, const SampleTimes& between, const std::vector<Eigen::VectorXd>& key_errors,
                   const std::vector<Eigen::VectorXd>& between_errors, double tolerance, SampleTimes& times) {
    int added = 0;
    times = SampleTimes();
    for (size_t m = 0; m < scene.meshes.size(); ++m) {
        const AnimatedMesh& mesh = scene.meshes[m];
        std::vector<float> merged;
        std::vector<ClipRange> clips;
        const bool measured = m < between.clips_per_mesh.size() && m < key_errors.size() &&
                              m < between_errors.size() && key_errors[m].size() == mesh.times.size() &&
                              between_errors[m].size() == between.times_per_mesh[m].size();
        // Keys are spent where the skin strays beyond both the tolerance and its largest error at a key: below
        // that, a key would not lower the file's largest error.
        const double worst_key = measured && key_errors[m].size() > 0 ? key_errors[m].maxCoeff() : 0.0;
        const double floor = std::max(tolerance * boundingDiagonal(mesh.rest), worst_key);
        for (size_t c = 0; c < mesh.clips.size(); ++c) {
            const ClipRange& clip = mesh.clips[c];
            ClipRange grown = clip;
            grown.first_frame = int(merged.size());
            const ClipRange* samples = measured && c < between.clips_per_mesh[m].size()
                                           ? &between.clips_per_mesh[m][c] : nullptr;
            int s = samples ? samples->first_frame : 0;
            const int s_end = samples ? samples->first_frame + samples->frame_count : 0;
            for (int k = clip.first_frame; k < clip.first_frame + clip.frame_count; ++k) {
                merged.push_back(mesh.times[k]);
                if (k + 1 >= clip.first_frame + clip.frame_count) break;
                // The worst sample between keys k and k + 1 becomes a key where it strays.
                double worst = -1;
                float at = 0;
                for (; s < s_end && between.times_per_mesh[m][s] < mesh.times[k + 1]; ++s) {
                    const float t = between.times_per_mesh[m][s];
                    if (t > mesh.times[k] && between_errors[m][s] > worst) {
                        worst = between_errors[m][s];
                        at = t;
                    }
                }
                if (worst > floor) {
                    merged.push_back(at);
                    ++added;
                }
            }
            grown.frame_count = int(merged.size()) - grown.first_frame;
            clips.push_back(grown);
        }
        times.times_per_mesh.push_back(Eigen::Map<const Eigen::VectorXf>(merged.data(), Eigen::Index(merged.size())));
        times.clips_per_mesh.push_back(std::move(clips));
    }
    return added;
}

std::vector<bool> framesAtKeys(const AnimatedMesh& mesh, const AnimatedMesh& keys) {
    std::vector<bool> at(size_t(mesh.times.size()), false);
    for (size_t c = 0; c < mesh.clips.size() && c < keys.clips.size(); ++c) {
        const ClipRange &clip = mesh.clips[c], &own = keys.clips[c];
        int o = own.first_frame;
        for (int k = clip.first_frame; k < clip.first_frame + clip.frame_count && k < mesh.times.size(); ++k) {
            while (o < own.first_frame + own.frame_count && o < keys.times.size() && keys.times[o] < mesh.times[k]) ++o;
            at[size_t(k)] = o < own.first_frame + own.frame_count && o < keys.times.size() && keys.times[o] == mesh.times[k];
        }
    }
    return at;
}

Status extendKeys(const AnimatedMesh& mesh, const AnimatedMesh& solved_at, Skinning& skinning) {
    const Eigen::Index F = mesh.frames.rows() / 3, old_F = solved_at.frames.rows() / 3;
    if (skinning.transforms.rows() != 3 * old_F || mesh.clips.size() != solved_at.clips.size())
        return Status::error(mesh.label + ": the skinning has " + std::to_string(skinning.transforms.rows() / 3) +
                             " frames and " + std::to_string(solved_at.clips.size()) + " clips, expected " +
                             std::to_string(old_F) + " and " + std::to_string(mesh.clips.size()));
    // Frame k of mesh is old frame from[k], or -1 (new: to fit), matched by time within each clip.
    std::vector<Eigen::Index> from(size_t(F), -1), added;
    for (size_t c = 0; c < mesh.clips.size(); ++c) {
        const ClipRange &clip = mesh.clips[c], &old = solved_at.clips[c];
        int o = old.first_frame;
        for (int k = clip.first_frame; k < clip.first_frame + clip.frame_count; ++k) {
            while (o < old.first_frame + old.frame_count && solved_at.times[o] < mesh.times[k]) ++o;
            if (o < old.first_frame + old.frame_count && solved_at.times[o] == mesh.times[k])
                from[size_t(k)] = o;
            else
                added.push_back(k);
        }
    }
    // The new frames alone, fitted with the weights fixed, starting from the nearest earlier key's transforms.
    AnimatedMesh fresh;
    fresh.rest = mesh.rest;
    fresh.frames.resize(3 * Eigen::Index(added.size()), mesh.frames.cols());
    Eigen::MatrixXd fresh_transforms(3 * Eigen::Index(added.size()), skinning.transforms.cols());
    for (size_t n = 0; n < added.size(); ++n) {
        const Eigen::Index k = added[n];
        fresh.frames.middleRows(3 * Eigen::Index(n), 3) = mesh.frames.middleRows(3 * k, 3);
        Eigen::Index start = 0;
        for (Eigen::Index e = k - 1; e >= 0; --e)
            if (from[size_t(e)] >= 0) {
                start = from[size_t(e)];
                break;
            }
        fresh_transforms.middleRows(3 * Eigen::Index(n), 3) = skinning.transforms.middleRows(3 * start, 3);
    }
    if (!added.empty()) fitFrames(fresh, skinning.weights, fresh_transforms, skinning.rigid);
    Eigen::MatrixXd transforms(3 * F, skinning.transforms.cols());
    size_t n = 0;
    for (Eigen::Index k = 0; k < F; ++k)
        transforms.middleRows(3 * k, 3) = from[size_t(k)] >= 0
                                              ? Eigen::MatrixXd(skinning.transforms.middleRows(3 * from[size_t(k)], 3))
                                              : Eigen::MatrixXd(fresh_transforms.middleRows(3 * Eigen::Index(n++), 3));
    keepIdentityBone(skinning, transforms);
    skinning.transforms = std::move(transforms);
    // Residual targets were fitted to the old frames; the caller fits them again (fitResidualTargets).
    skinning.targets.resize(0, 0);
    skinning.target_weights.resize(0, 0);
    skinning.target_defaults.resize(0);
    return {};
}

void fitStillPose(const AnimatedMesh& mesh, Skinning& skinning) {
    const Eigen::MatrixXd solved = std::move(skinning.still);
    skinning.still.resize(0, 0);
    const Eigen::Index B = skinning.transforms.cols() / 4;
    if (mesh.still.cols() == 0 || mesh.still.cols() != mesh.rest.cols() || B == 0) return;
    AnimatedMesh pose;
    pose.rest = mesh.rest;
    pose.frames = mesh.still;
    // From the solve's transforms for that pose (solveSkinning fits it as a frame), else the key nearest it (it
    // often is one), else the identity; a rigid fit needs a near start.
    Eigen::MatrixXd transforms(3, 4 * B);
    for (Eigen::Index j = 0; j < B; ++j) transforms.block<3, 4>(0, 4 * j) = Eigen::Matrix<double, 3, 4>::Identity();
    double nearest = solved.rows() == 3 && solved.cols() == 4 * B ? 0.0 : (mesh.still - mesh.rest).squaredNorm();
    if (nearest == 0.0) transforms = solved;
    for (Eigen::Index k = 0; k < std::min(mesh.frames.rows() / 3, skinning.transforms.rows() / 3); ++k) {
        const double d = (mesh.frames.middleRows(3 * k, 3) - mesh.still).squaredNorm();
        if (d < nearest) {
            nearest = d;
            transforms = skinning.transforms.middleRows(3 * k, 3);
        }
    }
    fitFrames(pose, skinning.weights, transforms, skinning.rigid);
    keepIdentityBone(skinning, transforms);
    skinning.still = std::move(transforms);
}

}  // namespace hyperskin
