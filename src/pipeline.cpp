// hyperskin: compress(), the whole job: the one place the stages are put in order. API and license in hyperskin.h.
//   import -> per instance: solve, round the weights, still pose -> per round of keys: normals, targets, write,
//   re-import and compare, midpoints between keys, add keys where the skin strays -> report.
#include "gltf/document.h"
#include "gltf/read.h"
#include "gltf/write.h"
#include "import/import.h"
#include "util/util.h"

#include <hyperskin/stages.h>

#include <Eigen/Core>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <new>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

namespace fs = std::filesystem;

namespace hyperskin {
namespace {

using Clock = std::chrono::steady_clock;
double secondsSince(Clock::time_point start) { return std::chrono::duration<double>(Clock::now() - start).count(); }

std::string lower(std::string s) {
    std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return char(std::tolower(c)); });
    return s;
}

// A number as typed (0.001, not 0.001000).
std::string shortNumber(double x) {
    char text[32];
    std::snprintf(text, sizeof text, "%g", x);
    return text;
}

std::string secondsText(double s) {
    char text[32];
    std::snprintf(text, sizeof text, "%.2f s", s);
    return text;
}

std::string percent(double fraction) {
    char text[64];
    std::snprintf(text, sizeof text, "%.3g%%", 100.0 * fraction);
    return text;
}

// Whether two paths name the same file: the same file on disk where both exist, else the same normalised path.
bool samePath(const std::string& a, const std::string& b) {
    std::error_code ec;
    if (fs::exists(a, ec) && fs::exists(b, ec)) return fs::equivalent(a, b, ec);
    return fs::weakly_canonical(fs::absolute(a), ec) == fs::weakly_canonical(fs::absolute(b), ec);
}

// The settings' limits on the solver's side: with rms_error the bone count is searched up to `bones`.
SolveSettings solveSettings(const CompressSettings& s, int vertices) {
    SolveSettings settings;
    settings.bones = std::min(s.bones, vertices);
    settings.influences = std::min(s.influences, settings.bones);
    settings.threads = s.threads;
    settings.refit_iterations = s.iterations;
    settings.weight_bits = s.weight_bits;
    settings.rigid = s.rigid;
    settings.rms_error = s.rms_error;
    return settings;
}

ExportSettings exportSettings(const CompressSettings& s, bool binary, const std::string& output_folder) {
    ExportSettings e;
    e.binary = binary;
    e.output_folder = output_folder;
    e.rigid = s.rigid;
    e.quantize_mesh = s.quantize_mesh;
    e.reorder_vertices = !s.keep_vertex_order;
    e.short_rotations = s.short_rotations;
    e.precise_scales = s.max_error > 0;  // the corrections assume the bones as solved
    e.position_bits = s.position_bits;
    e.compression = s.compression;
    return e;
}

// Where the run stands, for progress, warnings, cancelling, and the kind of an unexpected failure.
struct Run {
    const CompressSettings& settings;
    CompressResult& result;
    Clock::time_point start = Clock::now();
    ErrorKind stage_kind = ErrorKind::input;  // what an exception now means
    bool cancelled = false;

    bool reporting() const { return bool(settings.progress); }
    // A progress event; false (and cancelled set) when the callback asks to stop.
    bool progress(const std::string& stage, const std::string& text, int mesh = -1, double rms = -1,
                  int iteration = -1) {
        if (!settings.progress || cancelled) return !cancelled;
        CompressProgress p;
        p.stage = stage;
        p.text = text;
        p.mesh = mesh;
        p.rms = rms;
        p.solve_iteration = iteration;
        p.seconds = secondsSince(start);
        cancelled = !settings.progress(p);
        return !cancelled;
    }
    // Gives warnings about `path` and clears them.
    void warn(const std::string& path, std::vector<std::string>& warnings) {
        for (const std::string& w : warnings) {
            result.warnings.push_back(aboutFile(path, w));
            if (settings.warning) settings.warning(result.warnings.back());
        }
        warnings.clear();
    }
};

Status failure(ErrorKind kind, const std::string& path, const std::string& message) {
    return Status::error(aboutFile(path, message), kind);
}

Status cancelledStatus() { return Status::error("cancelled by the progress callback", ErrorKind::cancelled); }

// The output: its name in messages, GLB or .gltf, and for a file its folder (where input images may stay
// referenced by a .gltf; empty in memory: every image is embedded).
struct Output {
    std::string name;
    bool binary = true;
    std::string folder;
};

// The input: a file or folder on disk, or bytes in memory.
struct Input {
    std::string path;                                // file or folder; for bytes, their name in messages
    const std::vector<unsigned char>* bytes = nullptr;
    std::string rest_obj;
};

Status importInput(const Input& input, const ImportSettings& settings, Scene& scene,
                   std::vector<std::string>* warnings) {
    if (input.bytes) return importGltfBytes(*input.bytes, input.path, settings, scene, warnings);
    return importAnimation(input.path, input.rest_obj, settings, scene, warnings);
}

// The frames and clips of every instance of `scene`, to evaluate another file at the same times.
SampleTimes sampleTimesOf(const Scene& scene) {
    SampleTimes sample;
    for (const AnimatedMesh& mesh : scene.meshes) {
        sample.times_per_mesh.push_back(mesh.times);
        sample.clips_per_mesh.push_back(mesh.clips);
    }
    return sample;
}

int animatedCount(const Scene& scene) {
    int count = 0;
    for (const AnimatedMesh& mesh : scene.meshes) count += mesh.animated && mesh.frames.rows() > 0;
    return count;
}

// RMS vertex distance of the skinning (with its targets) over every frame; bones_only: over the vertices that bones
// move, not those at Skinning::identity_bone, which the targets alone place.
double rmsError(const AnimatedMesh& mesh, const Skinning& skinning, bool bones_only = false) {
    const Eigen::MatrixXd error = skinVertices(mesh, skinning) - mesh.frames.cast<double>();
    double sum = 0;
    Eigen::Index count = 0;
    for (Eigen::Index i = 0; i < error.cols(); ++i) {
        if (bones_only && atIdentityBone(skinning, i)) continue;
        sum += error.col(i).squaredNorm();
        count += error.rows() / 3;
    }
    return count > 0 ? std::sqrt(sum / double(count)) : 0.0;
}

// The skinned result of every instance (empty where it passes through), with what the report needs of the solve.
struct Solved {
    std::vector<Skinning> skinnings;
    std::vector<QuantizedSkin> quantized;
    SolveTimings timings;
    double quantize_seconds = 0;
    int bones = 0, influences = 0, meshes = 0;
    double rounding_before = 0, rounding_after = 0, rounding_count = 0;  // pooled squared errors
    // The bytes of the file with every instance kept as the input has it (keepWhereSmaller; 0: not measured): a
    // round of keys whose file is larger cannot win, and is the last.
    size_t kept_bytes = 0;
};

// Whether a written file meets the error targets: max_error at and between keys, rms_error at the keys.
bool meetsTargets(const Report& report, const CompressSettings& s) {
    const double worst = std::max(report.max_error_relative, report.max_error_between_keys_relative);
    return (s.max_error <= 0 || worst <= s.max_error * 1.001) &&
           (s.rms_error <= 0 || report.rms_relative <= s.rms_error * 1.001);
}

// Why instance m is not solved ("" if it is): engines cannot play it skinned, or (without reskin) the input moves it
// by a skin or its node alone, which is already a few bones' worth of data.
std::string unsolvedReason(const Scene& scene, size_t m, bool reskin) {
    const AnimatedMesh& mesh = scene.meshes[m];
    if (mesh.rest.cols() < 1) return "no vertices, passed through";
    const std::string unskinned = leftAsMorphTargets(scene, m);
    if (!unskinned.empty()) return unskinned + "; left as morph targets";
    if (!mesh.morph_animated && !reskin)
        return std::string(mesh.skinned ? "its skin" : "its node's animation") +
               " alone moves it in the input; kept as it is (reskin solves it)";
    return "";
}

