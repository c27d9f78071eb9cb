// hyperskin: the command line. Parses argv into CompressSettings, calls hyperskin::compress() or
// hyperskin::compareFiles(), prints, returns the exit code. API and license in hyperskin.h.
//   hyperskin compress INPUT -o OUTPUT [options]
//   hyperskin report REFERENCE CANDIDATE [--json FILE] [--match-vertices]
//   hyperskin help [compress|report]
#include <hyperskin/hyperskin.h>

#include <CLI/CLI.hpp>
#include <fcntl.h>
#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <random>
#include <regex>
#include <sstream>
#include <string>
#include <system_error>
#include <utility>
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
    kExitSignal = 128,  // + the signal's number: 130 SIGINT, 143 SIGTERM (the shell's convention)
};

// With --rms-error and no --bones: the largest bone count tried.
constexpr int kRmsErrorBones = 128;
// With --max-error and no --bones: the largest of the bone counts 4, 8, 16, ... whose files are measured.
constexpr int kMaxErrorBones = 64;

const char* const kUsage =
    "Usage: hyperskin compress INPUT -o OUTPUT [options]     (hyperskin help compress: every option)\n"
    "       hyperskin report REFERENCE CANDIDATE [--json FILE]\n";

const char* const kExitCodes =
    "Exit codes: 0 ok, 1 usage error, 2 input unreadable or invalid, 3 solve failed,\n"
    "4 output not written, 130 / 143 interrupted (SIGINT / SIGTERM); on any error OUTPUT and the report\n"
    "stay as they were.";
const char* const kReportExitCodes =
    "Exit codes: 0 ok, 1 usage error, 2 a file unreadable or invalid, or the two do not match,\n"
    "4 the JSON report not written, 130 / 143 interrupted (SIGINT / SIGTERM).";

const char* const kCompressFooter =
    "\nINPUT is a .glb/.gltf file (morph targets, skin or node animation) or a folder of .obj frames.\n"
    "OUTPUT is written as binary glTF for .glb and as .gltf with embedded buffers for .gltf.\n"
    "\nExamples:\n"
    "  hyperskin compress face.glb -o face-skinned.glb              plays in every tested loader\n"
    "  hyperskin compress face.glb -o small.glb --compress meshopt --position-bits 12\n"
    "                                                             smallest for three.js / Babylon.js\n"
    "  hyperskin compress face.glb -o exact.glb --max-error 0.001\n"
    "                                                             no vertex 0.1 % of D off, at any moment\n"
    "  hyperskin compress frames/ -o anim.glb --rest rest.obj     a folder of OBJ frames\n\n";

const char* const kReportFooter =
    "\nExamples:\n"
    "  hyperskin report face.glb face-skinned.glb                 errors and sizes of a compress output\n"
    "  hyperskin report face.glb packed.glb --match-vertices      a file another tool reordered\n\n";

int exitCode(ErrorKind kind) {
    switch (kind) {
        case ErrorKind::none: return kExitOk;
        case ErrorKind::settings: return kExitUsage;
        case ErrorKind::input: return kExitInput;
        case ErrorKind::solve: return kExitSolve;
        case ErrorKind::output:
        case ErrorKind::cancelled: return kExitOutput;
    }
    return kExitOutput;
}

// The library names its settings; the command line speaks in flags.
std::string inFlags(std::string text) {
    // A field name counts only as a word of the text (after a space, an opening bracket or the start, before a
    // space, a colon, a comma or a closing bracket), never inside a path or a name such as "max_error/x.glb".
    auto field = [](const std::string& name) {
        return std::regex("(^|[ (])" + name + "(?=$|[ :,)])");
    };
    static const std::vector<std::pair<std::regex, std::string>> flags = {
        {std::regex("(^|[ (])compression (none|meshopt|draco)(?=$|[ :,);])"), "$1--compress $2"},
        {field("output_path"), "$1-o"},
        {field("rest_obj"), "$1--rest"},
        {field("position_bits"), "$1--position-bits"},
        {field("quantize_mesh"), "$1--quantize-mesh"},
        {field("keep_vertex_order"), "$1--keep-vertex-order"},
        {field("short_rotations"), "$1--short-rotations"},
        {field("signed_target_weights"), "$1--signed-target-weights"},
        {field("residual_targets"), "$1--residual-targets"},
        {field("rms_error"), "$1--rms-error"},
        {field("normal_tolerance"), "$1--normal-tolerance"},
        {field("max_error"), "$1--max-error"},
        {field("key_tolerance"), "$1--key-tolerance"},
        {field("weight_bits"), "$1--weight-bits"},
        {field("always_skin"), "$1--always-skin"},
        {field("reskin"), "$1--reskin"},
        {std::regex("(^|: )bones (\\d+) exceeds"), "$1--bones $2 exceeds"},
        {std::regex("this hyperskin was built without Draco \\(HYPERSKIN"), "this hyperskin was built without Draco (-DHYPERSKIN"},
        {std::regex("without meshoptimizer \\(HYPERSKIN"), "without meshoptimizer (-DHYPERSKIN"},
    };
    for (const auto& [pattern, flag] : flags) text = std::regex_replace(text, pattern, flag);
    return text;
}

