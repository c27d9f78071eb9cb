// hyperskin: URIs of glTF buffers and images: percent-decoding and the rule that keeps file access inside
// the input's folder. API and license in hyperskin.h.
#pragma once

#include <filesystem>
#include <string>

namespace hyperskin {

// The URI with every "%XY" (two hex digits) replaced by the byte 0xXY; a '%' not followed by two hex digits
// stays as it is. Any byte value is safe (non-ASCII bytes included).
std::string percentDecode(const std::string& uri);

// Whether `uri` (a buffer's or image's uri) is one that import reads: a data: URI, or a relative file path
// (after percentDecode) with no scheme, no root and no ".." part. "" if it is, else the reason, for example
// "uri '../x.bin' points outside the input's folder ('..')".
std::string checkUri(const std::string& uri);

// Whether `path` (as tinygltf joins it: the input's folder, then the uri) names something strictly inside
// `base` (lexically, no ".." left); base "" is the current directory, where an absolute path is outside.
bool insideFolder(const std::filesystem::path& base, const std::string& path);

}  // namespace hyperskin