// Whether unsolvedReason only keeps what the input has (no warning: nothing is wrong with it).
bool keptByDefault(const AnimatedMesh& mesh, bool reskin) {
    return mesh.rest.cols() > 0 && !mesh.instanced && !mesh.points_or_lines && !mesh.morph_animated && !reskin;
}

// Solves instance m, rounds its weights to the stored grid and fits its still pose.
Status solveInstance(const Scene& scene, size_t m, const std::string& which, const ExportSettings& export_settings,
                     Run& run, Solved& solved) {
    const CompressSettings& s = run.settings;
    const AnimatedMesh& mesh = scene.meshes[m];
    const int V = int(mesh.rest.cols());
    std::vector<std::string> warnings;
    if (mesh.points_or_lines) {
        warnings.push_back(mesh.label + ": it draws points or lines and is skinned with the other primitives of its "
                           "node; engines that skin them (Blender) play it, three.js draws it unskinned");
        run.warn(scene.path, warnings);
    }
    SolveSettings settings = solveSettings(s, V);
    if (s.bones > V && s.rms_error <= 0) {
        warnings.push_back(mesh.label + ": bones " + std::to_string(s.bones) + " exceeds its " + std::to_string(V) +
                           " vertices; using " + std::to_string(V) + " bones");
        run.warn(scene.path, warnings);
    }
    const int mesh_index = int(m);
    run.progress("solve", "solve" + which + ": " + mesh.label + ", " + std::to_string(V) + " vertices, " +
                              std::to_string(mesh.frames.rows() / 3) + " frames, " +
                              (s.rms_error > 0 ? "bones for rms_error " + shortNumber(s.rms_error) + " (at most " +
                                                     std::to_string(settings.bones) + ")"
                                               : std::to_string(settings.bones) + " bones") +
                              ", " + std::to_string(settings.influences) + " influences",
                 mesh_index);
    if (run.reporting())
        settings.progress = [&run, which, mesh_index](const SolveProgress& p) {
            char line[256];
            std::snprintf(line, sizeof line, "solve%s: %-7s iter %3d  rms %.4g  %.2f s", which.c_str(),
                          p.stage.c_str(), p.iteration, p.rms, p.seconds);
            return run.progress("solve:" + p.stage, line, mesh_index, p.rms, p.iteration);
        };
    run.stage_kind = ErrorKind::solve;
    SolveTimings timings;
    Skinning& skinning = solved.skinnings[m];
    Status status = solveSkinning(mesh, settings, skinning, &timings, &warnings);
    run.warn(scene.path, warnings);
    if (run.cancelled) return cancelledStatus();
    if (!status.ok) return failure(ErrorKind::solve, scene.path, aboutFile(mesh.label, status.message));
    const int bones = int(skinning.transforms.cols() / 4);
    solved.bones = std::max(solved.bones, bones);
    solved.influences = std::max(solved.influences, std::min(settings.influences, bones));
    if (s.rms_error > 0) run.progress("solve", "solve" + which + ": " + std::to_string(bones) + " bones", mesh_index);
    solved.timings.vertex += timings.vertex;
    solved.timings.flat += timings.flat;
    solved.timings.simplex += timings.simplex;
    solved.timings.refit += timings.refit;

    const Clock::time_point t = Clock::now();
    // The weight rounding's transform refit sees the rest positions the file will store.
    AnimatedMesh as_stored = mesh;
    as_stored.rest = storedRest(mesh, export_settings);
    // The stored positions are the rest taken back through the node's world transform: a singular one (a scale
    // of 0) gives none.
    if (!as_stored.rest.allFinite())
        return failure(ErrorKind::input, scene.path,
                       aboutFile(mesh.label, "its node's world transform is singular (a scale of 0?), so its positions "
                                             "cannot be stored in the mesh's own space, as Draco needs"));
    // Residual targets and corrections are stored in the mesh's own space too.
    if ((s.residual_targets > 0 || s.max_error > 0) &&
        !(std::abs(residualTargetGrid(mesh, export_settings).to_world.determinant()) > 0))
        return failure(ErrorKind::input, scene.path,
                       aboutFile(mesh.label, "its node's world transform is singular (a scale of 0?), so morph targets "
                                             "cannot be stored in the mesh's own space, as residual_targets and "
                                             "max_error need"));
    run.stage_kind = ErrorKind::solve;
    QuantizedSkin& quantized = solved.quantized[m];
    quantized = quantizeSkin(as_stored, s.weight_bits, skinning);
    fitStillPose(as_stored, skinning);  // with the weights as stored
    const double vertex_frames = double(V) * double(mesh.frames.rows() / 3);
    solved.rounding_before += vertex_frames * quantized.rms_before_refit * quantized.rms_before_refit;
    solved.rounding_after += vertex_frames * quantized.rms_after_refit * quantized.rms_after_refit;
    solved.rounding_count += vertex_frames;
    solved.quantize_seconds += secondsSince(t);
    char line[256];
    std::snprintf(line, sizeof line, "quantize%s: %d-bit weights, rms %.4g with the solved bones -> %.4g refitted, %.2f s",
                  which.c_str(), s.weight_bits, quantized.rms_before_refit, quantized.rms_after_refit, secondsSince(t));
    if (!run.progress("quantize", line, mesh_index)) return cancelledStatus();
    return {};
}

// Quantized positions are stored in the mesh's own space, through the inverse of its node's world transform: where
// that is singular (a scale of 0) for a mesh to solve, the file stores float positions instead, with a warning.
// Draco quantizes in that space too, and has no float form: the solve then refuses the mesh.
void keepPositionsStorable(const Scene& scene, Run& run, ExportSettings& export_settings) {
    if (!export_settings.quantize_mesh || export_settings.compression == Compression::draco) return;
    for (size_t m = 0; m < scene.meshes.size(); ++m) {
        const AnimatedMesh& mesh = scene.meshes[m];
        if (!mesh.animated || mesh.frames.rows() == 0 || !unsolvedReason(scene, m, run.settings.reskin).empty()) continue;
        if (storedRest(mesh, export_settings).allFinite()) continue;
        std::vector<std::string> warnings{mesh.label +
                                          ": its node's world transform is singular (a scale of 0?), so its positions "
                                          "cannot be quantized in the mesh's own space; the file stores float "
                                          "positions (quantized geometry off)"};
        run.warn(scene.path, warnings);
        export_settings.quantize_mesh = false;
        return;
    }
}

