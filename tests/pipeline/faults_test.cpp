// hyperskin tests: what the library does where files fail it: reads confined to the input's folder once symbolic
// links are followed, input text quoted at a readable length, writes through a temporary file, and compress() into
// bytes for a caller that writes the file itself. API and license in include/hyperskin/hyperskin.h.
#include "support/helpers.h"

#include "gltf/uri.h"
#include "gltf/write.h"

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

// The names in `folder` that a write leaves behind when it fails: .hyperskin-XXXXXX.tmp.
std::vector<std::string> temporaryFiles(const fs::path& folder) {
    std::vector<std::string> names;
    for (const auto& entry : fs::directory_iterator(folder)) {
        const std::string name = entry.path().filename().string();
        if (name.rfind(".hyperskin-", 0) == 0) names.push_back(name);
    }
    return names;
}

// A glTF of one static point whose image (or, with `buffer`, whose buffer) is the file `uri` beside it.
std::string gltfWithFile(const std::string& uri, bool buffer) {
    const std::string data = "data:application/octet-stream;base64,AAAAAAAAAAAAAAAA";
    return std::string("{\"asset\":{\"version\":\"2.0\"},") +
           (buffer ? "" : "\"images\":[{\"uri\":\"" + uri + "\"}],") + "\"buffers\":[{\"byteLength\":12,\"uri\":\"" +
           (buffer ? uri : data) +
           "\"}],\"bufferViews\":[{\"buffer\":0,\"byteLength\":12}],"
           "\"accessors\":[{\"bufferView\":0,\"componentType\":5126,\"count\":1,\"type\":\"VEC3\","
           "\"min\":[0,0,0],\"max\":[0,0,0]}],\"meshes\":[{\"primitives\":[{\"attributes\":{\"POSITION\":0}}]}],"
           "\"nodes\":[{\"mesh\":0}],\"scenes\":[{\"nodes\":[0]}]}";
}

}  // namespace

TEST(ShownText, CutsLongTextAndNamesItsLength) {
    const std::string uri = "data:application/octet-stream;base64," + std::string(2000000, '!');
    const std::string shown = shownText(uri);
    EXPECT_LT(shown.size(), 260u);
    EXPECT_EQ(shown.compare(0, 37, uri, 0, 37), 0);
    EXPECT_NE(shown.find("... (" + std::to_string(uri.size()) + " bytes)"), std::string::npos) << shown;
    EXPECT_EQ(shownText("texture.png"), "texture.png");
    EXPECT_EQ(quotedUri("a b.bin"), "'a b.bin'");
}

TEST(ShownText, EscapesControlAndInvalidBytes) {
    EXPECT_EQ(shownText("a\x1b[31mb\n"), "a\\x1B[31mb\\x0A");
    EXPECT_EQ(shownText("\xff\xfe"), "\\xFF\\xFE");
    EXPECT_EQ(shownText("\xc3\xa9t\xc3\xa9"), "\xc3\xa9t\xc3\xa9");       // UTF-8 stays as it is
    EXPECT_EQ(shownText("\xc0\xaf"), "\\xC0\\xAF");                       // an overlong '/'
    EXPECT_EQ(shownText("\xed\xa0\x80"), "\\xED\\xA0\\x80");              // a surrogate
    EXPECT_EQ(shownText("\xc2\x9b"), "\\xC2\\x9B");                       // C1 control (CSI)
    EXPECT_EQ(shownText(std::string(300, 'x')).substr(0, 200), std::string(200, 'x'));
    // A character is never cut in two: 199 bytes of 'x', then a 2-byte character across the limit.
    const std::string shown = shownText(std::string(199, 'x') + "\xc3\xa9" + std::string(50, 'y'));
    EXPECT_EQ(shown.substr(0, 201), std::string(199, 'x') + "\xc3\xa9");
}

TEST(ResolvesInside, FollowsSymbolicLinks) {
    const fs::path folder = tempFolder("faults_resolves");
    writeText(folder / "inside.png", "png");
    fs::create_directories(folder / "sub");
    fs::create_symlink("/etc/passwd", folder / "outside.png");
    fs::create_symlink("inside.png", folder / "alias.png");
    fs::create_directory_symlink("/etc", folder / "etc");
    EXPECT_TRUE(resolvesInside(folder, folder / "inside.png"));
    EXPECT_TRUE(resolvesInside(folder, folder / "alias.png"));
    EXPECT_TRUE(resolvesInside(folder, folder / "sub" / "missing.png"));
    EXPECT_FALSE(resolvesInside(folder, folder / "outside.png"));
    EXPECT_FALSE(resolvesInside(folder, folder / "etc" / "passwd"));
    EXPECT_FALSE(resolvesInside(folder, folder / "etc" / "missing.png"));
    EXPECT_FALSE(resolvesInside(folder, folder));
    EXPECT_EQ(resolvedPath(folder / "outside.png"), fs::path("/etc/passwd"));
}

