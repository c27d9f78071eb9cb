// hyperskin: command line. Parses argv into settings, calls the library stages, prints, returns the exit
// code. API and license in src/hyperskin.h.
//   hyperskin compress INPUT -o OUTPUT [--bones N] [--influences K] [--weight-bits 8|16] [--rest FILE.obj]
//                      [--report FILE.json] [--threads N] [--quiet]
//   hyperskin report REFERENCE CANDIDATE [--json FILE]
#include "hyperskin.h"

#include <cstdlib>
#include <CLI/CLI.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <cmath>
#include <sstream>
#include <string>
#include <system_error>
#include <vector>

namespace fs = std::filesystem;
using namespace hyperskin;

namespace {

// Exit codes (also in --help and README.md).
enum Exit : int {
    kExitOk = 0,
    kExitUsage = 1,
    kExitInput = 2,
    kExitSolve = 3,
    kExitOutput = 4,
};

// With --max-error and no --bones: the largest bone count tried.
constexpr int kMaxErrorBones = 128;
// Keys added between the input's where the written skin strays (src/keys.cpp): at most this many rounds, each
// halving the intervals that still stray.
constexpr int kKeyRounds = 4;

const char* const kUsage =
    "Usage: hyperskin compress INPUT -o OUTPUT [--bones N] [--influences K] [--report FILE.json] [options]\n"
    "       hyperskin report REFERENCE CANDIDATE [--json FILE]        (hyperskin --help: every option)\n";

const char* const kFooter =
    "\nINPUT is a .glb/.gltf file (morph targets, skin or node animation) or a folder of .obj frames.\n"
    "OUTPUT is written as binary glTF for .glb and as .gltf with embedded buffers for .gltf.\n"
    "Exit codes: 0 ok, 1 usage error, 2 input unreadable or invalid, 3 solve failed, 4 output not written.";

// What an unexpected exception (e.g. out of memory) means for the exit code: the stage that was running.
int g_stage_exit = kExitInput;
std::string g_stage_path;
void enterStage(int exit_code, const std::string& path) {
    g_stage_exit = exit_code;
    g_stage_path = path;
}

using Clock = std::chrono::steady_clock;
double secondsSince(Clock::time_point start) { return std::chrono::duration<double>(Clock::now() - start).count(); }

// RMS vertex distance of the skin (with its residual targets) to the mesh's frames, in mesh units.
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
std::string seconds(double s) {
    char text[32];
    std::snprintf(text, sizeof text, "%.2f s", s);
    return text;
}

// Library messages already start with the file they are about; others get it in front.
std::string aboutFile(const std::string& path, const std::string& message) {
    if (message.rfind(path, 0) == 0) return message;
    // The importer names the file by its base name; the path as typed replaces it rather than repeating it.
    const std::string base = std::filesystem::path(path).filename().string() + ": ";
    if (!base.empty() && message.rfind(base, 0) == 0) return path + ": " + message.substr(base.size());
    return path + ": " + message;
}

int fail(int code, const std::string& path, const std::string& message) {
    std::cerr << "Error: " << aboutFile(path, message) << "\n";
    return code;
}

int usageError(const std::string& message) {
    std::cerr << "Error: " << message << "\nRun 'hyperskin --help' for every option.\n";
    return kExitUsage;
}

struct Warnings {
    bool quiet = false;
    void print(const std::string& path, std::vector<std::string>& warnings) const {
        if (!quiet)
            for (const std::string& w : warnings) std::cerr << "Warning: " << aboutFile(path, w) << "\n";
        warnings.clear();
    }
};

// A number as typed (0.001, not 0.001000).
std::string shortNumber(double x) {
    std::ostringstream out;
    out << x;
    return out.str();
}

std::string lower(std::string s) {
    std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return char(std::tolower(c)); });
    return s;
}

// A numeric option in [lo, hi] that `parse` (std::stol or std::stod) must read whole: the message names the value
// and the accepted range, `range` as the user would write it (CLI11 adds the flag). NaN and infinities are refused.
template <typename T, typename Parse>
CLI::Validator numericIn(T lo, T hi, const std::string& range, const std::string& kind, Parse parse) {
    return CLI::Validator(
        [lo, hi, range, kind, parse](std::string& text) -> std::string {
            size_t used = 0;
            T value = 0;
            try {
                value = parse(text, &used);
            } catch (const std::exception&) {
                used = 0;
            }
            if (used == 0 || used != text.size() || !std::isfinite(double(value)))
                return "'" + text + "' is not " + kind + " (accepted: " + range + ")";
            if (value < lo || value > hi) return "'" + text + "' is out of range (accepted: " + range + ")";
            return {};
        },
        "");
}

CLI::Validator integerIn(long lo, long hi) {
    return numericIn<long>(lo, hi, std::to_string(lo) + " .. " + std::to_string(hi), "an integer",
                           [](const std::string& text, size_t* used) { return std::stol(text, used); });
}

CLI::Validator numberIn(double lo, double hi, const std::string& range) {
    return numericIn<double>(lo, hi, range, "a number",
                             [](const std::string& text, size_t* used) { return std::stod(text, used); });
}

// Whether two paths name the same file: the same file on disk where both exist, else the same normalised path.
bool samePath(const std::string& a, const std::string& b) {
    std::error_code ec;
    if (fs::exists(a, ec) && fs::exists(b, ec)) return fs::equivalent(a, b, ec);
    return fs::weakly_canonical(fs::absolute(a), ec) == fs::weakly_canonical(fs::absolute(b), ec);
}

// A JSON report path that is a file the run reads or writes ("" if none): a usage error.
std::string reportPathClash(const std::string& flag, const std::string& path, const std::vector<std::string>& others) {
    if (path.empty() || path == "-") return {};
    for (const std::string& other : others)
        if (samePath(path, other)) return flag + " " + path + ": is also " + other + " (the report would replace it)";
    return {};
}

