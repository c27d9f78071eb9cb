// hyperskin tests: glTF files on the test side, read with tinygltf (models, accessors, GLB chunks) and checked
// with the Khronos validator (tests/support/validate.mjs). API and license in include/hyperskin/hyperskin.h.
#pragma once

#include "helpers.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <tiny_gltf.h>

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

namespace hyperskin::test {

#ifdef HYPERSKIN_WITH_MESHOPT
constexpr bool kWithMeshopt = true;
#else
constexpr bool kWithMeshopt = false;
#endif
#ifdef HYPERSKIN_WITH_DRACO
constexpr bool kWithDraco = true;
#else
constexpr bool kWithDraco = false;
#endif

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

// count x components doubles (float and normalized/unnormalized integer components); `raw` reads normalized
// integers as the integers stored. An accessor without a bufferView is zeros; sparse elements are substituted.
inline std::vector<double> readAccessor(const tinygltf::Model& model, int index, bool raw = false) {
    const tinygltf::Accessor& accessor = model.accessors.at(size_t(index));
    const bool normalized = accessor.normalized && !raw;
    const int components = tinygltf::GetNumComponentsInType(uint32_t(accessor.type));
    const int size = tinygltf::GetComponentSizeInBytes(uint32_t(accessor.componentType));
    auto component = [&](const unsigned char* p, int type) -> double {
        switch (type) {
            case TINYGLTF_COMPONENT_TYPE_FLOAT: {
                float f;
                std::memcpy(&f, p, 4);
                return f;
            }
            case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return normalized ? p[0] / 255.0 : p[0];
            case TINYGLTF_COMPONENT_TYPE_BYTE: {
                int8_t b;
                std::memcpy(&b, p, 1);
                return normalized ? std::max(b / 127.0, -1.0) : b;
            }
            case TINYGLTF_COMPONENT_TYPE_SHORT: {
                int16_t h;
                std::memcpy(&h, p, 2);
                return normalized ? std::max(h / 32767.0, -1.0) : h;
            }
            case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
                uint16_t u;
                std::memcpy(&u, p, 2);
                return normalized ? u / 65535.0 : u;
            }
            case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
                uint32_t u;
                std::memcpy(&u, p, 4);
                return u;
            }
            default: ADD_FAILURE() << "unexpected component type " << type; return 0;
        }
    };
    auto viewData = [&](int view_index, size_t offset) {
        const tinygltf::BufferView& view = model.bufferViews.at(size_t(view_index));
        return model.buffers.at(size_t(view.buffer)).data.data() + view.byteOffset + offset;
    };
    // Zeros without a bufferView (a sparse accessor over zeros), then the sparse elements substituted.
    std::vector<double> out(accessor.count * size_t(components), 0.0);
    if (accessor.bufferView >= 0) {
        const size_t stride = accessor.ByteStride(model.bufferViews.at(size_t(accessor.bufferView)));
        const unsigned char* base = viewData(accessor.bufferView, accessor.byteOffset);
        for (size_t e = 0; e < accessor.count; ++e)
            for (int c = 0; c < components; ++c)
                out[e * size_t(components) + size_t(c)] = component(base + e * stride + size_t(c * size), accessor.componentType);
    }
    if (accessor.sparse.isSparse) {
        const int index_type = accessor.sparse.indices.componentType;
        const size_t index_size = size_t(tinygltf::GetComponentSizeInBytes(uint32_t(index_type)));
        const unsigned char* indices = viewData(accessor.sparse.indices.bufferView, size_t(accessor.sparse.indices.byteOffset));
        const unsigned char* values = viewData(accessor.sparse.values.bufferView, size_t(accessor.sparse.values.byteOffset));
        for (size_t e = 0; e < size_t(accessor.sparse.count); ++e) {
            uint32_t at = 0;
            std::memcpy(&at, indices + e * index_size, index_size);  // little-endian, as glTF stores it
            for (int c = 0; c < components; ++c)
                out.at(size_t(at) * size_t(components) + size_t(c)) =
                    component(values + (e * size_t(components) + size_t(c)) * size_t(size), accessor.componentType);
        }
    }
    return out;
}

// Raw integer components (for the weight sums).
inline std::vector<uint32_t> readIntegers(const tinygltf::Model& model, int index) {
    const std::vector<double> values = readAccessor(model, index, /*raw=*/true);
    return std::vector<uint32_t>(values.begin(), values.end());
}