// Solves every animated instance that engines would play skinned; the others pass through (empty results).
Status solveScene(const Scene& scene, const ExportSettings& export_settings, Run& run, Solved& solved) {
    solved.skinnings.assign(scene.meshes.size(), Skinning());
    solved.quantized.assign(scene.meshes.size(), QuantizedSkin());
    int to_solve = 0;  // for the "solve 2/3" prefix
    for (size_t m = 0; m < scene.meshes.size(); ++m) {
        const AnimatedMesh& mesh = scene.meshes[m];
        to_solve += mesh.animated && mesh.frames.rows() > 0 && unsolvedReason(scene, m, run.settings.reskin).empty();
    }
    std::vector<std::string> warnings;
    for (size_t m = 0; m < scene.meshes.size(); ++m) {
        const AnimatedMesh& mesh = scene.meshes[m];
        if (!mesh.animated || mesh.frames.rows() == 0) continue;
        const std::string reason = unsolvedReason(scene, m, run.settings.reskin);
        if (!reason.empty()) {
            MeshChoice choice;
            choice.instance = int(m);
            choice.label = mesh.label;
            choice.written = "kept";
            choice.why = reason;
            run.result.report.mesh_choices.push_back(choice);
            if (keptByDefault(mesh, run.settings.reskin)) {
                if (!run.progress("solve", "solve: " + mesh.label + ": " + reason, int(m))) return cancelledStatus();
            } else {
                warnings.push_back(mesh.label + ": " + reason);
                run.warn(scene.path, warnings);
            }
            ++run.result.meshes_unsolved;
            continue;
        }
        MeshChoice choice;
        choice.instance = int(m);
        choice.label = mesh.label;
        choice.written = "skin";
        choice.why = run.settings.always_skin ? "skinned: always_skin" : "";
        run.result.report.mesh_choices.push_back(choice);
        ++solved.meshes;
        const std::string which =
            to_solve > 1 ? " " + std::to_string(solved.meshes) + "/" + std::to_string(to_solve) : "";
        const Status status = solveInstance(scene, m, which, export_settings, run, solved);
        if (!status.ok) return status;
        run.result.report.mesh_choices.back().bones = int(solved.skinnings[m].transforms.cols() / 4);
    }
    run.result.meshes_solved = solved.meshes;
    // Nothing to skin (no animation moves a mesh): the file is written through unsolved, as a build step over many
    // files expects, rather than refused.
    if (solved.meshes == 0) {
        bool all_kept = animatedCount(scene) > 0;
        for (const AnimatedMesh& mesh : scene.meshes)
            if (mesh.animated && mesh.frames.rows() > 0) all_kept = all_kept && keptByDefault(mesh, run.settings.reskin);
        if (all_kept) {
            if (!run.progress("solve", "solve: nothing to solve: skins or nodes alone move every animated mesh, and "
                                       "they are kept as they are (reskin solves them); written through"))
                return cancelledStatus();
        } else {
            warnings.push_back(animatedCount(scene) == 0
                                   ? "no animation moves a mesh: nothing to skin; written through unsolved"
                                   : "no animated mesh can be skinned: nothing to skin; written through unsolved");
            run.warn(scene.path, warnings);
        }
    }
    return {};
}

// The stored normals and normal targets of every solved instance (fitNormals), after its position targets: a vertex
// that falls back to the identity bone there is turned by it.
void fitRoundNormals(const Scene& scene, const ExportSettings& export_settings, Run& run, Solved& solved,
                     Report& report) {
    NormalTargetSettings settings;
    settings.tolerance = run.settings.normal_tolerance;
    settings.small_types = export_settings.quantize_mesh;
    if (export_settings.compression == Compression::draco) settings.max_targets = 0;  // Draco keeps no morph targets
    report.normal_targets = 0;  // this round's
    for (size_t m = 0; m < scene.meshes.size() && !run.cancelled; ++m) {
        Skinning& skinning = solved.skinnings[m];
        if (skinning.transforms.cols() == 0) continue;
        const Clock::time_point start = Clock::now();
        const NormalFit fit = fitNormals(scene.meshes[m], settings, skinning);
        report.normal_targets = std::max(report.normal_targets, fit.targets);
        if (fit.targets == 0 || !run.reporting()) continue;
        char line[300];
        std::snprintf(line, sizeof line,
                      "normals%s: %d normal morph targets (%d vertices), worst frame's mean %.3g -> %.3g degrees, "
                      "largest %.3g -> %.3g, %.2f s",
                      scene.meshes.size() > 1 ? (" " + std::to_string(m)).c_str() : "", fit.targets, fit.vertices,
                      fit.frame_mean_before, fit.frame_mean_after, fit.max_before, fit.max_after, secondsSince(start));
        run.progress("targets", line, int(m));
    }
}

// The stored normals and the morph targets fitted after the skin, at this round's keys.
void fitRound(const Scene& scene, const Scene& input_keys, int round,
                                      const ExportSettings& export_settings, Run& run, Solved& solved, Report& report) {
    const CompressSettings& s = run.settings;
    report.corrected_vertices = 0;  // this round's (the last round's are the file's)
    report.correction_targets = 0;
    if (s.residual_targets == 0 && s.max_error <= 0)
        return fitRoundNormals(scene, export_settings, run, solved, report);
    for (size_t m = 0; m < scene.meshes.size() && !run.cancelled; ++m) {
        Skinning& skinning = solved.skinnings[m];
        if (skinning.transforms.cols() == 0) continue;
        const Clock::time_point start = Clock::now();
        AnimatedMesh as_stored = scene.meshes[m];
        as_stored.rest = storedRest(scene.meshes[m], export_settings);
        // For the progress line only: the bones' error (the vertices at the identity bone are the targets' alone).
        const double before = run.reporting() ? rmsError(as_stored, skinning, true) : 0.0;
        // Fitted to the input's keys; keys added between them get weights only.
        const std::vector<bool> input_frames = round > 0 && m < input_keys.meshes.size()
                                                   ? framesAtKeys(scene.meshes[m], input_keys.meshes[m])
                                                   : std::vector<bool>();
        TargetSettings target_settings;
        target_settings.residual_targets = s.residual_targets;
        target_settings.unit_weights = !s.signed_target_weights;
        target_settings.max_vertex_error = s.max_error;
        const TargetFit fit = fitTargets(as_stored, residualTargetGrid(scene.meshes[m], export_settings),
                                         target_settings, input_frames, skinning, solved.quantized[m]);
        report.corrected_vertices += fit.corrected;
        report.correction_targets = std::max(report.correction_targets, fit.correction_targets);
        report.fallback_vertices += fit.fallback_vertices;  // every round's: they stay at the identity bone
        report.residual_targets = std::max(report.residual_targets, fit.residual_targets);
        if (run.reporting()) {
            char line[400];
            std::snprintf(line, sizeof line,
                          "targets%s: %d residual + %d key-correction morph targets (%lld vertex-keys%s), rms %.4g "
                          "-> %.4g, %.2f s",
                          scene.meshes.size() > 1 ? (" " + std::to_string(m)).c_str() : "", fit.residual_targets,
                          fit.correction_targets, (long long)fit.corrected,
                          fit.fallback_vertices > 0
                              ? (", " + std::to_string(fit.fallback_vertices) + " vertices to the identity bone").c_str()
                              : "",
                          before, rmsError(as_stored, skinning), secondsSince(start));
            run.progress("targets", line, int(m));
        }
    }
    fitRoundNormals(scene, export_settings, run, solved, report);
}

// The written file as an engine loads it: re-imported (at `sample`, or its own keys) with the writer's vertex
// reordering undone.
Status importWritten(const std::vector<unsigned char>& bytes, const Output& output, const SampleTimes* sample,
                     const std::vector<std::vector<uint32_t>>& vertex_order, bool normals, Scene& written) {
    ImportSettings settings;
    settings.include_static = true;
    settings.sample = sample;
    settings.normals = normals;
    std::vector<std::string> notes;  // the written file's own import notes are not the user's concern
    // A file's images may stay beside it (ExportSettings::output_folder): read back as the file at its path.
    Status status = output.folder.empty() ? importGltfBytes(bytes, output.name, settings, written, &notes)
                                          : importGltfBytesAt(bytes, output.name, settings, written, &notes);
    if (status.ok && sample) status = restoreVertexOrder(vertex_order, written);
    return status;
}

// Fills the report's byte counts and the solve's rounding errors.
void reportSizes(const ExportStats& stats, const Solved& solved, Report& report) {
    report.bones = solved.bones;
    report.influences = solved.influences;
    report.output_bytes = stats.file_bytes;
    report.animation_bytes = stats.animation_bytes;
    report.skin_bytes = stats.skin_bytes;
    report.inverse_bind_bytes = stats.inverse_bind_bytes;
    report.target_bytes = stats.target_bytes;
    report.geometry_bytes = stats.geometry_bytes;
    if (solved.rounding_count > 0) {
        report.rounding_rms_before = std::sqrt(solved.rounding_before / solved.rounding_count);
        report.rounding_rms_after = std::sqrt(solved.rounding_after / solved.rounding_count);
    }
}

