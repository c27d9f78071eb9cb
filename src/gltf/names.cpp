// hyperskin: names of glTF objects as messages show them. API and license in hyperskin.h.
#include "gltf/names.h"

#include "util/util.h"

#include <filesystem>
#include <sstream>

namespace hyperskin {

std::string quote(const std::string& name) { return "'" + clippedName(name) + "'"; }

std::string quoted(const char* kind, const std::string& name, int index) {
    if (name.empty()) return std::string(kind) + " " + std::to_string(index);
    const std::string shown = clippedName(name);
    return std::string(kind) + " '" + shown + "'" + (shown.size() < name.size() ? " (" + std::to_string(index) + ")" : "");
}

std::string nodeName(const tinygltf::Model& m, int n) { return quoted("node", m.nodes[size_t(n)].name, n); }
std::string meshName(const tinygltf::Model& m, int n) { return quoted("mesh", m.meshes[size_t(n)].name, n); }
std::string animationName(const tinygltf::Model& m, int a) {
    return quoted("animation", m.animations[size_t(a)].name, a);
}

std::string primitiveName(const tinygltf::Model& m, int mesh, int primitive) {
    return meshName(m, mesh) + " primitive " + std::to_string(primitive);
}

std::string instanceLabel(const tinygltf::Model& m, int node, int mesh, int primitive) {
    return nodeName(m, node) + " " + primitiveName(m, mesh, primitive);
}

std::string baseName(const std::string& path) {
    namespace fs = std::filesystem;
    std::string name = fs::path(path).filename().string();
    if (name.empty()) name = fs::path(path).parent_path().filename().string();
    return name.empty() ? path : name;
}

std::string formatBytes(int64_t bytes) {
    std::ostringstream s;
    s.precision(3);
    s << double(bytes) / double(1 << 20) << " MiB";
    return s.str();
}

}  // namespace hyperskin
