// hyperskin: compressed glTF input (EXT/KHR_meshopt_compression, KHR_draco_mesh_compression) -> plain buffer
// data for the importer. API and license in hyperskin.h; the interface to import.cpp in import_compressed.h.
#include "gltf/decompress.h"

#ifdef HYPERSKIN_WITH_MESHOPT
#include <meshoptimizer.h>
#endif
#ifdef HYPERSKIN_WITH_DRACO
#include <draco/compression/decode.h>
#endif

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <set>
#include <sstream>
#include <utility>

namespace hyperskin {

namespace {

constexpr const char* kMeshoptExt = "EXT_meshopt_compression";
constexpr const char* kMeshoptKhr = "KHR_meshopt_compression";
constexpr const char* kDraco = "KHR_draco_mesh_compression";
constexpr uint64_t kMaxInteger = uint64_t(1) << 53;  // JSON integers beyond this are not exact in glTF tools

std::string formatBytes(uint64_t bytes) {
    std::ostringstream s;
    s.precision(3);
    s << double(bytes) / double(1 << 20) << " MiB";
    return s.str();
}

std::string rangeText(uint64_t begin, uint64_t end) { return std::to_string(begin) + ".." + std::to_string(end); }

std::string quoted(const char* kind, const std::string& name, int index) {
    return name.empty() ? std::string(kind) + " " + std::to_string(index) : std::string(kind) + " '" + name + "'";
}

bool isMeshopt(const std::string& name) { return name == kMeshoptExt || name == kMeshoptKhr; }

// Errors name the file, then the object: "FILE: buffer view 3: EXT_meshopt_compression has no count".
struct FileError {
    const std::string& file;
    Status operator()(const std::string& object, const std::string& text) const {
        return Status::error(file + ": " + object + ": " + text);
    }
};

// A JSON integer >= 0 (and below 2^53) at object[key]: 1 found, 0 absent, -1 present but not such a number.
int unsignedField(const nlohmann::json& object, const char* key, uint64_t& out) {
    auto it = object.find(key);
    if (it == object.end()) return 0;
    if (!it->is_number_unsigned() || it->get<uint64_t>() >= kMaxInteger) return -1;
    out = it->get<uint64_t>();
    return 1;
}

// Components of the accessor types Draco can carry (no matrices).
[[maybe_unused]] int vectorComponents(int type) {
    switch (type) {
        case TINYGLTF_TYPE_SCALAR: return 1;
        case TINYGLTF_TYPE_VEC2: return 2;
        case TINYGLTF_TYPE_VEC3: return 3;
        case TINYGLTF_TYPE_VEC4: return 4;
        default: return 0;
    }
}

// Appends `bytes` zero bytes at a 4-byte aligned offset; returns the offset.
[[maybe_unused]] size_t appendZeros(std::vector<unsigned char>& data, size_t bytes) {
    while (data.size() % 4) data.push_back(0);
    const size_t offset = data.size();
    data.resize(offset + bytes, 0);
    return offset;
}

#ifdef HYPERSKIN_WITH_MESHOPT
// The first byte of a meshopt stream is 0xA0 (attributes), 0xE0 (triangles) or 0xD0 (indices), plus the
// format version in the low nibble.
std::string meshoptFailure(const char* function, int code, const StoredMeshoptView& mv, const unsigned char* data) {
    std::string why;
    if (code == -1) {
        char header[8];
        std::snprintf(header, sizeof header, "0x%02X", mv.byte_length > 0 ? unsigned(data[0]) : 0u);
        why = std::string("unsupported format (header byte ") + header + "; meshoptimizer " +
              std::to_string(MESHOPTIMIZER_VERSION / 1000) + "." + std::to_string(MESHOPTIMIZER_VERSION % 1000 / 10) +
              " decodes version 0)";
    } else if (code == -2) {
        why = "the compressed data is truncated or corrupt";
    } else if (code == -3) {
        why = "the compressed data does not end where count " + std::to_string(mv.count) + " x byteStride " +
              std::to_string(mv.byte_stride) + " says (corrupt data or wrong count)";
    } else {
        why = "decoder error";
    }
    return mv.extension + " " + mv.mode + " data does not decode (" + function + " returned " + std::to_string(code) +
           "): " + why;
}
#endif

#ifdef HYPERSKIN_WITH_DRACO
// One component of a Draco attribute value as a double.
double dracoComponent(const unsigned char* p, draco::DataType type) {
    switch (type) {
        case draco::DT_INT8: { int8_t v; std::memcpy(&v, p, 1); return v; }
        case draco::DT_UINT8:
        case draco::DT_BOOL: { uint8_t v; std::memcpy(&v, p, 1); return v; }
        case draco::DT_INT16: { int16_t v; std::memcpy(&v, p, 2); return v; }
        case draco::DT_UINT16: { uint16_t v; std::memcpy(&v, p, 2); return v; }
        case draco::DT_INT32: { int32_t v; std::memcpy(&v, p, 4); return v; }
        case draco::DT_UINT32: { uint32_t v; std::memcpy(&v, p, 4); return v; }
        case draco::DT_INT64: { int64_t v; std::memcpy(&v, p, 8); return double(v); }
        case draco::DT_UINT64: { uint64_t v; std::memcpy(&v, p, 8); return double(v); }
        case draco::DT_FLOAT32: { float v; std::memcpy(&v, p, 4); return v; }
        case draco::DT_FLOAT64: { double v; std::memcpy(&v, p, 8); return v; }
        default: return 0;
    }
}

bool dracoIsFloat(draco::DataType type) { return type == draco::DT_FLOAT32 || type == draco::DT_FLOAT64; }

// Largest value of a Draco integer type (for its normalized reading).
double dracoMax(draco::DataType type) {
    switch (type) {
        case draco::DT_INT8: return 127;
        case draco::DT_UINT8: return 255;
        case draco::DT_INT16: return 32767;
        case draco::DT_UINT16: return 65535;
        case draco::DT_INT32: return 2147483647.0;
        case draco::DT_UINT32: return 4294967295.0;
        default: return 1;
    }
}

// Stores value v as one component of the accessor's component type; false if it does not fit.
bool storeComponent(double v, int component_type, bool normalized, bool from_float, unsigned char* out) {
    auto integer = [&](double lo, double hi, double scale) -> bool {
        double x = v;
        if (from_float) {
            if (!normalized) return false;
            x = std::round(v * scale);
        }
        if (!(x >= lo && x <= hi) || x != std::floor(x)) return false;
        return true;
    };
    switch (component_type) {
        case TINYGLTF_COMPONENT_TYPE_FLOAT: {
            const float f = float(v);
            if (!std::isfinite(f) && std::isfinite(v)) return false;
            std::memcpy(out, &f, 4);
            return true;
        }
        case TINYGLTF_COMPONENT_TYPE_BYTE: {
            if (!integer(-128, 127, 127)) return false;
            const int8_t x = int8_t(from_float ? std::round(v * 127) : v);
            std::memcpy(out, &x, 1);
            return true;
        }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: {
            if (!integer(0, 255, 255)) return false;
            const uint8_t x = uint8_t(from_float ? std::round(v * 255) : v);
            std::memcpy(out, &x, 1);
            return true;
        }
        case TINYGLTF_COMPONENT_TYPE_SHORT: {
            if (!integer(-32768, 32767, 32767)) return false;
            const int16_t x = int16_t(from_float ? std::round(v * 32767) : v);
            std::memcpy(out, &x, 2);
            return true;
        }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
            if (!integer(0, 65535, 65535)) return false;
            const uint16_t x = uint16_t(from_float ? std::round(v * 65535) : v);
            std::memcpy(out, &x, 2);
            return true;
        }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
            if (!integer(0, 4294967295.0, 4294967295.0)) return false;
            const uint32_t x = uint32_t(from_float ? std::round(v * 4294967295.0) : v);
            std::memcpy(out, &x, 4);
            return true;
        }
        default: return false;
    }
}