// The length of the UTF-8 character at text[i] (1 .. 4), or 0 where the bytes there are not one (a stray
// continuation byte, an overlong form, a surrogate, past U+10FFFF, or cut short).
size_t utf8Length(const std::string& text, size_t i) {
    const auto byte = [&text](size_t k) { return k < text.size() ? static_cast<unsigned char>(text[k]) : 0u; };
    const unsigned lead = byte(i);
    if (lead < 0x80) return 1;
    size_t n = 0;
    unsigned lo = 0x80, hi = 0xBF;  // the range of the second byte
    if (lead >= 0xC2 && lead <= 0xDF) n = 2;
    else if (lead == 0xE0) n = 3, lo = 0xA0;
    else if (lead >= 0xE1 && lead <= 0xEF) n = 3, hi = lead == 0xED ? 0x9F : 0xBF;
    else if (lead == 0xF0) n = 4, lo = 0x90;
    else if (lead >= 0xF1 && lead <= 0xF3) n = 4;
    else if (lead == 0xF4) n = 4, hi = 0x8F;
    else return 0;
    if (byte(i + 1) < lo || byte(i + 1) > hi) return 0;
    for (size_t k = 2; k < n; ++k)
        if (byte(i + k) < 0x80 || byte(i + k) > 0xBF) return 0;
    return n;
}

// The most bytes of one message on stderr; the library already cuts what it quotes from the input to 200.
constexpr size_t kShownMessageBytes = 4096;

// Text for stderr: control characters (a name's or a path's; newlines too, unless `lines`) and bytes that are not
// UTF-8 as \xNN, so that nothing from the input moves the terminal's cursor or changes its state; past
// kShownMessageBytes cut, with "... (N bytes)".
std::string printable(const std::string& text, bool lines = false) {
    std::string out;
    size_t i = 0;
    while (i < text.size() && (lines || i < kShownMessageBytes)) {
        const unsigned char c = static_cast<unsigned char>(text[i]);
        const size_t n = utf8Length(text, i);
        const bool control = (c < 0x20 && !(lines && c == '\n')) || c == 0x7F ||
                             (c == 0xC2 && n == 2 && static_cast<unsigned char>(text[i + 1]) < 0xA0);
        if (n == 0 || control) {
            const size_t bytes = n == 0 ? 1 : n;
            for (size_t k = 0; k < bytes; ++k) {
                char escaped[8];
                std::snprintf(escaped, sizeof escaped, "\\x%02X", static_cast<unsigned char>(text[i + k]));
                out += escaped;
            }
            i += bytes;
        } else {
            out.append(text, i, n);
            i += n;
        }
    }
    if (i < text.size()) out += "... (" + std::to_string(text.size()) + " bytes)";
    return out;
}

int fail(int code, const std::string& message) {
    std::cerr << "Error: " << printable(message) << "\n";
    if (code == kExitUsage) std::cerr << "Run 'hyperskin help compress' or 'hyperskin help report' for the options.\n";
    return code;
}

int fail(const Status& status) { return fail(exitCode(status.kind), inFlags(status.message)); }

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

// One of `choices`, listed once (in the option's type name), not a second time by the validator.
CLI::Validator oneOf(std::vector<std::string> choices) {
    return CLI::Validator(
        [choices](std::string& text) -> std::string {
            if (std::find(choices.begin(), choices.end(), text) != choices.end()) return {};
            std::string list;
            for (const std::string& c : choices) list += (list.empty() ? "" : ", ") + c;
            return "'" + text + "' is not one of " + list;
        },
        "");
}

// --help at 100 columns: the flags in the left column, the description wrapped in the right one.
class WrappedFormatter : public CLI::Formatter {
public:
    WrappedFormatter() { column_width(32); }
    std::string make_option(const CLI::Option* opt, bool is_positional) const override {
        // A flag pair lists its names only, not CLI11's "{false}" of the negated form.
        const std::string left = std::regex_replace(
            "  " + make_option_name(opt, is_positional) + make_option_opts(opt), std::regex("\\{(true|false)\\}$"), "");
        std::istringstream words(make_option_desc(opt));
        std::vector<std::string> lines(1);
        const size_t width = 100 - column_width_;
        for (std::string word; words >> word;) {
            if (!lines.back().empty() && lines.back().size() + 1 + word.size() > width) lines.emplace_back();
            lines.back() += (lines.back().empty() ? "" : " ") + word;
        }
        std::string out = left;
        size_t first = 0;
        if (left.size() + 1 > column_width_) {
            out += "\n";
        } else {
            out += std::string(column_width_ - left.size(), ' ') + lines[0] + "\n";
            first = 1;
        }
        for (size_t n = first; n < lines.size(); ++n) out += std::string(column_width_, ' ') + lines[n] + "\n";
        return out;
    }
};

