// hyperskin: Draco blocks and meshopt modes and filters per buffer view. API and license in hyperskin.h.
#include "export/export_internal.h"

#include "gltf/accessor_view.h"
#include "gltf/accessors.h"
#include "gltf/codecs.h"

#include <algorithm>
#include <cmath>
#include <cstring>

namespace hyperskin {
namespace {

// EXT_meshopt_compression filters of the joint channels: rotations in fixed point through the EXPONENTIAL
// layout, on the grid of 2^-22 at unit length to about 1e-7 (unitQuaternionsOnGrid: engines that compose a
// key as stored and engines that normalise it agree to float precision), or with ExportSettings::
// short_rotations QUATERNION keys of 16-bit components (the filter's maximum: about 2e-5 rad, half the
// bytes); EXPONENTIAL scales with a 16-bit mantissa shared by x y z (relative error 2^-16 of the largest; with
// ExportSettings::precise_scales 16 bits more the bits between the largest and the smallest component, 2^-16 of
// each, at most 23 bits (meshoptimizer's encoder overflows at 24), so 2^-22 of the largest beyond that: an affine
// bone that nearly collapses has one component far below the others, which an error of 2^-16 of the largest
// would move by more than the key corrections allow); translations in fixed point through the EXPONENTIAL layout
// with a step of at most 2^-22 of the smallest solved rest diagonal D (error <= 1.2e-7 D, float32's own rounding
// of a coordinate near D; a 24-bit mantissa where the translations are too large for that step). Key times and
// everything else are stored exactly.
constexpr double kRotationStep = 1.0 / (1 << 22);
constexpr int kQuaternionBits = 16;
constexpr int kScaleMantissaBits = 16;
constexpr double kTranslationStep = 1.0 / (1 << 22);  // times D

// The shared mantissa bits for the scale keys xyz (x y z per key): kScaleMantissaBits more the bits between the
// largest and the smallest component of a key, at most 23 (meshoptExponentialFilter's most).
int scaleMantissaBits(const std::vector<float>& xyz) {
    double spread = 1;
    for (size_t n = 0; n + 2 < xyz.size(); n += 3) {
        const float* s = &xyz[n];
        const double largest = std::max({std::abs(s[0]), std::abs(s[1]), std::abs(s[2])});
        const double smallest = std::min({std::abs(s[0]), std::abs(s[1]), std::abs(s[2])});
        if (largest > 0) spread = smallest > 0 ? std::max(spread, largest / smallest) : 1e30;
    }
    return int(std::min(23.0, kScaleMantissaBits + std::ceil(std::log2(spread))));
}

// KHR_draco_mesh_compression quantization of float attributes (integer attributes, JOINTS/WEIGHTS
// among them, are stored exactly): positions ExportSettings::position_bits over the largest bounding-box
// side, normals 12, texture coordinates 14, colours 10; other float attributes exactly.
constexpr int kDracoNormalBits = 12;
constexpr int kDracoTexcoordBits = 14;
constexpr int kDracoColorBits = 10;

// Draco quantization bits of a float attribute (0 = exact).
int dracoBits(const std::string& name, int position_bits) {
    if (name == "POSITION") return position_bits;
    if (name == "NORMAL") return kDracoNormalBits;
    if (name.rfind("TEXCOORD_", 0) == 0) return kDracoTexcoordBits;
    if (name.rfind("COLOR_", 0) == 0) return kDracoColorBits;
    return 0;
}

// ---------------------------------------------------------------------------------------------
// Draco
// ---------------------------------------------------------------------------------------------

// The triangle list of a primitive with V vertices (its indices, or 0 .. V - 1 without them); empty, with a warning,
// where it has none.
Status dracoIndices(const tinygltf::Model& model, const tinygltf::Primitive& primitive, size_t V,
                    const std::string& what, std::vector<uint32_t>& indices, std::vector<std::string>* warnings) {
    if (primitive.indices >= 0) {
        std::vector<double> values;
        int components = 0;
        std::string error;
        if (!readAccessor(model, primitive.indices, values, components, error))
            return Status::error(what + ": indices " + error);
        indices.assign(values.begin(), values.end());
    } else if (V % 3 == 0) {
        indices.resize(V);
        for (size_t i = 0; i < V; ++i) indices[i] = uint32_t(i);
    }
    if (indices.empty() || indices.size() % 3 != 0) {
        warn(warnings, what + ": no triangles; written without Draco compression");
        indices.clear();
    }
    return Status{};
}

// The primitive's attributes as Draco attributes (by name: deterministic ids); empty, with a warning, where one
// cannot be stored in Draco.
Status dracoAttributes(const tinygltf::Model& model, const tinygltf::Primitive& primitive, size_t V, int position_bits,
                       const std::string& what, std::vector<DracoAttribute>& attributes,
                       std::vector<std::string>* warnings) {
    for (const auto& [name, index] : primitive.attributes) {
        const tinygltf::Accessor& accessor = model.accessors[size_t(index)];
        DracoAttribute a;
        a.name = name;
        a.component_type = accessor.componentType;
        a.components = componentCount(accessor.type);
        a.normalized = accessor.normalized;
        if (a.components < 1 || a.components > 4 || accessor.count != V) {
            warn(warnings,
                 what + ": attribute " + name + " cannot be stored in Draco; the primitive is written uncompressed");
            attributes.clear();
            return Status{};
        }
        std::string error;
        if (!readRawElements(model, index, a.data, error)) return Status::error(what + ": " + name + " " + error);
        if (a.component_type == kFloat) a.quantization_bits = dracoBits(name, position_bits);
        attributes.push_back(std::move(a));
    }
    return Status{};
}

// A Draco block of the attributes and triangles that decodes as written (block; decoded: the attributes as decoded),
// and the same encoding without JOINTS/WEIGHTS (geometry_block), for the skin's share. Compressed connectivity
// first; where Draco cannot decode what it wrote (a Draco 1.5.5 defect with compressed connectivity and quantized
// attributes on some meshes), raw indices.
Status encodeDraco(const std::vector<DracoAttribute>& attributes, const std::vector<uint32_t>& indices, size_t V,
                   const std::string& what, std::vector<unsigned char>& block,
                   std::vector<unsigned char>& geometry_block, std::vector<DracoAttribute>& decoded) {
    std::vector<DracoAttribute> encoded = attributes;  // dracoEncode sets the unique ids
    Status status;
    for (bool compress_connectivity : {true, false}) {
        status = dracoEncode(encoded, indices, V, compress_connectivity, block);
        if (!status.ok) return Status::error(what + ": " + status.message);
        // Decode what is written: the accessors must describe the decoded data (count, min/max), and
        // vertex i must still be vertex i (the report compares vertex by vertex).
        decoded = encoded;
        for (DracoAttribute& a : decoded) a.data.clear();
        std::vector<uint32_t> decoded_indices;
        size_t decoded_count = 0;
        status = dracoDecode(block.data(), block.size(), decoded, decoded_indices, decoded_count);
        if (status.ok && (decoded_count != V || decoded_indices != indices))
            status = Status::error("Draco changed the vertex or triangle order (" + std::to_string(decoded_count) +
                                   " vertices, expected " + std::to_string(V) + ")");
        for (size_t a = 0; a < encoded.size() && status.ok; ++a)
            if (encoded[a].quantization_bits == 0 && decoded[a].data != encoded[a].data)
                status = Status::error("Draco did not keep " + encoded[a].name + " exactly");
        if (!status.ok) continue;
        // The skin's share of the block: what JOINTS/WEIGHTS add to the same encoding without them.
        std::vector<DracoAttribute> geometry_only;
        for (const DracoAttribute& a : encoded)
            if (!isJointsOrWeights(a.name)) geometry_only.push_back(a);
        status = dracoEncode(geometry_only, indices, V, compress_connectivity, geometry_block);
        if (!status.ok) return Status::error(what + ": " + status.message);
        break;
    }
    if (!status.ok) return Status::error(what + ": the Draco block does not decode as written: " + status.message);
    return Status{};
}

// The primitive's data replaced by the block: accessors without views that describe the decoded data (min/max of
// it), the indices' type kept, and the extension naming the block's view and the attributes' ids.
void replaceByBlock(tinygltf::Model& model, int buffer, tinygltf::Primitive& primitive,
                    const std::vector<DracoAttribute>& decoded, size_t index_count, size_t V,
                    const std::vector<unsigned char>& block, AccessorRoles& roles) {
    const int view = appendView(model, buffer, block.data(), block.size(), 0);
    tinygltf::Value::Object ids;
    for (const DracoAttribute& d : decoded) {
        const int old_index = primitive.attributes.at(d.name);
        tinygltf::Accessor accessor = model.accessors[size_t(old_index)];
        accessor.bufferView = -1;
        accessor.byteOffset = 0;
        accessor.sparse = tinygltf::Accessor().sparse;
        if (!accessor.minValues.empty() || d.name == "POSITION") {
            const size_t component = size_t(componentSize(d.component_type));
            accessor.minValues.assign(size_t(d.components), std::numeric_limits<double>::infinity());
            accessor.maxValues.assign(size_t(d.components), -std::numeric_limits<double>::infinity());
            for (size_t e = 0; e < V * size_t(d.components); ++e) {
                const double v = readComponent(&d.data[e * component], d.component_type, false);
                const size_t c = e % size_t(d.components);
                accessor.minValues[c] = std::min(accessor.minValues[c], v);
                accessor.maxValues[c] = std::max(accessor.maxValues[c], v);
            }
        }
        model.accessors.push_back(accessor);
        const int new_index = int(model.accessors.size()) - 1;
        roles.skin.erase(old_index);
        primitive.attributes[d.name] = new_index;
        roles.draco.insert(new_index);
        ids[d.name] = tinygltf::Value(d.unique_id);
    }
    tinygltf::Accessor index_accessor;
    const int old_type = primitive.indices >= 0 ? model.accessors[size_t(primitive.indices)].componentType : -1;
    index_accessor.componentType = old_type == kUByte || old_type == kUShort || old_type == kUInt ? old_type
                                   : V <= 65535                                                    ? kUShort
                                                                                                   : kUInt;
    index_accessor.type = TINYGLTF_TYPE_SCALAR;
    index_accessor.count = index_count;
    model.accessors.push_back(index_accessor);
    primitive.indices = int(model.accessors.size()) - 1;
    roles.draco.insert(primitive.indices);
    primitive.mode = TINYGLTF_MODE_TRIANGLES;

    tinygltf::Value::Object extension;
    extension["bufferView"] = tinygltf::Value(view);
    extension["attributes"] = tinygltf::Value(std::move(ids));
    primitive.extensions["KHR_draco_mesh_compression"] = tinygltf::Value(std::move(extension));
}

// ---------------------------------------------------------------------------------------------
// meshopt
// ---------------------------------------------------------------------------------------------

// How each accessor is used: the mode follows from it (vertex data and animation: ATTRIBUTES; indices: TRIANGLES
// for triangle lists, else INDICES), and which views hold what.
struct ViewUses {
    std::set<int> attributes, others;     // vertex attributes; inverse binds and animation
    std::map<int, bool> index_triangles;  // index accessor -> every primitive using it is a triangle list
    std::map<int, std::vector<int>> users;  // view -> accessors reading it
    // Views of sparse indices and values (rebuildBuffers puts them in views of their own, one per kind): compressed
    // as plain ATTRIBUTES streams, indices 4 bytes a row, values 12 (two SHORT VEC3, four BYTE VEC3), zero-padded to
    // whole rows; the decoded view is then that much longer, which its accessors do not read.
    std::map<int, size_t> sparse_rows;
};

ViewUses viewUses(const tinygltf::Model& model) {
    ViewUses uses;
    for (const tinygltf::Mesh& mesh : model.meshes)
        for (const tinygltf::Primitive& primitive : mesh.primitives) {
            for (const auto& attribute : primitive.attributes) uses.attributes.insert(attribute.second);
            for (const auto& target : primitive.targets)
                for (const auto& attribute : target) uses.attributes.insert(attribute.second);
            if (primitive.indices >= 0) {
                const bool triangles = primitive.mode == TINYGLTF_MODE_TRIANGLES || primitive.mode == -1;
                auto it = uses.index_triangles.find(primitive.indices);
                uses.index_triangles[primitive.indices] = triangles && (it == uses.index_triangles.end() || it->second);
            }
        }
    for (const tinygltf::Node& node : model.nodes) {
        auto it = node.extensions.find("EXT_mesh_gpu_instancing");
        if (it != node.extensions.end() && it->second.Has("attributes"))
            for (const std::string& key : it->second.Get("attributes").Keys())
                uses.attributes.insert(it->second.Get("attributes").Get(key).GetNumberAsInt());
    }
    for (const tinygltf::Skin& skin : model.skins)
        if (skin.inverseBindMatrices >= 0) uses.others.insert(skin.inverseBindMatrices);
    for (const tinygltf::Animation& animation : model.animations)
        for (const tinygltf::AnimationSampler& sampler : animation.samplers) {
            uses.others.insert(sampler.input);
            uses.others.insert(sampler.output);
        }
    for (size_t a = 0; a < model.accessors.size(); ++a)
        if (model.accessors[a].bufferView >= 0) uses.users[model.accessors[a].bufferView].push_back(int(a));
    for (const tinygltf::Accessor& accessor : model.accessors)
        if (accessor.sparse.isSparse) {
            uses.sparse_rows[accessor.sparse.indices.bufferView] = 4;
            uses.sparse_rows[accessor.sparse.values.bufferView] = 12;
        }
    return uses;
}

// Buffer 0 as it is rebuilt: each encoded stream (aligned to 4) and each view left as it is, in view order; the
// compressed views' decoded extents in the fallback buffer (1).
struct PackedBuffers {
    std::vector<unsigned char> packed;
    size_t fallback = 0;
    static size_t align(size_t n) { return (n + 3) / 4 * 4; }
    void storeCompressed(tinygltf::BufferView& view, MeshoptView& mv, const std::vector<unsigned char>& encoded) {
        packed.resize(align(packed.size()), 0);
        mv.byte_offset = packed.size();
        mv.byte_length = encoded.size();
        packed.insert(packed.end(), encoded.begin(), encoded.end());
        fallback = align(fallback);
        view.buffer = 1;
        view.byteOffset = fallback;
        view.byteLength = mv.count * mv.byte_stride;
        fallback += view.byteLength;
    }
    void storePlain(tinygltf::BufferView& view, const unsigned char* p) {
        packed.resize(align(packed.size()), 0);
        const size_t offset = packed.size();
        packed.insert(packed.end(), p, p + view.byteLength);
        view.byteOffset = offset;
    }
};

// What the meshopt filters need beyond the accessors: the settings' filter choices and the translations' step.
struct FilterChoice {
    bool short_rotations = false, precise_scales = false;
    double translation_step = 0;  // not finite: 24-bit mantissas
};

// The stream to encode for the accessors `tiles` (sorted by offset) of one view at p: its stride, mode, filter
// and data (empty: the view is not compressed), and the component type its accessors decode to.
std::vector<unsigned char> viewStream(const tinygltf::Model& model, const std::vector<int>& tiles, const ViewUses& uses,
                                      const AccessorRoles& roles, const FilterChoice& choice,
                                      const tinygltf::BufferView& view, const unsigned char* p, MeshoptView& mv,
                                      int& new_component_type) {
    const int a = tiles.front();
    const tinygltf::Accessor& accessor = model.accessors[size_t(a)];
    const size_t element = size_t(elementSize(accessor));
    // One accessor, or several of one kind that tile the view back to back (the shared joint-channel views): the
    // view is then compressed as one stream of `count` elements.
    size_t count = 0;
    bool tiled = true;
    auto used = [&](int t) { return uses.attributes.count(t) || uses.others.count(t); };
    for (int t : tiles) {
        const tinygltf::Accessor& tile = model.accessors[size_t(t)];
        tiled = tiled && tile.byteOffset == count * element && tile.componentType == accessor.componentType &&
                tile.type == accessor.type && tile.normalized == accessor.normalized && !tile.sparse.isSparse &&
                uses.index_triangles.count(t) == uses.index_triangles.count(a) &&
                roles.channelKind(t) == roles.channelKind(a) && used(t) == used(a);
        count += tile.count;
    }
    mv.count = count;
    new_component_type = accessor.componentType;
    std::vector<unsigned char> data;
    const bool candidate = tiled && (tiles.size() == 1 || count * element == view.byteLength) && count > 0 &&
                           (tiles.size() == 1 || !uses.index_triangles.count(a));
    if (!candidate) return data;
    const bool vec3_float = accessor.componentType == kFloat && accessor.type == TINYGLTF_TYPE_VEC3;
    if (uses.index_triangles.count(a)) {
        mv.byte_stride = element;
        data.assign(p, p + count * element);
        if (element == 1) {  // byte indices widen to the codec's smallest index size
            std::vector<uint16_t> wide(p, p + count);
            data.assign(reinterpret_cast<const unsigned char*>(wide.data()),
                        reinterpret_cast<const unsigned char*>(wide.data()) + 2 * count);
            mv.byte_stride = 2;
            new_component_type = kUShort;
        }
        mv.mode = uses.index_triangles.at(a) && count % 3 == 0 ? MeshoptMode::triangles : MeshoptMode::indices;
    } else if (roles.rotations.count(a) && accessor.componentType == kFloat && accessor.type == TINYGLTF_TYPE_VEC4) {
        std::vector<float> xyzw(count * 4);
        std::memcpy(xyzw.data(), p, xyzw.size() * 4);
        if (choice.short_rotations) {
            data = meshoptQuaternionFilter(xyzw, kQuaternionBits);
            mv.byte_stride = 8;
            mv.filter = MeshoptFilter::quaternion;
            new_component_type = kShort;  // the filter decodes to normalized SHORT x y z w
        } else {
            data = meshoptFixedPointFilter(unitQuaternionsOnGrid(xyzw, kRotationStep), kRotationStep);
            mv.byte_stride = 16;
            mv.filter = MeshoptFilter::exponential;
        }
    } else if ((roles.scales.count(a) || roles.translations.count(a)) && vec3_float) {
        std::vector<float> xyz(count * 3);
        std::memcpy(xyz.data(), p, xyz.size() * 4);
        const int scale_bits = choice.precise_scales ? scaleMantissaBits(xyz) : kScaleMantissaBits;
        data = roles.scales.count(a) ? meshoptExponentialFilter(xyz, 3, scale_bits)
                                     : meshoptFixedPointFilter(xyz, choice.translation_step);
        mv.byte_stride = 12;
        mv.filter = MeshoptFilter::exponential;
    } else if (roles.targets.count(a) && vec3_float) {
        std::vector<float> xyz(count * 3);
        std::memcpy(xyz.data(), p, xyz.size() * 4);
        data = meshoptFixedPointFilter(xyz, roles.target_steps.count(a) ? roles.target_steps.at(a) : 0.0);
        mv.byte_stride = 12;
        mv.filter = MeshoptFilter::exponential;
    } else if (used(a)) {
        mv.byte_stride = view.byteStride ? view.byteStride : element;
        if (view.byteLength >= count * mv.byte_stride) data.assign(p, p + count * mv.byte_stride);
    }
    return data;
}

// Encodes data (count elements of mv's stride and mode) where the codec allows the layout and makes the view smaller
// than it was.
bool encodeSmaller(const std::vector<unsigned char>& data, const MeshoptView& mv, size_t view_bytes,
                   std::vector<unsigned char>& encoded) {
    return !data.empty() && meshoptLayoutAllowed(mv.count, mv.byte_stride, mv.mode, mv.filter) &&
           meshoptEncode(data.data(), mv.count, mv.byte_stride, mv.mode, encoded) && encoded.size() < view_bytes;
}

// View v (at p in the old buffer 0) compressed as its accessors' stream, where that is smaller: its accessors then
// read the decoded layout (offsets in the new stride, the filter's component type).
bool compressAccessorView(tinygltf::Model& model, size_t v, const unsigned char* p, const ViewUses& uses,
                          const AccessorRoles& roles, const FilterChoice& choice, PackedBuffers& buffers,
                          MeshoptViews& meshopt) {
    tinygltf::BufferView& view = model.bufferViews[v];
    std::vector<int> tiles = uses.users.at(int(v));
    std::sort(tiles.begin(), tiles.end(), [&](int x, int y) {
        return model.accessors[size_t(x)].byteOffset < model.accessors[size_t(y)].byteOffset;
    });
    const size_t element = size_t(elementSize(model.accessors[size_t(tiles.front())]));
    MeshoptView mv;
    int new_component_type = 0;
    const std::vector<unsigned char> data =
        viewStream(model, tiles, uses, roles, choice, view, p, mv, new_component_type);
    std::vector<unsigned char> encoded;
    if (!encodeSmaller(data, mv, view.byteLength, encoded)) return false;
    buffers.storeCompressed(view, mv, encoded);
    for (int t : tiles) {
        tinygltf::Accessor& tile = model.accessors[size_t(t)];
        tile.byteOffset = tile.byteOffset / element * mv.byte_stride;
        if (new_component_type != tile.componentType) {
            tile.componentType = new_component_type;
            tile.normalized = new_component_type == kShort;
            if (new_component_type == kShort) tile.minValues.clear(), tile.maxValues.clear();
        }
    }
    meshopt.views[int(v)] = mv;
    return true;
}

// A view of sparse indices or values (rows bytes a row) compressed as plain rows, where that is smaller.
bool compressSparseView(tinygltf::BufferView& view, int v, const unsigned char* p, size_t rows,
                        PackedBuffers& buffers, MeshoptViews& meshopt) {
    MeshoptView mv;
    mv.byte_stride = rows;
    mv.count = (view.byteLength + mv.byte_stride - 1) / mv.byte_stride;
    std::vector<unsigned char> data(p, p + view.byteLength);
    data.resize(mv.count * mv.byte_stride, 0);
    std::vector<unsigned char> encoded;
    if (!encodeSmaller(data, mv, view.byteLength, encoded)) return false;
    buffers.storeCompressed(view, mv, encoded);
    meshopt.views[v] = mv;
    return true;
}

}  // namespace

Status compressDraco(tinygltf::Model& model, int buffer, const std::vector<SolvedPrimitive>& solved, int position_bits,
                     const std::string& prefix, AccessorRoles& roles, DracoBytes& bytes,
                     std::vector<std::string>* warnings) {
    if (!dracoAvailable())
        return Status::error(prefix + "could not write: ExportSettings::compression = draco needs Draco (built with "
                                      "HYPERSKIN_WITH_DRACO=OFF)");
    for (const SolvedPrimitive& s : solved) {
        tinygltf::Primitive& primitive = model.meshes[size_t(s.mesh)].primitives[size_t(s.primitive)];
        const std::string& what = s.label;
        if (primitive.mode != TINYGLTF_MODE_TRIANGLES && primitive.mode != -1) {
            warn(warnings, what + ": not a triangle list; written without Draco compression "
                                  "(KHR_draco_mesh_compression compresses triangles only)");
            continue;
        }
        const size_t V = model.accessors[size_t(primitive.attributes.at("POSITION"))].count;
        std::vector<uint32_t> indices;
        Status status = dracoIndices(model, primitive, V, what, indices, warnings);
        if (!status.ok) return status;
        if (indices.empty()) continue;
        std::vector<DracoAttribute> attributes;
        status = dracoAttributes(model, primitive, V, position_bits, what, attributes, warnings);
        if (!status.ok) return status;
        if (attributes.empty()) continue;
        std::vector<unsigned char> block, geometry_block;
        std::vector<DracoAttribute> decoded;
        status = encodeDraco(attributes, indices, V, what, block, geometry_block, decoded);
        if (!status.ok) return status;
        replaceByBlock(model, buffer, primitive, decoded, indices.size(), V, block, roles);
        bytes.geometry += int64_t(geometry_block.size());
        bytes.skin += std::max<int64_t>(0, int64_t(block.size()) - int64_t(geometry_block.size()));
    }
    return Status{};
}

Status compressMeshopt(tinygltf::Model& model, const AccessorRoles& roles, const ExportSettings& settings,
                       double smallest_diagonal, const std::string& prefix, MeshoptViews& meshopt) {
    if (!meshoptAvailable())
        return Status::error(prefix + "could not write: ExportSettings::compression = meshopt needs meshoptimizer "
                                      "(built with HYPERSKIN_WITH_MESHOPT=OFF)");
    if (model.buffers.empty()) return Status{};
    const ViewUses uses = viewUses(model);
    FilterChoice choice;
    choice.short_rotations = settings.short_rotations;
    choice.precise_scales = settings.precise_scales;
    choice.translation_step = kTranslationStep * smallest_diagonal;
    const std::vector<unsigned char> old = std::move(model.buffers[0].data);
    PackedBuffers buffers;
    for (size_t v = 0; v < model.bufferViews.size(); ++v) {
        tinygltf::BufferView& view = model.bufferViews[v];
        const unsigned char* p = old.data() + view.byteOffset;
        const bool read = uses.users.count(int(v)) > 0;
        bool compressed =
            read && view.buffer == 0 && compressAccessorView(model, v, p, uses, roles, choice, buffers, meshopt);
        auto rows = uses.sparse_rows.find(int(v));
        if (!compressed && !read && rows != uses.sparse_rows.end() && view.buffer == 0 && view.byteLength > 0)
            compressed = compressSparseView(view, int(v), p, rows->second, buffers, meshopt);
        if (!compressed) buffers.storePlain(view, p);
    }
    buffers.packed.resize(PackedBuffers::align(buffers.packed.size()), 0);
    model.buffers[0].data = std::move(buffers.packed);
    if (!meshopt.views.empty()) {
        model.buffers.resize(1);
        model.buffers.emplace_back();  // the fallback: no data, byteLength and flag added to the JSON
        meshopt.fallback_bytes = buffers.fallback;
    }
    return Status{};
}

}  // namespace hyperskin
