// hyperskin: checks of a glTF file's JSON before tinygltf reads it (gltf/ only). API and license in hyperskin.h.
#pragma once

#include <hyperskin/hyperskin.h>

#include <nlohmann/json.hpp>
#include <tiny_gltf.h>

#include <string>
#include <utility>
#include <vector>

namespace hyperskin {

// tinygltf and nlohmann parse and copy JSON recursively: deep nesting overflows the stack (and deep extras take
// minutes and gigabytes to carry over). Refuses `text` nested deeper than 256 arrays and objects (strings
// skipped) before any parser sees it. Errors: "FILE: JSON nests deeper than 256 arrays and objects (at byte 9)".
Status checkJsonDepth(const std::string& file, const std::string& text);

// tinygltf reads indices and enums as int (2^40 becomes 0) and takes a negative or fractional byte offset,
// stride, length or count, or an index of the wrong JSON type, as absent. Checks them in the JSON first, by
// property name (extras and extensions are not glTF's and are left to their readers).
// Errors: "FILE: meshes[0].primitives[0].indices is -1, expected an index 0..2147483647".
Status checkJsonIntegers(const std::string& file, const nlohmann::json& root);

// tinygltf takes a required property that is missing or of the wrong JSON type as absent or empty: a skin
// without joints fails with no message, an odd byteStride with tinygltf's own text, and an animation without
// channels, a channel without a target or a mesh without primitives load and are written back invalid. Checks,
// in the JSON, the properties glTF requires of the objects hyperskin reads or carries over, and the numbers of
// a camera (which export writes back). Errors: "FILE: skins[0].joints is missing (glTF requires it)".
Status checkJsonShape(const std::string& file, const nlohmann::json& root);

// Every name in extensionsRequired is a compression extension this build decodes (gltf/decompress.h) or one
// that hyperskin reads or carries over correctly (knownExtension).
Status checkRequiredExtensions(const std::string& file, const nlohmann::json& root);

// Animation channels whose target names no node but has extensions (KHR_animation_pointer: the pointer says
// what it animates). tinygltf (2.x) requires target.node and leaves such a channel out; per animation, the
// channel's index among the channels the model holds and the channel as tinygltf would have read it, so that
// restoreExtensionChannels can put it back (export carries it over). A channel with neither node nor
// extensions animates nothing and stays out.
using ExtensionChannels = std::vector<std::vector<std::pair<size_t, tinygltf::AnimationChannel>>>;
ExtensionChannels extensionChannels(const nlohmann::json& root);

// Puts the channels of extensionChannels back where the file has them (tinygltf kept the others in file order).
void restoreExtensionChannels(ExtensionChannels& found, tinygltf::Model& model);

}  // namespace hyperskin