// Float accessor without sparse data, as count * components values.
inline std::vector<float> readFloats(const tinygltf::Model& m, int index) {
    const auto& a = m.accessors[size_t(index)];
    const auto& v = m.bufferViews[size_t(a.bufferView)];
    const int comps = tinygltf::GetNumComponentsInType(uint32_t(a.type));
    const size_t stride = v.byteStride ? v.byteStride : size_t(4 * comps);
    std::vector<float> out(a.count * size_t(comps));
    const unsigned char* p = m.buffers[size_t(v.buffer)].data.data() + v.byteOffset + a.byteOffset;
    for (size_t i = 0; i < a.count; ++i) std::memcpy(&out[i * size_t(comps)], p + i * stride, size_t(4 * comps));
    return out;
}

// Float VEC3 accessor without sparse data: 3 x count.
inline Eigen::Matrix3Xf readPositions(const tinygltf::Model& m, int index) {
    std::vector<float> v = readFloats(m, index);
    return Eigen::Map<Eigen::Matrix3Xf>(v.data(), 3, Eigen::Index(v.size() / 3));
}

// Float VEC3 accessor, sparse or not: 3 x count.
inline Eigen::Matrix3Xf readVec3(const tinygltf::Model& m, int index) {
    const std::vector<double> v = readAccessor(m, index);
    return Eigen::Map<const Eigen::Matrix3Xd>(v.data(), 3, Eigen::Index(v.size() / 3)).cast<float>();
}

// A GLB as its JSON and binary chunk, for making corrupt or edited variants of a file.
struct Glb {
    nlohmann::json json;
    std::vector<unsigned char> bin;
};

inline Glb readGlb(const std::string& path) {
    const std::vector<char> bytes = readFileBytes(path);
    Glb glb;
    uint32_t json_length = 0, bin_length = 0;
    EXPECT_GE(bytes.size(), 20u) << path;
    if (bytes.size() < 20) return glb;
    std::memcpy(&json_length, &bytes[12], 4);
    glb.json = nlohmann::json::parse(bytes.begin() + 20, bytes.begin() + 20 + json_length);
    const size_t bin = 20 + json_length;
    if (bin + 8 <= bytes.size()) {
        std::memcpy(&bin_length, &bytes[bin], 4);
        glb.bin.assign(bytes.begin() + std::ptrdiff_t(bin + 8), bytes.begin() + std::ptrdiff_t(bin + 8 + bin_length));
    }
    return glb;
}

inline std::string writeGlb(const std::filesystem::path& path, const Glb& glb) {
    std::string text = glb.json.dump();
    while (text.size() % 4) text += ' ';
    std::vector<unsigned char> bin = glb.bin;
    while (bin.size() % 4) bin.push_back(0);
    auto u32 = [](std::string& out, uint32_t v) { out.append(reinterpret_cast<const char*>(&v), 4); };
    std::string out = "glTF";
    u32(out, 2);
    u32(out, uint32_t(12 + 8 + text.size() + (bin.empty() ? 0 : 8 + bin.size())));
    u32(out, uint32_t(text.size()));
    out += "JSON" + text;
    if (!bin.empty()) {
        u32(out, uint32_t(bin.size()));
        out += std::string("BIN\0", 4);
        out.append(reinterpret_cast<const char*>(bin.data()), bin.size());
    }
    writeText(path, out);
    return path.string();
}

// Whether tests/support/validate.mjs can run: node and `npm ci` at the repository root.
inline bool validatorInstalled() {
    return std::filesystem::exists(repositoryRoot() / "node_modules" / "gltf-validator") && haveNode();
}

// The Khronos validator finds no error in the files (its output goes to `log`, shown on failure).
inline void expectValidatorPasses(const std::vector<std::string>& files, const std::string& log) {
    std::string command = "node \"" + supportFile("validate.mjs").string() + "\"";
    for (const std::string& file : files) command += " \"" + file + "\"";
    command += " > \"" + log + "\" 2>&1";
    const int rc = std::system(command.c_str());
    std::ifstream in(log);
    const std::string output((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    EXPECT_EQ(rc, 0) << output;
}

}  // namespace hyperskin::test
