// hyperskin: URIs of glTF buffers and images. API and license in hyperskin.h.
#include "gltf/uri.h"

#include <cctype>

namespace hyperskin {

std::string percentDecode(const std::string& uri) {
    std::string out;
    for (size_t i = 0; i < uri.size(); ++i) {
        // std::isxdigit is undefined for negative char values: bytes >= 0x80 go through unsigned char.
        if (uri[i] == '%' && i + 2 < uri.size() && std::isxdigit(static_cast<unsigned char>(uri[i + 1])) &&
            std::isxdigit(static_cast<unsigned char>(uri[i + 2]))) {
            out += char(std::stoi(uri.substr(i + 1, 2), nullptr, 16));
            i += 2;
        } else {
            out += uri[i];
        }
    }
    return out;
}

std::string checkUri(const std::string& uri) {
    if (uri.compare(0, 5, "data:") == 0) return "";
    const std::string path = percentDecode(uri);
    if (path.empty()) return "";
    const size_t colon = path.find(':');
    const size_t slash = path.find_first_of("/\\");
    if (colon != std::string::npos && (slash == std::string::npos || colon < slash))
        return "uri '" + uri + "' is not a relative file path (only data: URIs and files next to the input are read)";
    if (path[0] == '/' || path[0] == '\\')
        return "uri '" + uri + "' is an absolute path, expected a path inside the input's folder";
    size_t start = 0;
    while (start <= path.size()) {
        size_t end = path.find_first_of("/\\", start);
        if (end == std::string::npos) end = path.size();
        if (path.compare(start, end - start, "..") == 0 && end - start == 2)
            return "uri '" + uri + "' points outside the input's folder ('..')";
        start = end + 1;
    }
    return "";
}

bool insideFolder(const std::filesystem::path& base, const std::string& path) {
    const std::filesystem::path p = std::filesystem::path(path).lexically_normal();
    std::filesystem::path rel;
    if (base.empty()) {
        if (p.is_absolute() || p.has_root_name()) return false;
        rel = p;
    } else {
        rel = p.lexically_relative(base.lexically_normal());
    }
    if (rel.empty()) return false;
    for (const auto& part : rel)
        if (part == "..") return false;
    return true;
}

}  // namespace hyperskin
