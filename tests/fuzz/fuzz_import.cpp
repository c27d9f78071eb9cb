// libFuzzer target for the glTF importer: the input bytes go to importGltf as a .glb file (and, when
// they start with '{', also as a .gltf file), with include_static and a 64 MiB limit. On success every
// mesh must hold finite rest and frames, 3 rows per key time, and clips that partition the frames.
// Any violation, sanitizer report or uncaught exception is a finding. Build: tests/fuzz/run_fuzz.sh.
#include <hyperskin/stages.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>
#include <unistd.h>
#include <vector>

namespace {

const std::string& tempDir() {
    static const std::string dir = [] {
        const char* base = std::getenv("TMPDIR");
        std::string pattern = std::string(base && *base ? base : "/tmp") + "/hyperskin-fuzz-XXXXXX";
        std::vector<char> buf(pattern.begin(), pattern.end());
        buf.push_back('\0');
        if (!mkdtemp(buf.data())) {
            std::perror("mkdtemp");
            std::abort();
        }
        return std::string(buf.data());
    }();
    return dir;
}

[[noreturn]] void fail(const std::string& what) {
    std::fprintf(stderr, "fuzz_import: invariant violated: %s\n", what.c_str());
    std::abort();
}

void check(const hyperskin::Scene& scene) {
    for (const auto& mesh : scene.meshes) {
        const std::string& l = mesh.label;
        if (!mesh.rest.allFinite()) fail(l + ": rest has a non-finite value");
        if (!mesh.frames.allFinite()) fail(l + ": frames have a non-finite value");
        if (mesh.frames.rows() != 3 * mesh.times.size())
            fail(l + ": frames.rows() " + std::to_string(mesh.frames.rows()) + " != 3 * times.size() " +
                 std::to_string(mesh.times.size()));
        if (mesh.frames.cols() != mesh.rest.cols())
            fail(l + ": frames.cols() != rest.cols()");
        int64_t next = 0;
        for (const auto& clip : mesh.clips) {
            if (clip.first_frame != next || clip.frame_count < 0)
                fail(l + ": clip '" + clip.name + "' starts at " + std::to_string(clip.first_frame) +
                     " with " + std::to_string(clip.frame_count) + " frames, expected start " +
                     std::to_string(next));
            next += clip.frame_count;
        }
        if (next != mesh.times.size())
            fail(l + ": clips cover " + std::to_string(next) + " frames of " + std::to_string(mesh.times.size()));
    }
}

void importAs(const std::string& path, const uint8_t* data, size_t size) {
    {
        std::ofstream out(path, std::ios::binary | std::ios::trunc);
        out.write(reinterpret_cast<const char*>(data), std::streamsize(size));
        if (!out) {
            std::perror(path.c_str());
            std::abort();
        }
    }
    hyperskin::ImportSettings settings;
    settings.include_static = true;
    settings.max_bytes = int64_t(64) << 20;
    hyperskin::Scene scene;
    std::vector<std::string> warnings;
    const hyperskin::Status st = hyperskin::importGltf(path, settings, scene, &warnings);
    if (st.ok) check(scene);
    std::remove(path.c_str());
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    importAs(tempDir() + "/input.glb", data, size);
    if (size > 0 && data[0] == '{') importAs(tempDir() + "/input.gltf", data, size);
    return 0;
}
