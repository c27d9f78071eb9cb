// hyperskin: decoding of compressed glTF input for import.cpp (not installed). API and license in hyperskin.h.
// EXT_meshopt_compression / KHR_meshopt_compression buffer views and KHR_draco_mesh_compression primitives
// become plain buffer data before the importer validates and reads accessors.
#pragma once

#include "gltf/codecs.h"
#include "gltf/document.h"
#include "util/util.h"

#include <hyperskin/stages.h>

#include <nlohmann/json.hpp>

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

namespace hyperskin {

// Bytes of one component of a glTF core component type (BYTE .. FLOAT); 0 for any other value.
int componentSize(int component_type);

// True for the three compression extensions handled here.
bool isCompressionExtension(const std::string& name);

// Whether this build decodes `name` (meshoptimizer and Draco are optional dependencies); if not,
// `why` says which build option was off.
bool canDecodeExtension(const std::string& name, std::string& why);

// A meshopt fallback buffer without a uri: tinygltf cannot load a buffer that has neither a uri nor
// the GLB binary chunk, so prepareCompressed gives it a 4-byte data: URI in the JSON, and
// decodeCompressed empties it again after loading.
struct FallbackBuffer {
    int index = -1;
    uint64_t byte_length = 0;  // its declared byteLength
};

// A meshopt-compressed buffer view as its extension object says (integers at full precision: tinygltf
// keeps extension numbers as int).
struct StoredMeshoptView {
    int view = -1;
    std::string extension;  // EXT_meshopt_compression or KHR_meshopt_compression
    uint64_t buffer = 0, byte_offset = 0, byte_length = 0, byte_stride = 0, count = 0;
    std::string mode, filter = "NONE";
};

// A Draco-compressed primitive.
struct DracoPrimitive {
    int mesh = -1, primitive = -1;
    uint64_t buffer_view = 0;
    std::vector<std::pair<std::string, uint64_t>> attributes;  // glTF attribute name -> Draco unique id
    int64_t indices = -1;  // the primitive's indices accessor: tinygltf refuses one without a buffer view,
                           // so it is taken out of the JSON and put back by decodeCompressed
};

struct CompressedInput {
    bool json_changed = false;  // stubbed fallback buffers or Draco indices taken out: re-serialize
    std::vector<FallbackBuffer> fallbacks;
    std::vector<StoredMeshoptView> views;
    std::vector<DracoPrimitive> primitives;
};

// Before tinygltf parses `root`: reads the extension objects of the extensions this build decodes
// (types checked here, values in decodeCompressed) and stubs every buffer without a uri that is
// tagged as a meshopt fallback ("fallback": true) or that only meshopt-compressed buffer views
// reference (in a GLB, an untagged buffer 0 is the binary chunk), and takes the indices out of Draco
// primitives. `root` changes only where out.json_changed says so.
// Errors: "FILE: buffer view 3: EXT_meshopt_compression has no count".
Status prepareCompressed(const std::string& file, nlohmann::json& root, bool glb, CompressedInput& out);

// Per buffer view of the decoded model: what decodeCompressed did to it.
struct DecodedViews {
    std::vector<double> storage_ratio;  // stored (compressed) bytes / decoded bytes; 1 where not compressed.
                                        // For the morph-target byte count, which should be what the input stores.
    std::vector<char> decoded;          // 1: holds decoded data (meshopt or Draco), whose values may differ from
                                        // the uncompressed original that accessor min/max describe
};

// After tinygltf parsed the model, before any validation: decodes every meshopt-compressed buffer view
// and every Draco-compressed primitive into one new buffer appended to model.buffers, points the views
// (meshopt) and the primitives' accessors (Draco) at the plain data, and removes the extensions from the
// views, primitives, buffers and extensionsUsed/extensionsRequired, so that the model reads (and is
// exported) as an uncompressed one. Validates the extension objects, the byte ranges they name, the
// declared sizes against max_bytes before allocating, and the decoders' results.
// Errors: "FILE: buffer view 3: EXT_meshopt_compression ..." / "FILE: mesh 'M' primitive 0:
// KHR_draco_mesh_compression ...".
Status decodeCompressed(const std::string& file, int64_t max_bytes, const CompressedInput& in, tinygltf::Model& model,
                        DecodedViews& views, std::vector<std::string>* warnings);

}  // namespace hyperskin
