// hyperskin tests: compress() and compareFiles(), the library's whole-job calls. API and license in
// include/hyperskin/hyperskin.h.
#include "support/helpers.h"

#include <hyperskin/hyperskin.h>

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

namespace fs = std::filesystem;
using namespace hyperskin;
using namespace hyperskin::test;

namespace {

// A short solve of the bundled sample: enough for the whole pipeline, a fraction of a second.
CompressSettings quickSettings() {
    CompressSettings settings;
    settings.bones = 4;
    settings.iterations = 20;
    return settings;
}

std::string tentacle() { return samplesDir() + "/tentacle.glb"; }

std::vector<unsigned char> readBytes(const fs::path& path) {
    std::ifstream in(path, std::ios::binary);
    return std::vector<unsigned char>(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

}  // namespace

TEST(Compress, InMemoryWritesTheFileBytes) {
    const fs::path folder = tempFolder("compress_memory");
    CompressResult from_file;
    const Status status = compress(tentacle(), (folder / "out.glb").string(), quickSettings(), &from_file);
    ASSERT_TRUE(status.ok) << status.message;
    std::vector<unsigned char> output;
    CompressResult from_memory;
    const Status memory = compress(readBytes(tentacle()), "tentacle.glb", quickSettings(), output, &from_memory);
    ASSERT_TRUE(memory.ok) << memory.message;
    EXPECT_EQ(output, readBytes(folder / "out.glb"));
    EXPECT_EQ(from_memory.report.output_bytes, from_file.report.output_bytes);
    EXPECT_EQ(from_memory.report.rms, from_file.report.rms);
    EXPECT_EQ(from_file.meshes_solved, 1);
    EXPECT_GT(from_file.report.input_bytes, from_file.report.output_bytes);
}

// Each animated mesh is written as what measures smaller: the tentacle as a skin; the Fox (skinned in the input) kept
// as it is, and there its own bytes, as no file written is smaller; in memory as on disk.
TEST(Compress, EachMeshAsWhatMeasuresSmaller) {
    CompressResult result;
    std::vector<unsigned char> output;
    ASSERT_TRUE(compress(readBytes(tentacle()), "tentacle.glb", quickSettings(), output, &result).ok);
    ASSERT_EQ(result.report.mesh_choices.size(), 1u);
    const MeshChoice& skin = result.report.mesh_choices[0];
    EXPECT_EQ(skin.written, "skin");
    EXPECT_EQ(skin.instance, 0);
    EXPECT_EQ(skin.bones, 4);
    EXPECT_LT(skin.skin_file_bytes, skin.kept_file_bytes);
    EXPECT_EQ(result.meshes_solved, 1);

    const std::vector<unsigned char> fox = readBytes(dataDir() + "/gltf-samples/Fox/Fox.glb");
    ASSERT_TRUE(compress(fox, "Fox.glb", quickSettings(), output, &result).ok);
    ASSERT_EQ(result.report.mesh_choices.size(), 1u);
    EXPECT_EQ(result.report.mesh_choices[0].written, "kept");
    EXPECT_EQ(output, fox);
    EXPECT_EQ(result.meshes_solved, 0);
    EXPECT_EQ(result.meshes_unsolved, 1);
    EXPECT_EQ(result.report.max_error_relative, 0);

    // Asked for: the Fox re-solved and skinned.
    CompressSettings forced = quickSettings();
    forced.reskin = forced.always_skin = true;
    forced.key_rounds = 0;
    ASSERT_TRUE(compress(fox, "Fox.glb", forced, output, &result).ok);
    EXPECT_EQ(result.report.mesh_choices[0].written, "skin");
    EXPECT_EQ(result.report.mesh_choices[0].bones, 4);
    EXPECT_EQ(result.meshes_solved, 1);
    EXPECT_GT(result.report.max_error_relative, 0);
}

TEST(Compress, ReportEqualsCompareFiles) {
    const fs::path folder = tempFolder("compress_compare");
    const std::string out = (folder / "out.glb").string();
    CompressResult result;
    ASSERT_TRUE(compress(tentacle(), out, quickSettings(), &result).ok);
    CompareResult compared;
    const Status status = compareFiles(tentacle(), out, CompareSettings{}, compared);
    ASSERT_TRUE(status.ok) << status.message;
    EXPECT_DOUBLE_EQ(compared.report.rms, result.report.rms);
    EXPECT_DOUBLE_EQ(compared.report.max_error, result.report.max_error);
    EXPECT_DOUBLE_EQ(compared.report.max_error_between_keys, result.report.max_error_between_keys);
    EXPECT_FALSE(compared.looks_reordered);
}

TEST(Compress, ProgressNamesTheStagesInOrder) {
    const fs::path folder = tempFolder("compress_progress");
    std::vector<std::string> stages;
    CompressSettings settings = quickSettings();
    settings.progress = [&stages](const CompressProgress& p) {
        if (stages.empty() || stages.back() != p.stage) stages.push_back(p.stage);
        EXPECT_FALSE(p.text.empty());
        return true;
    };
    ASSERT_TRUE(compress(tentacle(), (folder / "out.glb").string(), settings, nullptr).ok);
    ASSERT_GE(stages.size(), 4u);
    EXPECT_EQ(stages.front(), "import");
    EXPECT_EQ(stages.back(), "evaluate");
    EXPECT_NE(std::find(stages.begin(), stages.end(), "export"), stages.end());
    EXPECT_NE(std::find(stages.begin(), stages.end(), "solve:refit"), stages.end());
    EXPECT_NE(std::find(stages.begin(), stages.end(), "quantize"), stages.end());
}

TEST(Compress, CancelLeavesTheOutputAsItWas) {
    const fs::path folder = tempFolder("compress_cancel");
    const fs::path out = folder / "out.glb";
    writeText(out, "the user's previous file");
    for (const std::string stop_at : {"solve:refit", "quantize", "export", "evaluate"}) {
        CompressSettings settings = quickSettings();
        settings.progress = [stop_at](const CompressProgress& p) { return p.stage != stop_at; };
        const Status status = compress(tentacle(), out.string(), settings, nullptr);
        EXPECT_FALSE(status.ok) << stop_at;
        EXPECT_EQ(status.kind, ErrorKind::cancelled) << stop_at;
        std::ifstream in(out);
        EXPECT_EQ(std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()),
                  "the user's previous file")
            << stop_at;
    }
    // Nothing else was left in the folder (no temporary file).
    EXPECT_EQ(std::distance(fs::directory_iterator(folder), fs::directory_iterator()), 1);
}

TEST(Compress, BadInputLeavesTheOutputAsItWas) {
    const fs::path folder = tempFolder("compress_bad_input");
    const fs::path out = folder / "out.glb";
    writeText(out, "kept");
    const Status status = compress(dataDir() + "/bad/nan_position.glb", out.string(), quickSettings(), nullptr);
    EXPECT_FALSE(status.ok);
    EXPECT_EQ(status.kind, ErrorKind::input);
    EXPECT_NE(status.message.find("nan_position.glb"), std::string::npos) << status.message;
    EXPECT_EQ(fs::file_size(out), 4u);
}

TEST(Compress, PathsAreCheckedFirst) {
    const fs::path folder = tempFolder("compress_paths");
    Status status = compress(tentacle(), (folder / "out.txt").string(), quickSettings(), nullptr);
    EXPECT_EQ(status.kind, ErrorKind::settings);
    EXPECT_NE(status.message.find("output_path"), std::string::npos) << status.message;
    status = compress(tentacle(), tentacle(), quickSettings(), nullptr);
    EXPECT_EQ(status.kind, ErrorKind::settings);
    status = compress((folder / "missing.glb").string(), (folder / "out.glb").string(), quickSettings(), nullptr);
    EXPECT_EQ(status.kind, ErrorKind::input);
    status = compress(tentacle(), (folder / "no" / "out.glb").string(), quickSettings(), nullptr);
    EXPECT_EQ(status.kind, ErrorKind::output);
    EXPECT_FALSE(fs::exists(folder / "no"));
}

TEST(Compress, WarningsReachTheCallbackOnce) {
    const fs::path folder = tempFolder("compress_warnings");
    CompressSettings settings = quickSettings();
    settings.bones = 300;  // the sample has 290 vertices
    settings.influences = 2;
    settings.iterations = 2;
    std::vector<std::string> given;
    settings.warning = [&given](const std::string& w) { given.push_back(w); };
    CompressResult result;
    ASSERT_TRUE(compress(tentacle(), (folder / "out.glb").string(), settings, &result).ok);
    ASSERT_EQ(given, result.warnings);
    ASSERT_FALSE(given.empty());
    EXPECT_NE(given[0].find("bones 300 exceeds its 290 vertices"), std::string::npos) << given[0];
    EXPECT_EQ(given[0].rfind(tentacle(), 0), 0u) << "names the file: " << given[0];
}

TEST(Validate, RulesBetweenSettingsNameTheSettings) {
    EXPECT_TRUE(validate(CompressSettings{}).ok);
    CompressSettings s;
    s.compression = Compression::draco;
    s.residual_targets = 4;
    Status status = validate(s);
    EXPECT_EQ(status.kind, ErrorKind::settings);
    EXPECT_EQ(status.message.rfind("residual_targets: not with compression draco", 0), 0u) << status.message;

    s = CompressSettings{};
    s.quantize_mesh = false;
    s.position_bits = 12;
    status = validate(s);
    EXPECT_EQ(status.message.rfind("position_bits 12:", 0), 0u) << status.message;

    s = CompressSettings{};
    s.short_rotations = true;
    EXPECT_EQ(validate(s).message.rfind("short_rotations: only compression meshopt", 0), 0u);

    s = CompressSettings{};
    s.bones = 0;
    EXPECT_EQ(validate(s).message, "bones 0: out of range (accepted: 1 .. 65535)");

    s = CompressSettings{};
    s.max_error = 2;
    EXPECT_FALSE(validate(s).ok);
}

TEST(Validate, CodecsOfThisBuild) {
    EXPECT_TRUE(compressionAvailable(Compression::none));
#ifdef HYPERSKIN_WITH_MESHOPT
    EXPECT_TRUE(compressionAvailable(Compression::meshopt));
#else
    EXPECT_FALSE(compressionAvailable(Compression::meshopt));
#endif
#ifdef HYPERSKIN_WITH_DRACO
    EXPECT_TRUE(compressionAvailable(Compression::draco));
#else
    EXPECT_FALSE(compressionAvailable(Compression::draco));
#endif
}