TEST(ImportGltf, RefusesAFileWhoseLinkLeadsOutOfTheFolder) {
    const fs::path folder = tempFolder("faults_symlink");
    fs::create_symlink("/etc/passwd", folder / "texture.png");
    fs::create_symlink("/etc/passwd", folder / "data.bin");
    writeText(folder / "image.gltf", gltfWithFile("texture.png", false));
    writeText(folder / "buffer.gltf", gltfWithFile("data.bin", true));
    for (const char* name : {"image.gltf", "buffer.gltf"}) {
        Scene scene;
        const Status status = importGltf((folder / name).string(), ImportSettings(), scene, nullptr);
        ASSERT_FALSE(status.ok) << name;
        EXPECT_NE(status.message.find(name), std::string::npos) << status.message;
        EXPECT_NE(status.message.find("leads to '/etc/passwd'"), std::string::npos) << status.message;
        EXPECT_NE(status.message.find("outside the input's folder"), std::string::npos) << status.message;
    }
    // A link that stays inside the folder is read as its target.
    writeText(folder / "real.png", "not really a png");
    fs::create_symlink("real.png", folder / "alias.png");
    writeText(folder / "alias.gltf", gltfWithFile("alias.png", false));
    Scene scene;
    const Status status = importGltf((folder / "alias.gltf").string(), ImportSettings(), scene, nullptr);
    EXPECT_TRUE(status.ok) << status.message;
}

TEST(ImportGltf, QuotesALongUriAtAReadableLength) {
    const fs::path folder = tempFolder("faults_long_uri");
    const std::string uri = "data:application/octet-stream;base64," + std::string(2000000, '!');
    writeText(folder / "bad.gltf", gltfWithFile(uri, true));
    Scene scene;
    const Status status = importGltf((folder / "bad.gltf").string(), ImportSettings(), scene, nullptr);
    ASSERT_FALSE(status.ok);
    EXPECT_LT(status.message.size(), 1500u) << status.message.substr(0, 2000);
    EXPECT_NE(status.message.find("bad.gltf"), std::string::npos) << status.message;
    EXPECT_NE(status.message.find("(" + std::to_string(uri.size()) + " bytes)"), std::string::npos)
        << status.message;
}

TEST(WriteFileAtomically, ReplacesTheFileAndLeavesNoTemporaryFile) {
    const fs::path folder = tempFolder("faults_write");
    const fs::path path = folder / "out.glb";
    writeText(path, "old");
    ASSERT_TRUE(writeFileAtomically(path.string(), {'n', 'e', 'w'}).ok);
    EXPECT_EQ(readBytes(path), (std::vector<unsigned char>{'n', 'e', 'w'}));
    EXPECT_TRUE(temporaryFiles(folder).empty());
    // A path that is a folder cannot be replaced: the error names it, and nothing is left beside it.
    fs::create_directories(folder / "taken.glb");
    const Status status = writeFileAtomically((folder / "taken.glb").string(), {'x'});
    EXPECT_FALSE(status.ok);
    EXPECT_NE(status.message.find("taken.glb: could not write: "), std::string::npos) << status.message;
    EXPECT_TRUE(fs::is_directory(folder / "taken.glb"));
    EXPECT_TRUE(temporaryFiles(folder).empty());
}

TEST(CheckFolderWritable, NamesAFolderThatTakesNoFiles) {
    const fs::path folder = tempFolder("faults_writable");
    EXPECT_TRUE(checkFolderWritable(folder.string()).ok);
    EXPECT_TRUE(temporaryFiles(folder).empty());
    Status status = checkFolderWritable((folder / "missing").string());
    EXPECT_FALSE(status.ok);
    EXPECT_NE(status.message.find("does not exist"), std::string::npos) << status.message;
    status = checkFolderWritable("/proc");
    EXPECT_FALSE(status.ok);
    EXPECT_NE(status.message.find("folder '/proc' takes no new files"), std::string::npos) << status.message;
}

TEST(Compress, IntoBytesWritesNothing) {
    const fs::path folder = tempFolder("faults_bytes");
    const fs::path out = folder / "out.glb";
    std::vector<unsigned char> bytes;
    CompressResult result;
    Status status = compress(tentacle(), out.string(), quickSettings(), bytes, &result);
    ASSERT_TRUE(status.ok) << status.message;
    EXPECT_FALSE(fs::exists(out));
    EXPECT_TRUE(temporaryFiles(folder).empty());
    EXPECT_EQ(int64_t(bytes.size()), result.report.output_bytes);
    // The same bytes as the file the path overload writes.
    ASSERT_TRUE(compress(tentacle(), out.string(), quickSettings(), nullptr).ok);
    EXPECT_EQ(readBytes(out), bytes);
}

TEST(Compress, IntoBytesChecksTheOutputPathFirst) {
    const fs::path folder = tempFolder("faults_bytes_paths");
    std::vector<unsigned char> bytes{'x'};
    int events = 0;
    CompressSettings settings = quickSettings();
    settings.progress = [&events](const CompressProgress&) {
        ++events;
        return true;
    };
    fs::create_directories(folder / "taken.glb");
    Status status = compress(tentacle(), (folder / "taken.glb").string(), settings, bytes, nullptr);
    EXPECT_EQ(status.kind, ErrorKind::output);
    EXPECT_NE(status.message.find("is a folder"), std::string::npos) << status.message;
    EXPECT_TRUE(bytes.empty());
    status = compress(tentacle(), "/proc/out.glb", settings, bytes, nullptr);
    EXPECT_EQ(status.kind, ErrorKind::output);
    EXPECT_NE(status.message.find("/proc/out.glb: folder '/proc' takes no new files"), std::string::npos)
        << status.message;
    status = compress(tentacle(), tentacle(), settings, bytes, nullptr);
    EXPECT_EQ(status.kind, ErrorKind::settings);
    EXPECT_EQ(events, 0);  // no work began
}