// Compares the written bytes with the input at its keys (the report), and returns per instance and key the largest
// vertex distance.
Status evaluateRound(const Scene& scene, const std::vector<unsigned char>& bytes, const Output& output,
                     const ExportStats& stats, const Solved& solved,
                     Report& report,
                     std::vector<Eigen::VectorXd>& key_errors) {
    const SampleTimes sample = inOutput(sampleTimesOf(scene), stats.animation_index);
    Scene written;
    // No animated mesh: nothing to sample. Meshes kept as the input has them are compared too (to round-off).
    const bool compared = animatedCount(scene) > 0;
    Status status = importWritten(bytes, output, compared ? &sample : nullptr, stats.vertex_order, true, written);
    if (!status.ok) return status;
    reportSizes(stats, solved, report);
    if (!compared) {
        report.input_bytes = scene.input_bytes;
        if (written.meshes.size() != scene.meshes.size())
            return Status::error(std::to_string(written.meshes.size()) + " mesh instances instead of " +
                                 std::to_string(scene.meshes.size()));
        return {};
    }
    status = compareScenes(scene, written, report);
    if (status.ok) status = frameErrors(scene, written, key_errors);
    return status;
}

// The written file at its own key times (a joint may be keyed more densely than the input), its clips numbered as the
// input's animations, for betweenKeyTimes: the instants between the keys of both, as `report INPUT OUTPUT` takes them.
Status writtenAtOwnKeys(const std::vector<unsigned char>& bytes, const Output& output, const ExportStats& stats,
                        Scene& written) {
    Status status = importWritten(bytes, output, nullptr, stats.vertex_order, false, written);
    if (!status.ok || stats.animation_index.empty()) return status;
    for (AnimatedMesh& mesh : written.meshes)
        for (ClipRange& clip : mesh.clips) {
            const auto in_input = std::find(stats.animation_index.begin(), stats.animation_index.end(), clip.animation);
            clip.animation = in_input != stats.animation_index.end() ? int(in_input - stats.animation_index.begin()) : -1;
        }
    return {};
}

// The largest vertex distance, per instance and instant of `between` (betweenKeyTimes of the input's scene), between
// the input and the written bytes. Empty when there are none.
Status betweenKeys(const Input& input, const Scene& scene, const std::vector<unsigned char>& bytes,
                   const Output& output, const SampleTimes& between, const ExportStats& stats,
                   std::vector<Eigen::VectorXd>& errors) {
    errors.clear();
    if (!anyTimes(between)) return {};  // no clip has two keys
    // Both files' import notes were given (or do not concern the user) at the keys.
    const EvaluateAt reference = [&](const SampleTimes& times, Scene& at) {
        ImportSettings settings;
        settings.include_static = true;
        settings.sample = &times;
        std::vector<std::string> notes;
        return importInput(input, settings, at, &notes);
    };
    const EvaluateAt written = [&](const SampleTimes& times, Scene& at) {
        const SampleTimes in_output = inOutput(times, stats.animation_index);
        return importWritten(bytes, output, &in_output, stats.vertex_order, false, at);
    };
    return errorsAtTimes(scene, between, reference, written, errors);
}

// The input at more key times (`more`, addKeysBetween's), with every solved skinning extended to them.
Status extendToKeys(const Input& input, const SampleTimes& more, const ExportSettings& export_settings,
                    const Scene& scene, Solved& solved, Scene& denser) {
    ImportSettings settings;
    settings.include_static = true;
    settings.sample = &more;
    settings.normals = true;  // for fitRestNormals at the added keys too
    std::vector<std::string> notes;  // given at the input's own keys
    Status status = importInput(input, settings, denser, &notes);
    for (size_t m = 0; status.ok && m < scene.meshes.size(); ++m) {
        if (solved.skinnings[m].transforms.cols() == 0) continue;
        AnimatedMesh as_stored = denser.meshes[m];
        as_stored.rest = storedRest(denser.meshes[m], export_settings);
        status = extendKeys(as_stored, scene.meshes[m], solved.skinnings[m]);
    }
    return status;
}

// How far the written file may stray between keys before a key is added there: the key tolerance, or the bound at
// the keys (max_error) where that is tighter, so that the bound holds between keys too.
double betweenTolerance(const CompressSettings& s) {
    return s.max_error > 0 ? std::min(s.key_tolerance, s.max_error) : s.key_tolerance;
}

struct Seconds {
    double import = 0, export_ = 0, evaluate = 0, between = 0;
};

// A written file of one round of keys, as measured.
struct RoundResult {
    double worst = std::numeric_limits<double>::infinity();  // largest error at and between keys, share of D
    std::vector<unsigned char> bytes;
    ExportStats stats;
    Report report;
};

// The choice of representation, by measuring: for each skinned instance in turn, the file written with it kept as the
// input has it (its morph targets, or its skin) instead; where that file is smaller, the instance is kept. A kept
// instance plays as the input does, so it can only be more faithful. `bytes` and `stats` are the file as chosen.
Status keepWhereSmaller(const Scene& scene, const ExportSettings& export_settings, Run& run, Solved& solved,
                        std::vector<unsigned char>& bytes, ExportStats& stats) {
    std::vector<MeshChoice>& choices = run.result.report.mesh_choices;
    for (size_t m = 0; m < scene.meshes.size(); ++m) {
        if (solved.skinnings[m].transforms.cols() == 0) continue;
        auto choice = std::find_if(choices.begin(), choices.end(),
                                   [m](const MeshChoice& c) { return c.instance == int(m); });
        Skinning skinning = std::move(solved.skinnings[m]);
        solved.skinnings[m] = Skinning();
        std::vector<unsigned char> kept;
        ExportStats kept_stats;
        std::vector<std::string> notes;  // given with the first write
        const Status status =
            writeGltfBytes(scene, solved.skinnings, solved.quantized, export_settings, kept, &kept_stats, &notes);
        if (!status.ok) return status;
        const bool smaller = kept.size() < bytes.size();
        if (choice != choices.end()) {
            choice->skin_file_bytes = int64_t(bytes.size());
            choice->kept_file_bytes = int64_t(kept.size());
            choice->written = smaller ? "kept" : "skin";
            choice->why = std::string(smaller ? "kept as the input has it: " : "skinned: ") +
                          std::to_string(smaller ? kept.size() : bytes.size()) + " bytes of file against " +
                          std::to_string(smaller ? bytes.size() : kept.size()) + (smaller ? " skinned" : " kept");
        }
        if (!smaller) {
            solved.skinnings[m] = std::move(skinning);
            continue;
        }
        solved.quantized[m] = QuantizedSkin();
        bytes = std::move(kept);
        stats = std::move(kept_stats);
        if (!run.progress("choose", "choose: " + scene.meshes[m].label + ": " + choice->why, int(m)))
            return cancelledStatus();
    }
    // The file with every instance kept, for the key rounds' bound.
    std::vector<Skinning> none(solved.skinnings.size());
    std::vector<unsigned char> all_kept;
    std::vector<std::string> notes;
    if (writeGltfBytes(scene, none, solved.quantized, export_settings, all_kept, nullptr, &notes).ok)
        solved.kept_bytes = all_kept.size();
    // The bones and influences of the skins written.
    solved.bones = solved.influences = 0;
    for (size_t m = 0; m < scene.meshes.size(); ++m) {
        const Skinning& skinning = solved.skinnings[m];
        if (skinning.transforms.cols() == 0) continue;
        const int bones = int(skinning.transforms.cols() / 4);
        solved.bones = std::max(solved.bones, bones);
        solved.influences = std::max(solved.influences, std::min(run.settings.influences, bones));
        for (MeshChoice& c : choices)
            if (c.instance == int(m)) c.bones = bones;
    }
    for (MeshChoice& c : choices)
        if (c.written == "kept") c.bones = 0;
    run.result.meshes_solved = 0;
    for (const Skinning& skinning : solved.skinnings) run.result.meshes_solved += skinning.transforms.cols() > 0;
    run.result.meshes_unsolved += solved.meshes - run.result.meshes_solved;
    // Nothing skinned: the targets, corrections and rounding of the skins fitted are not in the file.
    if (run.result.meshes_solved == 0) {
        Report& report = run.result.report;
        report.residual_targets = report.correction_targets = report.normal_targets = 0;
        report.corrected_vertices = report.fallback_vertices = 0;
        solved.rounding_before = solved.rounding_after = solved.rounding_count = 0;
    }
    return {};
}

