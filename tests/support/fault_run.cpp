// hyperskin tests: runs a command and does something to it at a moment of its run (a signal, a file removed, a
// file-size limit), then checks what it left: its exit code, its temporary files, and files that must be as they
// were. For tests/cli/fault_tests.cmake.
//   hyperskin_fault_run [options] -- COMMAND [ARGS...]
// Options:
//   --mkdir DIR        before the run, DIR as an empty folder (what an earlier run left there removed)
//   --seed SRC DEST    before the run, DEST = a copy of SRC; after it, DEST must still be byte-identical to SRC
//   --no-temp DIR      after the run, DIR must hold no .hyperskin-*.tmp file
//   --absent PATH      after the run, PATH must not exist
//   --exit N           the command must exit with N (not be killed by a signal)
//   --after TEXT       act once a line of the command's stderr contains TEXT (the command must print one)
//   --delay-ms N       or act N milliseconds after the command started
//   --signal INT|TERM  the act: send SIGINT or SIGTERM
//   --remove PATH      the act: remove PATH (a file or an empty folder), the command stopped meanwhile
//   --within-ms N      the command must end within N ms of the act (default 10000)
//   --fsize BYTES      run the command under RLIMIT_FSIZE = BYTES, SIGXFSZ ignored (a write past it fails, EFBIG)
// The command's stdout and stderr pass through; then one line says what was checked. Exits 0 when every check
// holds, 1 naming each one that does not, 2 on bad arguments.
#include <poll.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <string>
#include <utility>
#include <vector>

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {

std::string readAll(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

struct Options {
    std::vector<std::pair<std::string, std::string>> seeds;  // (source, destination)
    std::vector<std::string> mkdirs, no_temp, absent;
    int exit_code = -1;  // -1: not checked
    std::string after;
    long delay_ms = -1;
    int signal = 0;
    std::string remove;
    long within_ms = 10000;
    long long fsize = -1;
    std::vector<char*> command;
};

int usage(const std::string& why) {
    std::cerr << "hyperskin_fault_run: " << why << "\n";
    return 2;
}

// Parses argv into o; returns "" or what is wrong.
std::string parse(int argc, char** argv, Options& o) {
    int i = 1;
    auto next = [&](const char* flag) -> std::string {
        if (i + 1 >= argc) throw std::string(flag) + " needs a value";
        return argv[++i];
    };
    try {
        for (; i < argc; ++i) {
            const std::string a = argv[i];
            if (a == "--") {
                for (int k = i + 1; k < argc; ++k) o.command.push_back(argv[k]);
                break;
            }
            if (a == "--seed") {
                std::string source = next("--seed");
                o.seeds.emplace_back(source, next("--seed"));
            } else if (a == "--mkdir") {
                o.mkdirs.push_back(next("--mkdir"));
            } else if (a == "--no-temp") {
                o.no_temp.push_back(next("--no-temp"));
            } else if (a == "--absent") {
                o.absent.push_back(next("--absent"));
            } else if (a == "--exit") {
                o.exit_code = std::stoi(next("--exit"));
            } else if (a == "--after") {
                o.after = next("--after");
            } else if (a == "--delay-ms") {
                o.delay_ms = std::stol(next("--delay-ms"));
            } else if (a == "--signal") {
                const std::string name = next("--signal");
                o.signal = name == "INT" ? SIGINT : name == "TERM" ? SIGTERM : 0;
                if (!o.signal) return "--signal " + name + ": expected INT or TERM";
            } else if (a == "--remove") {
                o.remove = next("--remove");
            } else if (a == "--within-ms") {
                o.within_ms = std::stol(next("--within-ms"));
            } else if (a == "--fsize") {
                o.fsize = std::stoll(next("--fsize"));
            } else {
                return "unknown option " + a;
            }
        }
    } catch (const std::string& why) {
        return why;
    } catch (const std::exception&) {
        return "a number expected after " + std::string(argv[i - 1]);
    }
    if (o.command.empty()) return "no command after --";
    if ((o.signal || !o.remove.empty()) && o.after.empty() && o.delay_ms < 0)
        return "--signal and --remove need --after or --delay-ms";
    o.command.push_back(nullptr);
    return "";
}

// Starts the command with its stderr on a pipe (read end in err_fd) and, where asked, the file-size limit.
pid_t start(const Options& o, int& err_fd) {
    int fds[2];
    if (pipe(fds) != 0) return -1;
    const pid_t pid = fork();
    if (pid == 0) {
        dup2(fds[1], 2);
        close(fds[0]);
        close(fds[1]);
        if (o.fsize >= 0) {
            signal(SIGXFSZ, SIG_IGN);  // an ignored signal stays ignored across exec
            struct rlimit limit;
            limit.rlim_cur = limit.rlim_max = rlim_t(o.fsize);
            setrlimit(RLIMIT_FSIZE, &limit);
        }
        execvp(o.command[0], o.command.data());
        std::fprintf(stderr, "hyperskin_fault_run: cannot run %s: %s\n", o.command[0], std::strerror(errno));
        _exit(127);
    }
    close(fds[1]);
    err_fd = fds[0];
    return pid;
}

}  // namespace

int main(int argc, char** argv) {
    Options o;
    const std::string bad = parse(argc, argv, o);
    if (!bad.empty()) return usage(bad);
    std::vector<std::string> failures;
    std::vector<std::string> seeded;
    for (const std::string& folder : o.mkdirs) {
        std::error_code ec;
        fs::remove_all(folder, ec);
        if (!ec) fs::create_directories(folder, ec);
        if (ec) return usage("cannot create " + folder + ": " + ec.message());
    }
    for (const auto& [source, dest] : o.seeds) {
        std::error_code ec;
        fs::copy_file(source, dest, fs::copy_options::overwrite_existing, ec);
        if (ec) return usage("cannot copy " + source + " to " + dest + ": " + ec.message());
        seeded.push_back(readAll(source));
    }
    for (const std::string& path : o.absent) {
        std::error_code ec;
        fs::remove(path, ec);  // a stale file of an earlier run
    }

    int err_fd = -1;
    const Clock::time_point started = Clock::now();
    const pid_t pid = start(o, err_fd);
    if (pid < 0) return usage("cannot start the command");
    const bool acts = o.signal || !o.remove.empty();
    bool acted = false;
    Clock::time_point acted_at;
    std::string seen;  // stderr since the start, searched for --after
    auto act = [&]() {
        acted = true;
        acted_at = Clock::now();
        if (o.signal) {
            kill(pid, o.signal);
        } else {
            kill(pid, SIGSTOP);
            std::error_code ec;
            if (!fs::remove(o.remove, ec) || ec)
                failures.push_back("could not remove " + o.remove + ": " + ec.message());
            kill(pid, SIGCONT);
        }
    };
    for (;;) {
        int timeout = -1;
        if (acts && !acted && o.delay_ms >= 0) {
            const long elapsed =
                long(std::chrono::duration_cast<std::chrono::milliseconds>(Clock::now() - started).count());
            timeout = int(std::max(0L, o.delay_ms - elapsed));
        }
        struct pollfd p = {err_fd, POLLIN, 0};
        const int ready = poll(&p, 1, timeout);
        if (ready < 0 && errno == EINTR) continue;
        if (ready == 0) {
            act();
            continue;
        }
        char buffer[4096];
        const ssize_t n = read(err_fd, buffer, sizeof buffer);
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) break;
        std::cerr.write(buffer, n);
        if (acts && !acted && !o.after.empty()) {
            seen.append(buffer, size_t(n));
            if (seen.find(o.after) != std::string::npos) act();
        }
    }
    close(err_fd);
    int status = 0;
    while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
    }
    const Clock::time_point ended = Clock::now();

    if (acts && !acted) failures.push_back("the command ended before '" + o.after + "' on its stderr");
    if (acted) {
        const long ms = long(std::chrono::duration_cast<std::chrono::milliseconds>(ended - acted_at).count());
        if (ms > o.within_ms)
            failures.push_back("the command ended " + std::to_string(ms) + " ms after the act, expected within " +
                               std::to_string(o.within_ms));
    }
    if (WIFSIGNALED(status)) {
        failures.push_back("the command was killed by signal " + std::to_string(WTERMSIG(status)));
    } else if (o.exit_code >= 0 && WEXITSTATUS(status) != o.exit_code) {
        failures.push_back("exit code " + std::to_string(WEXITSTATUS(status)) + ", expected " +
                           std::to_string(o.exit_code));
    }
    for (size_t k = 0; k < o.seeds.size(); ++k) {
        const std::string& dest = o.seeds[k].second;
        std::error_code ec;
        if (!fs::exists(dest, ec)) failures.push_back(dest + " is gone, expected it as it was");
        else if (readAll(dest) != seeded[k]) failures.push_back(dest + " changed, expected it byte-identical");
    }
    for (const std::string& folder : o.no_temp) {
        std::error_code ec;
        for (const auto& entry : fs::directory_iterator(folder, ec)) {
            const std::string name = entry.path().filename().string();
            if (name.rfind(".hyperskin-", 0) == 0 && entry.path().extension() == ".tmp")
                failures.push_back("temporary file left: " + entry.path().string());
        }
        if (ec) failures.push_back("cannot list " + folder + ": " + ec.message());
    }
    for (const std::string& path : o.absent) {
        std::error_code ec;
        if (fs::exists(path, ec)) failures.push_back(path + " exists, expected no such file");
    }
    if (failures.empty()) {
        std::cerr << "hyperskin_fault_run: ok, exit "
                  << (WIFEXITED(status) ? std::to_string(WEXITSTATUS(status)) : std::string("by signal")) << "\n";
        return 0;
    }
    for (const std::string& f : failures) std::cerr << "hyperskin_fault_run: FAILED: " << f << "\n";
    return 1;
}
