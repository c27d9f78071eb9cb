// hyperskin: a tinygltf model as GLB or .gltf bytes, and atomic file writes. API and license in hyperskin.h.
#pragma once

#include "gltf/codecs.h"

#include <hyperskin/hyperskin.h>

#include <tiny_gltf.h>

#include <cstddef>
#include <map>
#include <string>
#include <vector>

namespace hyperskin {

// The EXT_meshopt_compression object of one buffer view: its compressed bytes in buffer 0 and how they decode
// (the view itself names its decoded extent in the fallback buffer).
struct MeshoptView {
    size_t byte_offset = 0, byte_length = 0;  // compressed bytes in buffer 0
    size_t byte_stride = 0, count = 0;        // decoded elements
    MeshoptMode mode = MeshoptMode::attributes;
    MeshoptFilter filter = MeshoptFilter::none;
};

// The compressed buffer views of a model (by view index; empty: none) and the byteLength of its fallback buffer
// (buffer 1, which has no data: a loader without the extension cannot read the file).
struct MeshoptViews {
    std::map<int, MeshoptView> views;
    size_t fallback_bytes = 0;
};

// The model as a file: binary, GLB (BIN chunk = buffer 0); else .gltf JSON (indented by 2) with every buffer as a
// data: URI. Images are written as the model names them (uri or bufferView) and never re-encoded. tinygltf's JSON
// is then corrected where tinygltf 2.7 writes what glTF forbids or loses what it read: null objects, default
// LINEAR interpolations, target.node -1, a perspective zfar of 0, texture samplers' names and extensions, skins'
// extras and extensions; and meshopt's EXT_meshopt_compression objects and fallback buffer are added, which it
// cannot write. Nothing touches the disk. Errors: "serialisation failed", or a GLB that tinygltf wrote malformed.
Status serializeGltf(const tinygltf::Model& model, bool binary, const MeshoptViews& meshopt,
                     std::vector<unsigned char>& bytes);

// Writes bytes to path through a temporary file in its folder (.hyperskin-XXXXXX.tmp: the same file system, so the
// rename is atomic; a short name, so an output name near the 255-byte limit still gets one; created anew, never an
// existing file), flushed to the disk and renamed over path on success: a failure leaves no partial file and an
// existing one unchanged. Errors: "PATH: could not write: REASON".
Status writeFileAtomically(const std::string& path, const std::vector<unsigned char>& bytes);

// Whether a file can be created in `folder` ("" = the current directory), tried by creating and removing a
// temporary file there as writeFileAtomically would: a folder that is missing, read-only, or that takes no files
// (/proc) fails before any work rather than at the end. Errors: "folder 'F' does not exist", "folder 'F' takes no
// new files: REASON".
Status checkFolderWritable(const std::string& folder);

}  // namespace hyperskin