// Rounds of keys: write, re-import and compare, and where the written skin strays from the input between two keys,
// the worst instant there becomes a key too, its bones fitted with the weights kept, and the file is written again.
// On return `bytes` is the round's file with the smallest largest error (a key's new corrections can stray more than
// what they fixed), `stats` and `report` its own, and `input_keys` the input at its own keys once keys were added.
Status writeRounds(const Input& input, const Output& output, const ExportSettings& export_settings, Run& run,
                   Solved& solved, Scene& scene, Scene& input_keys, Report& report, std::vector<unsigned char>& bytes,
                   ExportStats& stats, Seconds& seconds) {
    const CompressSettings& s = run.settings;
    RoundResult best;
    auto remember = [&]() {
        const double worst = std::max(report.max_error_relative, report.max_error_between_keys_relative);
        if (!(worst < best.worst)) return;
        best.worst = worst;
        best.bytes = bytes;
        best.stats = stats;
        best.report = report;
    };
    for (int round = 0;; ++round) {
        run.stage_kind = ErrorKind::output;
        Clock::time_point t = Clock::now();
        stats = ExportStats();
        fitRound(scene, input_keys, round, export_settings, run, solved, report);
        if (run.cancelled) return cancelledStatus();
        std::vector<std::string> warnings;
        Status status =
            writeGltfBytes(scene, solved.skinnings, solved.quantized, export_settings, bytes, &stats, &warnings);
        if (round > 0) warnings.clear();  // the same notes on the input as in round 0
        run.warn(output.name, warnings);
        if (!status.ok) return failure(ErrorKind::output, output.name, status.message);
        // OBJ frames have no representation to keep: the file is built from the skin.
        if (round == 0 && !s.always_skin && scene.document) {
            status = keepWhereSmaller(scene, export_settings, run, solved, bytes, stats);
            if (run.cancelled) return cancelledStatus();
            if (!status.ok) return failure(ErrorKind::output, output.name, status.message);
        }
        seconds.export_ += secondsSince(t);
        if (!run.progress("export", "export: " + std::to_string(stats.file_bytes) + " bytes, " +
                                        secondsText(secondsSince(t))))
            return cancelledStatus();

        // Evaluate what was written, as `hyperskin report INPUT OUTPUT` would: an output that does not read back is
        // not a result.
        t = Clock::now();
        std::vector<Eigen::VectorXd> key_errors;
        status = evaluateRound(scene, bytes, output, stats, solved, report, key_errors);
        if (!status.ok)
            return failure(ErrorKind::output, output.name,
                           "the written file does not read back as the input's animation: " + status.message);
        seconds.evaluate += secondsSince(t);
        if (solved.meshes > 0 && run.reporting()) {
            char line[200];
            std::snprintf(line, sizeof line,
                          "evaluate: the file as read back: rms %.4g (the solve's error with the storage's rounding), "
                          "%s",
                          report.rms, secondsText(secondsSince(t)).c_str());
            if (!run.progress("evaluate", line)) return cancelledStatus();
        }

        // Between the keys: the input and the written file densely between every two keys. OBJ frames say
        // nothing about the time between them.
        if (solved.meshes == 0 || (!input.bytes && fs::is_directory(input.path))) return {};
        t = Clock::now();
        Scene written_keys;
        status = writtenAtOwnKeys(bytes, output, stats, written_keys);
        if (!status.ok)
            return failure(ErrorKind::output, output.name, "the written file does not read back: " + status.message);
        const SampleTimes between = betweenKeyTimes(scene, &written_keys);
        std::vector<Eigen::VectorXd> between_errors;
        status = betweenKeys(input, scene, bytes, output, between, stats, between_errors);
        if (!status.ok)
            return failure(ErrorKind::output, output.name, "the written file does not read back between its keys: " +
                                                        status.message);
        setErrorBetweenKeys(between_errors, report);
        SampleTimes more;
        const bool beaten = solved.kept_bytes > 0 && bytes.size() > solved.kept_bytes;
        if (beaten && round < s.key_rounds &&
            !run.progress("keys", "keys: the file (" + std::to_string(bytes.size()) + " bytes) is larger than every "
                                  "mesh kept (" + std::to_string(solved.kept_bytes) + "): no more keys added"))
            return cancelledStatus();
        const int added = round < s.key_rounds && s.key_tolerance > 0 && !beaten
                              ? addKeysBetween(scene, between, key_errors, between_errors, betweenTolerance(s), more)
                              : 0;
        remember();
        if (added == 0) {
            seconds.between += secondsSince(t);
            bytes = std::move(best.bytes);
            stats = std::move(best.stats);
            report = std::move(best.report);
            return {};
        }
        if (!run.progress("keys", "keys: the skin strays up to " + percent(report.max_error_between_keys_relative) +
                                      " of the diagonal between keys; " + std::to_string(added) + " key(s) added there"))
            return cancelledStatus();
        report.keys_added += added;
        run.stage_kind = ErrorKind::input;
        Scene denser;
        status = extendToKeys(input, more, export_settings, scene, solved, denser);
        if (!status.ok) return failure(ErrorKind::input, input.path, status.message);
        if (round == 0) input_keys = std::move(scene);
        scene = std::move(denser);
        seconds.between += secondsSince(t);
    }
}

// After the key rounds, which add keys and corrections to the skins: where the file with every instance kept as the
// input has it is smaller than the one written, that file is the result, measured anew at the input's keys.
Status keepAllWhereSmaller(const Input& input, const Output& output, const ExportSettings& export_settings, Run& run,
                           Solved& solved, Scene& scene, Scene& input_keys, Report& report,
                           std::vector<unsigned char>& bytes, ExportStats& stats, Seconds& seconds) {
    if (run.settings.always_skin || !scene.document) return {};
    std::vector<Skinning> none(solved.skinnings.size());
    bool skinned = false;
    for (const Skinning& skinning : solved.skinnings) skinned = skinned || skinning.transforms.cols() > 0;
    if (!skinned) return {};
    std::vector<unsigned char> kept;
    ExportStats kept_stats;
    std::vector<std::string> notes;  // given with the first write
    const Status status = writeGltfBytes(scene, none, solved.quantized, export_settings, kept, &kept_stats, &notes);
    if (!status.ok) return failure(ErrorKind::output, output.name, status.message);
    // A file that misses the error targets is no result where the kept one (the input's own motion, to the grid's
    // rounding) can meet them, whatever its size.
    const bool missed = (run.settings.max_error > 0 || run.settings.rms_error > 0) && !meetsTargets(report, run.settings);
    if (kept.size() >= bytes.size() && !missed) return {};
    const size_t skinned_bytes = bytes.size();
    if (!run.progress("choose", "choose: every mesh kept as the input has it: " + std::to_string(kept.size()) +
                                    " bytes against " + std::to_string(skinned_bytes) + " skinned after the key rounds" +
                                    (missed ? ", which miss the error targets" : "")))
        return cancelledStatus();
    solved.skinnings = std::move(none);
    for (QuantizedSkin& q : solved.quantized) q = QuantizedSkin();
    if (report.keys_added > 0) scene = std::move(input_keys);
    std::vector<MeshChoice> choices = std::move(report.mesh_choices);
    report = Report();
    solved.bones = solved.influences = 0;
    solved.rounding_before = solved.rounding_after = solved.rounding_count = 0;
    Scene unused;
    Status measured = writeRounds(input, output, export_settings, run, solved, scene, unused, report, bytes, stats,
                                  seconds);
    if (!measured.ok) return measured;
    for (MeshChoice& choice : choices) {
        if (choice.written != "skin") continue;
        choice.written = "kept";
        choice.bones = 0;
        choice.why = "kept as the input has it: " + std::to_string(bytes.size()) + " bytes of file against " +
                     std::to_string(skinned_bytes) + " skinned after the key rounds" +
                     (missed ? ", which miss the error targets" : "");
    }
    report.mesh_choices = std::move(choices);
    run.result.meshes_unsolved += run.result.meshes_solved;
    run.result.meshes_solved = 0;
    return {};
}

