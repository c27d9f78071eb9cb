// hyperskin: validation of a parsed glTF model, once at the boundary, so that readers trust the data (gltf/ and
// import/ only). API and license in hyperskin.h.
#pragma once

#include <hyperskin/hyperskin.h>

#include <tiny_gltf.h>

#include <cstddef>
#include <cstdint>
#include <initializer_list>
#include <map>
#include <string>
#include <vector>

namespace hyperskin {

// Component types by their glTF names, for the layouts that expectAccessor allows.
constexpr int kByte = TINYGLTF_COMPONENT_TYPE_BYTE;
constexpr int kUByte = TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE;
constexpr int kShort = TINYGLTF_COMPONENT_TYPE_SHORT;
constexpr int kUShort = TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT;
constexpr int kUInt = TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT;
constexpr int kFloat = TINYGLTF_COMPONENT_TYPE_FLOAT;

// The model under validation with its name for messages and the memory limit; every check below names the
// object and the expectation: "face.glb: mesh 'Face' primitive 0: morph target 3 has 1198 positions, expected 1204".
class Validator {
public:
    Validator(const std::string& file, const tinygltf::Model& model, int64_t max_bytes)
        : file_(file), m_(model), max_bytes_(max_bytes) {}

    // "FILE: object: expectation".
    Status error(const std::string& object, const std::string& expectation) const {
        return Status::error(file_ + ": " + object + ": " + expectation);
    }

    // A component type an accessor may have, normalized as allowed: 0 = must not be normalized, 1 = must be
    // normalized, 2 = either; floats are never normalized.
    struct Component {
        int type;
        int normalized;
    };
    // The accessor `index` exists and has one of `types` (TINYGLTF_TYPE_*) and one of `components`.
    // Errors: "FILE: OBJECT: WHAT accessor 4 is VEC3 float, expected VEC4 of float, unsigned byte normalized".
    Status expectAccessor(int index, const std::string& object, const std::string& what,
                          std::initializer_list<int> types, std::initializer_list<Component> components) const;

    const std::string& file() const { return file_; }
    const tinygltf::Model& model() const { return m_; }
    int64_t maxBytes() const { return max_bytes_; }

private:
    std::string file_;
    const tinygltf::Model& m_;
    int64_t max_bytes_;
};

// The data layer: every buffer view lies inside its buffer (byteStride 4..252), every accessor inside its
// buffer view, of a glTF component type and type, within the memory limit, its sparse indices and values
// inside their views and the indices strictly increasing and below its count; image buffer views exist.
// Everything that decodes accessors (gltf/accessors.h) relies on it.
Status validateData(const Validator& val);

// min/max of the accessors that read decoded data (after validateData): the file's bounds describe the
// uncompressed original, the decoded (quantized) values may lie outside them, and export carries the accessors
// over. Raw component values (normalized integers unconverted), as glTF states them; only bounds the file gives
// are rewritten. decoded: per buffer view, 1 where it holds decoded data (DecodedViews::decoded).
void refreshDecodedBounds(tinygltf::Model& m, const std::vector<char>& decoded);

// Images in buffer views keep their encoded bytes in Image::image (after validateData: the ranges are valid),
// so that export passes them through unchanged.
void keepImageBytes(tinygltf::Model& m);

// Meshes: primitives agree on the morph target count, mode 0..6, material index, attribute sets numbered from 0
// without gaps, every attribute and morph target of an allowed layout with one element per vertex, indices
// unsigned and not normalized, JOINTS_n with WEIGHTS_n, finite default weights, one per target.
Status validateMeshes(const Validator& val, const tinygltf::Model& m);

// Node graph: indices, one parent per node, no cycles, transform property sizes, finite TRS-decomposable
// transforms, unit rotations, morph weights per target; scenes list root nodes, each once. Out: parent per
// node (-1: a root) and an order in which every parent comes before its children.
Status validateNodes(const Validator& val, const tinygltf::Model& m, std::vector<int>& parent,
                     std::vector<int>& order);

// Skins: joint and skeleton nodes exist; inverse bind matrices MAT4 float, one per joint, affine.
Status validateSkins(const Validator& val, const tinygltf::Model& m);

// Indices of the objects export carries over unchanged (materials, textures, cameras, the default scene, indices
// inside their extensions) and material factors within 0..1; meshes, nodes, skins and animations are checked
// where they are read.
Status validateReferences(const Validator& val, const tinygltf::Model& m);

// Export carries every accessor it does not replace over as it is (those of static meshes, texture coordinates,
// other animations): glTF forbids NaN and infinity in any float accessor, wants min/max to be the data's
// bounds, each vertex normal of unit length (the Khronos validator's tolerance: 0.00674) and TANGENT w of 1 or
// -1, and a material's textures read texture coordinates the primitive has. Checked last, so that the data
// hyperskin reads itself gets its more specific message first.
Status validateCarriedValues(const Validator& val, const tinygltf::Model& m);

// The accessor of attribute `name` (-1: none).
int attribute(const std::map<std::string, int>& attributes, const std::string& name);

// Morph targets of a mesh (those of its primitive 0; validateMeshes checks that all agree); 0 for mesh -1.
size_t meshTargetCount(const tinygltf::Model& m, int mesh);

// Whether every value is finite; if not and `where` is given, the index of the first that is not.
bool allFinite(const std::vector<float>& v, size_t* where);
bool allFinite(const std::vector<double>& v);

}  // namespace hyperskin
