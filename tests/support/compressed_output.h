// hyperskin tests: compressed output decoded on the test side (export and engine tests). API and license in
// include/hyperskin/hyperskin.h.
#pragma once

#include "gltf/codecs.h"
#include "gltf/document.h"
#include "solve/solve_internal.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstring>
#include <fstream>
#include <map>
#include <string>
#include <vector>

namespace hyperskin::test {

// ---------------------------------------------------------------------------------------------
// Compressed output, decoded on the test side: EXT_meshopt_compression views and KHR_draco_mesh_compression
// primitives become plain buffer data (with the library's decoders, src/gltf/*_codec.cpp), so that tinygltf,
// which decodes neither, loads the result and the checks above apply to what a decoder sees.
// ---------------------------------------------------------------------------------------------

inline std::vector<unsigned char> base64Decode(const std::string& text) {
    std::vector<unsigned char> out;
    uint32_t bits = 0;
    int count = 0;
    for (char ch : text) {
        int v;
        if (ch >= 'A' && ch <= 'Z') v = ch - 'A';
        else if (ch >= 'a' && ch <= 'z') v = ch - 'a' + 26;
        else if (ch >= '0' && ch <= '9') v = ch - '0' + 52;
        else if (ch == '+') v = 62;
        else if (ch == '/') v = 63;
        else continue;
        bits = bits << 6 | uint32_t(v);
        if (++count == 4) {
            out.push_back(uint8_t(bits >> 16));
            out.push_back(uint8_t(bits >> 8));
            out.push_back(uint8_t(bits));
            bits = 0;
            count = 0;
        }
    }
    if (count == 3) {
        out.push_back(uint8_t(bits >> 10));
        out.push_back(uint8_t(bits >> 2));
    } else if (count == 2) {
        out.push_back(uint8_t(bits >> 4));
    }
    return out;
}

inline std::string readBytes(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// The JSON of a .glb or .gltf file and its buffers (fallback buffers: zeros of their byteLength).
struct GltfFile {
    nlohmann::json json;
    std::vector<std::vector<unsigned char>> buffers;
};

inline GltfFile readGltfFile(const std::string& path) {
    const std::string bytes = readBytes(path);
    GltfFile file;
    std::vector<unsigned char> bin;
    if (bytes.size() >= 20 && bytes.compare(0, 4, "glTF") == 0) {
        uint32_t json_length = 0, bin_length = 0;
        std::memcpy(&json_length, bytes.data() + 12, 4);
        file.json = nlohmann::json::parse(bytes.substr(20, json_length));
        const size_t at = 20 + size_t(json_length);
        if (bytes.size() >= at + 8) {
            std::memcpy(&bin_length, bytes.data() + at, 4);
            bin.assign(bytes.begin() + std::ptrdiff_t(at + 8), bytes.begin() + std::ptrdiff_t(at + 8 + bin_length));
        }
    } else {
        file.json = nlohmann::json::parse(bytes);
    }
    for (size_t b = 0; b < file.json["buffers"].size(); ++b) {
        const nlohmann::json& buffer = file.json["buffers"][b];
        const size_t length = buffer["byteLength"].get<size_t>();
        if (buffer.contains("uri")) {
            const std::string uri = buffer["uri"].get<std::string>();
            file.buffers.push_back(base64Decode(uri.substr(uri.find(',') + 1)));
        } else if (b == 0 && !bin.empty()) {
            file.buffers.push_back(bin);
        } else {
            file.buffers.emplace_back(length, 0);
        }
        file.buffers.back().resize(std::max(file.buffers.back().size(), length));
    }
    return file;
}

inline void eraseExtension(nlohmann::json& object, const char* name) {
    if (!object.contains("extensions")) return;
    object["extensions"].erase(name);
    if (object["extensions"].empty()) object.erase("extensions");
}

inline MeshoptMode meshoptMode(const std::string& name) {
    return name == "TRIANGLES" ? MeshoptMode::triangles : name == "INDICES" ? MeshoptMode::indices : MeshoptMode::attributes;
}

inline MeshoptFilter meshoptFilter(const std::string& name) {
    return name == "OCTAHEDRAL"    ? MeshoptFilter::octahedral
           : name == "QUATERNION"  ? MeshoptFilter::quaternion
           : name == "EXPONENTIAL" ? MeshoptFilter::exponential
                                   : MeshoptFilter::none;
}

inline int componentCount(const std::string& type) {
    static const std::map<std::string, int> kCounts = {{"SCALAR", 1}, {"VEC2", 2}, {"VEC3", 3}, {"VEC4", 4},
                                                       {"MAT2", 4},   {"MAT3", 9}, {"MAT4", 16}};
    return kCounts.at(type);
}

// Writes a plain GLB with the content of `path` next to it and returns its path.
inline std::string decompressed(const std::string& path) {
    GltfFile file = readGltfFile(path);
    nlohmann::json& j = file.json;
    std::vector<unsigned char> extra;  // decoded Draco data, appended as one more buffer
    for (nlohmann::json& view : j["bufferViews"]) {
        if (!view.contains("extensions") || !view["extensions"].contains("EXT_meshopt_compression")) continue;
        const nlohmann::json& e = view["extensions"]["EXT_meshopt_compression"];
        const std::vector<unsigned char>& source = file.buffers.at(e["buffer"].get<size_t>());
        const size_t offset = e.value("byteOffset", size_t(0));
        std::vector<unsigned char> out;
        EXPECT_TRUE(meshoptDecode(source.data() + offset, e["byteLength"].get<size_t>(), e["count"].get<size_t>(),
                                  e["byteStride"].get<size_t>(), meshoptMode(e["mode"].get<std::string>()),
                                  meshoptFilter(e.value("filter", std::string("NONE"))), out))
            << path << ": " << view.dump();
        EXPECT_EQ(out.size(), view["byteLength"].get<size_t>());
        std::vector<unsigned char>& target = file.buffers.at(view["buffer"].get<size_t>());
        const size_t at = view.value("byteOffset", size_t(0));
        target.resize(std::max(target.size(), at + out.size()));
        std::copy(out.begin(), out.end(), target.begin() + std::ptrdiff_t(at));
        eraseExtension(view, "EXT_meshopt_compression");
    }
    for (nlohmann::json& mesh : j["meshes"])
        for (nlohmann::json& primitive : mesh["primitives"]) {
            if (!primitive.contains("extensions") || !primitive["extensions"].contains("KHR_draco_mesh_compression"))
                continue;
            const nlohmann::json& e = primitive["extensions"]["KHR_draco_mesh_compression"];
            const nlohmann::json& view = j["bufferViews"][e["bufferView"].get<size_t>()];
            const std::vector<unsigned char>& source = file.buffers.at(view["buffer"].get<size_t>());
            std::vector<DracoAttribute> attributes;
            for (const auto& [name, id] : e["attributes"].items()) {
                const nlohmann::json& accessor = j["accessors"][primitive["attributes"][name].get<size_t>()];
                DracoAttribute a;
                a.name = name;
                a.unique_id = id.get<int>();
                a.component_type = accessor["componentType"].get<int>();
                a.components = componentCount(accessor["type"].get<std::string>());
                attributes.push_back(a);
            }
            std::vector<uint32_t> indices;
            size_t vertex_count = 0;
            const Status status = dracoDecode(source.data() + view.value("byteOffset", size_t(0)),
                                              view["byteLength"].get<size_t>(), attributes, indices, vertex_count);
            EXPECT_TRUE(status.ok) << path << ": " << status.message;
            auto place = [&](const unsigned char* data, size_t size, nlohmann::json& accessor) {
                while (extra.size() % 4) extra.push_back(0);
                j["bufferViews"].push_back({{"buffer", j["buffers"].size()}, {"byteOffset", extra.size()}, {"byteLength", size}});
                extra.insert(extra.end(), data, data + size);
                accessor["bufferView"] = j["bufferViews"].size() - 1;
            };
            for (const DracoAttribute& a : attributes) {
                nlohmann::json& accessor = j["accessors"][primitive["attributes"][a.name].get<size_t>()];
                EXPECT_EQ(accessor["count"].get<size_t>(), vertex_count) << a.name;
                place(a.data.data(), a.data.size(), accessor);
            }
            nlohmann::json& index_accessor = j["accessors"][primitive["indices"].get<size_t>()];
            EXPECT_EQ(index_accessor["count"].get<size_t>(), indices.size());
            std::vector<unsigned char> index_bytes;
            const int index_type = index_accessor["componentType"].get<int>();
            for (uint32_t index : indices) {
                const size_t size = index_type == TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT ? 4
                                    : index_type == TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT ? 2 : 1;
                for (size_t b = 0; b < size; ++b) index_bytes.push_back(uint8_t(index >> (8 * b)));
            }
            place(index_bytes.data(), index_bytes.size(), index_accessor);
            eraseExtension(primitive, "KHR_draco_mesh_compression");
        }
    file.buffers.push_back(extra);
    // One buffer: every view moves by its buffer's offset in the concatenation.
    std::vector<size_t> base;
    std::vector<unsigned char> all;
    for (const std::vector<unsigned char>& buffer : file.buffers) {
        while (all.size() % 16) all.push_back(0);
        base.push_back(all.size());
        all.insert(all.end(), buffer.begin(), buffer.end());
    }
    while (all.size() % 4) all.push_back(0);
    for (nlohmann::json& view : j["bufferViews"]) {
        view["byteOffset"] = view.value("byteOffset", size_t(0)) + base.at(view["buffer"].get<size_t>());
        view["buffer"] = 0;
    }
    j["buffers"] = nlohmann::json::array({{{"byteLength", all.size()}}});
    for (const char* list : {"extensionsUsed", "extensionsRequired"}) {
        if (!j.contains(list)) continue;
        nlohmann::json kept = nlohmann::json::array();
        for (const auto& name : j[list])
            if (name != "EXT_meshopt_compression" && name != "KHR_draco_mesh_compression") kept.push_back(name);
        if (kept.empty()) j.erase(list);
        else j[list] = kept;
    }
    std::string json_text = j.dump();
    while (json_text.size() % 4) json_text += ' ';
    const uint32_t json_length = uint32_t(json_text.size()), bin_length = uint32_t(all.size());
    const uint32_t total = 12 + 8 + json_length + 8 + bin_length, version = 2;
    const std::string out_path = path + ".plain.glb";
    std::ofstream out(out_path, std::ios::binary);
    out.write("glTF", 4);
    out.write(reinterpret_cast<const char*>(&version), 4);
    out.write(reinterpret_cast<const char*>(&total), 4);
    out.write(reinterpret_cast<const char*>(&json_length), 4);
    out.write("JSON", 4);
    out << json_text;
    out.write(reinterpret_cast<const char*>(&bin_length), 4);
    out.write("BIN\0", 4);
    out.write(reinterpret_cast<const char*>(all.data()), std::streamsize(all.size()));
    return out_path;
}

}  // namespace hyperskin::test