// The input's own bytes, where writing them as they are is a valid result: a self-contained file (no external
// buffers or images) in the output's container, compressed only as asked, that imported without a note (nothing
// repaired). Empty otherwise.
std::vector<unsigned char> inputAsOutput(const Input& input, const Output& output, const Scene& scene,
                                         bool import_notes, Compression compression) {
    std::vector<unsigned char> original;
    if (import_notes || !scene.document) return original;
    // What the validator asks of every file that hyperskin's own writer fixes on the way: POSITION bounds.
    const tinygltf::Model& model = scene.document->model;
    for (const tinygltf::Mesh& mesh : model.meshes)
        for (const tinygltf::Primitive& primitive : mesh.primitives) {
            const auto position = primitive.attributes.find("POSITION");
            if (position == primitive.attributes.end() || position->second < 0 ||
                size_t(position->second) >= model.accessors.size())
                continue;
            const tinygltf::Accessor& accessor = model.accessors[size_t(position->second)];
            if (accessor.minValues.size() != 3 || accessor.maxValues.size() != 3) return original;
        }
    if (input.bytes) {
        original = *input.bytes;
    } else {
        std::error_code ec;
        if (fs::is_directory(input.path, ec)) return original;
        if (!readFileBytes(input.path, input.path, scene.input_bytes, original).ok) original.clear();
    }
    const bool glb = original.size() >= 4 && std::equal(original.begin(), original.begin() + 4, "glTF");
    if (int64_t(original.size()) != scene.input_bytes || glb != output.binary) original.clear();
    // A compressed input only where that compression is asked for: a loader chosen for the output's codec may lack
    // the input's. The name anywhere in the bytes counts (a conservative test: the copy is then not taken).
    auto names = [&original](const std::string& extension) {
        return std::search(original.begin(), original.end(), extension.begin(), extension.end()) != original.end();
    };
    const bool meshopt = names("EXT_meshopt_compression") || names("KHR_meshopt_compression");
    const bool draco = names("KHR_draco_mesh_compression");
    if ((meshopt && compression != Compression::meshopt) || (draco && compression != Compression::draco))
        original.clear();
    return original;
}

// Where the file written is no smaller than the input and the input itself is a valid result, the input is written as
// it is: a compressor never makes a file bigger. The report is then of the input against itself.
Status keepInputWhereSmaller(const Input& input, const Output& output, const Scene& scene, bool import_notes, Run& run,
                             std::vector<unsigned char>& bytes) {
    Report& report = run.result.report;
    if ((run.settings.always_skin && run.result.meshes_solved > 0) || scene.input_bytes <= 0 ||
        int64_t(bytes.size()) < scene.input_bytes)
        return {};
    std::vector<unsigned char> original = inputAsOutput(input, output, scene, import_notes, run.settings.compression);
    if (original.empty()) return {};
    const SampleTimes sample = sampleTimesOf(scene);
    Scene written;
    Status status = importWritten(original, output, &sample, {}, true, written);
    Report measured;
    if (status.ok) status = compareScenes(scene, written, measured);
    if (!status.ok && animatedCount(scene) > 0) return {};  // it does not compare with itself: keep the file written
    if (!status.ok) measured = report;  // nothing animated to compare: the report as it was, with the copy's size
    const int64_t written_bytes = int64_t(bytes.size());
    measured.input_bytes = scene.input_bytes;
    measured.output_bytes = int64_t(original.size());
    measured.max_error_between_keys = measured.max_error_between_keys_relative = 0;  // the same bytes play the same
    measured.seconds = report.seconds;
    measured.mesh_choices = std::move(report.mesh_choices);
    for (MeshChoice& choice : measured.mesh_choices) {
        choice.written = "kept";
        choice.bones = 0;
        choice.why = "the input file as it is: " + std::to_string(original.size()) + " bytes against " +
                     std::to_string(written_bytes) + " written";
    }
    report = std::move(measured);
    run.result.meshes_unsolved += run.result.meshes_solved;
    run.result.meshes_solved = 0;
    bytes = std::move(original);
    if (!run.progress("choose", "choose: the input (" + std::to_string(bytes.size()) + " bytes) is no larger than "
                                "the file written (" + std::to_string(written_bytes) + "): written as it is"))
        return cancelledStatus();
    return {};
}


// Whether the input's bytes name `text` anywhere (its JSON names the extensions it uses).
bool inputNames(const Input& input, const std::string& text) {
    std::vector<unsigned char> bytes;
    if (input.bytes) {
        bytes = *input.bytes;
    } else {
        std::error_code ec;
        if (fs::is_directory(input.path, ec) || !readFileBytes(input.path, input.path, int64_t(4) << 30, bytes).ok)
            return false;
    }
    return std::search(bytes.begin(), bytes.end(), text.begin(), text.end()) != bytes.end();
}

