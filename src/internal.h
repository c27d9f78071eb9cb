// hyperskin: helpers shared by src/*.cpp only (not installed). API and license in hyperskin.h.
#pragma once

#include "hyperskin.h"

#include <tiny_gltf.h>

#include <string>

namespace hyperskin {

// The parsed source glTF, kept so that export can carry over everything it does not replace.
// Images are kept encoded (Image::as_is, bytes in Image::image) so they pass through unchanged.
struct Document {
    tinygltf::Model model;
    std::string path;       // the input file
    std::string base_dir;   // its folder, for external URIs
};

// Number of worker threads for a `threads` setting (0 = all cores).
int threadCount(int threads);

}  // namespace hyperskin
