// hyperskin: the compression codecs of glTF buffers (EXT_meshopt_compression, KHR_draco_mesh_compression) as plain
// bytes in and out; gltf/ and export/ place them in the file. API and license in hyperskin.h.
#pragma once

#include "util/util.h"

#include <tiny_gltf.h>

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace hyperskin {

// ---------------------------------------------------------------------------------------------
// Compression streams (meshopt_codec.cpp, draco_codec.cpp): plain bytes in and out; export/compression.cpp
// places them in the file. Without HYPERSKIN_WITH_MESHOPT / HYPERSKIN_WITH_DRACO the *Available()
// functions return false and encoding/decoding fails.
// ---------------------------------------------------------------------------------------------

// EXT_meshopt_compression modes and filters (bufferView extension "mode" / "filter").
enum class MeshoptMode { attributes, triangles, indices };
enum class MeshoptFilter { none, octahedral, quaternion, exponential };
const char* meshoptModeName(MeshoptMode mode);        // "ATTRIBUTES", ...
const char* meshoptFilterName(MeshoptFilter filter);  // "NONE", ...
bool meshoptAvailable();
// The extension's layout rules: ATTRIBUTES stride a multiple of 4 up to 256 (OCTAHEDRAL 4 or 8,
// QUATERNION 8); TRIANGLES/INDICES stride 2 or 4, no filter, TRIANGLES count a multiple of 3.
bool meshoptLayoutAllowed(size_t count, size_t stride, MeshoptMode mode, MeshoptFilter filter);
// Encodes `count` elements of `stride` bytes (indices of 2 or 4 bytes for TRIANGLES/INDICES). False when
// the layout is not allowed or meshoptimizer is not built in.
bool meshoptEncode(const unsigned char* data, size_t count, size_t stride, MeshoptMode mode,
                   std::vector<unsigned char>& out);
// Filter encoders: the bytes to pass to meshoptEncode (ATTRIBUTES). QUATERNION: unit quaternions (x y z w)
// -> 8 bytes each, decoding to normalized SHORT x y z w; `bits` 4..16. EXPONENTIAL: vectors of
// `components` floats -> 4 bytes per float (one exponent per vector), `bits` mantissa bits 1..23 (24 is the
// extension's most, but meshoptimizer 0.18 flips the sign of a value that rounds up to a power of two there).
std::vector<unsigned char> meshoptQuaternionFilter(const std::vector<float>& xyzw, int bits);
std::vector<unsigned char> meshoptExponentialFilter(const std::vector<float>& values, size_t components, int bits);
// Unit quaternions (x y z w) moved onto the grid of `step` (a power of two, at most 2^-2), each to a grid
// point near it whose length is nearly 1: among those within 3 steps of it in the three smaller components,
// the largest one completing the length from below or above, the least rotation error plus 100 times the
// engines' disagreement (a key of length l: |1 - l^2| |R - I| per unit distance from the pivot). At 2^-22
// over 4000 rotations (test MeshoptRotationsOnAUnitGrid): disagreement mean 3.6e-9, max 1.4e-7; rotation
// error max 3.1e-6. Signs are kept. The values then pass meshoptFixedPointFilter(values, step) exactly.
std::vector<float> unitQuaternionsOnGrid(const std::vector<float>& xyzw, double step);
// EXPONENTIAL layout with one exponent for all `values`: fixed point with the step 2^e, the largest power
// of two up to `step` that still gives every value a 24-bit mantissa (else as coarse as that needs). Keys
// then differ by small integers, which the codec stores in fewer bytes than floats.
std::vector<unsigned char> meshoptFixedPointFilter(const std::vector<float>& values, double step);
// Decodes a compressed view into count * stride bytes and applies the filter. False on corrupt data.
bool meshoptDecode(const unsigned char* data, size_t size, size_t count, size_t stride, MeshoptMode mode,
                   MeshoptFilter filter, std::vector<unsigned char>& out);
// Reorders a triangle list for vertex-cache locality (vertex indices unchanged), which the TRIANGLES
// codec compresses best. strip: meshopt's strip-like order, a slightly lower cache hit rate but, with the
// vertices then put in fetch order (meshoptVertexFetchOrder), smaller streams: consecutive triangles share
// vertices that were just used, which the codec encodes in fewest bits (with the input's vertex order it is not
// better). No-op without meshoptimizer.
void meshoptOptimizeTriangles(std::vector<uint32_t>& indices, size_t vertex_count, bool strip);
// Vertex order for fetch locality (first use by the triangles, as meshopt_optimizeVertexFetch), which
// the TRIANGLES codec and the attribute deltas compress best: order[n] = the old index of new vertex n.
// Vertices no triangle uses follow in their old order. Identity without meshoptimizer.
std::vector<uint32_t> meshoptVertexFetchOrder(const std::vector<uint32_t>& indices, size_t vertex_count);

// One attribute of a KHR_draco_mesh_compression block, vertex i at data[i * element size].
struct DracoAttribute {
    std::string name;               // glTF attribute name: POSITION, NORMAL, TEXCOORD_0, JOINTS_0, ...
    int component_type = TINYGLTF_COMPONENT_TYPE_FLOAT;  // glTF component type (no UNSIGNED_INT for floats)
    int components = 3;             // 1 .. 4
    bool normalized = false;
    std::vector<unsigned char> data;  // vertex_count x components values of component_type
    int quantization_bits = 0;      // FLOAT only: Draco quantization bits (0 = stored losslessly)
    int unique_id = -1;             // dracoEncode sets it; dracoDecode reads it
};
bool dracoAvailable();
// Encodes a triangle list and its attributes (vertex order and face order kept: sequential encoding).
// compress_connectivity: delta + entropy coded indices instead of raw ones. Draco 1.5.5 writes blocks it
// cannot decode for some meshes with it and quantized attributes: callers decode the result to check.
Status dracoEncode(std::vector<DracoAttribute>& attributes, const std::vector<uint32_t>& indices, size_t vertex_count,
                   bool compress_connectivity, std::vector<unsigned char>& out);
// Decodes a block: the indices, the vertex count, and for each attribute (by unique_id, converted to its
// component_type and components) the data.
Status dracoDecode(const unsigned char* data, size_t size, std::vector<DracoAttribute>& attributes,
                   std::vector<uint32_t>& indices, size_t& vertex_count);


}  // namespace hyperskin
