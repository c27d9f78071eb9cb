// hyperskin: reading glTF input into a Document: file bytes, GLB container, JSON checks, tinygltf (gltf/ and
// import/ only). API and license in hyperskin.h.
#pragma once

#include "gltf/decompress.h"
#include "gltf/document.h"

#include <cstdint>
#include <string>
#include <vector>

namespace hyperskin {

// Where the bytes of a glTF input come from.
struct GltfSource {
    std::string file;         // its name in messages: "face.glb" in "face.glb: accessor 3: ..."
    std::string path;         // the input file (Document::path); for bytes in memory, their name
    bool has_folder = true;   // false: bytes in memory, which have no folder to read external files from
};

// Reads the file at `path` whole, refusing a folder, a missing file, one over max_bytes (or 4 GiB, GLB's
// limit), and, from its first 64 bytes and before reading the rest, one that is neither GLB nor JSON or a GLB
// header that disagrees with the file size. Messages start with `file`: "face.glb: cannot open: no such file".
Status readFileBytes(const std::string& path, const std::string& file, int64_t max_bytes,
                     std::vector<unsigned char>& out);

// The size limit of readFileBytes for bytes already in memory: "NAME: 5000 bytes, more than the limit of ...".
Status checkInputSize(const std::string& file, uint64_t size, int64_t max_bytes);

// Parses GLB or glTF JSON `bytes` into doc.model (images kept encoded), after checking the container, the
// JSON's nesting, integers and required properties, extensionsRequired, and every buffer and image URI: a
// data: URI, or with source.has_folder a file inside the input's folder (external files are read through
// callbacks that refuse any path outside it; their sizes are added to external_bytes). Without a folder any
// other URI is refused. Compressed views and primitives are prepared (`compressed`) for decodeCompressed.
// No validation of the model itself (gltf/validate.h does that). Missing images add warnings.
Status loadModel(const std::vector<unsigned char>& bytes, const GltfSource& source, Document& doc,
                 int64_t& external_bytes, CompressedInput& compressed, std::vector<std::string>* warnings);

}  // namespace hyperskin
