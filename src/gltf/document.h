// hyperskin: the parsed glTF document that import keeps and export carries over (gltf/ and its users only).
// API and license in hyperskin.h.
#pragma once

#include <hyperskin/hyperskin.h>

#include <tiny_gltf.h>

#include <string>
#include <vector>

namespace hyperskin {


// The parsed source glTF, kept so that export can carry over everything it does not replace.
// Images are kept encoded (Image::as_is, bytes in Image::image) so they pass through unchanged.
struct Document {
    tinygltf::Model model;
    std::string path;       // the input file
    std::string base_dir;   // its folder, for external URIs
    std::vector<std::string> files_read;  // the external files read (buffers, images), where their links lead
};

// Extensions whose JSON holds no accessor, buffer view or buffer index, or that writeGltf updates: export
// carries them over unchanged, and import accepts a file that requires them (gltf/json_checks.cpp).
bool knownExtension(const std::string& name);

}  // namespace hyperskin
