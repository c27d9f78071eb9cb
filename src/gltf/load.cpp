// hyperskin: glTF input into a Document: file bytes, GLB container, URIs, tinygltf with encoded images and a
// folder-bound file system. API and license in hyperskin.h.
#include "gltf/read.h"

#include "gltf/accessors.h"
#include "gltf/json_checks.h"
#include "gltf/names.h"
#include "gltf/uri.h"
#include "util/util.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cctype>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <set>

namespace hyperskin {

namespace {

namespace fs = std::filesystem;

struct FsContext {
    fs::path base;               // the input's folder ("" = current directory)
    bool files = true;           // false: bytes in memory, no file is read
    int64_t external_bytes = 0;  // sizes of the external files read, each file once
    std::set<fs::path> read;     // the external files read, where their links lead
};

// A file that tinygltf asks for is one only inside the input's folder, also once symbolic links are followed.
bool fsFileExists(const std::string& path, void* user) {
    const auto* ctx = static_cast<const FsContext*>(user);
    if (!ctx->files || !insideFolder(ctx->base, path) || !resolvesInside(ctx->base, path)) return false;
    std::error_code ec;
    return fs::is_regular_file(path, ec);
}

std::string fsExpandFilePath(const std::string& path, void*) { return path; }

bool fsReadWholeFile(std::vector<unsigned char>* out, std::string* err, const std::string& path, void* user) {
    auto* ctx = static_cast<FsContext*>(user);
    if (!ctx->files) {
        if (err) *err += "input from memory has no folder to read files from";
        return false;
    }
    if (!insideFolder(ctx->base, path) || !resolvesInside(ctx->base, path)) {
        if (err) *err += "outside the input's folder";
        return false;
    }
    // The file is opened where its links lead, the path just checked.
    std::ifstream in(resolvedPath(path), std::ios::binary);
    if (!in) {
        if (err) *err += "cannot open";
        return false;
    }
    in.seekg(0, std::ios::end);
    const std::streamoff size = in.tellg();
    in.seekg(0, std::ios::beg);
    if (size < 0) {
        if (err) *err += "cannot read";
        return false;
    }
    out->resize(size_t(size));
    if (size > 0 && !in.read(reinterpret_cast<char*>(out->data()), size)) {
        if (err) *err += "cannot read";
        return false;
    }
    // A file named by several uris (or twice by one) is one file on disk, counted once.
    if (ctx->read.insert(resolvedPath(path)).second) ctx->external_bytes += int64_t(size);
    return true;
}

bool fsWriteWholeFile(std::string* err, const std::string&, const std::vector<unsigned char>&, void*) {
    if (err) *err += "the importer does not write files";
    return false;
}

// Keeps images encoded so export can pass them through byte for byte. Images in buffer views are
// copied after validation (tinygltf hands them over before any range check).
bool keepEncodedImage(tinygltf::Image* image, const int, std::string*, std::string*, int, int,
                      const unsigned char* bytes, int size, void*) {
    image->as_is = true;
    if (image->bufferView < 0 && bytes && size > 0) image->image.assign(bytes, bytes + size);
    return true;
}

// tinygltf hands an image's buffer view to the image loader before any range check: check it here.
Status checkImageView(const std::string& file, const nlohmann::json& root, const nlohmann::json& image, int index) {
    auto view_index = image.find("bufferView");
    if (view_index == image.end()) return {};
    const std::string object = file + ": image " + std::to_string(index) + ": ";
    auto views = root.find("bufferViews");
    auto buffers = root.find("buffers");
    if (!view_index->is_number_unsigned() || views == root.end() || !views->is_array() ||
        view_index->get<uint64_t>() >= views->size())
        return Status::error(object + "buffer view " + view_index->dump() + " does not exist");
    const auto& view = (*views)[view_index->get<size_t>()];
    auto number = [](const nlohmann::json& o, const char* key) -> int64_t {
        auto v = o.is_object() ? o.find(key) : o.end();
        return v != o.end() && v->is_number_unsigned()
                   ? int64_t(std::min<uint64_t>(v->get<uint64_t>(), uint64_t(1) << 60))
                   : -1;
    };
    const int64_t buffer = number(view, "buffer"), offset = std::max<int64_t>(0, number(view, "byteOffset"));
    const int64_t length = number(view, "byteLength");
    if (buffer < 0 || length < 1 || buffers == root.end() || !buffers->is_array() ||
        uint64_t(buffer) >= buffers->size())
        return Status::error(object + "buffer view " + view_index->dump() + " is not a valid buffer view");
    const int64_t buffer_length = number((*buffers)[size_t(buffer)], "byteLength");
    if (offset + length > buffer_length)
        return Status::error(object + "buffer view " + view_index->dump() + " byte range " +
                             rangeText(uint64_t(offset), uint64_t(offset + length)) + " exceeds buffer " +
                             std::to_string(buffer) + " length " + std::to_string(buffer_length));
    return {};
}

// A uri's file `target` must stay inside the input's folder `base` once symbolic links are followed: a link beside
// the input that leads elsewhere (to /etc/passwd) is refused, not read. `what` starts the message.
Status checkResolvesInside(const std::string& what, const fs::path& base, const fs::path& target) {
    const fs::path resolved = resolvedPath(target), folder = resolvedPath(base);
    // A path that cannot be resolved (a name too long, a folder that cannot be searched) cannot be opened either,
    // and fsReadWholeFile refuses it; nor can the folder itself ("."): the checks after this one say what is wrong.
    if (resolved.empty() || folder.empty() || resolved == folder || resolvesInside(base, target)) return {};
    return Status::error(what + " leads to '" + shownText(resolved.string()) + "' (through a symbolic link), " +
                         "outside the input's folder '" + shownText(folder.string()) + "'; only files inside it " +
                         "are read");
}

// Buffer and image URIs must stay inside `base` (the input's folder; null: bytes in memory, which can hold
// data: URIs only), also once symbolic links are followed; a missing buffer file is an error.
Status checkUris(const std::string& file, const nlohmann::json& root, const fs::path* base,
                 std::vector<std::string>* warnings) {
    for (const char* kind : {"buffers", "images"}) {
        auto it = root.find(kind);
        if (it == root.end() || !it->is_array()) continue;
        for (size_t i = 0; i < it->size(); ++i) {
            const auto& item = (*it)[i];
            if (!item.is_object()) continue;
            if (kind[0] == 'i') {
                Status st = checkImageView(file, root, item, int(i));
                if (!st.ok) return st;
            }
            auto uri = item.find("uri");
            if (uri == item.end() || !uri->is_string()) continue;
            const std::string text = uri->get<std::string>();
            const std::string object = std::string(kind).substr(0, std::strlen(kind) - 1) + " " + std::to_string(i);
            const std::string why = checkUri(text);
            if (!why.empty()) return Status::error(file + ": " + object + ": " + why);
            if (text.compare(0, 5, "data:") == 0) continue;
            const std::string shown = quotedUri(text);
            if (!base)
                return Status::error(file + ": " + object + ": uri " + shown +
                                     " names an external file, which input from memory cannot have (there is no "
                                     "folder to read it from); expected a data: URI or " +
                                     (kind[0] == 'b' ? "the GLB's BIN chunk" : "a buffer view"));
            std::error_code ec;
            const fs::path target = *base / percentDecode(text);
            Status confined = checkResolvesInside(file + ": " + object + ": uri " + shown, *base, target);
            if (!confined.ok) return confined;
            if (fs::exists(target, ec) && !fs::is_regular_file(target, ec))
                return Status::error(file + ": " + object + ": uri " + shown + " is " +
                                     (fs::is_directory(target, ec) ? "a folder" : "not a regular file") +
                                     ", expected a file");
            if (!fs::is_regular_file(target, ec)) {
                if (kind[0] == 'b')
                    return Status::error(file + ": " + object + ": file " + shown + " not found next to the input");
                if (warnings)
                    warnings->push_back(object + ": file " + shown + " not found next to the input; keeping its uri");
            }
        }
    }
    return {};
}

uint32_t readU32(const unsigned char* p) {
    return uint32_t(p[0]) | (uint32_t(p[1]) << 8) | (uint32_t(p[2]) << 16) | (uint32_t(p[3]) << 24);
}

// Checks the GLB header (its first 12 bytes) against the file size; out: length (the declared length).
Status checkGlbHeader(const std::string& file, const unsigned char* header, uint64_t size, uint64_t& length) {
    const uint32_t version = readU32(header + 4);
    length = readU32(header + 8);
    if (version != 2) return Status::error(file + ": GLB version " + std::to_string(version) + ", expected 2");
    if (length > size)
        return Status::error(file + ": truncated GLB: header length " + std::to_string(length) + " exceeds file size " +
                             std::to_string(size));
    if (length < 20) return Status::error(file + ": GLB header length " + std::to_string(length) + " is below 20");
    return {};
}

// Checks the GLB container; out: length (the GLB's declared length) and the JSON chunk text.
Status checkGlb(const std::string& file, const std::vector<unsigned char>& bytes, uint64_t& length, std::string& json) {
    const uint64_t size = bytes.size();
    if (size < 20)
        return Status::error(file + ": truncated GLB: " + std::to_string(size) +
                             " bytes, expected at least 20 (header and JSON chunk header)");
    Status st = checkGlbHeader(file, bytes.data(), size, length);
    if (!st.ok) return st;
    const uint64_t json_length = readU32(&bytes[12]);
    if (readU32(&bytes[16]) != 0x4E4F534Au) return Status::error(file + ": GLB chunk 0 is not JSON");
    if (json_length == 0 || 20 + json_length > length)
        return Status::error(file + ": GLB JSON chunk length " + std::to_string(json_length) +
                             " runs past the end of the file (" + std::to_string(length) + " bytes)");
    // Chunk 1 starts right after the JSON chunk (whose length the spec pads to 4), as tinygltf reads it.
    const uint64_t pos = 20 + json_length;
    if (pos < length) {
        if (pos + 8 > length)
            return Status::error(file + ": GLB chunk header at byte " + std::to_string(pos) + " is truncated");
        const uint64_t chunk_length = readU32(&bytes[size_t(pos)]);
        if (pos + 8 + chunk_length > length)
            return Status::error(file + ": GLB chunk 1 length " + std::to_string(chunk_length) +
                                 " runs past the end of the file (" + std::to_string(length) + " bytes)");
    }
    json.assign(reinterpret_cast<const char*>(&bytes[20]), size_t(json_length));
    return {};
}

bool isGlb(const unsigned char* bytes, size_t n) { return n >= 4 && std::memcmp(bytes, "glTF", 4) == 0; }

// Position of a glTF text's first character after white space and a UTF-8 byte order mark (n if none).
size_t jsonStart(const unsigned char* bytes, size_t n) {
    size_t first = 0;
    while (first < n && std::isspace(bytes[first])) ++first;
    if (n >= first + 3 && bytes[first] == 0xEF && bytes[first + 1] == 0xBB && bytes[first + 2] == 0xBF) first += 3;
    while (first < n && std::isspace(bytes[first])) ++first;
    return first;
}

Status notGltf(const std::string& file, const unsigned char* bytes, size_t n) {
    std::string magic;
    for (size_t i = 0; i < std::min<size_t>(4, n); ++i) magic += std::isprint(bytes[i]) ? char(bytes[i]) : '?';
    return Status::error(file + ": not a glTF file: starts with '" + magic +
                         "', expected the GLB magic 'glTF' or a JSON object");
}

std::string joinLines(std::string text) {
    while (!text.empty() && (text.back() == '\n' || text.back() == '\r')) text.pop_back();
    std::string out;
    for (char c : text) {
        if (c == '\r') continue;
        out += c == '\n' ? std::string("; ") : std::string(1, c);
    }
    return out;
}

// A parser's message (tinygltf's, nlohmann's) as a message shows it: it quotes what it read (a whole data: URI, a
// string token), so each word goes through shownText, and the whole is cut after kShownMessageBytes.
constexpr size_t kShownMessageBytes = 1000;
std::string shownParserMessage(const std::string& text) {
    std::string out;
    size_t begin = 0;
    while (begin < text.size() && out.size() < kShownMessageBytes) {
        size_t end = text.find(' ', begin);
        if (end == std::string::npos) end = text.size();
        out += shownText(text.substr(begin, end - begin));
        if (end < text.size()) out += ' ';
        begin = end + 1;
    }
    if (begin < text.size()) out += "... (" + std::to_string(text.size()) + " bytes)";
    return out;
}

// The JSON text of GLB or glTF `bytes` (after white space and a byte order mark); for a GLB, its declared
// length too.
Status containerJson(const std::string& file, const std::vector<unsigned char>& bytes, bool glb,
                     uint64_t& glb_length, std::string& json_text) {
    if (glb) return checkGlb(file, bytes, glb_length, json_text);
    const size_t first = jsonStart(bytes.data(), bytes.size());
    if (first >= bytes.size() || bytes[first] != '{') return notGltf(file, bytes.data(), bytes.size());
    json_text.assign(reinterpret_cast<const char*>(bytes.data() + first), bytes.size() - first);
    return {};
}

// Parses the JSON text (its nesting checked first) into root and checks its integers and required properties.
Status parseJson(const std::string& file, const std::string& json_text, nlohmann::json& root) {
    Status st = checkJsonDepth(file, json_text);
    if (!st.ok) return st;
    try {
        root = nlohmann::json::parse(json_text);
    } catch (const std::exception& e) {
        std::string what = e.what();  // "[json.exception.parse_error.101] parse error at line 1, column 9: ..."
        if (what.rfind("[json.exception.", 0) == 0 && what.find("] ") != std::string::npos)
            what = what.substr(what.find("] ") + 2);
        return Status::error(file + ": invalid JSON: " + shownParserMessage(what));
    }
    if (!root.is_object()) return Status::error(file + ": JSON top level is not an object");
    st = checkJsonIntegers(file, root);
    if (!st.ok) return st;
    return checkJsonShape(file, root);
}

// In a GLB, buffer 0 without a uri is the BIN chunk (tinygltf: "Invalid binary data in `Buffer', or GLB with
// empty BIN chunk", naming no buffer): the chunk exists and holds the buffer's byteLength.
Status checkBinChunk(const std::string& file, const std::vector<unsigned char>& bytes, uint64_t glb_length,
                     nlohmann::json& root) {
    if (!root.contains("buffers") || root["buffers"].empty() || root["buffers"][0].contains("uri")) return {};
    const uint64_t pos = 20 + uint64_t(readU32(&bytes[12]));
    const bool has_bin = pos + 8 <= glb_length && readU32(&bytes[size_t(pos) + 4]) == 0x004E4942u;
    const uint64_t bin = has_bin ? readU32(&bytes[size_t(pos)]) : 0;
    const nlohmann::json& declared = root["buffers"][0]["byteLength"];
    if (!has_bin) return Status::error(file + ": buffers[0] has no uri, and the GLB has no BIN chunk to be it");
    if (declared.is_number_unsigned() && declared.get<uint64_t>() > bin)
        return Status::error(file + ": buffers[0].byteLength is " + std::to_string(declared.get<uint64_t>()) +
                             ", but the GLB's BIN chunk holds " + std::to_string(bin) + " bytes");
    return {};
}

// The GLB that tinygltf reads after prepareCompressed changed the JSON: the new JSON chunk (padded to 4 bytes),
// then the original chunks after it.
Status rebuildGlb(const std::string& file, const std::vector<unsigned char>& bytes, std::string& json_text,
                  uint64_t& glb_length, std::vector<unsigned char>& glb_bytes) {
    while (json_text.size() % 4) json_text += ' ';
    const uint64_t rest_begin = 20 + uint64_t(readU32(&bytes[12]));
    const uint64_t rest = glb_length > rest_begin ? glb_length - rest_begin : 0;
    const uint64_t length = 20 + json_text.size() + rest;
    if (length > std::numeric_limits<uint32_t>::max())
        return Status::error(file + ": GLB too large after preparing its compressed data");
    std::vector<unsigned char> rebuilt(static_cast<size_t>(length));
    auto put32 = [&](size_t at, uint32_t v) {
        for (int b = 0; b < 4; ++b) rebuilt[at + size_t(b)] = static_cast<unsigned char>(v >> (8 * b));
    };
    std::memcpy(rebuilt.data(), bytes.data(), 8);  // magic and version
    put32(8, uint32_t(length));
    put32(12, uint32_t(json_text.size()));
    put32(16, 0x4E4F534Au);
    std::memcpy(rebuilt.data() + 20, json_text.data(), json_text.size());
    if (rest > 0) std::memcpy(rebuilt.data() + 20 + json_text.size(), bytes.data() + rest_begin, size_t(rest));
    glb_bytes = std::move(rebuilt);
    glb_length = length;
    return {};
}

// tinygltf reads the GLB (`glb_length` bytes at `glb`) or, with glb null, the JSON text into doc.model,
// reading external files through `ctx`.
Status runTinygltf(const std::string& file, const unsigned char* glb, uint64_t glb_length,
                   const std::string& json_text, FsContext& ctx, Document& doc) {
    tinygltf::TinyGLTF loader;
    loader.SetImageLoader(&keepEncodedImage, nullptr);
    loader.SetFsCallbacks(
        tinygltf::FsCallbacks{&fsFileExists, &fsExpandFilePath, &fsReadWholeFile, &fsWriteWholeFile, &ctx});
    std::string err, warn;
    bool loaded = false;
    if (glb)
        loaded = loader.LoadBinaryFromMemory(&doc.model, &err, &warn, glb, unsigned(glb_length), doc.base_dir);
    else
        loaded = loader.LoadASCIIFromString(&doc.model, &err, &warn, json_text.data(), unsigned(json_text.size()),
                                            doc.base_dir);
    if (!loaded)
        return Status::error(file + ": " +
                             (err.empty() ? std::string("tinygltf could not parse it (a property has the wrong type?)")
                                          : shownParserMessage(joinLines(err))));
    return {};
}

}  // namespace

Status checkInputSize(const std::string& file, uint64_t size, int64_t max_bytes) {
    if (int64_t(size) > max_bytes || size > std::numeric_limits<uint32_t>::max())
        return Status::error(file + ": " + std::to_string(size) + " bytes, more than the limit of " +
                             formatBytes(std::min<int64_t>(max_bytes, std::numeric_limits<uint32_t>::max())));
    return {};
}

Status readFileBytes(const std::string& path, const std::string& file, int64_t max_bytes,
                     std::vector<unsigned char>& out) {
    std::error_code ec;
    if (fs::is_directory(path, ec)) return Status::error(file + ": is a folder, expected a .glb or .gltf file");
    if (!fs::exists(path, ec)) return Status::error(file + ": cannot open: no such file");
    const auto size = fs::file_size(path, ec);
    if (ec) return Status::error(file + ": cannot read: " + ec.message());
    Status st = checkInputSize(file, size, max_bytes);
    if (!st.ok) return st;
    std::ifstream in(path, std::ios::binary);
    if (!in) return Status::error(file + ": cannot open for reading");
    // The first bytes tell a file that is neither GLB nor JSON, or a GLB header that disagrees with the
    // file size, before a large file is read whole.
    unsigned char start[64];
    const size_t head = size_t(std::min<uintmax_t>(size, sizeof(start)));
    if (head > 0 && !in.read(reinterpret_cast<char*>(start), std::streamsize(head)))
        return Status::error(file + ": cannot read");
    if (isGlb(start, head) && head >= 12) {
        uint64_t length = 0;
        st = checkGlbHeader(file, start, size, length);
        if (!st.ok) return st;
    } else if (!isGlb(start, head)) {
        const size_t first = jsonStart(start, head);
        if (first + 3 <= head && start[first] != '{') return notGltf(file, start, head);
    }
    out.resize(size_t(size));
    if (head > 0) std::memcpy(out.data(), start, head);
    if (size > head && !in.read(reinterpret_cast<char*>(out.data() + head), std::streamsize(size - head)))
        return Status::error(file + ": cannot read");
    return {};
}

Status loadModel(const std::vector<unsigned char>& bytes, const GltfSource& source, Document& doc,
                 int64_t& external_bytes, CompressedInput& compressed, std::vector<std::string>* warnings) {
    const std::string& file = source.file;
    if (bytes.empty()) return Status::error(file + ": empty file, expected glTF or GLB");
    const bool glb = isGlb(bytes.data(), bytes.size());
    std::string json_text;
    uint64_t glb_length = 0;
    Status st = containerJson(file, bytes, glb, glb_length, json_text);
    if (!st.ok) return st;
    nlohmann::json root;
    st = parseJson(file, json_text, root);
    if (!st.ok) return st;
    if (glb) {
        st = checkBinChunk(file, bytes, glb_length, root);
        if (!st.ok) return st;
    }
    // Compressed data is decoded after loading (gltf/decompress.cpp) where this build can; any other
    // required extension must be one that hyperskin reads or carries over correctly.
    st = checkRequiredExtensions(file, root);
    if (!st.ok) return st;
    st = prepareCompressed(file, root, glb, compressed);
    if (!st.ok) return st;
    std::vector<unsigned char> glb_bytes;  // the GLB tinygltf reads, when it differs from `bytes`
    if (compressed.json_changed) {
        // tinygltf reads the changed JSON (and, for a GLB, the original chunks after it).
        json_text = root.dump();
        if (glb) {
            st = rebuildGlb(file, bytes, json_text, glb_length, glb_bytes);
            if (!st.ok) return st;
        }
    }
    doc.path = source.path;
    doc.base_dir = source.has_folder ? fs::path(source.path).parent_path().string() : std::string();
    FsContext ctx;
    ctx.base = fs::path(doc.base_dir);
    ctx.files = source.has_folder;
    st = checkUris(file, root, source.has_folder ? &ctx.base : nullptr, warnings);
    if (!st.ok) return st;
    ExtensionChannels extension_channels = extensionChannels(root);
    root = nlohmann::json();

    const unsigned char* glb_data = !glb ? nullptr : glb_bytes.empty() ? bytes.data() : glb_bytes.data();
    st = runTinygltf(file, glb_data, glb_length, json_text, ctx, doc);
    if (!st.ok) return st;
    restoreExtensionChannels(extension_channels, doc.model);
    external_bytes = ctx.external_bytes;
    for (const fs::path& read : ctx.read) doc.files_read.push_back(read.string());
    return {};
}

}  // namespace hyperskin
