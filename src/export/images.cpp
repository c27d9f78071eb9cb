// hyperskin: the output's images, copied or embedded, mimeTypes settled. API and license in hyperskin.h.
#include "export/export_internal.h"

#include "gltf/names.h"
#include "gltf/uri.h"

#include <algorithm>
#include <cctype>
#include <cstring>
#include <fstream>
#include <iterator>

namespace hyperskin {
namespace {

namespace fs = std::filesystem;

// The image format its first bytes show ("" when they show none of these).
std::string mimeOfBytes(const unsigned char* bytes, size_t size) {
    auto starts = [&](const char* magic, size_t n) { return size >= n && std::memcmp(bytes, magic, n) == 0; };
    if (starts("\x89PNG", 4)) return "image/png";
    if (starts("\xFF\xD8\xFF", 3)) return "image/jpeg";
    if (size >= 12 && std::memcmp(bytes, "RIFF", 4) == 0 && std::memcmp(bytes + 8, "WEBP", 4) == 0) return "image/webp";
    if (starts("\xABKTX 20", 7)) return "image/ktx2";
    if (starts("DDS ", 4)) return "image/vnd-ms.dds";
    return "";
}

std::string mimeFromBytes(const std::vector<unsigned char>& bytes, const std::string& uri) {
    const std::string shown = mimeOfBytes(bytes.data(), bytes.size());
    if (!shown.empty()) return shown;
    std::string ext = fs::path(uri).extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
    if (ext == ".png") return "image/png";
    if (ext == ".jpg" || ext == ".jpeg") return "image/jpeg";
    if (ext == ".webp") return "image/webp";
    if (ext == ".ktx2") return "image/ktx2";
    return "application/octet-stream";
}

std::string base64(const std::vector<unsigned char>& bytes) {
    static const char kTable[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    std::string out;
    out.reserve((bytes.size() + 2) / 3 * 4);
    for (size_t i = 0; i < bytes.size(); i += 3) {
        const uint32_t n = uint32_t(bytes[i]) << 16 | (i + 1 < bytes.size() ? uint32_t(bytes[i + 1]) << 8 : 0) |
                           (i + 2 < bytes.size() ? uint32_t(bytes[i + 2]) : 0);
        out += kTable[(n >> 18) & 63];
        out += kTable[(n >> 12) & 63];
        out += i + 1 < bytes.size() ? kTable[(n >> 6) & 63] : '=';
        out += i + 2 < bytes.size() ? kTable[n & 63] : '=';
    }
    return out;
}

bool readFile(const fs::path& path, std::vector<unsigned char>& bytes) {
    std::ifstream in(path, std::ios::binary);
    if (!in) return false;
    bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    return !in.bad();
}

// The image's mimeType is the format its bytes show (the validator rejects a declared one that differs); where they
// show none it stays as declared, or comes from the URI's extension.
void settleMimeType(tinygltf::Image& image, const std::vector<unsigned char>& bytes, const std::string& what,
                    std::vector<std::string>* warnings) {
    const std::string shown = mimeOfBytes(bytes.data(), bytes.size());
    if (image.mimeType.empty()) {
        image.mimeType = mimeFromBytes(bytes, image.uri);
    } else if (!shown.empty() && shown != image.mimeType) {
        warn(warnings, what + ": its mimeType is " + quote(image.mimeType) + " but its data is " + shown +
                           "; written as " + shown);
        image.mimeType = shown;
    }
}

// Whether an external or embedded image is to be embedded, with its bytes: not where its URI resolves next to a .gltf
// output, nor (with a warning) where they cannot be read; those keep their URI.
bool imageBytes(const tinygltf::Image& image, const ImageSources& sources, const std::string& what,
                std::vector<unsigned char>& bytes, std::vector<std::string>* warnings) {
    if (image.as_is && !image.image.empty()) bytes = image.image;
    if (!image.uri.empty()) {
        const std::string decoded = percentDecode(image.uri);
        std::error_code ec;
        // Resolves next to the output (the same file when writing into the input folder).
        if (!sources.binary && sources.output_folder && fs::exists(*sources.output_folder / decoded, ec)) return false;
        if (bytes.empty() && !readFile(fs::path(sources.base_dir) / decoded, bytes)) bytes.clear();
        if (bytes.empty()) {
            warn(warnings, what + ": cannot read " + quote(image.uri) + "; the output refers to it unchanged");
            return false;
        }
    }
    if (bytes.empty()) {
        warn(warnings, what + " has no data; it is written without a source");
        return false;
    }
    return true;
}

}  // namespace

Status placeImages(tinygltf::Model& model, const ImageSources& sources, tinygltf::Model& out,
                   std::map<int, int>& view_map, std::vector<std::string>* warnings) {
    for (size_t i = 0; i < model.images.size(); ++i) {
        tinygltf::Image& image = model.images[i];
        const std::string what = "image " + std::to_string(i) + (image.name.empty() ? "" : " " + quote(image.name));
        if (image.bufferView >= 0) {
            const int old_view = image.bufferView;
            if (!view_map.count(old_view)) {
                const std::vector<tinygltf::BufferView>& views = model.bufferViews;
                const size_t size = size_t(old_view) < views.size() ? views[size_t(old_view)].byteLength : 0;
                const unsigned char* p = nullptr;
                Status status = viewRange(model, old_view, 0, size, p, what);
                if (!status.ok) return status;
                view_map[old_view] = appendView(out, 0, p, size, 0);
                settleMimeType(image, std::vector<unsigned char>(p, p + std::min<size_t>(size, 16)), what, warnings);
            }
            image.bufferView = view_map[old_view];
            image.uri.clear();
            continue;
        }
        if (image.uri.rfind("data:", 0) == 0) continue;  // self-contained already
        std::vector<unsigned char> bytes;
        if (!imageBytes(image, sources, what, bytes, warnings)) continue;
        settleMimeType(image, bytes, what, warnings);
        if (sources.binary) {
            image.bufferView = appendView(out, 0, bytes.data(), bytes.size(), 0);
            image.uri.clear();
        } else {
            image.uri = "data:" + image.mimeType + ";base64," + base64(bytes);
        }
    }
    return Status{};
}

}  // namespace hyperskin