const char* componentText(int component_type) {
    switch (component_type) {
        case TINYGLTF_COMPONENT_TYPE_BYTE: return "byte";
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return "unsigned byte";
        case TINYGLTF_COMPONENT_TYPE_SHORT: return "short";
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: return "unsigned short";
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: return "unsigned int";
        case TINYGLTF_COMPONENT_TYPE_FLOAT: return "float";
        default: return "unknown component type";
    }
}
#endif

}  // namespace

bool isCompressionExtension(const std::string& name) { return isMeshopt(name) || name == kDraco; }

bool canDecodeExtension(const std::string& name, std::string& why) {
    if (isMeshopt(name)) {
#ifdef HYPERSKIN_WITH_MESHOPT
        return true;
#else
        why = "built without HYPERSKIN_WITH_MESHOPT";
        return false;
#endif
    }
    if (name == kDraco) {
#ifdef HYPERSKIN_WITH_DRACO
        return true;
#else
        why = "built without HYPERSKIN_WITH_DRACO";
        return false;
#endif
    }
    why = "not a compression extension";
    return false;
}

namespace {

// prepareCompressed, step 1: the meshopt extension objects of the buffer views (JSON array `views`) into `out`,
// types checked; view_is_meshopt[v] = 1 where view v has one.
Status readMeshoptViews(const nlohmann::json& views, const FileError& error, std::vector<char>& view_is_meshopt,
                        std::vector<StoredMeshoptView>& out) {
    view_is_meshopt.assign(views.size(), 0);
    for (size_t v = 0; v < views.size(); ++v) {
        const nlohmann::json& view = views[v];
        if (!view.is_object()) continue;  // tinygltf reports it
        auto extensions = view.find("extensions");
        if (extensions == view.end() || !extensions->is_object()) continue;
        const bool ext = extensions->contains(kMeshoptExt), khr = extensions->contains(kMeshoptKhr);
        if (!ext && !khr) continue;
        const std::string name = "buffer view " + std::to_string(v);
        if (ext && khr)
            return error(name, std::string("uses both ") + kMeshoptExt + " and " + kMeshoptKhr + ", expected one");
        StoredMeshoptView mv;
        mv.view = int(v);
        mv.extension = ext ? kMeshoptExt : kMeshoptKhr;
        const nlohmann::json& object = (*extensions)[mv.extension];
        if (!object.is_object()) return error(name, mv.extension + " is not a JSON object");
        struct Field {
            const char* key;
            uint64_t* value;
            bool required;
        };
        for (const Field& f : {Field{"buffer", &mv.buffer, true}, Field{"byteOffset", &mv.byte_offset, false},
                               Field{"byteLength", &mv.byte_length, true},
                               Field{"byteStride", &mv.byte_stride, true}, Field{"count", &mv.count, true}}) {
            const int got = unsignedField(object, f.key, *f.value);
            if (got < 0)
                return error(name, mv.extension + " " + f.key + " " + object[f.key].dump() +
                                       " is not an integer in 0.." + std::to_string(kMaxInteger - 1));
            if (got == 0 && f.required) return error(name, mv.extension + " has no " + f.key);
        }
        auto mode = object.find("mode");
        if (mode == object.end()) return error(name, mv.extension + " has no mode");
        if (!mode->is_string()) return error(name, mv.extension + " mode " + mode->dump() + " is not a string");
        mv.mode = mode->get<std::string>();
        auto filter = object.find("filter");
        if (filter != object.end()) {
            if (!filter->is_string())
                return error(name, mv.extension + " filter " + filter->dump() + " is not a string");
            mv.filter = filter->get<std::string>();
        }
        view_is_meshopt[v] = 1;
        out.push_back(std::move(mv));
    }
    return {};
}

// prepareCompressed, step 2: the Draco extension objects of the primitives of `meshes` (a JSON array) into
// out.primitives, types checked. Takes the indices out of each such primitive (tinygltf refuses an indices
// accessor without a buffer view).
Status readDracoPrimitives(nlohmann::json& meshes, const FileError& error, CompressedInput& out) {
    for (size_t mi = 0; mi < meshes.size(); ++mi) {
        nlohmann::json& mesh = meshes[mi];
        if (!mesh.is_object()) continue;
        auto primitives = mesh.find("primitives");
        if (primitives == mesh.end() || !primitives->is_array()) continue;
        auto mesh_name = mesh.find("name");
        const std::string mname = quoted(
            "mesh", mesh_name != mesh.end() && mesh_name->is_string() ? mesh_name->get<std::string>() : "", int(mi));
        for (size_t pi = 0; pi < primitives->size(); ++pi) {
            const nlohmann::json& primitive = (*primitives)[pi];
            if (!primitive.is_object()) continue;
            auto extensions = primitive.find("extensions");
            if (extensions == primitive.end() || !extensions->is_object() || !extensions->contains(kDraco)) continue;
            const std::string pname = mname + " primitive " + std::to_string(pi);
            const nlohmann::json& object = (*extensions)[kDraco];
            if (!object.is_object()) return error(pname, std::string(kDraco) + " is not a JSON object");
            DracoPrimitive dp;
            dp.mesh = int(mi);
            dp.primitive = int(pi);
            const int got = unsignedField(object, "bufferView", dp.buffer_view);
            if (got == 0) return error(pname, std::string(kDraco) + " has no bufferView");
            if (got < 0)
                return error(pname, std::string(kDraco) + " bufferView " + object["bufferView"].dump() +
                                        " is not a non-negative integer");
            auto attributes = object.find("attributes");
            if (attributes == object.end()) return error(pname, std::string(kDraco) + " has no attributes");
            if (!attributes->is_object())
                return error(pname, std::string(kDraco) + " attributes is not a JSON object");
            for (auto it = attributes->begin(); it != attributes->end(); ++it) {
                if (!it->is_number_unsigned() || it->get<uint64_t>() > std::numeric_limits<uint32_t>::max())
                    return error(pname, std::string(kDraco) + " attribute " + it.key() + " id " + it->dump() +
                                            " is not an integer in 0..4294967295");
                dp.attributes.emplace_back(it.key(), it->get<uint64_t>());
            }
            auto indices = primitive.find("indices");
            if (indices != primitive.end()) {
                uint64_t index = 0;
                if (!indices->is_number_unsigned() || (index = indices->get<uint64_t>()) > uint64_t(INT32_MAX))
                    return error(pname, "indices " + indices->dump() + " is not an accessor index");
                dp.indices = int64_t(index);
                (*primitives)[pi].erase("indices");
                out.json_changed = true;
            }
            out.primitives.push_back(std::move(dp));
        }
    }
    return {};
}

// prepareCompressed, step 3: placeholder buffers without data (of the JSON array `buffers`) get a stub data: URI
// so that tinygltf loads the file. `views` is the bufferViews array, or null where the file has none;
// view_is_meshopt comes from readMeshoptViews.
void stubFallbackBuffers(nlohmann::json& buffers, const nlohmann::json* views, const std::vector<char>& view_is_meshopt,
                         bool glb, CompressedInput& out) {
    for (size_t b = 0; b < buffers.size(); ++b) {
        nlohmann::json& buffer = buffers[b];
        if (!buffer.is_object() || buffer.contains("uri")) continue;
        bool tagged = false;
        auto extensions = buffer.find("extensions");
        if (extensions != buffer.end() && extensions->is_object())
            for (const char* name : {kMeshoptExt, kMeshoptKhr}) {
                auto e = extensions->find(name);
                if (e != extensions->end() && e->is_object()) {
                    auto fallback = e->find("fallback");
                    tagged |= fallback != e->end() && fallback->is_boolean() && fallback->get<bool>();
                }
            }
        bool by_meshopt = false, by_plain = false;
        if (views)
            for (size_t v = 0; v < views->size(); ++v) {
                const nlohmann::json& view = (*views)[v];
                auto index = view.is_object() ? view.find("buffer") : view.end();
                if (index == view.end() || !index->is_number_unsigned() || index->get<uint64_t>() != b) continue;
                (view_is_meshopt[v] ? by_meshopt : by_plain) = true;
            }
        // In a GLB an untagged buffer 0 without a uri is the binary chunk.
        if (!(tagged || (by_meshopt && !by_plain && !(glb && b == 0)))) continue;
        FallbackBuffer fb;
        fb.index = int(b);
        uint64_t length = 0;
        if (unsignedField(buffer, "byteLength", length) == 1) fb.byte_length = length;
        buffer["byteLength"] = 4;
        buffer["uri"] = "data:application/octet-stream;base64,AAAAAA==";
        out.fallbacks.push_back(fb);
        out.json_changed = true;
    }
}

}  // namespace

