// hyperskin-bench: hyperskin::compress() over every .glb/.gltf file of a folder, one tab-separated row per file.
//   hyperskin-bench FOLDER [--bones N] [--influences K] [--threads N] [--bones-for NAME=N ...] [--ground-truth]
// Per file (sorted by name; subfolders are skipped): the library call `hyperskin compress` makes, with its defaults
// but for the options above, to a temporary .glb. A file that fails prints its error in its row and the run goes
// on; a file whose animation moves no mesh prints "skipped" (not a failure). Exit: 0 every file ran or was
// skipped, 1 usage error, 2 a file failed. API and license in hyperskin.h.
#include <hyperskin/stages.h>

#include <CLI/CLI.hpp>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <iostream>
#include <map>
#include <string>
#include <system_error>
#include <vector>

namespace fs = std::filesystem;
using namespace hyperskin;

namespace {

using Clock = std::chrono::steady_clock;
double secondsSince(Clock::time_point start) { return std::chrono::duration<double>(Clock::now() - start).count(); }

std::string lower(std::string s) {
    std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return char(std::tolower(c)); });
    return s;
}

// Peak resident set of the process so far (cumulative over the files), MiB.
double peakMiB() {
    rusage usage{};
    getrusage(RUSAGE_SELF, &usage);
    return double(usage.ru_maxrss) / 1024.0;  // Linux: KiB
}

std::string oneLine(std::string s) {
    for (char& c : s)
        if (c == '\t' || c == '\n' || c == '\r') c = ' ';
    return s;
}

struct Row {
    Report report;
    double total = 0;
    bool skipped = false;  // no animation moves a mesh: nothing to skin (compress writes such a file through)
};

// Seconds of one stage in the report (0 where it has none).
double stageSeconds(const Report& report, const std::string& stage) {
    for (const auto& [name, seconds] : report.seconds)
        if (name == stage) return seconds;
    return 0;
}

// hyperskin::compress() on one file, as `hyperskin compress FILE -o TEMP.glb` with the bone count, influences and
// threads given. Returns "" or the error; "" with row.skipped set when no mesh was solved.
std::string runFile(const fs::path& input, const CompressSettings& settings, Row& row) {
    const Clock::time_point start = Clock::now();
    const fs::path output = fs::temp_directory_path() / ("hyperskin-bench-" + std::to_string(getpid()) + ".glb");
    CompressResult result;
    const Status status = compress(input.string(), output.string(), settings, &result);
    std::error_code ec;
    fs::remove(output, ec);
    if (!status.ok) return status.message;
    row.report = result.report;
    row.skipped = result.meshes_solved == 0;
    row.total = secondsSince(start);
    return "";
}

// --ground-truth: an exact LBS set (STEM = SET-poses-N with SET.gtw.bin and STEM.gtt.bin beside it) solved
// with bones = influences = h and float weights, against its true skinning. Returns "" or the error.
std::string runGroundTruth(const fs::path& input, const fs::path& weights, const fs::path& transforms, int threads,
                           std::string& row) {
    const Clock::time_point start = Clock::now();
    std::vector<std::string> warnings;
    Scene scene;
    Status status = importGltf(input.string(), ImportSettings{}, scene, &warnings);
    if (!status.ok) return "import: " + status.message;
    if (scene.meshes.size() != 1 || !scene.meshes[0].animated) return "import: expected one animated mesh";
    const AnimatedMesh& mesh = scene.meshes[0];
    const int V = int(mesh.rest.cols()), F = int(mesh.frames.rows() / 3);
    Skinning truth;
    status = readGroundTruth(weights.string(), transforms.string(), V, F, truth);
    if (!status.ok) return "ground truth: " + status.message;
    const int h = int(truth.weights.rows());
    SolveSettings settings;
    settings.bones = settings.influences = h;
    settings.weight_bits = 0;  // the solve itself: no storage rounding
    settings.threads = threads;
    Skinning solved;
    SolveTimings timings;
    status = solveSkinning(mesh, settings, solved, &timings, &warnings);
    if (!status.ok) return "solve: " + status.message;
    const double seconds = secondsSince(start);
    const double D = double((mesh.rest.rowwise().maxCoeff() - mesh.rest.rowwise().minCoeff()).norm());
    const double scale = D > 0 ? 1 / D : 0;
    const double e_rms = 1000 * (skinVertices(mesh, solved) - mesh.frames.cast<double>()).norm() /
                         std::sqrt(3.0 * F * V) * 2 * scale;
    char text[400];
    std::snprintf(text, sizeof text, "%d\t%d\t%d\t%.3g\t%.3g\t%.4g\t%.4f\t%.3f\t%.1f", V, F, h,
                  maxVertexError(mesh, solved) * scale, maxVertexError(mesh, truth) * scale, e_rms,
                  matchedWeightError(Eigen::MatrixXd(solved.weights), Eigen::MatrixXd(truth.weights)), seconds,
                  peakMiB());
    row = text;
    return "";
}

}  // namespace

