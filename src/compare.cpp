// hyperskin: compareFiles(), `hyperskin report` as a library call: two animations evaluated at the reference's keys
// and between them. API and license in hyperskin.h.
#include "util/util.h"

#include <hyperskin/stages.h>

#include <Eigen/Core>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <string>
#include <system_error>
#include <vector>

namespace fs = std::filesystem;

namespace hyperskin {
namespace {

using Clock = std::chrono::steady_clock;
double secondsSince(Clock::time_point start) { return std::chrono::duration<double>(Clock::now() - start).count(); }

Status failure(const std::string& path, const std::string& message) {
    return Status::error(aboutFile(path, message), ErrorKind::input);
}

// Whether some vertex of instance m is more than a tenth of the diagonal away from the same-index vertex of the
// candidate at the first frame: the sign of a reordered candidate compared by index.
bool rearranged(const Scene& reference, const Scene& candidate, double diagonal) {
    for (size_t m = 0; m < reference.meshes.size() && m < candidate.meshes.size(); ++m) {
        const auto& a = reference.meshes[m].frames;
        const auto& b = candidate.meshes[m].frames;
        if (a.cols() != b.cols() || a.cols() == 0 || a.rows() < 3 || b.rows() < 3) continue;
        if ((a.topRows<3>() - b.topRows<3>()).colwise().norm().maxCoeff() > 0.1 * diagonal) return true;
    }
    return false;
}

// The largest vertex distance between the two files densely between both files' keys, into the report: a candidate
// with keys between the reference's (compress adds some) may part from the reference between any of them.
Status measureBetweenKeys(const std::string& reference_path, const std::string& candidate_path,
                          const Scene& reference, Report& report) {
    Scene candidate_keys;  // the candidate at its own key times
    ImportSettings own;
    own.include_static = true;
    std::vector<std::string> notes;  // given at the keys
    Status status = importGltf(candidate_path, own, candidate_keys, &notes);
    if (!status.ok) return failure(candidate_path, status.message);
    const SampleTimes between = betweenKeyTimes(reference, &candidate_keys);
    if (!anyTimes(between)) return {};  // no clip has two keys
    auto at = [&notes](const std::string& path) {
        return [&notes, path](const SampleTimes& times, Scene& scene) {
            ImportSettings settings;
            settings.include_static = true;
            settings.sample = &times;
            return importGltf(path, settings, scene, &notes);
        };
    };
    std::vector<Eigen::VectorXd> errors;
    status = errorsAtTimes(reference, between, at(reference_path), at(candidate_path), errors);
    if (!status.ok) return failure(candidate_path, "between the keys: " + status.message);
    setErrorBetweenKeys(errors, report);
    return {};
}

}  // namespace

Status compareFiles(const std::string& reference_path, const std::string& candidate_path,
                    const CompareSettings& settings, CompareResult& result) {
    result = CompareResult();
    const Clock::time_point start = Clock::now();
    std::error_code ec;
    if (!fs::exists(reference_path, ec)) return failure(reference_path, "no such file or folder");
    if (!fs::exists(candidate_path, ec)) return failure(candidate_path, "no such file or folder");
    try {
        Clock::time_point t = Clock::now();
        Scene reference;
        ImportSettings import;
        import.include_static = true;
        import.normals = true;  // the normal angles, where both files have normals
        std::vector<std::string> warnings;
        Status status = importAnimation(reference_path, "", import, reference, &warnings);
        for (const std::string& w : warnings) result.warnings.push_back(aboutFile(reference_path, w));
        if (!status.ok) return failure(reference_path, status.message);
        bool animated = false;
        for (const AnimatedMesh& mesh : reference.meshes) animated = animated || (mesh.animated && mesh.frames.rows() > 0);
        if (!animated) return failure(reference_path, "no animated mesh to compare");
        const double reference_seconds = secondsSince(t);

        // The candidate at the reference's key times, so that frame k of both is the same instant.
        t = Clock::now();
        SampleTimes sample;
        for (const AnimatedMesh& mesh : reference.meshes) {
            sample.times_per_mesh.push_back(mesh.times);
            sample.clips_per_mesh.push_back(mesh.clips);
        }
        import.sample = &sample;
        Scene candidate;
        warnings.clear();
        status = importAnimation(candidate_path, "", import, candidate, &warnings);
        for (const std::string& w : warnings) result.warnings.push_back(aboutFile(candidate_path, w));
        if (!status.ok) return failure(candidate_path, status.message);
        const double candidate_seconds = secondsSince(t);

        t = Clock::now();
        if (settings.match_vertices) {
            status = matchVertices(reference, candidate, &result.match_distance);
            if (!status.ok) return failure(candidate_path, status.message);
        }
        Report& report = result.report;
        status = compareScenes(reference, candidate, report);
        if (!status.ok) return failure(candidate_path, status.message);
        // Between the keys, where an engine interpolates each file its own way: not for OBJ frames, which have no
        // time between them, nor for a candidate whose vertices were matched (its order holds at the keys only).
        if (!settings.match_vertices && !fs::is_directory(reference_path, ec) && !fs::is_directory(candidate_path, ec)) {
            status = measureBetweenKeys(reference_path, candidate_path, reference, report);
            if (!status.ok) return status;
        }
        result.looks_reordered = !settings.match_vertices && rearranged(reference, candidate, report.diagonal);
        report.seconds = {{"reference", reference_seconds},
                          {"candidate", candidate_seconds},
                          {"compare", secondsSince(t)},
                          {"total", secondsSince(start)}};
    } catch (const std::exception& e) {
        return failure(candidate_path, std::string("unexpected failure: ") + e.what());
    }
    return {};
}

}  // namespace hyperskin
