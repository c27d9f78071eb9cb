// hyperskin: URIs of glTF buffers and images. API and license in hyperskin.h.
#include "gltf/uri.h"

#include <cctype>
#include <cstdio>
#include <system_error>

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
        return "uri " + quotedUri(uri) +
               " is not a relative file path (only data: URIs and files next to the input are read)";
    if (path[0] == '/' || path[0] == '\\')
        return "uri " + quotedUri(uri) + " is an absolute path, expected a path inside the input's folder";
    size_t start = 0;
    while (start <= path.size()) {
        size_t end = path.find_first_of("/\\", start);
        if (end == std::string::npos) end = path.size();
        if (path.compare(start, end - start, "..") == 0 && end - start == 2)
            return "uri " + quotedUri(uri) + " points outside the input's folder ('..')";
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

std::filesystem::path resolvedPath(const std::filesystem::path& path) {
    namespace fs = std::filesystem;
    std::error_code ec;
    const fs::path absolute = fs::absolute(path.empty() ? fs::path(".") : path, ec);
    if (ec) return {};
    fs::path resolved = fs::weakly_canonical(absolute, ec);
    if (ec) return {};
    return resolved;
}

bool resolvesInside(const std::filesystem::path& base, const std::filesystem::path& path) {
    const std::filesystem::path root = resolvedPath(base), target = resolvedPath(path);
    if (root.empty() || target.empty()) return false;
    const std::filesystem::path rel = target.lexically_relative(root);
    if (rel.empty() || rel == ".") return false;
    for (const auto& part : rel)
        if (part == "..") return false;
    return true;
}

namespace {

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

}  // namespace

std::string shownText(const std::string& text, size_t limit) {
    std::string out;
    size_t i = 0;
    while (i < text.size() && i < limit) {
        const unsigned char c = static_cast<unsigned char>(text[i]);
        const size_t n = utf8Length(text, i);
        // C0 and C1 control characters move a terminal's cursor or change its state; DEL erases.
        const bool control =
            c < 0x20 || c == 0x7F || (c == 0xC2 && n == 2 && static_cast<unsigned char>(text[i + 1]) < 0xA0);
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

std::string quotedUri(const std::string& uri) { return "'" + shownText(uri) + "'"; }

}  // namespace hyperskin