// Whether two paths name the same file: the same file on disk where both exist, else the same normalised path.
bool samePath(const std::string& a, const std::string& b) {
    std::error_code ec;
    if (fs::exists(a, ec) && fs::exists(b, ec)) return fs::equivalent(a, b, ec);
    return fs::weakly_canonical(fs::absolute(a), ec) == fs::weakly_canonical(fs::absolute(b), ec);
}

// The signal that asks the run to stop (SIGINT, SIGTERM), 0 while none has come. Set by onStopSignal, on whichever
// thread the signal lands (the solver's workers included); read by the progress callback, which then cancels
// compress(), and once more before the files are put in place. Lock-free, so a signal handler may store to it.
std::atomic<int> g_stop_signal{0};
static_assert(std::atomic<int>::is_always_lock_free, "a signal handler stores g_stop_signal");

extern "C" void onStopSignal(int signal) { g_stop_signal.store(signal); }

// From here on SIGINT and SIGTERM set g_stop_signal instead of ending the process at once, so that the run stops at
// its next progress event and removes its temporary files. SA_RESTART: a read or write that the signal interrupts
// goes on instead of failing.
void catchStopSignals() {
    struct sigaction action;
    std::memset(&action, 0, sizeof action);
    action.sa_handler = onStopSignal;
    sigemptyset(&action.sa_mask);
    action.sa_flags = SA_RESTART;
    sigaction(SIGINT, &action, nullptr);
    sigaction(SIGTERM, &action, nullptr);
}

// The exit of a run that a signal stopped: nothing of it was put in place.
int interrupted(const std::string& path) {
    const int signal = g_stop_signal.load();
    std::cerr << "Error: " << printable(path) << ": not written: interrupted by "
              << (signal == SIGINT ? "SIGINT" : signal == SIGTERM ? "SIGTERM" : "a signal") << "\n";
    return kExitSignal + signal;
}