int main(int argc, char** argv) {
    // As in tools/hyperskin.cpp: idle OpenMP workers sleep instead of spinning.
    setenv("OMP_WAIT_POLICY", "passive", 0);

    std::string folder;
    int bones = 16, influences = 4, threads = 0;
    std::vector<std::string> bones_for;
    CLI::App app{"hyperskin-bench " HYPERSKIN_VERSION
                 ": hyperskin::compress() (the command line's defaults, with every animated mesh skinned: --reskin --always-skin) for every\n"
                 ".glb/.gltf of a folder; one tab-separated row per file",
                 "hyperskin-bench"};
    app.add_option("FOLDER", folder, "Folder of .glb/.gltf files (subfolders are skipped)")->required();
    app.add_option("-b,--bones", bones, "Bones B (per mesh at most its vertex count)")
        ->capture_default_str()
        ->check(CLI::Range(1, 65535));
    app.add_option("-k,--influences", influences, "Bones per vertex K (at most B)")
        ->capture_default_str()
        ->check(CLI::Range(1, 65535));
    app.add_option("-t,--threads", threads, "Worker threads (0 = all cores)")
        ->capture_default_str()
        ->check(CLI::Range(0, 1024));
    app.add_option("--bones-for", bones_for, "NAME=N: N bones for the file with stem NAME (repeatable)")
        ->type_name("NAME=N");
    bool ground_truth = false;
    app.add_flag("--ground-truth", ground_truth,
                 "Only the exact LBS sets (SET-poses-N.glb, SET.gtw.bin and\n"
                 "SET-poses-N.gtt.bin): h bones, float weights, against the truth");
    try {
        app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
        return app.exit(e);
    }

    std::map<std::string, int> bones_by_stem;
    for (const std::string& entry : bones_for) {
        const size_t eq = entry.rfind('=');
        int n = 0;
        size_t used = 0;
        if (eq != std::string::npos && eq > 0) {
            try {
                n = std::stoi(entry.substr(eq + 1), &used);
            } catch (const std::exception&) {
                used = 0;
            }
        }
        if (eq == std::string::npos || eq == 0 || used == 0 || used != entry.size() - eq - 1 || n < 1) {
            std::cerr << "Error: --bones-for '" << entry << "': expected NAME=N with N >= 1\n";
            return 1;
        }
        bones_by_stem[entry.substr(0, eq)] = n;
    }

    std::error_code ec;
    if (!fs::is_directory(folder, ec)) {
        std::cerr << "Error: " << folder << ": not a folder\n";
        return 1;
    }
    std::vector<fs::path> files;
    for (const fs::directory_entry& entry : fs::directory_iterator(folder, ec)) {
        if (!entry.is_regular_file(ec)) continue;
        const std::string ext = lower(entry.path().extension().string());
        if (ext == ".glb" || ext == ".gltf") files.push_back(entry.path());
    }
    std::sort(files.begin(), files.end(),
              [](const fs::path& a, const fs::path& b) { return a.filename().string() < b.filename().string(); });

    if (ground_truth) {
        std::printf("file\tvertices\tframes\tbones\tmax_error_relative\ttruth_max_error_relative\te_rms\t"
                    "weight_error\ttotal_s\tpeak_MiB\n");
        std::fflush(stdout);
        int failed = 0;
        for (const fs::path& file : files) {
            const std::string stem = file.stem().string();
            const size_t at = stem.rfind("-poses-");
            if (at == std::string::npos || at == 0) continue;
            const fs::path weights = file.parent_path() / (stem.substr(0, at) + ".gtw.bin");
            const fs::path transforms = file.parent_path() / (stem + ".gtt.bin");
            if (!fs::is_regular_file(weights, ec) || !fs::is_regular_file(transforms, ec)) continue;
            std::string row, error;
            try {
                error = runGroundTruth(file, weights, transforms, threads, row);
            } catch (const std::exception& e) {
                error = std::string("unexpected failure: ") + e.what();
            }
            if (!error.empty()) ++failed;
            std::printf("%s\t%s\n", file.filename().string().c_str(),
                        error.empty() ? row.c_str() : ("ERROR: " + oneLine(error)).c_str());
            std::fflush(stdout);
        }
        return failed == 0 ? 0 : 2;
    }

    std::printf(
        "file\tvertices\tframes\tbones\tinfluences\te_rms\tmax_error_relative\tkg_error\tbpvf_file\t"
        "vertex_s\tflat_s\tsimplex_s\trefit_s\ttotal_s\tpeak_MiB\n");
    std::fflush(stdout);
    int failed = 0;
    for (const fs::path& file : files) {
        const std::string stem = file.stem().string();
        const auto it = bones_by_stem.find(stem);
        const int b = it != bones_by_stem.end() ? it->second : bones;
        CompressSettings settings;
        settings.bones = b;
        settings.influences = std::min(influences, b);
        settings.threads = threads;
        // The table measures the solve: every animated mesh is solved and skinned, whatever would be smaller.
        settings.reskin = settings.always_skin = true;
        Row row;
        const std::string error = runFile(file, settings, row);
        const std::string name = file.filename().string();
        if (error.empty() && row.skipped) {
            std::printf("%s\tskipped: no animation moves a mesh, nothing to skin\t\t\t\t\t\t\t\t\t\t\t\t\t%.1f\n",
                        name.c_str(), peakMiB());
        } else if (!error.empty()) {
            ++failed;
            std::printf("%s\tERROR: %s\t\t\t\t\t\t\t\t\t\t\t\t\t%.1f\n", name.c_str(), oneLine(error).c_str(), peakMiB());
        } else {
            const Report& r = row.report;
            std::printf("%s\t%lld\t%lld\t%d\t%d\t%.4f\t%.6f\t%.4f\t%.3f\t%.3f\t%.3f\t%.3f\t%.3f\t%.3f\t%.1f\n",
                        name.c_str(), (long long)r.vertices, (long long)r.frames, r.bones, r.influences, r.e_rms,
                        r.max_error_relative, r.kg_error, r.bpvf_file, stageSeconds(r, "solve_vertex"),
                        stageSeconds(r, "solve_flat"), stageSeconds(r, "solve_simplex"), stageSeconds(r, "solve_refit"),
                        row.total, peakMiB());
        }
        std::fflush(stdout);
    }
    return failed == 0 ? 0 : 2;
}