// The whole job from an input to the bytes of the written file.
Status compressToBytes(const Input& input, const Output& output, Run& run, std::vector<unsigned char>& bytes) {
    const std::string& output_name = output.name;
    const CompressSettings& s = run.settings;
    Report& report = run.result.report;
    Seconds seconds;

    // Import. include_static keeps every instance, so instance m of the input is instance m of the output.
    run.stage_kind = ErrorKind::input;
    Clock::time_point t = Clock::now();
    Scene scene;
    ImportSettings import_settings;
    import_settings.include_static = true;
    import_settings.normals = true;  // the solve fits them
    std::vector<std::string> warnings;
    Status status = importInput(input, import_settings, scene, &warnings);
    const bool import_notes = !warnings.empty();
    run.warn(input.path, warnings);
    if (!status.ok) return failure(ErrorKind::input, input.path, status.message);
    seconds.import = secondsSince(t);
    if (scene.document) {
        run.result.input_files = scene.document->files_read;
        for (const std::string& file : run.result.input_files)
            if (!output.folder.empty() && samePath(file, output.name))
                return Status::error("output_path " + output.name + ": is " + file +
                                         ", which the input reads (the output would replace it)",
                                     ErrorKind::settings);
    }
    if (!run.progress("import", "import: " + std::to_string(scene.meshes.size()) + " instance(s), " +
                                    std::to_string(animatedCount(scene)) + " animated, " +
                                    secondsText(seconds.import)))
        return cancelledStatus();

    ExportSettings export_settings = exportSettings(s, output.binary, output.folder);
    keepPositionsStorable(scene, run, export_settings);
    if (s.influences > 4) {
        warnings.push_back("influences " + std::to_string(s.influences) + ": the influences after the first 4 are "
                           "stored in JOINTS_1/WEIGHTS_1, which three.js does not read (it plays the first 4, "
                           "normalised); Blender and the glTF specification use every set, as the report does");
        run.warn(output_name, warnings);
    }
    Solved solved;
    status = solveScene(scene, export_settings, run, solved);
    if (!status.ok) return status;

    ExportStats stats;
    Scene input_keys;  // once keys were added: the input at its own key times, which the report measures
    status = writeRounds(input, output, export_settings, run, solved, scene, input_keys, report, bytes, stats,
                         seconds);
    if (!status.ok) return status;
    status = keepAllWhereSmaller(input, output, export_settings, run, solved, scene, input_keys, report, bytes, stats,
                                 seconds);
    if (!status.ok) return status;
    // The report measures at the input's key times, as `hyperskin report INPUT OUTPUT` does.
    if (report.keys_added > 0) {
        t = Clock::now();
        const SampleTimes sample = inOutput(sampleTimesOf(input_keys), stats.animation_index);
        Scene written;
        status = importWritten(bytes, output, &sample, stats.vertex_order, true, written);
        if (status.ok) status = compareScenes(input_keys, written, report);
        if (!status.ok)
            return failure(ErrorKind::output, output_name,
                           "the written file does not read back as the input's animation: " + status.message);
        seconds.evaluate += secondsSince(t);
    }
    status = keepInputWhereSmaller(input, output, report.keys_added > 0 ? input_keys : scene, import_notes, run, bytes);
    if (!status.ok) return status;
    if (report.output_bytes > scene.input_bytes && scene.input_bytes > 0) {
        std::string why = "the skins and their keys cost more than the input's morph targets";
        if (s.always_skin && run.result.meshes_solved > 0)
            why = "always_skin skins every mesh, also where keeping it writes fewer bytes";
        else if (!output.binary) why = "a .gltf embeds its buffers as base64, a third more bytes than a .glb";
        else if (s.compression == Compression::none && inputNames(input, "EXT_meshopt_compression"))
            why = "the input is meshopt-compressed and the output is not (compression meshopt keeps that)";
        else if (s.compression == Compression::none && inputNames(input, "KHR_draco_mesh_compression"))
            why = "the input is Draco-compressed and the output is not (compression draco or meshopt)";
        else if (import_notes) why = "the input was repaired on reading (see its notes), so it is not written as it is";
        warnings.push_back("the written file has " + std::to_string(report.output_bytes) + " bytes, more than the "
                           "input's " + std::to_string(scene.input_bytes) + ": " + why);
        run.warn(output_name, warnings);
    }
    // The budget is met by the solve, in double; the file stores floats (and, where asked, quantized positions and
    // rotations), which add their own error. Where that pushes the file past the budget, say so.
    if (s.rms_error > 0 && solved.meshes > 0 && report.rms_relative > s.rms_error * 1.001) {
        char rms[32];
        std::snprintf(rms, sizeof rms, "%.3g", report.rms_relative);
        warnings.push_back("the written file's RMS error is " + std::string(rms) + " of the diagonal, above rms_error " +
                           shortNumber(s.rms_error) + ": the solve met it; the file's float or quantized storage adds "
                           "the rest");
        run.warn(output_name, warnings);
    }
    report.max_error_target = s.max_error;
    report.rms_error_target = s.rms_error;
    report.targets_met = meetsTargets(report, s);
    if (!report.targets_met) {
        warnings.push_back("the written file misses the error targets (max error " +
                           percent(std::max(report.max_error_relative, report.max_error_between_keys_relative)) +
                           ", RMS " + percent(report.rms_relative) + " of the diagonal): more bones, residual_targets "
                           "or a looser target");
        run.warn(output_name, warnings);
    }
    report.seconds = {{"import", seconds.import},           {"solve_vertex", solved.timings.vertex},
                      {"solve_flat", solved.timings.flat},   {"solve_simplex", solved.timings.simplex},
                      {"solve_refit", solved.timings.refit}, {"quantize", solved.quantize_seconds},
                      {"export", seconds.export_},           {"evaluate", seconds.evaluate},
                      {"between_keys", seconds.between},     {"total", secondsSince(run.start)}};
    return {};
}

// Runs compressToBytes, turning an exception (out of memory) into the failure of the stage that was running.
Status guardedOnce(const Input& input, const Output& output, Run& run, std::vector<unsigned char>& bytes) {
    const std::string& output_name = output.name;
    try {
        return compressToBytes(input, output, run, bytes);
    } catch (const std::bad_alloc&) {
        return failure(run.stage_kind, run.stage_kind == ErrorKind::output ? output_name : input.path,
                       "out of memory");
    } catch (const std::exception& e) {
        return failure(run.stage_kind, run.stage_kind == ErrorKind::output ? output_name : input.path,
                       std::string("unexpected failure: ") + e.what());
    }
}

// The whole job; with choose_bones, once per bone count of 4, 8, 16, ... up to `bones`, keeping the file of fewest
// bytes that meets the targets (or, where none does, the one nearest to them). The counts stop at the first file that
// meets them and is no smaller than one that did. Warnings are given for the file kept only.
Status guarded(const Input& input, const Output& output, Run& run, std::vector<unsigned char>& bytes) {
    const CompressSettings& s = run.settings;
    if (!s.choose_bones || !(s.max_error > 0 || s.rms_error > 0)) return guardedOnce(input, output, run, bytes);
    std::vector<int> counts;
    for (int b = 4; b < s.bones; b *= 2) counts.push_back(b);
    counts.push_back(s.bones);
    struct Candidate {
        std::vector<unsigned char> bytes;
        CompressResult result;
        bool met = false;
        double worst = std::numeric_limits<double>::infinity();
        int bones = 0;  // the count asked for (the file may keep meshes, or the solve use fewer)
    };
    Candidate best;
    bool have = false;
    for (int bones : counts) {
        CompressSettings one = s;
        one.bones = bones;
        one.choose_bones = false;
        one.warning = nullptr;
        if (s.progress)
            one.progress = [&s, bones, &run](const CompressProgress& p) {
                CompressProgress q = p;
                q.text = "bones " + std::to_string(bones) + ": " + p.text;
                q.seconds = secondsSince(run.start);
                return s.progress(q);
            };
        Candidate c;
        c.bones = bones;
        Run sub{one, c.result};
        const Status status = guardedOnce(input, output, sub, c.bytes);
        if (!status.ok) return status;
        const Report& r = c.result.report;
        c.met = meetsTargets(r, s);
        c.worst = std::max(s.max_error > 0 ? std::max(r.max_error_relative, r.max_error_between_keys_relative) /
                                                 s.max_error
                                           : 0.0,
                           s.rms_error > 0 ? r.rms_relative / s.rms_error : 0.0);
        if (!run.progress("choose", "choose: " + std::to_string(bones) + " bones: " + std::to_string(c.bytes.size()) +
                                        " bytes, " + (c.met ? "meets" : "misses") + " the error targets"))
            return cancelledStatus();
        const bool better = !have || (c.met && (!best.met || c.bytes.size() < best.bytes.size())) ||
                            (!c.met && !best.met && c.worst < best.worst);
        const bool larger_met = have && best.met && c.met && c.bytes.size() >= best.bytes.size();
        if (better) {
            best = std::move(c);
            have = true;
        }
        if (larger_met) break;  // past the fewest bytes: more bones only add joint keys
    }
    if (!run.progress("choose", "choose: written: the file of " + std::to_string(best.bones) + " bones, " +
                                    std::to_string(best.bytes.size()) + " bytes" +
                                    (best.met ? "" : " (none met the error targets: it is the nearest)")))
        return cancelledStatus();
    run.result = std::move(best.result);
    bytes = std::move(best.bytes);
    if (s.warning)
        for (const std::string& w : run.result.warnings) s.warning(w);
    return {};
}