Status prepareCompressed(const std::string& file, nlohmann::json& root, bool glb, CompressedInput& out) {
    out = CompressedInput();
    const FileError error{file};
    std::string why;
    const bool meshopt = canDecodeExtension(kMeshoptExt, why);
    const bool draco = canDecodeExtension(kDraco, why);
    auto views = root.find("bufferViews");
    const bool have_views = views != root.end() && views->is_array();
    std::vector<char> view_is_meshopt;
    if (meshopt && have_views) {
        const Status status = readMeshoptViews(*views, error, view_is_meshopt, out.views);
        if (!status.ok) return status;
    }
    auto meshes = root.find("meshes");
    if (draco && meshes != root.end() && meshes->is_array()) {
        const Status status = readDracoPrimitives(*meshes, error, out);
        if (!status.ok) return status;
    }
    auto buffers = root.find("buffers");
    if (meshopt && buffers != root.end() && buffers->is_array())
        stubFallbackBuffers(*buffers, have_views ? &*views : nullptr, view_is_meshopt, glb, out);
    return {};
}

namespace {

// The buffer that decodeCompressed fills and appends to the model.
struct DecodedBuffer {
    int index = -1;                   // its index in model.buffers once appended
    std::vector<unsigned char> data;  // its bytes
    uint64_t declared_bytes = 0;      // declared sizes of everything decoded, checked against max_bytes
};

// Empties the stubbed fallback buffers again (their 4-byte data: URI only let tinygltf load the file); returns
// their indices.
std::set<int> emptyFallbackBuffers(const std::vector<FallbackBuffer>& fallbacks, tinygltf::Model& model) {
    std::set<int> fallback;
    for (const FallbackBuffer& fb : fallbacks)
        if (fb.index >= 0 && size_t(fb.index) < model.buffers.size()) {
            fallback.insert(fb.index);
            model.buffers[size_t(fb.index)].data.clear();
            model.buffers[size_t(fb.index)].uri.clear();
        }
    return fallback;
}

// The byte length of buffer `buffer` as the file declares it (a stubbed fallback buffer's own byteLength).
uint64_t declaredLength(const std::vector<FallbackBuffer>& fallbacks, const tinygltf::Model& model, int buffer) {
    for (const FallbackBuffer& fb : fallbacks)
        if (fb.index == buffer) return fb.byte_length;
    return model.buffers[size_t(buffer)].data.size();
}

// Checks one meshopt buffer view's extension object against the model (buffers, byte ranges, mode, filter,
// stride, count) and adds its decoded size to `declared_bytes`, which must stay within max_bytes.
Status checkMeshoptView(const StoredMeshoptView& mv, const std::vector<FallbackBuffer>& fallbacks,
                        const std::set<int>& fallback, const tinygltf::Model& model, int64_t max_bytes,
                        const FileError& error, uint64_t& declared_bytes) {
    const std::string name = "buffer view " + std::to_string(mv.view);
    const std::string& ext = mv.extension;
    if (size_t(mv.view) >= model.bufferViews.size()) return error(name, "does not exist");
    const tinygltf::BufferView& view = model.bufferViews[size_t(mv.view)];
    if (view.buffer < 0 || size_t(view.buffer) >= model.buffers.size())
        return error(name, "buffer " + std::to_string(view.buffer) + " does not exist (" +
                               std::to_string(model.buffers.size()) + " buffers)");
    if (mv.buffer >= model.buffers.size())
        return error(name, ext + " buffer " + std::to_string(mv.buffer) + " does not exist (" +
                               std::to_string(model.buffers.size()) + " buffers)");
    if (fallback.count(int(mv.buffer)))
        return error(name, ext + " buffer " + std::to_string(mv.buffer) +
                               " is a fallback buffer without data, expected the buffer with the compressed data");
    const uint64_t source_length = model.buffers[size_t(mv.buffer)].data.size();
    if (mv.byte_length > source_length || mv.byte_offset > source_length - mv.byte_length)
        return error(name, ext + " byte range " + rangeText(mv.byte_offset, mv.byte_offset + mv.byte_length) +
                               " exceeds buffer " + std::to_string(mv.buffer) + " length " +
                               std::to_string(source_length));
    const bool attributes = mv.mode == "ATTRIBUTES", triangles = mv.mode == "TRIANGLES";
    if (!attributes && !triangles && mv.mode != "INDICES")
        return error(name, ext + " mode '" + mv.mode + "', expected ATTRIBUTES, TRIANGLES or INDICES");
    const bool khr = ext == kMeshoptKhr;
    if (mv.filter != "NONE" && mv.filter != "OCTAHEDRAL" && mv.filter != "QUATERNION" && mv.filter != "EXPONENTIAL" &&
        !(khr && mv.filter == "COLOR"))
        return error(name, ext + " filter '" + mv.filter + "', expected NONE, OCTAHEDRAL, QUATERNION" +
                               (khr ? ", EXPONENTIAL or COLOR" : " or EXPONENTIAL"));
    if (mv.filter == "COLOR")
        return error(name, ext + " filter COLOR is not supported by the meshoptimizer version of this build");
    if (attributes && (mv.byte_stride < 4 || mv.byte_stride > 256 || mv.byte_stride % 4 != 0))
        return error(name, ext + " byteStride " + std::to_string(mv.byte_stride) +
                               ", expected a multiple of 4 in 4..256 for mode ATTRIBUTES");
    if (!attributes && mv.byte_stride != 2 && mv.byte_stride != 4)
        return error(name,
                     ext + " byteStride " + std::to_string(mv.byte_stride) + ", expected 2 or 4 for mode " + mv.mode);
    if (!attributes && mv.filter != "NONE")
        return error(name, ext + " filter " + mv.filter + " with mode " + mv.mode + ", expected NONE");
    if (triangles && mv.count % 3 != 0)
        return error(name, ext + " count " + std::to_string(mv.count) +
                               " is not a multiple of 3, expected whole triangles for mode TRIANGLES");
    if (mv.filter == "OCTAHEDRAL" && mv.byte_stride != 4 && mv.byte_stride != 8)
        return error(name,
                     ext + " byteStride " + std::to_string(mv.byte_stride) + ", expected 4 or 8 for filter OCTAHEDRAL");
    if (mv.filter == "QUATERNION" && mv.byte_stride != 8)
        return error(name, ext + " byteStride " + std::to_string(mv.byte_stride) + ", expected 8 for filter QUATERNION");
    // byte_stride <= 256 and count < 2^53: the product fits (checked before it is formed).
    if (mv.count > std::numeric_limits<uint64_t>::max() / 256)
        return error(name, ext + " count " + std::to_string(mv.count) + " is too large");
    const uint64_t bytes = mv.count * mv.byte_stride;
    if (bytes != view.byteLength)
        return error(name, ext + " count " + std::to_string(mv.count) + " x byteStride " +
                               std::to_string(mv.byte_stride) + " = " + std::to_string(bytes) +
                               " bytes, expected the buffer view's byteLength " + std::to_string(view.byteLength));
    const uint64_t parent_length = declaredLength(fallbacks, model, view.buffer);
    if (view.byteLength > parent_length || view.byteOffset > parent_length - view.byteLength)
        return error(name, "byte range " + rangeText(view.byteOffset, view.byteOffset + view.byteLength) +
                               " exceeds buffer " + std::to_string(view.buffer) + " length " +
                               std::to_string(parent_length));
    declared_bytes += bytes;
    if (declared_bytes > uint64_t(max_bytes))
        return error(name, ext + ": the decoded buffer views need " + formatBytes(declared_bytes) +
                               ", more than the memory limit of " + formatBytes(uint64_t(max_bytes)));
    return {};
}

#ifdef HYPERSKIN_WITH_MESHOPT
// Sizes the decoded buffer once for every checked meshopt view, decodes each into it and points the view there.
Status decodeMeshoptViews(const std::vector<StoredMeshoptView>& views, const FileError& error, tinygltf::Model& model,
                          DecodedBuffer& decoded, DecodedViews& decoded_views) {
    std::vector<size_t> offsets(views.size());
    if (!views.empty()) {
        size_t total = 0;
        for (size_t k = 0; k < views.size(); ++k) {
            total = (total + 3) / 4 * 4;
            offsets[k] = total;
            total += size_t(views[k].count * views[k].byte_stride);
        }
        decoded.data.assign(total, 0);
    }
    for (size_t k = 0; k < views.size(); ++k) {
        const StoredMeshoptView& mv = views[k];
        const std::string name = "buffer view " + std::to_string(mv.view);
        const unsigned char* source = model.buffers[size_t(mv.buffer)].data.data() + mv.byte_offset;
        unsigned char* target = decoded.data.data() + offsets[k];
        const size_t count = size_t(mv.count), stride = size_t(mv.byte_stride), length = size_t(mv.byte_length);
        int code = 0;
        const char* function = "";
        if (mv.mode == "ATTRIBUTES") {
            function = "meshopt_decodeVertexBuffer";
            code = meshopt_decodeVertexBuffer(target, count, stride, source, length);
        } else if (mv.mode == "TRIANGLES") {
            function = "meshopt_decodeIndexBuffer";
            code = meshopt_decodeIndexBuffer(target, count, stride, source, length);
        } else {
            function = "meshopt_decodeIndexSequence";
            code = meshopt_decodeIndexSequence(target, count, stride, source, length);
        }
        if (code != 0) return error(name, meshoptFailure(function, code, mv, source));
        if (mv.filter == "OCTAHEDRAL") meshopt_decodeFilterOct(target, count, stride);
        if (mv.filter == "QUATERNION") meshopt_decodeFilterQuat(target, count, stride);
        if (mv.filter == "EXPONENTIAL") meshopt_decodeFilterExp(target, count, stride);
        tinygltf::BufferView& view = model.bufferViews[size_t(mv.view)];
        view.buffer = decoded.index;
        view.byteOffset = offsets[k];
        view.extensions.erase(mv.extension);
        decoded_views.storage_ratio[size_t(mv.view)] =
            view.byteLength > 0 ? double(mv.byte_length) / double(view.byteLength) : 1.0;
        decoded_views.decoded[size_t(mv.view)] = 1;
    }
    return {};
}
#endif

#ifdef HYPERSKIN_WITH_DRACO
// An accessor of a Draco primitive to fill from the decoded mesh.
struct DracoTarget {
    std::string what;  // "POSITION", "indices"
    int64_t id;        // Draco unique id, -1 for indices
    int accessor;
};

// Which accessors the decoded Draco data already filled, across primitives.
struct DracoWrites {
    std::map<std::pair<int, int64_t>, int> written;  // (Draco view, attribute id or -1 for indices) -> accessor
    std::set<int> taken;                             // accessors already filled from some Draco data
};

// Appends `bytes` to the decoded buffer at a 4-byte aligned offset as a new buffer view; returns its index.
int addDecodedView(const std::vector<unsigned char>& bytes, size_t byte_stride, int target, DecodedBuffer& decoded,
                   tinygltf::Model& model) {
    const size_t offset = appendZeros(decoded.data, bytes.size());
    std::copy(bytes.begin(), bytes.end(), decoded.data.begin() + std::ptrdiff_t(offset));
    tinygltf::BufferView plain;
    plain.buffer = decoded.index;
    plain.byteOffset = offset;
    plain.byteLength = bytes.size();
    plain.byteStride = byte_stride;
    plain.target = target;
    model.bufferViews.push_back(plain);
    return int(model.bufferViews.size()) - 1;
}

// The bytes of the buffer view that holds a primitive's Draco data, its range checked; null on error.
const std::vector<unsigned char>* dracoSource(const DracoPrimitive& dp, const tinygltf::Model& model,
                                              const DecodedBuffer& decoded, const std::string& pname,
                                              const std::string& ext, const FileError& error, Status& status) {
    if (dp.buffer_view >= model.bufferViews.size()) {
        status = error(pname, ext + "buffer view " + std::to_string(dp.buffer_view) + " does not exist (" +
                                  std::to_string(model.bufferViews.size()) + " buffer views)");
        return nullptr;
    }
    const tinygltf::BufferView& view = model.bufferViews[size_t(dp.buffer_view)];
    if (view.buffer < 0 || size_t(view.buffer) >= model.buffers.size() + (decoded.data.empty() ? 0 : 1)) {
        status = error(pname, ext + "buffer view " + std::to_string(dp.buffer_view) + ": buffer " +
                                  std::to_string(view.buffer) + " does not exist");
        return nullptr;
    }
    const std::vector<unsigned char>& source_data =
        view.buffer == decoded.index ? decoded.data : model.buffers[size_t(view.buffer)].data;
    if (view.byteLength > source_data.size() || view.byteOffset > source_data.size() - view.byteLength) {
        status = error(pname, ext + "buffer view " + std::to_string(dp.buffer_view) + " byte range " +
                                  rangeText(view.byteOffset, view.byteOffset + view.byteLength) + " exceeds buffer " +
                                  std::to_string(view.buffer) + " length " + std::to_string(source_data.size()));
        return nullptr;
    }
    return &source_data;
}

// The accessors a Draco primitive fills (its extension's attributes, then its indices), checked before anything
// is decoded; `bytes` gets their decoded size.
Status dracoTargets(const DracoPrimitive& dp, const tinygltf::Primitive& prim, const tinygltf::Model& model,
                    const std::string& pname, const std::string& ext, const FileError& error,
                    std::vector<DracoTarget>& targets, uint64_t& bytes) {
    for (const auto& attribute : dp.attributes) {
        auto it = prim.attributes.find(attribute.first);
        if (it == prim.attributes.end())
            return error(pname, ext + "attribute " + attribute.first +
                                    " is not an attribute of the primitive (the extension's attributes must be a "
                                    "subset of the primitive's)");
        targets.push_back(DracoTarget{attribute.first, int64_t(attribute.second), it->second});
    }
    if (prim.indices >= 0) targets.push_back(DracoTarget{"indices", -1, prim.indices});
    bytes = 0;
    for (const DracoTarget& t : targets) {
        if (t.accessor < 0 || size_t(t.accessor) >= model.accessors.size())
            return error(pname, t.what + " accessor " + std::to_string(t.accessor) + " does not exist (" +
                                    std::to_string(model.accessors.size()) + " accessors)");
        const tinygltf::Accessor& a = model.accessors[size_t(t.accessor)];
        const std::string aname = t.what + " accessor " + std::to_string(t.accessor);
        if (componentSize(a.componentType) == 0 || vectorComponents(a.type) == 0)
            return error(pname, aname + " has component type " + std::to_string(a.componentType) + " and type " +
                                    std::to_string(a.type) +
                                    ", expected a scalar or vector of a glTF component type for Draco data");
        if (t.id < 0 && (a.type != TINYGLTF_TYPE_SCALAR || a.componentType == TINYGLTF_COMPONENT_TYPE_FLOAT ||
                         a.componentType == TINYGLTF_COMPONENT_TYPE_BYTE ||
                         a.componentType == TINYGLTF_COMPONENT_TYPE_SHORT))
            return error(pname, aname + " is not SCALAR unsigned byte, short or int");
        if (a.sparse.isSparse)
            return error(pname, aname + " is sparse, expected no sparse data for Draco-compressed data");
        if (a.count > uint64_t(std::numeric_limits<int32_t>::max()))
            return error(pname, aname + " count " + std::to_string(a.count) + " is too large");
        bytes += uint64_t(a.count) * uint64_t(vectorComponents(a.type)) * 4;
    }
    return {};
}

// Decodes the Draco data `size` bytes at `data` (named `dname` in errors) into a triangle mesh.
Status decodeDracoMesh(const unsigned char* data, size_t size, const std::string& pname, const std::string& dname,
                       const FileError& error, std::unique_ptr<draco::Mesh>& mesh) {
    draco::DecoderBuffer buffer;
    buffer.Init(reinterpret_cast<const char*>(data), size);
    auto type = draco::Decoder::GetEncodedGeometryType(&buffer);
    if (!type.ok()) return error(pname, dname + " does not decode: " + type.status().error_msg_string());
    if (type.value() != draco::TRIANGULAR_MESH)
        return error(pname, dname + " is a point cloud, expected a triangle mesh");
    draco::Decoder decoder;
    auto result = decoder.DecodeMeshFromBuffer(&buffer);
    if (!result.ok()) return error(pname, dname + " does not decode: " + result.status().error_msg_string());
    mesh = std::move(result).value();
    if (!mesh) return error(pname, dname + " does not decode");
    return {};
}

// Writes the decoded triangles into indices accessor t.accessor (a copy of it where other Draco data already
// filled it), as a plain view of the decoded buffer; `accessor` becomes the accessor written.
Status writeDracoIndices(const draco::Mesh& mesh, const DracoTarget& t, const std::string& pname,
                         const std::string& dname, const FileError& error, const std::set<int>& taken,
                         tinygltf::Primitive& prim, tinygltf::Model& model, DecodedBuffer& decoded, int& accessor) {
    const uint64_t points = mesh.num_points(), faces = mesh.num_faces();
    tinygltf::Accessor& a = model.accessors[size_t(accessor)];
    const std::string aname = t.what + " accessor " + std::to_string(accessor);
    const int csize = componentSize(a.componentType);
    const bool strip = prim.mode == TINYGLTF_MODE_TRIANGLE_STRIP;
    // Draco stores a strip as its triangles: the decoded primitive becomes a triangle list.
    if (!strip && a.count != 3 * faces)
        return error(pname, aname + " has count " + std::to_string(a.count) + ", the " + dname + " has " +
                                std::to_string(faces) + " triangles (" + std::to_string(3 * faces) + " indices)");
    std::vector<unsigned char> bytes(size_t(3 * faces) * size_t(csize));
    for (uint64_t f = 0; f < faces; ++f) {
        const draco::Mesh::Face& face = mesh.face(draco::FaceIndex(uint32_t(f)));
        for (int c = 0; c < 3; ++c) {
            const uint32_t index = face[size_t(c)].value();
            if (index >= points)
                return error(pname, dname + " triangle " + std::to_string(f) + " refers to point " +
                                        std::to_string(index) + ", not below its " + std::to_string(points) +
                                        " points");
            if (!storeComponent(double(index), a.componentType, false, false,
                                &bytes[size_t(3 * f + uint64_t(c)) * size_t(csize)]))
                return error(pname, aname + " is " + componentText(a.componentType) + ", too small for index " +
                                        std::to_string(index));
        }
    }
    if (taken.count(accessor)) {
        model.accessors.push_back(a);
        accessor = int(model.accessors.size()) - 1;
        prim.indices = accessor;
    }
    tinygltf::Accessor& out = model.accessors[size_t(accessor)];
    out.count = size_t(3 * faces);
    out.bufferView = addDecodedView(bytes, 0, TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER, decoded, model);
    out.byteOffset = 0;
    if (strip) prim.mode = TINYGLTF_MODE_TRIANGLES;
    return {};
}

// The values of Draco attribute `att` for every point, in accessor a's component type, one 4-byte aligned
// `stride` apart.
Status convertDracoValues(const draco::PointAttribute& att, uint64_t points, const tinygltf::Accessor& a,
                          const DracoTarget& t, const std::string& aname, const std::string& pname,
                          const std::string& dname, const FileError& error, std::vector<unsigned char>& bytes,
                          size_t& stride) {
    const int comps = vectorComponents(a.type), csize = componentSize(a.componentType);
    const size_t element = size_t(comps * csize);
    const draco::DataType dt = att.data_type();
    const int type_bytes = draco::DataTypeLength(dt);
    if (type_bytes <= 0 || dt == draco::DT_INVALID)
        return error(pname, dname + " attribute id " + std::to_string(t.id) + " has an unknown data type");
    if (att.num_components() != comps)
        return error(pname, dname + " attribute id " + std::to_string(t.id) + " (" + t.what + ") has " +
                                std::to_string(int(att.num_components())) + " components, " + aname + " has " +
                                std::to_string(comps));
    const draco::DataBuffer* data = att.buffer();
    const int64_t value_bytes = int64_t(comps) * type_bytes;
    if (!data || att.byte_stride() < value_bytes || att.byte_offset() < 0 ||
        (!att.is_mapping_identity() && att.indices_map_size() < points))
        return error(pname, dname + " attribute id " + std::to_string(t.id) + " is inconsistent");
    const bool from_float = dracoIsFloat(dt);
    const bool draco_normalized = att.normalized() && !from_float;
    stride = (element + 3) / 4 * 4;  // vertex attributes are 4-byte aligned
    bytes.assign(size_t(points) * stride, 0);
    for (uint64_t i = 0; i < points; ++i) {
        const uint64_t value = att.mapped_index(draco::PointIndex(uint32_t(i))).value();
        const int64_t at = att.byte_offset() + att.byte_stride() * int64_t(value);
        if (value >= att.size() || at < 0 || uint64_t(at + value_bytes) > uint64_t(data->data_size()))
            return error(pname, dname + " attribute id " + std::to_string(t.id) + " point " + std::to_string(i) +
                                    " maps to value " + std::to_string(value) + " outside its " +
                                    std::to_string(att.size()) + " values");
        const unsigned char* p = data->data() + at;
        for (int c = 0; c < comps; ++c) {
            double v = dracoComponent(p + c * type_bytes, dt);
            if (draco_normalized && a.componentType == TINYGLTF_COMPONENT_TYPE_FLOAT)
                v = std::max(v / dracoMax(dt), -1.0);
            if (!storeComponent(v, a.componentType, a.normalized, from_float,
                                &bytes[size_t(i) * stride + size_t(c * csize)]))
                return error(pname, dname + " attribute id " + std::to_string(t.id) + " (" + t.what + ") value " +
                                        std::to_string(v) + " of point " + std::to_string(i) + " does not fit " +
                                        aname + " (" + componentText(a.componentType) +
                                        (a.normalized ? " normalized" : "") + ")");
        }
    }
    return {};
}

// Draco quantizes float weights: their sums stray from 1, which glTF forbids and export would write through.
// Rescales each point's `comps` float weights (one `stride` apart in `bytes`) to sum 1.
void normalizeWeightSums(uint64_t points, int comps, size_t stride, std::vector<unsigned char>& bytes) {
    for (uint64_t i = 0; i < points; ++i) {
        float w[4] = {0, 0, 0, 0};
        std::memcpy(w, &bytes[size_t(i) * stride], size_t(comps) * sizeof(float));
        double sum = 0;
        for (int c = 0; c < comps; ++c) sum += double(w[c]);
        if (!(sum > 0)) continue;
        for (int c = 0; c < comps; ++c) w[c] = float(double(w[c]) / sum);
        std::memcpy(&bytes[size_t(i) * stride], w, size_t(comps) * sizeof(float));
    }
}

// Writes decoded attribute t.id into accessor t.accessor (a copy of it where other Draco data already filled
// it), as a plain view of the decoded buffer; `accessor` becomes the accessor written.
Status writeDracoAttribute(const draco::Mesh& mesh, const DracoTarget& t, const std::string& pname,
                           const std::string& dname, const std::string& ext, const FileError& error,
                           const std::set<int>& taken, tinygltf::Primitive& prim, tinygltf::Model& model,
                           DecodedBuffer& decoded, int& accessor) {
    const uint64_t points = mesh.num_points();
    tinygltf::Accessor& a = model.accessors[size_t(accessor)];
    const std::string aname = t.what + " accessor " + std::to_string(accessor);
    const int comps = vectorComponents(a.type), csize = componentSize(a.componentType);
    const size_t element = size_t(comps * csize);
    if (a.count != points)
        return error(pname, aname + " has count " + std::to_string(a.count) + ", the " + dname + " has " +
                                std::to_string(points) + " points");
    const draco::PointAttribute* att = mesh.GetAttributeByUniqueId(uint32_t(t.id));
    if (!att)
        return error(pname,
                     ext + "attribute " + t.what + " id " + std::to_string(t.id) + " is not in the " + dname);
    std::vector<unsigned char> bytes;
    size_t stride = 0;
    const Status status = convertDracoValues(*att, points, a, t, aname, pname, dname, error, bytes, stride);
    if (!status.ok) return status;
    // With one weight set each vertex's weights sum to 1.
    if (t.what == "WEIGHTS_0" && comps <= 4 && a.componentType == TINYGLTF_COMPONENT_TYPE_FLOAT &&
        !prim.attributes.count("WEIGHTS_1"))
        normalizeWeightSums(points, comps, stride, bytes);
    if (taken.count(accessor)) {
        model.accessors.push_back(a);
        accessor = int(model.accessors.size()) - 1;
        prim.attributes[t.what] = accessor;
    }
    tinygltf::Accessor& out = model.accessors[size_t(accessor)];
    out.bufferView =
        addDecodedView(bytes, stride != element ? stride : 0, TINYGLTF_TARGET_ARRAY_BUFFER, decoded, model);
    out.byteOffset = 0;
    return {};
}

// A Draco primitive without an indices accessor: the decoded triangles get a new one (unsigned int).
Status addDracoIndices(const draco::Mesh& mesh, const std::string& pname, const std::string& dname,
                       const FileError& error, tinygltf::Primitive& prim, tinygltf::Model& model,
                       DecodedBuffer& decoded) {
    const uint64_t points = mesh.num_points(), faces = mesh.num_faces();
    tinygltf::Accessor a;
    a.componentType = TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT;
    a.type = TINYGLTF_TYPE_SCALAR;
    a.count = size_t(3 * faces);
    const size_t offset = appendZeros(decoded.data, size_t(12 * faces));
    for (uint64_t f = 0; f < faces; ++f) {
        const draco::Mesh::Face& face = mesh.face(draco::FaceIndex(uint32_t(f)));
        for (int c = 0; c < 3; ++c) {
            const uint32_t index = face[size_t(c)].value();
            if (index >= points)
                return error(pname, dname + " triangle " + std::to_string(f) + " refers to point " +
                                        std::to_string(index) + ", not below its " + std::to_string(points) +
                                        " points");
            std::memcpy(&decoded.data[offset + size_t(3 * f + uint64_t(c)) * 4], &index, 4);
        }
    }
    tinygltf::BufferView plain;
    plain.buffer = decoded.index;
    plain.byteOffset = offset;
    plain.byteLength = size_t(12 * faces);
    plain.target = TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER;
    model.bufferViews.push_back(plain);
    a.bufferView = int(model.bufferViews.size()) - 1;
    model.accessors.push_back(a);
    prim.indices = int(model.accessors.size()) - 1;
    if (prim.mode == TINYGLTF_MODE_TRIANGLE_STRIP) prim.mode = TINYGLTF_MODE_TRIANGLES;
    return {};
}

// Decodes one Draco primitive and writes its accessors as plain views of the decoded buffer.
Status decodeDracoPrimitive(const DracoPrimitive& dp, int64_t max_bytes, const FileError& error,
                            tinygltf::Model& model, DecodedBuffer& decoded, DracoWrites& writes) {
    if (size_t(dp.mesh) >= model.meshes.size() ||
        size_t(dp.primitive) >= model.meshes[size_t(dp.mesh)].primitives.size())
        return {};  // tinygltf dropped it: nothing refers to it
    tinygltf::Primitive& prim = model.meshes[size_t(dp.mesh)].primitives[size_t(dp.primitive)];
    prim.indices = int(dp.indices);
    const std::string pname =
        quoted("mesh", model.meshes[size_t(dp.mesh)].name, dp.mesh) + " primitive " + std::to_string(dp.primitive);
    const std::string ext = std::string(kDraco) + " ";
    if (prim.mode != -1 && prim.mode != TINYGLTF_MODE_TRIANGLES && prim.mode != TINYGLTF_MODE_TRIANGLE_STRIP)
        return error(pname, "mode " + std::to_string(prim.mode) + " with " + kDraco +
                                ", expected TRIANGLES (4) or TRIANGLE_STRIP (5)");
    Status status;
    const std::vector<unsigned char>* source_data = dracoSource(dp, model, decoded, pname, ext, error, status);
    if (!source_data) return status;
    const tinygltf::BufferView& view = model.bufferViews[size_t(dp.buffer_view)];
    std::vector<DracoTarget> targets;
    uint64_t primitive_bytes = 0;
    status = dracoTargets(dp, prim, model, pname, ext, error, targets, primitive_bytes);
    if (!status.ok) return status;
    decoded.declared_bytes += primitive_bytes;
    if (decoded.declared_bytes > uint64_t(max_bytes))
        return error(pname, ext + "decoded data needs " + formatBytes(decoded.declared_bytes) +
                                ", more than the memory limit of " + formatBytes(uint64_t(max_bytes)));

    const std::string dname = "Draco data (buffer view " + std::to_string(dp.buffer_view) + ")";
    std::unique_ptr<draco::Mesh> mesh;
    status = decodeDracoMesh(source_data->data() + view.byteOffset, view.byteLength, pname, dname, error, mesh);
    if (!status.ok) return status;
    for (const DracoTarget& t : targets) {
        int accessor = t.accessor;
        const auto key = std::make_pair(int(dp.buffer_view), t.id);
        auto done = writes.written.find(key);
        if (done != writes.written.end() && done->second == accessor) continue;  // a primitive sharing the data
        if (t.id < 0)
            status = writeDracoIndices(*mesh, t, pname, dname, error, writes.taken, prim, model, decoded, accessor);
        else
            status = writeDracoAttribute(*mesh, t, pname, dname, ext, error, writes.taken, prim, model, decoded,
                                         accessor);
        if (!status.ok) return status;
        writes.written[key] = accessor;
        writes.taken.insert(accessor);
    }
    if (prim.indices < 0) {
        status = addDracoIndices(*mesh, pname, dname, error, prim, model, decoded);
        if (!status.ok) return status;
    }
    prim.extensions.erase(kDraco);
    return {};
}
#endif

// Appends the decoded buffer and removes from the model every trace of the extensions this build decodes:
// the model then holds plain data.
void finishDecodedModel(const std::set<int>& fallback, bool compressed, DecodedBuffer& decoded,
                        tinygltf::Model& model, DecodedViews& decoded_views) {
    if (!decoded.data.empty() || compressed) {
        tinygltf::Buffer plain;
        plain.data = std::move(decoded.data);
        model.buffers.push_back(std::move(plain));
    }
    decoded_views.storage_ratio.resize(model.bufferViews.size(), 1.0);
    decoded_views.decoded.resize(model.bufferViews.size(), 1);  // the views added for Draco data
    std::set<std::string> gone;
    std::string why;
    for (const char* name : {kMeshoptExt, kMeshoptKhr, kDraco})
        if (canDecodeExtension(name, why)) gone.insert(name);
    for (auto* list : {&model.extensionsUsed, &model.extensionsRequired})
        list->erase(std::remove_if(list->begin(), list->end(), [&](const std::string& s) { return gone.count(s) > 0; }),
                    list->end());
    for (int b : fallback) {
        model.buffers[size_t(b)].extensions.erase(kMeshoptExt);
        model.buffers[size_t(b)].extensions.erase(kMeshoptKhr);
    }
}

}  // namespace

