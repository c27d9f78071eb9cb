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

// Where `path` leads once every symbolic link in it is followed (std::filesystem::weakly_canonical of its absolute
// form: a part that does not exist stays as written), or "" where that cannot be told. The path a file of the
// input is read from.
std::filesystem::path resolvedPath(const std::filesystem::path& path);

// Whether `path`, with every symbolic link followed, is strictly inside `base` with every symbolic link followed
// (base "" is the current directory): a link beside the input that points out of its folder is outside.
bool resolvesInside(const std::filesystem::path& base, const std::filesystem::path& path);

// Text from the input (a uri, a name, a parser's excerpt) as a message shows it: bytes that are control characters
// or not UTF-8 as \xNN, and past `limit` bytes cut at a character boundary and ended with "... (N bytes)", N the
// text's full length. A 2 MB data: URI shows as its first 200 bytes.
std::string shownText(const std::string& text, size_t limit = 200);

// A uri quoted for a message: 'uri' with its text through shownText.
std::string quotedUri(const std::string& uri);

}  // namespace hyperskin
