// hyperskin: names of glTF objects as messages show them. API and license in hyperskin.h.
#pragma once

#include <tiny_gltf.h>

#include <cstdint>
#include <string>

namespace hyperskin {

// A name from the input in quotes, clipped (clippedName): 'Face'.
std::string quote(const std::string& name);

// An object by kind, name and index: "mesh 'Face'", "mesh 3" (no name), or "mesh 'Face...' (3)" when the name
// is clipped, so that two long names that start alike stay apart.
std::string quoted(const char* kind, const std::string& name, int index);

// quoted() of model objects by index (which must exist): "node 'Head'", "mesh 'Face'", "animation 'Talk'",
// "mesh 'Face' primitive 1", and an instance of a primitive: "node 'Head' mesh 'Face' primitive 1".
std::string nodeName(const tinygltf::Model& model, int node);
std::string meshName(const tinygltf::Model& model, int mesh);
std::string animationName(const tinygltf::Model& model, int animation);
std::string primitiveName(const tinygltf::Model& model, int mesh, int primitive);
std::string instanceLabel(const tinygltf::Model& model, int node, int mesh, int primitive);

// The file name of a path for messages ("face.glb"; a path ending in '/' gives its folder's name).
std::string baseName(const std::string& path);

// A byte count in MiB with 3 significant digits: "1.5 MiB".
std::string formatBytes(int64_t bytes);

}  // namespace hyperskin
