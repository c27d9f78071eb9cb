// hyperskin tests: glTF files on the test side, read with tinygltf and checked with the Khronos validator
// (tests/validate.mjs). API and license in src/hyperskin.h.
#pragma once

#include "helpers.h"

#include <gtest/gtest.h>
#include <tiny_gltf.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

namespace hyperskin::test {

// The model as tinygltf reads it (.glb by extension, else .gltf). Images stay undecoded: with keep_images
// their bytes are kept as stored (image.as_is), otherwise they are dropped.
inline tinygltf::Model loadModel(const std::string& path, bool keep_images = false) {
    tinygltf::TinyGLTF loader;
    if (keep_images)
        loader.SetImageLoader([](tinygltf::Image* image, const int, std::string*, std::string*, int, int,
                                 const unsigned char* bytes, int size, void*) {
            image->image.assign(bytes, bytes + size);
            image->as_is = true;
            return true;
        }, nullptr);
    else
        loader.SetImageLoader([](tinygltf::Image*, const int, std::string*, std::string*, int, int,
                                 const unsigned char*, int, void*) { return true; }, nullptr);
    tinygltf::Model model;
    std::string error, warning;
    const bool binary = path.size() > 4 && path.substr(path.size() - 4) == ".glb";
    const bool ok = binary ? loader.LoadBinaryFromFile(&model, &error, &warning, path)
                           : loader.LoadASCIIFromFile(&model, &error, &warning, path);
    EXPECT_TRUE(ok) << path << ": " << error << warning;
    return model;
}

// Whether tests/validate.mjs can run: node and `npm ci` at the repository root.
inline bool validatorInstalled() {
    return std::filesystem::exists(repositoryRoot() / "node_modules" / "gltf-validator") && haveNode();
}

// The Khronos validator finds no error in the files (its output goes to `log`, shown on failure).
inline void expectValidatorPasses(const std::vector<std::string>& files, const std::string& log) {
    std::string command = "node \"" + (repositoryRoot() / "tests" / "validate.mjs").string() + "\"";
    for (const std::string& file : files) command += " \"" + file + "\"";
    command += " > \"" + log + "\" 2>&1";
    const int rc = std::system(command.c_str());
    std::ifstream in(log);
    const std::string output((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    EXPECT_EQ(rc, 0) << output;
}

}  // namespace hyperskin::test