Status decodeCompressed(const std::string& file, int64_t max_bytes, const CompressedInput& in, tinygltf::Model& model,
                        DecodedViews& decoded_views, std::vector<std::string>* warnings) {
    (void)warnings;
    const FileError error{file};
    const std::set<int> fallback = emptyFallbackBuffers(in.fallbacks, model);
    const std::vector<StoredMeshoptView>& views = in.views;
    const std::vector<DracoPrimitive>& primitives = in.primitives;
    decoded_views.storage_ratio.assign(model.bufferViews.size(), 1.0);
    decoded_views.decoded.assign(model.bufferViews.size(), 0);
    if (views.empty() && primitives.empty()) return {};

    DecodedBuffer decoded;
    decoded.index = int(model.buffers.size());
    // Meshopt: check every view, then size the output once and decode into it.
    for (const StoredMeshoptView& mv : views) {
        const Status status =
            checkMeshoptView(mv, in.fallbacks, fallback, model, max_bytes, error, decoded.declared_bytes);
        if (!status.ok) return status;
    }
#ifdef HYPERSKIN_WITH_MESHOPT
    Status status = decodeMeshoptViews(views, error, model, decoded, decoded_views);
    if (!status.ok) return status;
#else
    if (!views.empty()) return error("buffer view " + std::to_string(views[0].view), "meshopt is not built in");
#endif

    // Draco: decode each primitive, then write its accessors as plain views of the decoded buffer.
#ifdef HYPERSKIN_WITH_DRACO
    DracoWrites writes;
    for (const DracoPrimitive& dp : primitives) {
        const Status primitive_status = decodeDracoPrimitive(dp, max_bytes, error, model, decoded, writes);
        if (!primitive_status.ok) return primitive_status;
    }
#else
    if (!primitives.empty())
        return error(quoted("mesh", "", primitives[0].mesh) + " primitive " + std::to_string(primitives[0].primitive),
                     "Draco is not built in");
#endif

    finishDecodedModel(fallback, !views.empty() || !primitives.empty(), decoded, model, decoded_views);
    return {};
}

}  // namespace hyperskin