// Where the output path cannot take the result ("" if it can be tried), checked before any work: its extension,
// the input, the rest pose, and a folder that exists and takes new files (the temporary file of the final write).
Status checkPaths(const std::string& input, const std::string& output, const std::string& rest_obj) {
    const std::string extension = lower(fs::path(output).extension().string());
    if (extension != ".glb" && extension != ".gltf")
        return Status::error("output_path " + output + ": the output must end in .glb or .gltf", ErrorKind::settings);
    std::error_code ec;
    if (!fs::exists(input, ec)) return failure(ErrorKind::input, input, "no such file or folder");
    if (samePath(output, input))
        return Status::error("output_path " + output + ": is the input file (the output would replace it)",
                             ErrorKind::settings);
    const bool folder = fs::is_directory(input, ec);
    if (!rest_obj.empty() && !folder)
        return Status::error("rest_obj " + rest_obj + ": only a folder of OBJ frames takes a separate rest pose; " +
                                 input + " is a file",
                             ErrorKind::settings);
    if (!rest_obj.empty() && !fs::exists(rest_obj, ec)) return failure(ErrorKind::input, rest_obj, "no such file");
    if (!rest_obj.empty() && !fs::is_regular_file(rest_obj, ec))
        return failure(ErrorKind::input, rest_obj, "not a regular file");
    if (fs::is_directory(output, ec)) return failure(ErrorKind::output, output, "is a folder, expected a file name");
    // The final rename would replace a device, a pipe or a socket by a file.
    if (fs::exists(output, ec) && !fs::is_regular_file(output, ec))
        return failure(ErrorKind::output, output, "exists and is not a regular file");
    const fs::path out_folder = fs::absolute(fs::path(output)).parent_path();
    if (!fs::is_directory(out_folder, ec))
        return failure(ErrorKind::output, output, "folder '" + out_folder.string() + "' does not exist");
    const Status writable = checkFolderWritable(out_folder.string());
    if (!writable.ok) return failure(ErrorKind::output, output, writable.message);
    return {};
}

}  // namespace

bool compressionAvailable(Compression compression) {
    switch (compression) {
        case Compression::none: return true;
#ifdef HYPERSKIN_WITH_MESHOPT
        case Compression::meshopt: return true;
#endif
#ifdef HYPERSKIN_WITH_DRACO
        case Compression::draco: return true;
#endif
        default: return false;
    }
}

Status validate(const CompressSettings& s) {
    auto rule = [](std::string text) { return Status::error(std::move(text), ErrorKind::settings); };
    auto outside = [&rule](const char* name, double value, const char* range) {
        return rule(std::string(name) + " " + shortNumber(value) + ": out of range (accepted: " + range + ")");
    };
    if (s.bones < 1 || s.bones > 65535) return outside("bones", s.bones, "1 .. 65535");
    if (s.influences < 1 || s.influences > 65535) return outside("influences", s.influences, "1 .. 65535");
    if (s.iterations < 1 || s.iterations > 100000) return outside("iterations", s.iterations, "1 .. 100000");
    if (!(s.rms_error == 0 || (s.rms_error >= 1e-9 && s.rms_error <= 1)))
        return outside("rms_error", s.rms_error, "0, or 1e-9 .. 1");
    if (s.weight_bits != 8 && s.weight_bits != 16) return outside("weight_bits", s.weight_bits, "8 or 16");
    if (s.threads < 0 || s.threads > 1024) return outside("threads", s.threads, "0 .. 1024");
    if (s.position_bits < 8 || s.position_bits > 16) return outside("position_bits", s.position_bits, "8 .. 16");
    if (!(s.key_tolerance >= 0 && s.key_tolerance <= 1)) return outside("key_tolerance", s.key_tolerance, "0 .. 1");
    if (s.key_rounds < 0 || s.key_rounds > 32) return outside("key_rounds", s.key_rounds, "0 .. 32");
    if (s.residual_targets < 0 || s.residual_targets > 64)
        return outside("residual_targets", s.residual_targets, "0 .. 64");
    if (!(s.max_error >= 0 && s.max_error <= 1))
        return outside("max_error", s.max_error, "0 .. 1");
    if (!(s.normal_tolerance >= 0 && s.normal_tolerance <= 90))
        return outside("normal_tolerance", s.normal_tolerance, "0 .. 90");
    if (s.compression != Compression::none && s.compression != Compression::meshopt &&
        s.compression != Compression::draco)
        return outside("compression", double(int(s.compression)), "none, meshopt or draco");
    if (s.compression == Compression::draco && !compressionAvailable(Compression::draco))
        return rule("compression draco: this hyperskin was built without Draco (HYPERSKIN_WITH_DRACO=OFF)");
    if (s.compression == Compression::meshopt && !compressionAvailable(Compression::meshopt))
        return rule("compression meshopt: this hyperskin was built without meshoptimizer (HYPERSKIN_WITH_MESHOPT=OFF)");
    const bool meshopt = s.compression == Compression::meshopt, draco = s.compression == Compression::draco;
    if (s.position_bits != 16 && !s.quantize_mesh && !draco &&
        !(meshopt && (s.residual_targets > 0 || s.max_error > 0)))
        return rule("position_bits " + std::to_string(s.position_bits) +
                    ": positions are quantized only with quantize_mesh, compression draco or (residual targets, key "
                    "corrections) compression meshopt with residual_targets or max_error");
    if (s.keep_vertex_order && !meshopt) return rule("keep_vertex_order: only compression meshopt reorders vertices");
    if (s.short_rotations && !meshopt)
        return rule("short_rotations: only compression meshopt stores 16-bit rotations (otherwise they are float)");
    if (s.signed_target_weights && s.residual_targets == 0)
        return rule("signed_target_weights: only with residual_targets");
    if (s.residual_targets > 0 && draco)
        return rule("residual_targets: not with compression draco (Draco stores the vertices in its own order, which "
                    "the morph targets would have to follow); use compression meshopt");
    if (s.max_error > 0 && draco)
        return rule("max_error: not with compression draco (Draco stores the vertices in its own order, which "
                    "the correction morph targets would have to follow); use compression meshopt");
    return {};
}

Status compress(const std::string& input_path, const std::string& output_path, const CompressSettings& settings,
                CompressResult* result) {
    std::vector<unsigned char> bytes;
    Status status = compress(input_path, output_path, settings, bytes, result);
    if (!status.ok) return status;
    status = writeFileAtomically(output_path, bytes);
    if (!status.ok) return failure(ErrorKind::output, output_path, status.message);
    return {};
}

Status compress(const std::string& input_path, const std::string& output_path, const CompressSettings& settings,
                std::vector<unsigned char>& output_bytes, CompressResult* result) {
    CompressResult local;
    CompressResult& out = result ? *result : local;
    out = CompressResult();
    output_bytes.clear();
    Status status = validate(settings);
    if (status.ok) status = checkPaths(input_path, output_path, settings.rest_obj);
    if (!status.ok) return status;
    Run run{settings, out};
    Input input;
    input.path = input_path;
    input.rest_obj = settings.rest_obj;
    std::vector<unsigned char> bytes;
    Output output;
    output.name = output_path;
    output.binary = lower(fs::path(output_path).extension().string()) == ".glb";
    output.folder = fs::path(output_path).parent_path().string();
    if (output.folder.empty()) output.folder = ".";
    status = guarded(input, output, run, bytes);
    if (!status.ok) return status;
    output_bytes = std::move(bytes);
    return {};
}

Status compress(const std::vector<unsigned char>& input_bytes, const std::string& name,
                const CompressSettings& settings, std::vector<unsigned char>& output, CompressResult* result) {
    CompressResult local;
    CompressResult& out = result ? *result : local;
    out = CompressResult();
    Status status = validate(settings);
    if (!status.ok) return status;
    if (!settings.rest_obj.empty())
        return Status::error("rest_obj: only a folder of OBJ frames takes a separate rest pose", ErrorKind::settings);
    Run run{settings, out};
    Input input;
    input.path = name;
    input.bytes = &input_bytes;
    std::vector<unsigned char> bytes;
    Output in_memory;
    in_memory.name = name + " (output)";
    status = guarded(input, in_memory, run, bytes);
    if (!status.ok) return status;
    output = std::move(bytes);
    return {};
}

}  // namespace hyperskin