// A new file beside `destination` (.hyperskin-XXXXXX.tmp in its folder: the same file system, so that a rename is
// atomic; a short name, so that a destination near the 255-byte limit still gets one). O_EXCL never opens a file
// that is there already, another run's included. Returns "" with fd and temp set, or the reason.
std::string createBeside(const std::string& destination, int& fd, std::string& temp) {
    const fs::path folder = fs::path(destination).parent_path();
    std::random_device random;
    int error = EEXIST;
    for (int attempt = 0; attempt < 100 && error == EEXIST; ++attempt) {
        char name[32];
        std::snprintf(name, sizeof name, ".hyperskin-%06x.tmp", unsigned(random()) & 0xffffffu);
        temp = ((folder.empty() ? fs::path(".") : folder) / name).string();
        fd = ::open(temp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
        error = fd < 0 ? errno : 0;
    }
    if (error) temp.clear();
    return error ? std::strerror(error) : "";
}

// A file that the run writes (the output, a JSON report): its bytes go to a temporary file beside it, which
// commit() renames over it and the destructor removes where it was not committed. Whatever fails, and whenever a
// signal comes, the destination is as it was and no temporary file is left.
class PendingFile {
public:
    explicit PendingFile(std::string destination) : destination_(std::move(destination)) {}
    ~PendingFile() { discard(); }
    PendingFile(const PendingFile&) = delete;
    PendingFile& operator=(const PendingFile&) = delete;

    const std::string& destination() const { return destination_; }

    // Writes the bytes to a new temporary file and flushes them to the disk. Returns "" or the reason.
    std::string write(const void* data, size_t size) {
        discard();
        int fd = -1;
        std::string why = createBeside(destination_, fd, temp_);
        if (!why.empty()) return why;
        const char* p = static_cast<const char*>(data);
        int error = 0;
        while (size > 0 && !error) {
            const ssize_t n = ::write(fd, p, size);
            if (n < 0 && errno == EINTR) continue;
            if (n <= 0) error = n < 0 ? errno : EIO;
            else p += n, size -= size_t(n);
        }
        if (!error && ::fsync(fd) != 0) error = errno;
        if (::close(fd) != 0 && !error) error = errno;
        if (error) discard();
        return error ? std::strerror(error) : "";
    }

    // Renames the written file over the destination. Returns "" or the reason (the destination is then as it was).
    std::string commit() {
        if (temp_.empty()) return "nothing was written";
        if (::rename(temp_.c_str(), destination_.c_str()) != 0) {
            const std::string why = std::strerror(errno);
            discard();
            return why;
        }
        temp_.clear();
        return "";
    }

    void discard() {
        if (!temp_.empty()) ::unlink(temp_.c_str());
        temp_.clear();
    }

private:
    std::string destination_, temp_;
};

// Puts the output in place, then the report. Until the report is in place too, the output's old file (where there
// is one) stays as a hard link beside it, and it goes back where the report cannot be renamed: a run that fails
// leaves both paths as they were. Returns "" or the message.
std::string commitFiles(PendingFile& output, PendingFile* report) {
    const std::string& out = output.destination();
    if (!report) {
        const std::string why = output.commit();
        return why.empty() ? "" : out + ": could not write: " + why;
    }
    std::string kept;  // the old output's second name, "" where there was none (or no hard link could be made)
    std::error_code ec;
    if (fs::is_regular_file(out, ec)) {
        int fd = -1;
        // A fresh name, then the link in its place (link() does not replace a file).
        if (createBeside(out, fd, kept).empty()) {
            ::close(fd);
            ::unlink(kept.c_str());
            if (::link(out.c_str(), kept.c_str()) != 0) kept.clear();
        }
    }
    std::string why = output.commit();
    if (!why.empty()) {
        if (!kept.empty()) ::unlink(kept.c_str());
        return out + ": could not write: " + why;
    }
    why = report->commit();
    if (!why.empty()) {
        if (!kept.empty()) ::rename(kept.c_str(), out.c_str());
        else ::unlink(out.c_str());
        return report->destination() + ": cannot write the report: " + why;
    }
    if (!kept.empty()) ::unlink(kept.c_str());
    return "";
}

// Checks a JSON report path before any work: a file the run reads or writes is a usage error (exit 1); a path
// that is a folder or not a regular file, or whose folder is missing or takes no new files, cannot be written
// (exit 4). Returns kExitOk or prints and returns.
int checkReportPath(const std::string& flag, const std::string& path, const std::vector<std::string>& others) {
    if (path.empty() || path == "-") return kExitOk;
    for (const std::string& other : others)
        if (samePath(path, other))
            return fail(kExitUsage, flag + " " + path + ": is also " + other + " (the report would replace it)");
    std::error_code ec;
    if (fs::is_directory(path, ec)) return fail(kExitOutput, path + ": is a folder, expected a file name");
    // An existing file is replaced only where it is a report: anything else may be a file the input reads (a
    // .gltf's buffer or image, an OBJ frame, the rest pose).
    std::string extension = fs::path(path).extension().string();
    std::transform(extension.begin(), extension.end(), extension.begin(),
                   [](unsigned char c) { return char(std::tolower(c)); });
    if (fs::exists(path, ec) && extension != ".json")
        return fail(kExitUsage, flag + " " + path + ": exists and is not a .json file (the report would replace it)");
    if (fs::exists(path, ec) && !fs::is_regular_file(path, ec))
        return fail(kExitOutput, path + ": exists and is not a regular file");
    const fs::path folder = fs::absolute(fs::path(path)).parent_path();
    if (!fs::is_directory(folder, ec))
        return fail(kExitOutput, path + ": folder '" + folder.string() + "' does not exist");
    // The report's temporary file, tried now rather than after the solve.
    PendingFile probe(path);
    const std::string why = probe.write("", 0);
    if (!why.empty())
        return fail(kExitOutput, path + ": cannot write the report: folder '" + folder.string() +
                                     "' takes no new files: " + why);
    return kExitOk;
}

// "60,316" for 60316.
std::string grouped(int64_t n) {
    std::string digits = std::to_string(n), out;
    for (size_t i = 0; i < digits.size(); ++i) {
        if (i > 0 && (digits.size() - i) % 3 == 0) out += ',';
        out += digits[i];
    }
    return out;
}

std::string percentText(double fraction) {
    char text[32];
    std::snprintf(text, sizeof text, "%.3g %%", 100 * fraction);
    return text;
}

// The last line of `compress`: where the file went, its size against the input's, and its error (of the file as
// read back, which includes the storage's rounding) against the tolerance the settings state.
std::string verdict(const std::string& output, const CompressSettings& s, const CompressResult& result) {
    const Report& r = result.report;
    std::string line = "wrote " + output + ": " + grouped(r.output_bytes) + " bytes";
    if (r.input_bytes > 0) {
        char share[32];
        std::snprintf(share, sizeof share, "%.0f %%", 100.0 * double(r.output_bytes) / double(r.input_bytes));
        line += r.output_bytes <= r.input_bytes ? " (" + std::string(share) + " of the input's " + grouped(r.input_bytes) + ")"
                                                : ", LARGER than the input's " + grouped(r.input_bytes);
    }
    if (result.meshes_solved == 0) {
        line += r.mesh_choices.empty() ? "; nothing was skinned" : "; every animated mesh kept as the input has it";
        if (r.meshes == 0) return line;  // nothing compared
    }
    line += "; read back: RMS " + percentText(r.rms_relative) + ", max " + percentText(r.max_error_relative) +
            " of the diagonal at the keys";
    double worst = r.max_error_relative;
    if (r.max_error_between_keys >= 0) {
        line += ", " + percentText(r.max_error_between_keys_relative) + " between them";
        worst = std::max(worst, r.max_error_between_keys_relative);
    }
    std::string targets;
    if (s.max_error > 0) {
        const bool within = worst <= s.max_error * 1.001;
        targets = std::string(": ") + (within ? "within" : "OVER") + " --max-error " + percentText(s.max_error);
    }
    if (s.rms_error > 0) {
        const bool within = r.rms_relative <= s.rms_error * 1.001;
        targets += std::string(targets.empty() ? ": " : ", ") + "RMS " + (within ? "within" : "OVER") + " --rms-error " +
                   percentText(s.rms_error);
    }
    if (!targets.empty()) return line + targets;
    if (result.meshes_solved == 0) return line;  // the input's own motion: no skin to hold to the key tolerance
    if (s.key_tolerance > 0) {
        const bool within = worst <= s.key_tolerance;
        line += std::string(": ") + (within ? "within" : "OVER") + " the --key-tolerance of " +
                percentText(s.key_tolerance);
        // Keys are added only where the skin strays between keys by more than its error at them: what is left is the
        // skin's own error, which more bones or key corrections lower.
        if (!within) line += " (more --bones or --max-error lower it)";
        return line;
    }
    return line;
}

// The text report to stdout, or to stderr when stdout carries the JSON ("-"); then the JSON where asked.
void printReports(const Report& report, const std::string& json_path, const std::string& json, bool quiet) {
    const std::string text = reportText(report);
    if (json_path == "-") {
        if (!quiet) std::cerr << printable(text, true);
        std::cout << json << std::flush;
    } else {
        std::cout << printable(text, true) << std::flush;  // labels from the input may hold control bytes
    }
}

// The JSON report in `json`; "" or why it cannot be made.
std::string makeReportJson(const Report& report, std::string& json) {
    try {
        json = reportJson(report);
    } catch (const std::exception& e) {
        return e.what();
    }
    return "";
}

// The JSON report of `report` written to its temporary file beside json_path (none for "" and "-"), and how that
// went: kExitOk, or the failure printed and its exit code.
int writeReportFile(const Report& report, const std::string& json_path, std::string& json,
                    std::unique_ptr<PendingFile>& file) {
    if (json_path.empty()) return kExitOk;
    std::string why = makeReportJson(report, json);
    if (why.empty() && json_path != "-") {
        file = std::make_unique<PendingFile>(json_path);
        why = file->write(json.data(), json.size());
    }
    return why.empty() ? kExitOk : fail(kExitOutput, json_path + ": cannot write the report: " + why);
}

// Progress lines on stderr: the first line of each stage, later ones at most every half second; the last line of
// a stage is printed when the next stage starts or the run ends.
struct ProgressLines {
    std::string stage, held;
    double printed_at = -1;
    void add(const CompressProgress& p) {
        const std::string line = printable(inFlags(p.text)) + "\n";
        if (p.stage == stage && p.seconds < printed_at + 0.5) {
            held = line;
            return;
        }
        if (p.stage != stage) flush();
        std::cerr << line;
        stage = p.stage;
        printed_at = p.seconds;
    }
    void flush() {
        std::cerr << held;
        held.clear();
    }
};

struct CompressOptions {
    std::string input, output, report;
    CompressSettings settings;
    bool quiet = false;
};

int runCompress(CompressOptions& o) {
    catchStopSignals();
    ProgressLines lines;
    // Also with --quiet: the callback is where a signal cancels the run.
    const bool quiet = o.quiet;
    o.settings.progress = [&lines, quiet](const CompressProgress& p) {
        if (!quiet) lines.add(p);
        return g_stop_signal == 0;
    };
    if (!o.quiet)
        o.settings.warning = [](const std::string& w) { std::cerr << "Warning: " << printable(inFlags(w)) << "\n"; };
    const Status settings_status = validate(o.settings);
    if (!settings_status.ok) return fail(settings_status);
    const int report_check = checkReportPath("--report", o.report, {o.input, o.output});
    if (report_check != kExitOk) return report_check;
    // The library makes the file's bytes (read back and measured); the output path is touched once, at the end,
    // by a rename, and only after the report's temporary file is written too: exit 4 means the output as it was.
    std::vector<unsigned char> bytes;
    CompressResult result;
    const Status status = compress(o.input, o.output, o.settings, bytes, &result);
    lines.flush();
    if (g_stop_signal) return interrupted(o.output);
    if (!status.ok) return fail(status);
    for (MeshChoice& choice : result.report.mesh_choices) choice.why = inFlags(choice.why);
    std::error_code same_ec;
    for (const std::string& file : result.input_files)
        if (!o.report.empty() && o.report != "-" && fs::equivalent(file, o.report, same_ec))
            return fail(kExitUsage, "--report " + o.report + ": is " + file +
                                        ", which the input reads (the report would replace it)");
    PendingFile output(o.output);
    const std::string why = output.write(bytes.data(), bytes.size());
    if (!why.empty()) return fail(kExitOutput, o.output + ": could not write: " + why);
    std::string json;
    std::unique_ptr<PendingFile> report_file;
    const int report_code = writeReportFile(result.report, o.report, json, report_file);
    if (report_code != kExitOk) return report_code;
    // The last moment a signal stops the run: the handler only sets the flag, so one that comes after this test
    // lets both renames happen, and the run ends as it succeeded.
    if (g_stop_signal) return interrupted(o.output);
    const std::string failed = commitFiles(output, report_file.get());
    if (!failed.empty()) return fail(kExitOutput, failed);
    printReports(result.report, o.report, json, o.quiet);
    if (o.report == "-") {
        if (!o.quiet) std::cerr << printable(verdict(o.output, o.settings, result)) << "\n";
    } else {
        std::cout << verdict(o.output, o.settings, result) << "\n";
    }
    return kExitOk;
}

struct ReportOptions {
    std::string reference, candidate, json;
    bool match_vertices = false;
};

int runReport(const ReportOptions& o) {
    const int json_check = checkReportPath("--json", o.json, {o.reference, o.candidate});
    if (json_check != kExitOk) return json_check;
    CompareSettings settings;
    settings.match_vertices = o.match_vertices;
    CompareResult result;
    const Status status = compareFiles(o.reference, o.candidate, settings, result);
    for (const std::string& w : result.warnings) std::cerr << "Warning: " << printable(w) << "\n";
    if (!status.ok) return fail(status);
    if (o.match_vertices)
        std::cerr << "report: vertices matched by position at the first frame, farthest match " << result.match_distance
                  << " mesh units\n";
    if (result.looks_reordered)
        std::cerr << "report: warning: at the first frame some vertex is more than a tenth of the diagonal from the "
                     "reference's; if the candidate's vertices were reordered (e.g. by gltfpack), use --match-vertices\n";
    // The comparison cannot be cancelled, so a signal ends it at once; from the report's write on, a signal is
    // handled as in compress: the temporary file removed and --json as it was.
    catchStopSignals();
    std::string json;
    std::unique_ptr<PendingFile> json_file;
    const int code = writeReportFile(result.report, o.json, json, json_file);
    if (code != kExitOk) return code;
    if (json_file) {
        if (g_stop_signal) return interrupted(o.json);
        const std::string why = json_file->commit();
        if (!why.empty()) return fail(kExitOutput, o.json + ": cannot write the report: " + why);
    }
    printReports(result.report, o.json, json, false);
    return kExitOk;
}

void addCompressOptions(CLI::App& compress, CompressOptions& c) {
    CompressSettings& s = c.settings;
    compress.add_option("INPUT", c.input, "Animated .glb/.gltf file, or a folder of .obj frames (natural name order)")
        ->required()
        ->type_name("PATH");
    compress.add_option("-o,--output", c.output, "Output .glb or .gltf (kind by extension)")->required()->type_name("FILE");
    compress.add_option("-b,--bones", s.bones, "Bones per mesh (a mesh with fewer vertices gets one per vertex)")
        ->type_name("N")
        ->capture_default_str()
        ->check(integerIn(1, 65535));
    compress.add_option("-k,--influences", s.influences,
                        "Bones per vertex, 1 .. --bones (default 4, or --bones if fewer); above 4 adds a second "
                        "weight set, which three.js ignores")
        ->type_name("K")
        ->default_str("4")
        ->check(integerIn(1, 65535));
    compress.add_option("--rms-error", s.rms_error,
                        "Instead of a fixed bone count: the fewest bones whose RMS vertex error is at most E x the "
                            "rest pose's bounding-box diagonal (0.001 = 0.1 %), 1e-9 .. 1; searched up to --bones, or "
                            "up to " + std::to_string(kRmsErrorBones) + " where --bones is not given")
        ->type_name("E")
        ->check(numberIn(1e-9, 1.0, "1e-9 .. 1"));
    compress.add_option("--iterations", s.iterations,
                        "Refit iterations at most, 1 .. 100000 (it stops earlier once an iteration gains under "
                        "0.01 %); fewer: faster, higher error")
        ->type_name("N")
        ->capture_default_str()
        ->check(integerIn(1, 100000));
    compress.add_option("--transforms", c.settings.rigid,
                        "affine: scale and shear too (two nodes per bone); rigid: rotation + translation (one node "
                        "per bone, two over quantized geometry)")
        ->type_name("affine|rigid")
        ->default_str("affine")
        ->transform(CLI::Validator(
            [](std::string& text) -> std::string {
                if (text == "affine") text = "false";
                else if (text == "rigid") text = "true";
                else return "'" + text + "' is not one of affine, rigid";
                return {};
            },
            ""));
    compress.add_option("--weight-bits", s.weight_bits, "Bits per stored weight")
        ->type_name("8|16")
        ->capture_default_str()
        ->check(oneOf({"8", "16"}));
    compress.add_option("--compress", c.settings.compression,
                        "Buffer compression: none (every loader), meshopt (EXT_meshopt_compression: three.js, "
                        "Babylon.js), draco (KHR_draco_mesh_compression of the geometry)")
        ->type_name("none|meshopt|draco")
        ->default_str("none")
        ->transform(CLI::Validator(
            [](std::string& text) -> std::string {
                if (text == "none") text = "0";
                else if (text == "meshopt") text = "1";
                else if (text == "draco") text = "2";
                else return "'" + text + "' is not one of none, meshopt, draco";
                return {};
            },
            ""));
    compress.add_flag("--quantize-mesh,!--no-quantize-mesh", s.quantize_mesh,
                      std::string("Rest geometry on a grid of --position-bits (KHR_mesh_quantization, which every "
                                  "tested loader reads): about half the geometry bytes for an error of about "
                                  "2^-bits of the largest side; --no-quantize-mesh: float positions. Default ") +
                          (s.quantize_mesh ? "--quantize-mesh" : "--no-quantize-mesh"));
    compress.add_option("--position-bits", s.position_bits,
                        "Bits per quantized rest-position coordinate (--quantize-mesh, draco), 8 .. 16: fewer is "
                        "smaller, with an error of about 2^-bits of the largest side; also the grid of residual "
                        "targets and corrections")
        ->type_name("N")
        ->capture_default_str()
        ->check(integerIn(8, 16));
    compress.add_flag("--keep-vertex-order", s.keep_vertex_order,
                      "With --compress meshopt: keep the input's vertex order (by default the vertices are reordered "
                      "as the triangles use them, which compresses better)");
    compress.add_flag("--short-rotations", s.short_rotations,
                      "With --compress meshopt: 16-bit joint rotations, about half their bytes; their length is 1 to "
                      "~1e-5 only, so three.js (which does not normalise them) and Blender differ by ~1e-6 of the "
                      "diagonal");
    compress.add_option("--key-tolerance", s.key_tolerance,
                        "Add a key between two keys where the skin strays there (sampled at 240 Hz and 7 points "
                        "between every two keys) by more than E x the diagonal (with --max-error, the smaller "
                        "of the two) and its largest error at a key, 0 .. 1; 0: only the input's keys")
        ->type_name("E")
        ->capture_default_str()
        ->check(numberIn(0.0, 1.0, "0 .. 1"));
    compress.add_option("--key-rounds", s.key_rounds,
                        "At most N rounds of added keys (each round refits the bones at the new keys and writes the "
                        "file again), 0 .. 32; the round whose largest error at and between keys is smallest is written")
        ->type_name("N")
        ->capture_default_str()
        ->check(integerIn(0, 32));
    compress.add_option("--residual-targets", s.residual_targets,
                        "Also store what the bones miss as up to R morph targets per mesh, 0 .. 64: more bytes, much "
                        "lower error where the motion is not a skin (a collapse, a face); not with draco")
        ->type_name("R")
        ->capture_default_str()
        ->check(integerIn(0, 64));
    // The names before the error targets were renamed: refused with the new name, never read with another meaning.
    compress
        .add_option_function<std::string>(
            "--max-vertex-error",
            [](const std::string&) {
                throw CLI::ValidationError("--max-vertex-error", "renamed to --max-error (the largest error at any "
                                                                 "moment); an RMS budget is --rms-error");
            })
        ->group("");
    compress.add_option("-e,--max-error", s.max_error,
                        "The largest distance of any vertex from the input at any moment, as engines play the file: "
                        "at most E x the diagonal, at every key by sparse correction morph targets (up to the position "
                        "grid; vertices the bones cannot carry move to an identity joint) and between keys by added "
                        "keys, 0 .. 1, 0 = none; not with draco. Without --bones, the file of fewest bytes among 4, 8, "
                        "16, 32 and " + std::to_string(kMaxErrorBones) + " bones that meets it is written")
        ->type_name("E")
        ->capture_default_str()
        ->check(numberIn(0.0, 1.0, "0 .. 1"));
    compress.add_option("--normal-tolerance", s.normal_tolerance,
                        "Where the skin turns the input's normals by more than DEGREES on some frame's average, or by "
                        "more than 30 at some vertex, up to 8 morph targets that move normals alone (engines that "
                        "skin normals, three.js, Babylon.js; Blender recomputes its own), 0 .. 90, 0 = none")
        ->type_name("DEGREES")
        ->capture_default_str()
        ->check(numberIn(0.0, 90.0, "0 .. 90"));
    compress.add_flag("--signed-target-weights", s.signed_target_weights,
                      "With --residual-targets: weights in [-1, 1] instead of [0, 1] plus an offset target (fewer "
                      "bytes; Blender clamps negative weights and plays them wrong)");
    compress.add_flag("--reskin", s.reskin,
                      "Also solve meshes that only their skin or their node's animation moves in the input (by "
                      "default they are kept as they are); like morph-target meshes, each is written as a skin only "
                      "where that makes the file smaller");
    compress.add_flag("--always-skin", s.always_skin,
                      "Skin every solved mesh, also where keeping it as the input has it (its morph targets, or the "
                      "input file as it is) writes fewer bytes; the file may then be larger than the input");
    compress.add_option("--rest", s.rest_obj, "Rest pose .obj for a folder input (default: its first file)")
        ->type_name("FILE.obj");
    compress.add_option("-r,--report", c.report, "Also write the report as JSON to FILE ('-' = stdout)")
        ->type_name("FILE.json");
    compress.add_option("-t,--threads", s.threads, "Worker threads, 0 .. 1024, 0 = all cores (same output)")
        ->type_name("N")
        ->capture_default_str()
        ->check(integerIn(0, 1024));
    compress.add_flag("-q,--quiet", c.quiet, "No progress or warnings on stderr (errors and the report still print)");
    compress.footer(std::string(kCompressFooter) + kExitCodes);
}

void addReportOptions(CLI::App& report, ReportOptions& r) {
    report.add_option("REFERENCE", r.reference, "The reference animation (.glb/.gltf or OBJ folder)")
        ->required()
        ->type_name("PATH");
    report.add_option("CANDIDATE", r.candidate, "The animation to measure, evaluated at the reference's key times")
        ->required()
        ->type_name("PATH");
    report.add_flag("--match-vertices", r.match_vertices,
                    "Pair vertices by nearest position at the first frame instead of by index (for files whose "
                    "vertices were reordered or welded, e.g. by gltfpack)");
    report.add_option("-j,--json", r.json, "Also write the report as JSON to FILE ('-' = stdout)")->type_name("FILE");
    report.footer(std::string(kReportFooter) + kReportExitCodes);
}

}  // namespace