// Why a JSON report could not be written there ("" if it can be tried): checked before any work, as -o is.
std::string reportPathUnwritable(const std::string& path) {
    if (path.empty() || path == "-") return {};
    std::error_code ec;
    if (fs::is_directory(path, ec)) return "is a folder, expected a file name";
    const fs::path folder = fs::absolute(fs::path(path)).parent_path();
    if (!fs::is_directory(folder, ec)) return "folder '" + folder.string() + "' does not exist";
    return {};
}

// Writes `text` to `path` ("-" = stdout). Returns false with the reason in `error`.
bool writeText(const std::string& path, const std::string& text, std::string& error) {
    if (path == "-") {
        std::cout << text << std::flush;
        return true;
    }
    std::ofstream file(path, std::ios::binary | std::ios::trunc);
    if (file) file << text;
    if (file) file.flush();
    if (!file) {
        error = "cannot write the report";
        return false;
    }
    return true;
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

bool exists(const std::string& path) {
    std::error_code ec;
    return fs::exists(path, ec);
}

// The text report to stdout, or to stderr when stdout carries the JSON ("-").
int printReports(const Report& report, const std::string& json_path, bool quiet) {
    const std::string text = reportText(report);
    if (json_path == "-") {
        if (!quiet) std::cerr << text;
    } else {
        std::cout << text << std::flush;
    }
    if (json_path.empty()) return kExitOk;
    std::string error;
    if (!writeText(json_path, reportJson(report), error)) return fail(kExitOutput, json_path, error);
    return kExitOk;
}

struct CompressOptions {
    std::string input, output, rest, report;
    int bones = 16, influences = 4, weight_bits = 8, threads = 0, iterations = SolveSettings{}.refit_iterations;
    double max_error = 0;
    double key_tolerance = 1e-2;
    std::string transforms = "affine", compress = "none";
    bool quantize_mesh = false, keep_vertex_order = false, short_rotations = false, bones_given = false;
    int position_bits = 16;
    int residual_targets = 0;
    bool signed_target_weights = false;
    double max_vertex_error = 0;  // > 0: key corrections (addKeyCorrections) at this share of the diagonal
    bool quiet = false;
};

// Progress lines of one solve on stderr: the first line of each stage is printed, later ones at most every
// half second; the last line of a stage is printed when the next stage starts or the solve ends.
struct ProgressLines {
    std::string stage, held;
    double printed_at = -1;
    void add(const std::string& line_stage, double seconds, const std::string& line) {
        if (line_stage == stage && seconds < printed_at + 0.5) {
            held = line;
            return;
        }
        if (line_stage != stage) flush();
        std::cerr << line;
        held.clear();
        stage = line_stage;
        printed_at = seconds;
    }
    void flush() {
        std::cerr << held;
        held.clear();
    }
};

ExportSettings exportSettings(const CompressOptions& o) {
    ExportSettings s;
    s.binary = lower(fs::path(o.output).extension().string()) == ".glb";
    s.rigid = o.transforms == "rigid";
    s.quantize_mesh = o.quantize_mesh;
    s.reorder_vertices = !o.keep_vertex_order;
    s.short_rotations = o.short_rotations;
    s.precise_scales = o.max_vertex_error > 0;  // the corrections assume the bones as solved
    s.position_bits = o.position_bits;
    s.compression = o.compress == "meshopt" ? Compression::meshopt
                    : o.compress == "draco" ? Compression::draco
                                            : Compression::none;
    return s;
}

std::string percent(double fraction) {
    char text[64];
    std::snprintf(text, sizeof text, "%.3g%%", 100.0 * fraction);
    return text;
}

// The largest vertex distance, per instance and midpoint, between INPUT and the written OUTPUT at `midpoints`
// (midpointTimes of the input's scene); vertex_order undoes the writer's reordering. Empty when there are none.
Status betweenKeys(const std::string& input, const std::string& output, const SampleTimes& midpoints,
                   const std::vector<std::vector<uint32_t>>& vertex_order, const std::vector<int>& animation_index,
                   std::vector<Eigen::VectorXd>& errors) {
    errors.clear();
    bool any = false;
    for (const Eigen::VectorXf& times : midpoints.times_per_mesh) any = any || times.size() > 0;
    if (!any) return {};  // no clip has two keys
    ImportSettings settings;
    settings.include_static = true;
    settings.sample = &midpoints;
    Scene reference, written;
    std::vector<std::string> notes;  // both files' import notes were given (or do not concern the user) at the keys
    Status status = importGltf(input, settings, reference, &notes);
    const SampleTimes in_output = inOutput(midpoints, animation_index);
    settings.sample = &in_output;
    if (status.ok) status = importGltf(output, settings, written, &notes);
    if (status.ok) status = restoreVertexOrder(vertex_order, written);
    if (status.ok) status = frameErrors(reference, written, errors);
    return status;
}

// The report's error between keys from betweenKeys' errors (none: not measured).
void measureBetweenKeys(const std::vector<Eigen::VectorXd>& errors, Report& report) {
    report.max_error_between_keys = -1;
    for (const Eigen::VectorXd& e : errors)
        if (e.size() > 0) report.max_error_between_keys = std::max(report.max_error_between_keys, e.maxCoeff());
    report.max_error_between_keys_relative =
        report.max_error_between_keys >= 0 && report.diagonal > 0 ? report.max_error_between_keys / report.diagonal : 0;
}

int runCompress(const CompressOptions& o) {
    const Clock::time_point start = Clock::now();
    const Warnings warn{o.quiet};
    std::vector<std::string> warnings;
    Report report;
    // A failure after the first write removes that file: no output that is not the result.
    auto failRemoving = [&o](bool remove, int code, const std::string& path, const std::string& message) {
        std::error_code ec;
        if (remove) fs::remove(o.output, ec);
        return fail(code, path, message);
    };

    // Usage checks that need more than one flag.
    const std::string extension = lower(fs::path(o.output).extension().string());
    if (extension != ".glb" && extension != ".gltf")
        return usageError("-o " + o.output + ": the output must end in .glb or .gltf");
#ifndef HYPERSKIN_WITH_DRACO
    if (o.compress == "draco")
        return usageError("--compress draco: this hyperskin was built without Draco (-DHYPERSKIN_WITH_DRACO=OFF)");
#endif
#ifndef HYPERSKIN_WITH_MESHOPT
    if (o.compress == "meshopt")
        return usageError("--compress meshopt: this hyperskin was built without meshoptimizer "
                          "(-DHYPERSKIN_WITH_MESHOPT=OFF)");
#endif
    if (o.influences > o.bones)
        return usageError("--influences " + std::to_string(o.influences) + " exceeds --bones " +
                          std::to_string(o.bones) + " (a vertex cannot follow more bones than there are)");
    if (o.position_bits != 16 && !o.quantize_mesh && o.compress != "draco" &&
        !(o.compress == "meshopt" && (o.residual_targets > 0 || o.max_vertex_error > 0)))
        return usageError("--position-bits " + std::to_string(o.position_bits) +
                          ": positions are quantized only with --quantize-mesh, --compress draco or (residual "
                          "targets, key corrections) --compress meshopt with --residual-targets or --max-vertex-error");
    if (o.keep_vertex_order && o.compress != "meshopt")
        return usageError("--keep-vertex-order: only --compress meshopt reorders vertices");
    if (o.short_rotations && o.compress != "meshopt")
        return usageError("--short-rotations: only --compress meshopt stores 16-bit rotations (otherwise they are float)");
    if (o.signed_target_weights && o.residual_targets == 0)
        return usageError("--signed-target-weights: only with --residual-targets");
    if (o.residual_targets > 0 && o.compress == "draco")
        return usageError("--residual-targets: not with --compress draco (Draco stores the vertices in its own order, "
                          "which the morph targets would have to follow); use --compress meshopt");
    if (o.max_vertex_error > 0 && o.compress == "draco")
        return usageError("--max-vertex-error: not with --compress draco (Draco stores the vertices in its own order, "
                          "which the correction morph targets would have to follow); use --compress meshopt");
    if (!exists(o.input)) return fail(kExitInput, o.input, "no such file or folder");
    if (samePath(o.output, o.input))
        return usageError("-o " + o.output + ": is the input file (the output would replace it)");
    const std::string report_clash = reportPathClash("--report", o.report, {o.input, o.output});
    if (!report_clash.empty()) return usageError(report_clash);
    const std::string report_unwritable = reportPathUnwritable(o.report);
    if (!report_unwritable.empty()) return fail(kExitOutput, o.report, report_unwritable);
    const bool folder = fs::is_directory(o.input);
    if (!o.rest.empty() && !folder)
        return usageError("--rest " + o.rest + ": only a folder of OBJ frames takes a separate rest pose; " + o.input +
                          " is a file");
    if (!o.rest.empty() && !exists(o.rest)) return fail(kExitInput, o.rest, "no such file");
    if (!o.rest.empty() && !fs::is_regular_file(o.rest)) return fail(kExitInput, o.rest, "not a regular file");
    const fs::path out_folder = fs::absolute(fs::path(o.output)).parent_path();
    if (!fs::is_directory(out_folder))
        return fail(kExitOutput, o.output, "folder '" + out_folder.string() + "' does not exist");

    // Import. include_static keeps every instance, so instance m of the input is instance m of the output.
    enterStage(kExitInput, o.input);
    Clock::time_point t = Clock::now();
    Scene scene;
    ImportSettings import_settings;
    import_settings.include_static = true;
    import_settings.normals = true;  // the solve fits them
    Status status = importAnimation(o.input, o.rest, import_settings, scene, &warnings);
    warn.print(o.input, warnings);
    if (!status.ok) return fail(kExitInput, o.input, status.message);
    const double import_seconds = secondsSince(t);
    if (!o.quiet)
        std::cerr << "import: " << scene.meshes.size() << " instance(s), " << animatedCount(scene) << " animated, "
                  << seconds(import_seconds) << "\n";

    // Solve and quantize each animated instance; static ones pass through (empty results).
    const ExportSettings export_settings = exportSettings(o);
    std::vector<Skinning> skinnings(scene.meshes.size());
    std::vector<QuantizedSkin> quantized(scene.meshes.size());
    SolveTimings timings;
    double quantize_seconds = 0;
    int bones_used = 0, influences_used = 0, solved = 0;
    double rounding_before = 0, rounding_after = 0, rounding_count = 0;  // pooled squared errors
    int to_solve = 0;  // for the "solve 2/3" prefix
    for (size_t m = 0; m < scene.meshes.size(); ++m) {
        const AnimatedMesh& mesh = scene.meshes[m];
        to_solve += mesh.animated && mesh.frames.rows() > 0 && mesh.rest.cols() > 0 && leftAsMorphTargets(scene, m).empty();
    }
    for (size_t m = 0; m < scene.meshes.size(); ++m) {
        const AnimatedMesh& mesh = scene.meshes[m];
        if (!mesh.animated || mesh.frames.rows() == 0) continue;
        const int V = int(mesh.rest.cols());
        if (V < 1) {
            warnings.push_back(mesh.label + ": no vertices, passed through");
            warn.print(o.input, warnings);
            continue;
        }
        const std::string unskinned = leftAsMorphTargets(scene, m);
        if (!unskinned.empty()) {
            warnings.push_back(mesh.label + ": " + unskinned + "; left as morph targets");
            warn.print(o.input, warnings);
            continue;
        }
        if (mesh.points_or_lines) {
            warnings.push_back(mesh.label + ": it draws points or lines and is skinned with the other primitives of its "
                               "node; engines that skin them (Blender) play it, three.js draws it unskinned");
            warn.print(o.input, warnings);
        }
        ++solved;
        SolveSettings settings;
        settings.bones = o.bones;
        settings.influences = o.influences;
        settings.threads = o.threads;
        settings.refit_iterations = o.iterations;
        settings.weight_bits = o.weight_bits;
        settings.rigid = o.transforms == "rigid";
        settings.max_error = o.max_error;
        if (o.max_error > 0 && !o.bones_given) settings.bones = kMaxErrorBones;
        if (o.bones > V) {
            settings.bones = V;
            settings.influences = std::min(o.influences, V);
            warnings.push_back(mesh.label + ": --bones " + std::to_string(o.bones) + " exceeds its " +
                               std::to_string(V) + " vertices; using " + std::to_string(V) + " bones");
            warn.print(o.input, warnings);
        }
        const std::string which = to_solve > 1 ? " " + std::to_string(solved) + "/" + std::to_string(to_solve) : "";
        if (!o.quiet)
            std::cerr << "solve" << which << ": " << mesh.label << ", " << V << " vertices, " << mesh.frames.rows() / 3
                      << " frames, "
                      << (o.max_error > 0 ? "bones for --max-error " + shortNumber(o.max_error) + " (at most " +
                                                std::to_string(settings.bones) + ")"
                                          : std::to_string(settings.bones) + " bones")
                      << ", " << settings.influences << " influences\n";
        // Progress: the first and last line of every stage, and in between at most two lines a second, so a
        // short solve does not print hundreds of lines and a long one still shows that it moves.
        ProgressLines progress;  // outlives the solve, the only caller of settings.progress
        if (!o.quiet)
            settings.progress = [which, &progress](const SolveProgress& p) {
                char line[256];
                std::snprintf(line, sizeof line, "solve%s: %-7s iter %3d  rms %.4g  %.2f s\n", which.c_str(),
                              p.stage.c_str(), p.iteration, p.rms, p.seconds);
                progress.add(p.stage, p.seconds, line);
                return true;
            };
        enterStage(kExitSolve, o.input);
        SolveTimings mesh_timings;
        status = solveSkinning(mesh, settings, skinnings[m], &mesh_timings, &warnings);
        progress.flush();
        warn.print(o.input, warnings);
        if (!status.ok) return fail(kExitSolve, o.input, aboutFile(mesh.label, status.message));
        const int bones = int(skinnings[m].transforms.cols() / 4);
        bones_used = std::max(bones_used, bones);
        influences_used = std::max(influences_used, std::min(settings.influences, bones));
        if (!o.quiet && o.max_error > 0) std::cerr << "solve" << which << ": " << bones << " bones\n";
        timings.vertex += mesh_timings.vertex;
        timings.flat += mesh_timings.flat;
        timings.simplex += mesh_timings.simplex;
        timings.refit += mesh_timings.refit;

        t = Clock::now();
        // The weight rounding's transform refit sees the rest positions the file will store.
        AnimatedMesh as_stored = mesh;
        as_stored.rest = storedRest(mesh, export_settings);
        // The stored positions are the rest taken back through the node's world transform: a singular one (a
        // scale of 0) gives none (before: exit 4, "bone transforms are not finite", naming the output).
        if (!as_stored.rest.allFinite())
            return fail(kExitInput, o.input,
                        aboutFile(mesh.label, "its node's world transform is singular (a scale of 0?), so its positions "
                                              "cannot be stored in the mesh's own space, as --quantize-mesh and "
                                              "--compress draco need"));
        quantized[m] = quantizeSkin(as_stored, o.weight_bits, skinnings[m]);
        fitStillPose(as_stored, skinnings[m]);  // with the weights as stored
        const double vertex_frames = double(V) * double(mesh.frames.rows() / 3);
        rounding_before += vertex_frames * quantized[m].rms_before_refit * quantized[m].rms_before_refit;
        rounding_after += vertex_frames * quantized[m].rms_after_refit * quantized[m].rms_after_refit;
        rounding_count += vertex_frames;
        quantize_seconds += secondsSince(t);
        if (!o.quiet) {
            char line[256];
            std::snprintf(line, sizeof line,
                          "quantize%s: %d-bit weights, rms %.4g with the solved bones -> %.4g refitted, %.2f s\n",
                          which.c_str(), o.weight_bits, quantized[m].rms_before_refit, quantized[m].rms_after_refit,
                          secondsSince(t));
            std::cerr << line;
        }
    }
    // Nothing to skin (no animation moves a mesh): the file is written through unsolved, as a build step
    // over many files expects, rather than refused.
    if (solved == 0) {
        warnings.push_back(animatedCount(scene) == 0
                               ? "no animation moves a mesh: nothing to skin; written through unsolved"
                               : "no animated mesh can be skinned: nothing to skin; written through unsolved");
        warn.print(o.input, warnings);
    }

    // Export: writeGltf writes a temporary file and renames it, so a failure leaves no partial output.
    // Rounds: where the written skin strays from the input between two keys (src/keys.cpp), the midpoint becomes a
    // key too, its bones fitted with the weights kept, and the file is written again; at most kKeyRounds times.
    double export_seconds = 0, evaluate_seconds = 0, between_seconds = 0;
    ExportStats stats;
    Scene input_keys;  // once keys were added: the input at its own key times, which the report measures
    for (int round = 0;; ++round) {
        enterStage(kExitOutput, o.output);
        t = Clock::now();
        stats = ExportStats();
        // The stored normals that the final skin turns nearest to the input's (where the input has them).
        for (size_t m = 0; m < scene.meshes.size(); ++m)
            if (skinnings[m].transforms.cols() > 0) skinnings[m].normals = fitRestNormals(scene.meshes[m], skinnings[m]);
        // Residual morph targets for what the final skin misses, then the key corrections, at this round's keys.
        report.corrected_vertices = 0;  // this round's (the last round's are the file's)
        report.correction_targets = 0;
        // Per instance and key, the largest vertex distance before the corrections: the key rounds below judge the
        // skin by it, not by the corrections, which would lower the bar for adding keys to --key-tolerance alone
        // and add keys wherever the joints' interpolation strays (horse-gallop, 32 bones, 0.01 %: 178 keys).
        std::vector<Eigen::VectorXd> uncorrected_key_errors(scene.meshes.size());
        for (size_t m = 0; (o.residual_targets > 0 || o.max_vertex_error > 0) && m < scene.meshes.size(); ++m) {
            if (skinnings[m].transforms.cols() == 0) continue;
            const Clock::time_point fit_start = Clock::now();
            AnimatedMesh as_stored = scene.meshes[m];
            as_stored.rest = storedRest(scene.meshes[m], export_settings);
            // For the progress line only: the bones' error (the vertices at the identity bone are the targets' alone).
            const double before = o.quiet ? 0.0 : rmsError(as_stored, skinnings[m], true);
            // Fitted to the input's keys; keys added between them get weights only.
            const std::vector<bool> input_frames =
                round > 0 && m < input_keys.meshes.size() ? framesAtKeys(scene.meshes[m], input_keys.meshes[m])
                                                          : std::vector<bool>();
            TargetSettings target_settings;
            target_settings.residual_targets = o.residual_targets;
            target_settings.unit_weights = !o.signed_target_weights;
            target_settings.max_vertex_error = o.max_vertex_error;
            const TargetFit fit = fitTargets(as_stored, residualTargetGrid(scene.meshes[m], export_settings),
                                             target_settings, input_frames, skinnings[m], quantized[m]);
            uncorrected_key_errors[m] = fit.uncorrected_key_errors;
            report.corrected_vertices += fit.corrected;
            report.correction_targets = std::max(report.correction_targets, fit.correction_targets);
            report.fallback_vertices += fit.fallback_vertices;  // every round's: they stay at the identity bone
            report.residual_targets = std::max(report.residual_targets, fit.residual_targets);
            if (!o.quiet) {
                char line[400];
                std::snprintf(line, sizeof line,
                              "targets%s: %d residual + %d key-correction morph targets (%lld vertex-keys%s), rms %.4g "
                              "-> %.4g, %.2f s\n",
                              scene.meshes.size() > 1 ? (" " + std::to_string(m)).c_str() : "", fit.residual_targets,
                              fit.correction_targets, (long long)fit.corrected,
                              fit.fallback_vertices > 0
                                  ? (", " + std::to_string(fit.fallback_vertices) + " vertices to the identity bone").c_str()
                                  : "",
                              before, rmsError(as_stored, skinnings[m]), secondsSince(fit_start));
                std::cerr << line;
            }
        }
        status = writeGltf(scene, skinnings, quantized, o.output, export_settings, &stats, &warnings);
        if (round > 0) warnings.clear();  // the same notes on the input as in round 0
        warn.print(o.output, warnings);
        if (!status.ok) return failRemoving(round > 0, kExitOutput, o.output, status.message);
        export_seconds += secondsSince(t);
        if (!o.quiet) std::cerr << "export: " << stats.file_bytes << " bytes, " << seconds(secondsSince(t)) << "\n";

        // Evaluate what was written, as `hyperskin report INPUT OUTPUT` would. An output that does not read
        // back is not a result: it is removed (exit 4) rather than left half-right.
        t = Clock::now();
        const SampleTimes sample = inOutput(sampleTimesOf(scene), stats.animation_index);
        Scene written;
        std::vector<Eigen::VectorXd> key_errors;  // per instance and key: the largest vertex distance
        ImportSettings reimport;
        reimport.include_static = true;
        reimport.sample = solved > 0 ? &sample : nullptr;  // nothing solved: nothing to sample
        reimport.normals = true;                           // the report's normal angles
        status = importGltf(o.output, reimport, written, &warnings);
        warnings.clear();  // the written file's own import notes are not the user's concern
        if (status.ok) {
            report.bones = bones_used;
            report.influences = influences_used;
            report.output_bytes = stats.file_bytes;
            report.animation_bytes = stats.animation_bytes;
            report.skin_bytes = stats.skin_bytes;
            report.inverse_bind_bytes = stats.inverse_bind_bytes;
            report.target_bytes = stats.target_bytes;
            report.geometry_bytes = stats.geometry_bytes;
            if (rounding_count > 0) {
                report.rounding_rms_before = std::sqrt(rounding_before / rounding_count);
                report.rounding_rms_after = std::sqrt(rounding_after / rounding_count);
            }
            if (solved > 0) {
                status = restoreVertexOrder(stats.vertex_order, written);
                if (status.ok) status = compareScenes(scene, written, report);
                if (status.ok) status = frameErrors(scene, written, key_errors);
                for (size_t m = 0; m < key_errors.size() && m < uncorrected_key_errors.size(); ++m)
                    if (uncorrected_key_errors[m].size() == key_errors[m].size())
                        key_errors[m] = key_errors[m].cwiseMax(uncorrected_key_errors[m]);
            } else {
                report.input_bytes = scene.input_bytes;
                if (written.meshes.size() != scene.meshes.size())
                    status = Status::error(std::to_string(written.meshes.size()) + " mesh instances instead of " +
                                           std::to_string(scene.meshes.size()));
            }
        }
        if (!status.ok) {
            std::error_code ec;
            fs::remove(o.output, ec);
            return fail(kExitOutput, o.output, "the written file does not read back as the input's animation (removed): " +
                                                   status.message);
        }
        evaluate_seconds += secondsSince(t);

        // Between the keys: the input and the written file at the midpoints of every two keys.
        if (solved == 0 || fs::is_directory(o.input)) break;  // OBJ frames say nothing about the time between them
        t = Clock::now();
        const SampleTimes midpoints = midpointTimes(scene);
        std::vector<Eigen::VectorXd> midpoint_errors;
        status = betweenKeys(o.input, o.output, midpoints, stats.vertex_order, stats.animation_index, midpoint_errors);
        if (!status.ok)
            return failRemoving(true, kExitOutput, o.output,
                                "the written file does not read back between its keys (removed): " + status.message);
        measureBetweenKeys(midpoint_errors, report);
        SampleTimes more;
        const int added = round < kKeyRounds && o.key_tolerance > 0
                              ? addKeysBetween(scene, midpoints, key_errors, midpoint_errors, o.key_tolerance, more)
                              : 0;
        if (added == 0) {
            between_seconds += secondsSince(t);
            break;
        }
        if (!o.quiet)
            std::cerr << "keys: the skin strays up to " << percent(report.max_error_between_keys_relative)
                      << " of the diagonal between keys; " << added << " key(s) added there\n";
        report.keys_added += added;
        enterStage(kExitInput, o.input);
        Scene denser;
        ImportSettings denser_settings;
        denser_settings.include_static = true;
        denser_settings.sample = &more;
        denser_settings.normals = true;  // for fitRestNormals at the added keys too
        std::vector<std::string> notes;  // given at the input's own keys
        status = importAnimation(o.input, o.rest, denser_settings, denser, &notes);
        for (size_t m = 0; status.ok && m < scene.meshes.size(); ++m) {
            if (skinnings[m].transforms.cols() == 0) continue;
            AnimatedMesh as_stored = denser.meshes[m];
            as_stored.rest = storedRest(denser.meshes[m], export_settings);
            status = extendKeys(as_stored, scene.meshes[m], skinnings[m]);
        }
        if (!status.ok) return failRemoving(true, kExitInput, o.input, status.message);
        if (round == 0) input_keys = std::move(scene);
        scene = std::move(denser);
        between_seconds += secondsSince(t);
    }
    // The report measures at the input's key times, as `hyperskin report INPUT OUTPUT` does.
    if (report.keys_added > 0) {
        t = Clock::now();
        const SampleTimes sample = inOutput(sampleTimesOf(input_keys), stats.animation_index);
        Scene written;
        ImportSettings reimport;
        reimport.include_static = true;
        reimport.sample = &sample;
        reimport.normals = true;
        std::vector<std::string> notes;
        status = importGltf(o.output, reimport, written, &notes);
        if (status.ok) status = restoreVertexOrder(stats.vertex_order, written);
        if (status.ok) status = compareScenes(input_keys, written, report);
        if (!status.ok)
            return failRemoving(true, kExitOutput, o.output,
                                "the written file does not read back as the input's animation (removed): " +
                                    status.message);
        evaluate_seconds += secondsSince(t);
    }

    // The budget is met by the solve, in double; the file stores floats (and, where asked, quantized positions and
    // rotations), which add their own error. Where that pushes the file past the budget, say so.
    if (o.max_error > 0 && solved > 0 && report.rms_relative > o.max_error * 1.001) {
        char rms[32];
        std::snprintf(rms, sizeof rms, "%.3g", report.rms_relative);
        warnings.push_back("the written file's RMS error is " + std::string(rms) + " of the diagonal, above --max-error " +
                           shortNumber(o.max_error) +
                           ": the solve met it; the file's float or quantized storage adds the rest");
        warn.print(o.output, warnings);
    }
    report.seconds = {{"import", import_seconds},         {"solve_vertex", timings.vertex},
                      {"solve_flat", timings.flat},       {"solve_simplex", timings.simplex},
                      {"solve_refit", timings.refit},     {"quantize", quantize_seconds},
                      {"export", export_seconds},         {"evaluate", evaluate_seconds},
                      {"between_keys", between_seconds},  {"total", secondsSince(start)}};
    const int code = printReports(report, o.report, o.quiet);
    if (code != kExitOk) {  // the report was asked for and not written: exit 4 means no output
        std::error_code ec;
        fs::remove(o.output, ec);
    }
    return code;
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

struct ReportOptions {
    std::string reference, candidate, json;
    bool match_vertices = false;
};

int runReport(const ReportOptions& o) {
    const Clock::time_point start = Clock::now();
    std::vector<std::string> warnings;
    const Warnings warn{false};
    if (!exists(o.reference)) return fail(kExitInput, o.reference, "no such file or folder");
    if (!exists(o.candidate)) return fail(kExitInput, o.candidate, "no such file or folder");
    const std::string json_clash = reportPathClash("--json", o.json, {o.reference, o.candidate});
    if (!json_clash.empty()) return usageError(json_clash);
    const std::string json_unwritable = reportPathUnwritable(o.json);
    if (!json_unwritable.empty()) return fail(kExitOutput, o.json, json_unwritable);

    enterStage(kExitInput, o.reference);
    Clock::time_point t = Clock::now();
    Scene reference;
    ImportSettings settings;
    settings.include_static = true;
    settings.normals = true;  // the normal angles, where both files have normals
    Status status = importAnimation(o.reference, "", settings, reference, &warnings);
    warn.print(o.reference, warnings);
    if (!status.ok) return fail(kExitInput, o.reference, status.message);
    if (animatedCount(reference) == 0) return fail(kExitInput, o.reference, "no animated mesh to compare");
    const double reference_seconds = secondsSince(t);

    // The candidate at the reference's key times, so that frame k of both is the same instant.
    t = Clock::now();
    const SampleTimes sample = sampleTimesOf(reference);
    settings.sample = &sample;
    enterStage(kExitInput, o.candidate);
    Scene candidate;
    status = importAnimation(o.candidate, "", settings, candidate, &warnings);
    warn.print(o.candidate, warnings);
    if (!status.ok) return fail(kExitInput, o.candidate, status.message);
    const double candidate_seconds = secondsSince(t);

    t = Clock::now();
    if (o.match_vertices) {
        double distance = 0;
        status = matchVertices(reference, candidate, &distance);
        if (!status.ok) return fail(kExitInput, o.candidate, status.message);
        std::cerr << "report: vertices matched by position at the first frame, farthest match " << distance << " mesh units\n";
    }
    Report report;
    status = compareScenes(reference, candidate, report);
    if (!status.ok) return fail(kExitInput, o.candidate, status.message);
    // Between the keys, where an engine interpolates each file its own way (not for OBJ frames, which have no
    // time between them, nor for a candidate whose vertices were matched: its order holds at the keys only): at
    // the midpoints of both files' keys, since a candidate with keys between the reference's (compress adds
    // some) meets the reference at the reference's midpoints and may part from it between those.
    if (!o.match_vertices && !fs::is_directory(o.reference) && !fs::is_directory(o.candidate)) {
        Scene candidate_keys;  // the candidate at its own key times
        ImportSettings own;
        own.include_static = true;
        std::vector<std::string> notes;  // given above
        status = importGltf(o.candidate, own, candidate_keys, &notes);
        if (!status.ok) return fail(kExitInput, o.candidate, status.message);
        std::vector<Eigen::VectorXd> midpoint_errors;
        status = betweenKeys(o.reference, o.candidate, midpointTimes(reference, &candidate_keys), {}, {},
                             midpoint_errors);
        if (!status.ok) return fail(kExitInput, o.candidate, "between the keys: " + status.message);
        measureBetweenKeys(midpoint_errors, report);
    }
    if (!o.match_vertices && rearranged(reference, candidate, report.diagonal))
        std::cerr << "report: warning: at the first frame some vertex is more than a tenth of the diagonal from the "
                     "reference's; if the candidate's vertices were reordered (e.g. by gltfpack), use --match-vertices\n";
    report.seconds = {{"reference", reference_seconds},
                      {"candidate", candidate_seconds},
                      {"compare", secondsSince(t)},
                      {"total", secondsSince(start)}};
    return printReports(report, o.json, false);
}

}  // namespace

int main(int argc, char** argv) {
    // Idle OpenMP workers sleep instead of spinning: the solver's parallel loops are short and many,
    // and spinning workers slow everything else on a busy build machine (measured 30x on 2 cores).
    setenv("OMP_WAIT_POLICY", "passive", 0);
    if (argc <= 1) {
        std::cerr << kUsage;
        return kExitUsage;
    }

    const std::string first = argv[1];
    if (first.empty() || (first[0] != '-' && first != "compress" && first != "report"))
        return usageError("unknown command '" + first + "' (expected compress or report)");

    CLI::App app{"hyperskin " HYPERSKIN_VERSION
                 ": morph-target / vertex-animated glTF -> linear-blend-skinned glTF\n"
                 "(Liu, Tan, Deng, Gingold 2020, Hyperspectral Inverse Skinning)",
                 "hyperskin"};
    app.set_version_flag("--version", HYPERSKIN_VERSION, "Print the version and exit");
    // -h/--help lists every subcommand with all of its options.
    app.set_help_flag();
    app.set_help_all_flag("-h,--help", "Print every option with its default and exit");
    app.footer(kFooter);
    app.require_subcommand(1);

    CompressOptions c;
    CLI::App* compress =
        app.add_subcommand("compress", "Fit bones and sparse weights to the animation and write skinned glTF");
    compress->add_option("INPUT", c.input, "Animated .glb/.gltf file, or a folder of .obj frames (natural name order)")
        ->required()
        ->type_name("PATH");
    compress->add_option("-o,--output", c.output, "Output .glb or .gltf (kind by extension)")->required()->type_name("FILE");
    compress->add_option("-b,--bones", c.bones, "Bones B, 1 .. 65535 (above a mesh's vertex count: that count, with a warning)")
        ->type_name("N")
        ->capture_default_str()
        ->check(integerIn(1, 65535));
    compress->add_option("-k,--influences", c.influences, "Bones per vertex K, 1 .. --bones (default 4, or --bones if that is fewer)")
        ->type_name("K")
        ->capture_default_str()
        ->check(integerIn(1, 65535));
    compress->add_option("--iterations", c.iterations,
                         "Weight / transform refit iterations at most, 1 .. 100000 (it stops earlier once an "
                         "iteration improves the error by less than 0.01%); fewer: faster, higher error")
        ->type_name("N")
        ->capture_default_str()
        ->check(integerIn(1, 100000));
    compress->add_option("--weight-bits", c.weight_bits, "Bits per stored weight: 8 or 16")
        ->type_name("8|16")
        ->capture_default_str()
        ->check(CLI::Validator(
            [](std::string& text) -> std::string {
                return text == "8" || text == "16" ? "" : "'" + text + "' is not 8 or 16";
            },
            ""));
    compress->add_option("-e,--max-error", c.max_error,
                         "Instead of a fixed bone count: the fewest bones (at most --bones, default " +
                             std::to_string(kMaxErrorBones) +
                             ") whose RMS vertex error is <= E x the rest pose's bounding-box diagonal")
        ->type_name("E")
        ->check(numberIn(1e-9, 1.0, "1e-9 .. 1"));
    compress->add_option("--transforms", c.transforms,
                         "Bone transforms: affine (scale and shear too; two nodes per bone) or rigid "
                         "(rotation + translation; one node per bone)")
        ->type_name("affine|rigid")
        ->capture_default_str()
        ->check(CLI::IsMember({"affine", "rigid"}));
    compress->add_option("--compress", c.compress,
                         "Output compression: none, meshopt (EXT_meshopt_compression) or draco "
                         "(KHR_draco_mesh_compression)")
        ->type_name("none|meshopt|draco")
        ->capture_default_str()
        ->check(CLI::IsMember({"none", "meshopt", "draco"}));
    compress->add_flag("--quantize-mesh", c.quantize_mesh,
                       "Store the rest geometry quantized (KHR_mesh_quantization)");
    compress->add_option("--position-bits", c.position_bits,
                         "Bits per rest-position coordinate with --quantize-mesh or --compress draco, 8 .. 16 (fewer: "
                         "smaller, and the error of the grid, about 2^-bits of the largest side, adds to the solve's); also the "
                         "residual targets' grid (one position unit with --quantize-mesh, else with --compress meshopt "
                         "2^-bits of the diagonal)")
        ->type_name("N")
        ->capture_default_str()
        ->check(integerIn(8, 16));
    compress->add_flag("--keep-vertex-order", c.keep_vertex_order,
                       "With --compress meshopt: keep the input's vertex order (by default the skinned meshes' vertices "
                       "are reordered as their triangles use them, which compresses better)");
    compress->add_flag("--short-rotations", c.short_rotations,
                       "With --compress meshopt: joint rotations as 16-bit quaternions (QUATERNION filter; about half the "
                       "rotation bytes, but their length is 1 only to ~1e-5, so three.js, which does not normalise them, "
                       "and Blender differ by up to ~1e-6 of the diagonal; by default they are unit to ~1e-7)");
    compress->add_option("--key-tolerance", c.key_tolerance,
                         "Where the skin, as engines interpolate it, strays midway between two keys by more than E x the "
                         "diagonal and twice the largest error at a key, add the midpoint as a key (up to " +
                             std::to_string(kKeyRounds) + " times); 0: only the input's key times")
        ->type_name("E")
        ->capture_default_str()
        ->check(numberIn(0.0, 1.0, "0 .. 1"));
    compress->add_option("--residual-targets", c.residual_targets,
                         "Also store what the bones miss as up to R morph targets per mesh, animated with the joints "
                         "(engines apply them before the skin); 0 .. 64, 0 = none. More bits, much lower error where "
                         "the motion is not a skin (a collapse, a face); not with --compress draco")
        ->type_name("R")
        ->capture_default_str()
        ->check(integerIn(0, 64));
    compress->add_option("--max-vertex-error", c.max_vertex_error,
                         "Bound the largest error at the keys: each vertex farther than E x the diagonal from its "
                         "frame gets a correction there, one sparse morph target per such key (weight 1 at it, "
                         "interpolated to 0 at the next keys); 0 = none. Up to the position grid's rounding. A vertex "
                         "that its bones collapse at a key and not at the next moves to one more joint at the "
                         "identity, where the corrections alone place it (its normal then stays the rest's); not "
                         "with --compress draco")
        ->type_name("E")
        ->capture_default_str()
        ->check(numberIn(0.0, 1.0, "0 .. 1"));
    compress->add_flag("--signed-target-weights", c.signed_target_weights,
                       "With --residual-targets: target weights in [-1, 1] instead of [0, 1] plus an offset target "
                       "(fewer bits, but Blender's importer clamps negative weights and plays them wrong)");
    compress->add_option("--rest", c.rest, "Rest pose .obj for a folder input (default: its first file)")
        ->type_name("FILE.obj");
    compress->add_option("-r,--report", c.report, "Also write the report as JSON to FILE ('-' = stdout)")
        ->type_name("FILE.json");
    compress->add_option("-t,--threads", c.threads, "Worker threads, 0 .. 1024 (0 = all cores)")
        ->type_name("N")
        ->capture_default_str()
        ->check(integerIn(0, 1024));
    compress->add_flag("-q,--quiet", c.quiet, "No progress or warnings on stderr (errors and the report still print)");

    ReportOptions r;
    CLI::App* compare = app.add_subcommand(
        "report", "Compare two animations with the same vertices (e.g. input and output) and print every metric");
    compare->add_option("REFERENCE", r.reference, "The reference animation (.glb/.gltf or OBJ folder)")
        ->required()
        ->type_name("PATH");
    compare->add_option("CANDIDATE", r.candidate, "The animation to measure, evaluated at the reference's key times")
        ->required()
        ->type_name("PATH");
    compare->add_flag("--match-vertices", r.match_vertices,
                      "Pair vertices by nearest position at the first frame instead of by index (for files whose vertices were "
                      "reordered or welded, e.g. by gltfpack)");
    compare->add_option("-j,--json", r.json, "Also write the report as JSON to FILE ('-' = stdout)")->type_name("FILE");

    try {
        app.parse(argc, argv);
    } catch (const CLI::CallForHelp& e) {
        return app.exit(e);
    } catch (const CLI::CallForAllHelp& e) {
        return app.exit(e);
    } catch (const CLI::CallForVersion& e) {
        return app.exit(e);
    } catch (const CLI::ParseError& e) {
        return usageError(e.what());
    }

    try {
        c.bones_given = compress->count("--bones") > 0;
        // The default of 4 influences means "up to 4": fewer bones than that are not a usage error.
        if (compress->count("--influences") == 0) c.influences = std::min(c.influences, c.bones);
        if (compress->parsed()) return runCompress(c);
        return runReport(r);
    } catch (const std::exception& e) {
        // The library does not throw; this is the last guard (e.g. out of memory) so no run ends in abort().
        return fail(g_stage_exit, g_stage_path, std::string("unexpected failure: ") + e.what());
    }
}