int main(int argc, char** argv) {
    // Idle OpenMP workers sleep instead of spinning: the solver's parallel loops are short and many, and spinning
    // workers slow everything else on a busy machine.
    setenv("OMP_WAIT_POLICY", "passive", 0);
    if (argc <= 1) {
        std::cerr << kUsage;
        return kExitUsage;
    }
    const std::string first = argv[1];
    if (first.empty() || (first[0] != '-' && first != "compress" && first != "report" && first != "help"))
        return fail(kExitUsage, "unknown command '" + first + "' (expected compress, report or help)");

    CLI::App app{"hyperskin " HYPERSKIN_VERSION
                 ": morph-target / vertex-animated glTF -> linear-blend-skinned glTF\n"
                 "(Liu, Tan, Deng, Gingold 2020, Hyperspectral Inverse Skinning)",
                 "hyperskin"};
    app.formatter(std::make_shared<WrappedFormatter>());
    app.set_version_flag("--version", HYPERSKIN_VERSION, "Print the version and exit");
    app.set_help_flag("-h,--help", "Print the commands, or with a command its options, and exit");
    app.footer("\nhyperskin help COMMAND (or hyperskin COMMAND --help) lists a command's options.\n" +
               std::string(kExitCodes));
    app.require_subcommand(1);

    CompressOptions c;
    CLI::App* compress =
        app.add_subcommand("compress", "Fit bones and weights to the animation; write skinned glTF");
    addCompressOptions(*compress, c);
    ReportOptions r;
    CLI::App* report = app.add_subcommand(
        "report", "Compare two animations of one mesh (e.g. input and output)");
    addReportOptions(*report, r);
    std::string help_topic;
    CLI::App* help = app.add_subcommand("help", "Print the options of a command (compress, report) and exit");
    help->add_option("COMMAND", help_topic, "compress or report")->check(oneOf({"compress", "report"}));

    try {
        app.parse(argc, argv);
    } catch (const CLI::CallForHelp& e) {
        return app.exit(e);
    } catch (const CLI::CallForVersion& e) {
        return app.exit(e);
    } catch (const CLI::ParseError& e) {
        return fail(kExitUsage, e.what());
    }
    if (help->parsed()) {
        // The formatter directly: App::help() would show the parsed `help` command's own help.
        const CLI::App* topic = help_topic == "compress" ? compress : help_topic == "report" ? report : &app;
        std::cout << app.get_formatter()->make_help(topic, topic == &app ? "hyperskin" : "hyperskin " + help_topic,
                                                    CLI::AppFormatMode::Normal);
        return kExitOk;
    }
    // The default of 4 influences means "up to 4": fewer bones than that are not a usage error; more influences
    // than bones asked for explicitly are.
    if (compress->parsed()) {
        if (compress->count("--influences") > 0 && c.settings.influences > c.settings.bones)
            return fail(kExitUsage, "--influences " + std::to_string(c.settings.influences) + " exceeds --bones " +
                                        std::to_string(c.settings.bones) +
                                        " (a vertex cannot follow more bones than there are)");
        if (compress->count("--bones") == 0 && c.settings.max_error > 0) {
            c.settings.choose_bones = true;
            c.settings.bones = kMaxErrorBones;
        } else if (compress->count("--bones") == 0 && c.settings.rms_error > 0) {
            c.settings.bones = kRmsErrorBones;
        }
        // --max-error and no --position-bits: the fewest bits whose rounding (half a step in each axis, at most
        // sqrt(3)/2 steps of the largest side, which is at most the diagonal) stays within a quarter of the bound,
        // leaving the rest to the skin; the grid of positions, residual targets and corrections.
        const bool grid = c.settings.quantize_mesh || c.settings.compression == Compression::draco;
        if (compress->count("--position-bits") == 0 && c.settings.max_error > 0 && grid) {
            int bits = 8;
            // With --rms-error too: the rounding's RMS (about half a step of the largest side) within half of it.
            auto coarse = [&c](int b) {
                const double step = 1.0 / double((1 << b) - 1);
                return std::sqrt(3.0) / 2 * step > c.settings.max_error / 4 ||
                       (c.settings.rms_error > 0 && step / 2 > c.settings.rms_error / 2);
            };
            while (bits < 16 && coarse(bits)) ++bits;
            c.settings.position_bits = bits;
        }
        return runCompress(c);
    }
    return runReport(r);
}
