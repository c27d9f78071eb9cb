// hyperskin: glTF / OBJ -> AnimatedMesh: load (tinygltf), validate, evaluate morph, skin and node animation
// per frame. API and license in hyperskin.h.
#include "import_compressed.h"
#include "internal.h"

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <set>
#include <sstream>

namespace hyperskin {

int componentSize(int component_type) {
    switch (component_type) {
        case TINYGLTF_COMPONENT_TYPE_BYTE:
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return 1;
        case TINYGLTF_COMPONENT_TYPE_SHORT:
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: return 2;
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT:
        case TINYGLTF_COMPONENT_TYPE_FLOAT: return 4;
        default: return 0;
    }
}

bool knownExtension(const std::string& name) {
    static const std::set<std::string> kKnown = {
        "KHR_draco_mesh_compression", "EXT_meshopt_compression", "EXT_mesh_gpu_instancing", "KHR_mesh_quantization",
        "KHR_texture_transform", "KHR_texture_basisu", "EXT_texture_webp", "EXT_texture_avif", "MSFT_texture_dds",
        "KHR_lights_punctual", "KHR_materials_variants", "KHR_xmp_json_ld", "KHR_animation_pointer",
        "EXT_lights_image_based"};
    return kKnown.count(name) > 0 || name.rfind("KHR_materials_", 0) == 0;
}

namespace {

namespace fs = std::filesystem;
using tinygltf::Accessor;
using tinygltf::Model;

// ---------------------------------------------------------------------------------------------
// Names for messages
// ---------------------------------------------------------------------------------------------

std::string baseName(const std::string& path) {
    std::string name = fs::path(path).filename().string();
    if (name.empty()) name = fs::path(path).parent_path().filename().string();
    return name.empty() ? path : name;
}

std::string quoted(const char* kind, const std::string& name, int index) {
    if (name.empty()) return std::string(kind) + " " + std::to_string(index);
    const std::string shown = clippedName(name);
    return std::string(kind) + " '" + shown + "'" + (shown.size() < name.size() ? " (" + std::to_string(index) + ")" : "");
}

std::string nodeName(const Model& m, int n) { return quoted("node", m.nodes[size_t(n)].name, n); }
std::string meshName(const Model& m, int n) { return quoted("mesh", m.meshes[size_t(n)].name, n); }
std::string animationName(const Model& m, int a) { return quoted("animation", m.animations[size_t(a)].name, a); }

std::string primitiveName(const Model& m, int mesh, int primitive) {
    return meshName(m, mesh) + " primitive " + std::to_string(primitive);
}

std::string instanceLabel(const Model& m, int node, int mesh, int primitive) {
    return nodeName(m, node) + " " + primitiveName(m, mesh, primitive);
}

const char* typeName(int type) {
    switch (type) {
        case TINYGLTF_TYPE_SCALAR: return "SCALAR";
        case TINYGLTF_TYPE_VEC2: return "VEC2";
        case TINYGLTF_TYPE_VEC3: return "VEC3";
        case TINYGLTF_TYPE_VEC4: return "VEC4";
        case TINYGLTF_TYPE_MAT2: return "MAT2";
        case TINYGLTF_TYPE_MAT3: return "MAT3";
        case TINYGLTF_TYPE_MAT4: return "MAT4";
        default: return "unknown type";
    }
}

const char* componentName(int component_type) {
    switch (component_type) {
        case TINYGLTF_COMPONENT_TYPE_BYTE: return "byte";
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return "unsigned byte";
        case TINYGLTF_COMPONENT_TYPE_SHORT: return "short";
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: return "unsigned short";
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: return "unsigned int";
        case TINYGLTF_COMPONENT_TYPE_FLOAT: return "float";
        case TINYGLTF_COMPONENT_TYPE_DOUBLE: return "double";
        default: return "unknown component type";
    }
}

std::string describeAccessor(const Accessor& a) {
    std::string s = std::string(typeName(a.type)) + " " + componentName(a.componentType);
    if (a.normalized) s += " normalized";
    return s;
}

std::string formatBytes(int64_t bytes) {
    std::ostringstream s;
    s.precision(3);
    s << double(bytes) / double(1 << 20) << " MiB";
    return s.str();
}

// ---------------------------------------------------------------------------------------------
// Accessor layout and decoding (ranges are checked by validateData before any decoding)
// ---------------------------------------------------------------------------------------------

int componentCount(int type) {
    switch (type) {
        case TINYGLTF_TYPE_SCALAR: return 1;
        case TINYGLTF_TYPE_VEC2: return 2;
        case TINYGLTF_TYPE_VEC3: return 3;
        case TINYGLTF_TYPE_VEC4: return 4;
        case TINYGLTF_TYPE_MAT2: return 4;
        case TINYGLTF_TYPE_MAT3: return 9;
        case TINYGLTF_TYPE_MAT4: return 16;
        default: return 0;
    }
}

// Bytes of one element in a tightly packed layout. Matrices of 1- and 2-byte components have
// column padding (glTF data alignment rule).
uint64_t elementSize(int type, int component_type) {
    const int c = componentSize(component_type);
    if (type == TINYGLTF_TYPE_MAT2 && c == 1) return 8;
    if (type == TINYGLTF_TYPE_MAT3 && c == 1) return 12;
    if (type == TINYGLTF_TYPE_MAT3 && c == 2) return 24;
    return uint64_t(c) * uint64_t(componentCount(type));
}

// Byte offset of component `c` inside an element (column padding of small matrices).
uint64_t componentOffset(int type, int component_type, int c) {
    const int size = componentSize(component_type);
    if ((type == TINYGLTF_TYPE_MAT2 && size == 1) || (type == TINYGLTF_TYPE_MAT3 && size <= 2)) {
        const int rows = type == TINYGLTF_TYPE_MAT2 ? 2 : 3;
        const int column_bytes = ((rows * size + 3) / 4) * 4;
        return uint64_t((c / rows) * column_bytes + (c % rows) * size);
    }
    return uint64_t(c) * uint64_t(size);
}

double readComponent(const unsigned char* p, int component_type, bool normalized) {
    switch (component_type) {
        case TINYGLTF_COMPONENT_TYPE_BYTE: {
            int8_t v;
            std::memcpy(&v, p, 1);
            return normalized ? std::max(v / 127.0, -1.0) : double(v);
        }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: {
            uint8_t v;
            std::memcpy(&v, p, 1);
            return normalized ? v / 255.0 : double(v);
        }
        case TINYGLTF_COMPONENT_TYPE_SHORT: {
            int16_t v;
            std::memcpy(&v, p, 2);
            return normalized ? std::max(v / 32767.0, -1.0) : double(v);
        }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
            uint16_t v;
            std::memcpy(&v, p, 2);
            return normalized ? v / 65535.0 : double(v);
        }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
            uint32_t v;
            std::memcpy(&v, p, 4);
            return normalized ? v / 4294967295.0 : double(v);
        }
        case TINYGLTF_COMPONENT_TYPE_FLOAT: {
            float v;
            std::memcpy(&v, p, 4);
            return double(v);
        }
        default: return 0;
    }
}

// Reads the element values of a validated accessor into out (count * components), applying the
// normalized-integer rule (unless raw) and sparse substitution.
template <typename T>
void decodeAccessor(const Model& model, int index, std::vector<T>& out, bool raw = false) {
    const Accessor& a = model.accessors[size_t(index)];
    const bool normalized = a.normalized && !raw;
    const int comps = componentCount(a.type);
    out.assign(a.count * size_t(comps), T(0));
    if (a.bufferView >= 0) {
        const tinygltf::BufferView& view = model.bufferViews[size_t(a.bufferView)];
        const unsigned char* base = model.buffers[size_t(view.buffer)].data.data() + view.byteOffset + a.byteOffset;
        const uint64_t stride = view.byteStride ? view.byteStride : elementSize(a.type, a.componentType);
        for (size_t i = 0; i < a.count; ++i)
            for (int c = 0; c < comps; ++c)
                out[i * size_t(comps) + size_t(c)] = T(readComponent(
                    base + i * stride + componentOffset(a.type, a.componentType, c), a.componentType, normalized));
    }
    if (a.sparse.isSparse) {
        const auto& si = a.sparse.indices;
        const auto& sv = a.sparse.values;
        const tinygltf::BufferView& iview = model.bufferViews[size_t(si.bufferView)];
        const tinygltf::BufferView& vview = model.bufferViews[size_t(sv.bufferView)];
        const unsigned char* ip =
            model.buffers[size_t(iview.buffer)].data.data() + iview.byteOffset + size_t(si.byteOffset);
        const unsigned char* vp =
            model.buffers[size_t(vview.buffer)].data.data() + vview.byteOffset + size_t(sv.byteOffset);
        const uint64_t isize = uint64_t(componentSize(si.componentType));
        const uint64_t esize = elementSize(a.type, a.componentType);
        for (int k = 0; k < a.sparse.count; ++k) {
            const size_t i = size_t(readComponent(ip + uint64_t(k) * isize, si.componentType, false));
            for (int c = 0; c < comps; ++c)
                out[i * size_t(comps) + size_t(c)] =
                    T(readComponent(vp + uint64_t(k) * esize + componentOffset(a.type, a.componentType, c),
                                    a.componentType, normalized));
        }
    }
}

// The values of a validated accessor without a buffer view, as far as they differ: its sparse values, and one
// element of zeros where some element is not substituted (glTF: the others are zeros). Their bounds and
// finiteness are the accessor's, without decoding `count` elements (a 2 KB file can declare 2e8 of them).
template <typename T>
void decodeViewless(const Model& model, int index, std::vector<T>& out, bool raw = false) {
    const Accessor& a = model.accessors[size_t(index)];
    const size_t comps = size_t(componentCount(a.type));
    const size_t substituted = a.sparse.isSparse ? size_t(a.sparse.count) : 0;
    out.assign((substituted + (a.count > substituted ? 1 : 0)) * comps, T(0));
    if (!a.sparse.isSparse) return;
    const auto& sv = a.sparse.values;
    const tinygltf::BufferView& vview = model.bufferViews[size_t(sv.bufferView)];
    const unsigned char* vp = model.buffers[size_t(vview.buffer)].data.data() + vview.byteOffset + size_t(sv.byteOffset);
    const uint64_t esize = elementSize(a.type, a.componentType);
    for (size_t k = 0; k < substituted; ++k)
        for (size_t c = 0; c < comps; ++c)
            out[k * comps + c] = T(readComponent(vp + k * esize + componentOffset(a.type, a.componentType, int(c)),
                                                 a.componentType, a.normalized && !raw));
}

// end = offset + (count - 1) * stride + element, false on overflow. count 0 gives end = offset.
bool byteRangeEnd(uint64_t offset, uint64_t count, uint64_t stride, uint64_t element, uint64_t& end) {
    const uint64_t kMax = std::numeric_limits<uint64_t>::max() / 4;
    if (count == 0) {
        end = offset;
        return offset < kMax;
    }
    if (stride > 0 && count - 1 > (kMax - element) / stride) return false;
    end = (count - 1) * stride + element;
    if (offset > kMax - end) return false;
    end += offset;
    return true;
}

std::string rangeText(uint64_t begin, uint64_t end) { return std::to_string(begin) + ".." + std::to_string(end); }

// ---------------------------------------------------------------------------------------------
// Loading: bytes, GLB header, URI checks, tinygltf with encoded images and a folder-bound file system
// ---------------------------------------------------------------------------------------------

struct FsContext {
    fs::path base;               // the input's folder ("" = current directory)
    int64_t external_bytes = 0;  // sizes of the external files read
};

bool insideFolder(const fs::path& base, const std::string& path) {
    const fs::path p = fs::path(path).lexically_normal();
    fs::path rel;
    if (base.empty()) {
        if (p.is_absolute() || p.has_root_name()) return false;
        rel = p;
    } else {
        rel = p.lexically_relative(base.lexically_normal());
    }
    if (rel.empty()) return false;
    for (const auto& part : rel)
        if (part == "..") return false;
    return true;
}

bool fsFileExists(const std::string& path, void* user) {
    const auto* ctx = static_cast<const FsContext*>(user);
    if (!insideFolder(ctx->base, path)) return false;
    std::error_code ec;
    return fs::is_regular_file(path, ec);
}

std::string fsExpandFilePath(const std::string& path, void*) { return path; }

bool fsReadWholeFile(std::vector<unsigned char>* out, std::string* err, const std::string& path, void* user) {
    auto* ctx = static_cast<FsContext*>(user);
    if (!insideFolder(ctx->base, path)) {
        if (err) *err += "outside the input's folder";
        return false;
    }
    std::ifstream in(path, std::ios::binary);
    if (!in) {
        if (err) *err += "cannot open";
        return false;
    }
    in.seekg(0, std::ios::end);
    const std::streamoff size = in.tellg();
    in.seekg(0, std::ios::beg);
    if (size < 0) {
        if (err) *err += "cannot read";
        return false;
    }
    out->resize(size_t(size));
    if (size > 0 && !in.read(reinterpret_cast<char*>(out->data()), size)) {
        if (err) *err += "cannot read";
        return false;
    }
    ctx->external_bytes += int64_t(size);
    return true;
}

bool fsWriteWholeFile(std::string* err, const std::string&, const std::vector<unsigned char>&, void*) {
    if (err) *err += "the importer does not write files";
    return false;
}

// Keeps images encoded so export can pass them through byte for byte. Images in buffer views are
// copied after validation (tinygltf hands them over before any range check).
bool keepEncodedImage(tinygltf::Image* image, const int, std::string*, std::string*, int, int,
                      const unsigned char* bytes, int size, void*) {
    image->as_is = true;
    if (image->bufferView < 0 && bytes && size > 0) image->image.assign(bytes, bytes + size);
    return true;
}

std::string percentDecode(const std::string& s) {
    std::string out;
    for (size_t i = 0; i < s.size(); ++i) {
        if (s[i] == '%' && i + 2 < s.size() && std::isxdigit(static_cast<unsigned char>(s[i + 1])) &&
            std::isxdigit(static_cast<unsigned char>(s[i + 2]))) {
            out += char(std::stoi(s.substr(i + 1, 2), nullptr, 16));
            i += 2;
        } else {
            out += s[i];
        }
    }
    return out;
}

// A buffer or image URI must be a data: URI or a relative path that stays inside the input's folder.
std::string checkUri(const std::string& uri) {
    if (uri.compare(0, 5, "data:") == 0) return "";
    const std::string path = percentDecode(uri);
    if (path.empty()) return "";
    const size_t colon = path.find(':');
    const size_t slash = path.find_first_of("/\\");
    if (colon != std::string::npos && (slash == std::string::npos || colon < slash))
        return "uri '" + uri + "' is not a relative file path (only data: URIs and files next to the input are read)";
    if (path[0] == '/' || path[0] == '\\')
        return "uri '" + uri + "' is an absolute path, expected a path inside the input's folder";
    size_t start = 0;
    while (start <= path.size()) {
        size_t end = path.find_first_of("/\\", start);
        if (end == std::string::npos) end = path.size();
        if (path.compare(start, end - start, "..") == 0 && end - start == 2)
            return "uri '" + uri + "' points outside the input's folder ('..')";
        start = end + 1;
    }
    return "";
}

// tinygltf hands an image's buffer view to the image loader before any range check: check it here.
Status checkImageView(const std::string& file, const nlohmann::json& root, const nlohmann::json& image, int index) {
    auto view_index = image.find("bufferView");
    if (view_index == image.end()) return {};
    const std::string object = file + ": image " + std::to_string(index) + ": ";
    auto views = root.find("bufferViews");
    auto buffers = root.find("buffers");
    if (!view_index->is_number_unsigned() || views == root.end() || !views->is_array() ||
        view_index->get<uint64_t>() >= views->size())
        return Status::error(object + "buffer view " + view_index->dump() + " does not exist");
    const auto& view = (*views)[view_index->get<size_t>()];
    auto number = [](const nlohmann::json& o, const char* key) -> int64_t {
        auto v = o.is_object() ? o.find(key) : o.end();
        return v != o.end() && v->is_number_unsigned()
                   ? int64_t(std::min<uint64_t>(v->get<uint64_t>(), uint64_t(1) << 60))
                   : -1;
    };
    const int64_t buffer = number(view, "buffer"), offset = std::max<int64_t>(0, number(view, "byteOffset"));
    const int64_t length = number(view, "byteLength");
    if (buffer < 0 || length < 1 || buffers == root.end() || !buffers->is_array() ||
        uint64_t(buffer) >= buffers->size())
        return Status::error(object + "buffer view " + view_index->dump() + " is not a valid buffer view");
    const int64_t buffer_length = number((*buffers)[size_t(buffer)], "byteLength");
    if (offset + length > buffer_length)
        return Status::error(object + "buffer view " + view_index->dump() + " byte range " +
                             rangeText(uint64_t(offset), uint64_t(offset + length)) + " exceeds buffer " +
                             std::to_string(buffer) + " length " + std::to_string(buffer_length));
    return {};
}

// Buffer and image URIs must stay inside `base` (the input's folder); a missing buffer file is an error.
Status checkUris(const std::string& file, const nlohmann::json& root, const fs::path& base,
                 std::vector<std::string>* warnings) {
    for (const char* kind : {"buffers", "images"}) {
        auto it = root.find(kind);
        if (it == root.end() || !it->is_array()) continue;
        for (size_t i = 0; i < it->size(); ++i) {
            const auto& item = (*it)[i];
            if (!item.is_object()) continue;
            if (kind[0] == 'i') {
                Status st = checkImageView(file, root, item, int(i));
                if (!st.ok) return st;
            }
            auto uri = item.find("uri");
            if (uri == item.end() || !uri->is_string()) continue;
            const std::string text = uri->get<std::string>();
            const std::string object = std::string(kind).substr(0, std::strlen(kind) - 1) + " " + std::to_string(i);
            const std::string why = checkUri(text);
            if (!why.empty()) return Status::error(file + ": " + object + ": " + why);
            if (text.compare(0, 5, "data:") == 0) continue;
            std::error_code ec;
            const fs::path target = base / percentDecode(text);
            if (fs::exists(target, ec) && !fs::is_regular_file(target, ec))
                return Status::error(file + ": " + object + ": uri '" + text + "' is " +
                                     (fs::is_directory(target, ec) ? "a folder" : "not a regular file") +
                                     ", expected a file");
            if (!fs::is_regular_file(target, ec)) {
                if (kind[0] == 'b')
                    return Status::error(file + ": " + object + ": file '" + text + "' not found next to the input");
                if (warnings)
                    warnings->push_back(object + ": file '" + text + "' not found next to the input; keeping its uri");
            }
        }
    }
    return {};
}

uint32_t readU32(const unsigned char* p) {
    return uint32_t(p[0]) | (uint32_t(p[1]) << 8) | (uint32_t(p[2]) << 16) | (uint32_t(p[3]) << 24);
}

// Checks the GLB header (its first 12 bytes) against the file size; out: length (the declared length).
Status checkGlbHeader(const std::string& file, const unsigned char* header, uint64_t size, uint64_t& length) {
    const uint32_t version = readU32(header + 4);
    length = readU32(header + 8);
    if (version != 2) return Status::error(file + ": GLB version " + std::to_string(version) + ", expected 2");
    if (length > size)
        return Status::error(file + ": truncated GLB: header length " + std::to_string(length) + " exceeds file size " +
                             std::to_string(size));
    if (length < 20) return Status::error(file + ": GLB header length " + std::to_string(length) + " is below 20");
    return {};
}

// Checks the GLB container; out: length (the GLB's declared length) and the JSON chunk text.
Status checkGlb(const std::string& file, const std::vector<unsigned char>& bytes, uint64_t& length, std::string& json) {
    const uint64_t size = bytes.size();
    if (size < 20)
        return Status::error(file + ": truncated GLB: " + std::to_string(size) +
                             " bytes, expected at least 20 (header and JSON chunk header)");
    Status st = checkGlbHeader(file, bytes.data(), size, length);
    if (!st.ok) return st;
    const uint64_t json_length = readU32(&bytes[12]);
    if (readU32(&bytes[16]) != 0x4E4F534Au) return Status::error(file + ": GLB chunk 0 is not JSON");
    if (json_length == 0 || 20 + json_length > length)
        return Status::error(file + ": GLB JSON chunk length " + std::to_string(json_length) +
                             " runs past the end of the file (" + std::to_string(length) + " bytes)");
    // Chunk 1 starts right after the JSON chunk (whose length the spec pads to 4), as tinygltf reads it.
    const uint64_t pos = 20 + json_length;
    if (pos < length) {
        if (pos + 8 > length)
            return Status::error(file + ": GLB chunk header at byte " + std::to_string(pos) + " is truncated");
        const uint64_t chunk_length = readU32(&bytes[size_t(pos)]);
        if (pos + 8 + chunk_length > length)
            return Status::error(file + ": GLB chunk 1 length " + std::to_string(chunk_length) +
                                 " runs past the end of the file (" + std::to_string(length) + " bytes)");
    }
    json.assign(reinterpret_cast<const char*>(&bytes[20]), size_t(json_length));
    return {};
}

bool isGlb(const unsigned char* bytes, size_t n) { return n >= 4 && std::memcmp(bytes, "glTF", 4) == 0; }

// Position of a glTF text's first character after white space and a UTF-8 byte order mark (n if none).
size_t jsonStart(const unsigned char* bytes, size_t n) {
    size_t first = 0;
    while (first < n && std::isspace(bytes[first])) ++first;
    if (n >= first + 3 && bytes[first] == 0xEF && bytes[first + 1] == 0xBB && bytes[first + 2] == 0xBF) first += 3;
    while (first < n && std::isspace(bytes[first])) ++first;
    return first;
}

Status notGltf(const std::string& file, const unsigned char* bytes, size_t n) {
    std::string magic;
    for (size_t i = 0; i < std::min<size_t>(4, n); ++i) magic += std::isprint(bytes[i]) ? char(bytes[i]) : '?';
    return Status::error(file + ": not a glTF file: starts with '" + magic +
                         "', expected the GLB magic 'glTF' or a JSON object");
}

Status readBytes(const std::string& path, const std::string& file, int64_t max_bytes, std::vector<unsigned char>& out) {
    std::error_code ec;
    if (fs::is_directory(path, ec)) return Status::error(file + ": is a folder, expected a .glb or .gltf file");
    if (!fs::exists(path, ec)) return Status::error(file + ": cannot open: no such file");
    const auto size = fs::file_size(path, ec);
    if (ec) return Status::error(file + ": cannot read: " + ec.message());
    if (int64_t(size) > max_bytes || size > std::numeric_limits<uint32_t>::max())
        return Status::error(file + ": " + std::to_string(size) + " bytes, more than the limit of " +
                             formatBytes(std::min<int64_t>(max_bytes, std::numeric_limits<uint32_t>::max())));
    std::ifstream in(path, std::ios::binary);
    if (!in) return Status::error(file + ": cannot open for reading");
    // The first bytes tell a file that is neither GLB nor JSON, or a GLB header that disagrees with the
    // file size, before a large file is read whole.
    unsigned char start[64];
    const size_t head = size_t(std::min<uintmax_t>(size, sizeof(start)));
    if (head > 0 && !in.read(reinterpret_cast<char*>(start), std::streamsize(head)))
        return Status::error(file + ": cannot read");
    if (isGlb(start, head) && head >= 12) {
        uint64_t length = 0;
        Status st = checkGlbHeader(file, start, size, length);
        if (!st.ok) return st;
    } else if (!isGlb(start, head)) {
        const size_t first = jsonStart(start, head);
        if (first + 3 <= head && start[first] != '{') return notGltf(file, start, head);
    }
    out.resize(size_t(size));
    if (head > 0) std::memcpy(out.data(), start, head);
    if (size > head && !in.read(reinterpret_cast<char*>(out.data() + head), std::streamsize(size - head)))
        return Status::error(file + ": cannot read");
    return {};
}

std::string joinLines(std::string text) {
    while (!text.empty() && (text.back() == '\n' || text.back() == '\r')) text.pop_back();
    std::string out;
    for (char c : text) {
        if (c == '\r') continue;
        out += c == '\n' ? std::string("; ") : std::string(1, c);
    }
    return out;
}

// tinygltf and nlohmann parse and copy JSON recursively: deep nesting overflows the stack (and deep
// extras take minutes and gigabytes to carry over). Refuses text nested deeper than kMaxJsonDepth
// arrays and objects (strings skipped) before any parser sees it.
constexpr int kMaxJsonDepth = 256;

Status checkJsonDepth(const std::string& file, const std::string& text) {
    int depth = 0;
    bool in_string = false;
    for (size_t i = 0; i < text.size(); ++i) {
        const char c = text[i];
        if (in_string) {
            if (c == '\\')
                ++i;
            else if (c == '"')
                in_string = false;
        } else if (c == '"') {
            in_string = true;
        } else if (c == '[' || c == '{') {
            if (++depth > kMaxJsonDepth)
                return Status::error(file + ": JSON nests deeper than " + std::to_string(kMaxJsonDepth) +
                                     " arrays and objects (at byte " + std::to_string(i) + ")");
        } else if (c == ']' || c == '}') {
            --depth;
        }
    }
    return {};
}

// tinygltf reads indices and enums as int (2^40 becomes 0) and takes a negative or fractional byte offset,
// stride, length or count, or an index of the wrong JSON type, as absent. Checks them in the JSON first, by
// property name (extras and extensions are not glTF's and are left to their readers).
enum class IntegerProperty { kNone, kIndex, kIndexArray, kIndexMap, kIndexMaps, kSize };

IntegerProperty integerProperty(const std::string& key, bool top_level) {
    static const std::set<std::string> kIndex = {
        "scene",   "camera", "skin",     "mesh",     "node",      "sampler",     "source",
        "index",   "input",  "output",   "buffer",   "bufferView", "indices",    "material",
        "skeleton", "inverseBindMatrices", "texCoord", "componentType", "mode", "magFilter", "minFilter",
        "wrapS",   "wrapT"};
    if (kIndex.count(key)) return IntegerProperty::kIndex;
    if (key == "children" || key == "joints" || (key == "nodes" && !top_level)) return IntegerProperty::kIndexArray;
    if (key == "attributes") return IntegerProperty::kIndexMap;
    if (key == "targets") return IntegerProperty::kIndexMaps;
    if (key == "byteOffset" || key == "byteLength" || key == "byteStride" || key == "count")
        return IntegerProperty::kSize;
    return IntegerProperty::kNone;
}

// A JSON location, spelled out only for a message.
struct JsonPath {
    const JsonPath* parent;
    const std::string* key;  // null: array element `index`
    size_t index;
    std::string text() const {
        std::string head = parent ? parent->text() : std::string();
        if (!key) return head + "[" + std::to_string(index) + "]";
        return head.empty() ? clippedName(*key) : head + "." + clippedName(*key);
    }
};

std::string jsonValueText(const nlohmann::json& v) {
    if (v.is_object()) return v.empty() ? "an empty object" : "an object";
    if (v.is_array()) return v.empty() ? "an empty array" : "an array";
    const std::string text = v.dump();
    return text.size() > 40 ? text.substr(0, 40) + "..." : text;
}

// JSON (an extension object, extras) as a tinygltf value, as tinygltf would have read it.
tinygltf::Value tinygltfValue(const nlohmann::json& v) {
    if (v.is_boolean()) return tinygltf::Value(v.get<bool>());
    if (v.is_number_integer() && v.get<int64_t>() >= std::numeric_limits<int>::min() &&
        v.get<int64_t>() <= std::numeric_limits<int>::max())
        return tinygltf::Value(int(v.get<int64_t>()));
    if (v.is_number()) return tinygltf::Value(v.get<double>());
    if (v.is_string()) return tinygltf::Value(v.get<std::string>());
    if (v.is_array()) {
        tinygltf::Value::Array array;
        for (const nlohmann::json& element : v) array.push_back(tinygltfValue(element));
        return tinygltf::Value(std::move(array));
    }
    if (v.is_object()) {
        tinygltf::Value::Object object;
        for (auto it = v.begin(); it != v.end(); ++it) object[it.key()] = tinygltfValue(it.value());
        return tinygltf::Value(std::move(object));
    }
    return tinygltf::Value();
}

// Animation channels whose target names no node but has extensions (KHR_animation_pointer: the pointer says what
// it animates). tinygltf (2.x) requires target.node and leaves such a channel out; per animation, the channel's
// index among the channels the model holds and the channel as tinygltf would have read it, so that restoreExtensionChannels can put it back
// (export carries it over). A channel with neither node nor extensions animates nothing and stays out.
using ExtensionChannels = std::vector<std::vector<std::pair<size_t, tinygltf::AnimationChannel>>>;

ExtensionChannels extensionChannels(const nlohmann::json& root) {
    ExtensionChannels found;
    if (!root.contains("animations") || !root["animations"].is_array()) return found;
    for (const nlohmann::json& animation : root["animations"]) {
        found.emplace_back();
        if (!animation.is_object() || !animation.contains("channels") || !animation["channels"].is_array()) continue;
        const nlohmann::json& channels = animation["channels"];
        size_t kept = 0;  // channels before this one that the model will hold
        for (size_t c = 0; c < channels.size(); ++c) {
            const nlohmann::json& channel = channels[c];
            if (!channel.is_object() || !channel.contains("target") || !channel["target"].is_object()) continue;
            const nlohmann::json& target = channel["target"];
            if (target.contains("node")) {
                ++kept;
                continue;
            }
            if (!target.contains("extensions") || !target["extensions"].is_object() ||
                target["extensions"].empty() || !target.contains("path") || !target["path"].is_string() ||
                !channel.contains("sampler") || !channel["sampler"].is_number_integer())
                continue;
            tinygltf::AnimationChannel parsed;
            parsed.sampler = int(channel["sampler"].get<int64_t>());
            parsed.target_node = -1;
            parsed.target_path = target["path"].get<std::string>();
            for (auto it = target["extensions"].begin(); it != target["extensions"].end(); ++it)
                parsed.target_extensions[it.key()] = tinygltfValue(it.value());
            if (channel.contains("extras")) parsed.extras = tinygltfValue(channel["extras"]);
            if (channel.contains("extensions") && channel["extensions"].is_object())
                for (auto it = channel["extensions"].begin(); it != channel["extensions"].end(); ++it)
                    parsed.extensions[it.key()] = tinygltfValue(it.value());
            found.back().emplace_back(kept++, std::move(parsed));
        }
    }
    return found;
}

// Puts the channels of extensionChannels back where the file has them (tinygltf kept the others in file order).
void restoreExtensionChannels(ExtensionChannels& found, tinygltf::Model& model) {
    for (size_t a = 0; a < found.size() && a < model.animations.size(); ++a)
        for (auto& [index, channel] : found[a]) {
            std::vector<tinygltf::AnimationChannel>& channels = model.animations[a].channels;
            channels.insert(channels.begin() + std::ptrdiff_t(std::min(index, channels.size())), std::move(channel));
        }
}

Status checkJsonIntegers(const std::string& file, const nlohmann::json& value, const JsonPath* path, bool sparse) {
    constexpr int64_t kIntMax = std::numeric_limits<int32_t>::max();
    auto integer = [&](const nlohmann::json& v, const JsonPath& at, bool index, bool in_sparse) -> Status {
        const int64_t limit = index || in_sparse ? kIntMax : std::numeric_limits<int64_t>::max();
        if (v.is_number_unsigned() && v.get<uint64_t>() <= uint64_t(limit)) return {};
        if (v.is_number_integer() && !v.is_number_unsigned() && v.get<int64_t>() >= 0) return {};
        return Status::error(file + ": " + at.text() + " is " + jsonValueText(v) + ", expected " +
                             (index            ? "an index 0.." + std::to_string(limit)
                              : in_sparse      ? "an integer 0.." + std::to_string(limit)
                                               : std::string("a non-negative integer")));
    };
    // An attribute map: {"NAME": accessor index, ...}.
    auto indexMap = [&](const nlohmann::json& v, const JsonPath& at) -> Status {
        if (!v.is_object())
            return Status::error(file + ": " + at.text() + " is " + jsonValueText(v) + ", expected an object");
        for (auto e = v.begin(); e != v.end(); ++e) {
            Status st = integer(e.value(), JsonPath{&at, &e.key(), 0}, true, false);
            if (!st.ok) return st;
        }
        return {};
    };
    if (value.is_array()) {
        for (size_t i = 0; i < value.size(); ++i) {
            if (!value[i].is_structured()) continue;
            const JsonPath at{path, nullptr, i};
            Status st = checkJsonIntegers(file, value[i], &at, sparse);
            if (!st.ok) return st;
        }
        return {};
    }
    if (!value.is_object()) return {};
    for (auto it = value.begin(); it != value.end(); ++it) {
        const std::string& key = it.key();
        const nlohmann::json& v = it.value();
        if (key == "extras" || key == "extensions") continue;
        const JsonPath at{path, &key, 0};
        const bool in_sparse = sparse || key == "sparse";
        Status st;
        switch (integerProperty(key, path == nullptr)) {
            case IntegerProperty::kIndex:
                if (key == "indices" && v.is_object()) {  // an accessor's sparse indices
                    st = checkJsonIntegers(file, v, &at, in_sparse);
                    break;
                }
                st = integer(v, at, true, in_sparse);
                break;
            case IntegerProperty::kSize: st = integer(v, at, false, in_sparse); break;
            case IntegerProperty::kIndexArray:
            case IntegerProperty::kIndexMaps:
                if (!v.is_array()) {
                    st = Status::error(file + ": " + at.text() + " is " + jsonValueText(v) + ", expected an array");
                    break;
                }
                for (size_t i = 0; i < v.size() && st.ok; ++i) {
                    const JsonPath element{&at, nullptr, i};
                    st = key == "targets" ? indexMap(v[i], element) : integer(v[i], element, true, false);
                }
                break;
            case IntegerProperty::kIndexMap: st = indexMap(v, at); break;
            case IntegerProperty::kNone:
                if (v.is_structured()) st = checkJsonIntegers(file, v, &at, in_sparse);
                break;
        }
        if (!st.ok) return st;
    }
    return {};
}

// tinygltf takes a required property that is missing or of the wrong JSON type as absent or empty: a skin
// without joints fails with no message, an odd byteStride with tinygltf's own text, and an animation without
// channels, a channel without a target or a mesh without primitives load and are written back invalid. Checks,
// in the JSON, the properties glTF requires of the objects hyperskin reads or carries over, and the numbers of
// a camera (which export writes back).
Status checkJsonShape(const std::string& file, const nlohmann::json& root) {
    auto fail = [&](const std::string& at, const nlohmann::json* v, const std::string& expected) {
        if (!v) return Status::error(file + ": " + at + " is missing (glTF requires it)");
        return Status::error(file + ": " + at + " is " + jsonValueText(*v) + ", expected " + expected);
    };
    // Property `key` of `object` (at `at`): 'a' array (non-empty where `nonempty`), 'o' object (non-empty
    // where `nonempty`), 's' string, 'n' number. Absent is fine unless `required`.
    auto need = [&](const nlohmann::json& object, const std::string& at, const char* key, char kind, bool required,
                    bool nonempty) -> Status {
        const std::string where = at + "." + key;
        auto it = object.find(key);
        if (it == object.end()) return required ? fail(where, nullptr, "") : Status{};
        const nlohmann::json& v = *it;
        const bool ok = kind == 'a'   ? v.is_array() && !(nonempty && v.empty())
                        : kind == 'o' ? v.is_object() && !(nonempty && v.empty())
                        : kind == 's' ? v.is_string()
                                      : v.is_number();
        if (ok) return {};
        const char* what = kind == 'a'   ? (nonempty ? "a non-empty array" : "an array")
                           : kind == 'o' ? (nonempty ? "a non-empty object" : "an object")
                           : kind == 's' ? "a string"
                                         : "a number";
        return fail(where, &v, what);
    };
    auto number = [&](const nlohmann::json& object, const std::string& at, const char* key, bool required,
                      double above, bool or_equal, const char* expected) -> Status {
        Status st = need(object, at, key, 'n', required, false);
        if (!st.ok || !object.contains(key)) return st;
        const double x = object[key].get<double>();
        if (x > above || (or_equal && x == above)) return {};
        return fail(at + "." + key, &object[key], expected);
    };
    static const char* const kArrays[] = {"accessors", "animations", "buffers",  "bufferViews", "cameras",
                                          "images",    "materials",  "meshes",   "nodes",       "samplers",
                                          "scenes",    "skins",      "textures"};
    for (const char* key : kArrays) {
        auto it = root.find(key);
        if (it == root.end()) continue;
        if (!it->is_array()) return fail(key, &*it, "an array");
        for (size_t i = 0; i < it->size(); ++i)
            if (!(*it)[i].is_object()) return fail(std::string(key) + "[" + std::to_string(i) + "]", &(*it)[i], "an object");
    }
    auto each = [&](const char* key, const std::function<Status(const nlohmann::json&, const std::string&)>& f) {
        auto it = root.find(key);
        if (it == root.end()) return Status{};
        for (size_t i = 0; i < it->size(); ++i) {
            Status st = f((*it)[i], std::string(key) + "[" + std::to_string(i) + "]");
            if (!st.ok) return st;
        }
        return Status{};
    };
    for (const char* key : {"extensionsUsed", "extensionsRequired"}) {  // names, each once
        auto it = root.find(key);
        if (it == root.end()) continue;
        if (!it->is_array()) return fail(key, &*it, "an array of extension names");
        std::set<std::string> seen;
        for (size_t i = 0; i < it->size(); ++i) {
            const std::string at = std::string(key) + "[" + std::to_string(i) + "]";
            if (!(*it)[i].is_string()) return fail(at, &(*it)[i], "an extension name");
            if (!seen.insert((*it)[i].get<std::string>()).second)
                return fail(at, &(*it)[i], "each extension once (it is listed before)");
        }
    }
    Status st = need(root, "glTF", "asset", 'o', true, false);
    if (st.ok) st = need(root["asset"], "asset", "version", 's', true, false);
    if (st.ok) st = each("accessors", [&](const nlohmann::json& a, const std::string& at) {
        Status s = need(a, at, "componentType", 'n', true, false);
        if (s.ok) s = need(a, at, "count", 'n', true, false);
        if (s.ok) s = need(a, at, "type", 's', true, false);
        static const std::set<std::string> kTypes = {"SCALAR", "VEC2", "VEC3", "VEC4", "MAT2", "MAT3", "MAT4"};
        if (s.ok && !kTypes.count(a["type"].get<std::string>()))
            s = fail(at + ".type", &a["type"], "SCALAR, VEC2, VEC3, VEC4, MAT2, MAT3 or MAT4");
        static const std::set<int64_t> kComponents = {5120, 5121, 5122, 5123, 5125, 5126};
        if (s.ok && !(a["componentType"].is_number_integer() && kComponents.count(a["componentType"].get<int64_t>())))
            s = fail(at + ".componentType", &a["componentType"], "5120, 5121, 5122, 5123, 5125 or 5126");
        if (s.ok) s = need(a, at, "sparse", 'o', false, false);
        if (s.ok && a.contains("sparse")) {
            const nlohmann::json& sparse = a["sparse"];
            const std::string sat = at + ".sparse";
            s = need(sparse, sat, "count", 'n', true, false);
            for (const char* part : {"indices", "values"}) {
                if (s.ok) s = need(sparse, sat, part, 'o', true, false);
                if (s.ok) s = need(sparse[part], sat + "." + part, "bufferView", 'n', true, false);
            }
            if (s.ok) s = need(sparse["indices"], sat + ".indices", "componentType", 'n', true, false);
        }
        for (const char* bound : {"min", "max"}) {
            if (s.ok) s = need(a, at, bound, 'a', false, true);
            if (!s.ok || !a.contains(bound)) continue;
            for (size_t c = 0; c < a[bound].size() && s.ok; ++c)
                if (!a[bound][c].is_number())
                    s = fail(at + "." + bound + "[" + std::to_string(c) + "]", &a[bound][c], "a number");
        }
        return s;
    });
    if (st.ok) st = each("animations", [&](const nlohmann::json& a, const std::string& at) {
        Status s = need(a, at, "channels", 'a', true, true);
        if (s.ok) s = need(a, at, "samplers", 'a', true, true);
        for (size_t c = 0; s.ok && c < a["channels"].size(); ++c) {
            const nlohmann::json& ch = a["channels"][c];
            const std::string cat = at + ".channels[" + std::to_string(c) + "]";
            if (!ch.is_object()) return fail(cat, &ch, "an object");
            s = need(ch, cat, "sampler", 'n', true, false);
            if (s.ok) s = need(ch, cat, "target", 'o', true, false);
            if (s.ok) s = need(ch["target"], cat + ".target", "path", 's', true, false);
        }
        for (size_t k = 0; s.ok && k < a["samplers"].size(); ++k) {
            const nlohmann::json& sampler = a["samplers"][k];
            const std::string sat = at + ".samplers[" + std::to_string(k) + "]";
            if (!sampler.is_object()) return fail(sat, &sampler, "an object");
            s = need(sampler, sat, "input", 'n', true, false);
            if (s.ok) s = need(sampler, sat, "output", 'n', true, false);
        }
        return s;
    });
    if (st.ok) st = each("buffers", [&](const nlohmann::json& b, const std::string& at) {
        return need(b, at, "byteLength", 'n', true, false);
    });
    if (st.ok) st = each("bufferViews", [&](const nlohmann::json& v, const std::string& at) {
        Status s = need(v, at, "buffer", 'n', true, false);
        if (s.ok) s = need(v, at, "byteLength", 'n', true, false);
        auto stride = v.find("byteStride");  // an integer, checked above
        if (s.ok && stride != v.end() && stride->is_number_unsigned()) {
            const uint64_t x = stride->get<uint64_t>();
            if (x < 4 || x > 252 || x % 4 != 0) s = fail(at + ".byteStride", &*stride, "a multiple of 4 in 4..252");
        }
        return s;
    });
    if (st.ok) st = each("meshes", [&](const nlohmann::json& mesh, const std::string& at) {
        Status s = need(mesh, at, "primitives", 'a', true, true);
        for (size_t p = 0; s.ok && p < mesh["primitives"].size(); ++p) {
            const nlohmann::json& prim = mesh["primitives"][p];
            const std::string pat = at + ".primitives[" + std::to_string(p) + "]";
            if (!prim.is_object()) return fail(pat, &prim, "an object");
            s = need(prim, pat, "attributes", 'o', true, true);
            if (s.ok && prim.contains("targets"))
                for (size_t t = 0; s.ok && t < prim["targets"].size(); ++t)
                    if (prim["targets"][t].empty())
                        s = fail(pat + ".targets[" + std::to_string(t) + "]", &prim["targets"][t],
                                 "a non-empty object");
        }
        return s;
    });
    if (st.ok) st = each("images", [&](const nlohmann::json& image, const std::string& at) {
        Status s = need(image, at, "uri", 's', false, false);
        if (s.ok && !image.contains("uri") && !image.contains("bufferView"))
            s = Status::error(file + ": " + at + " has neither uri nor bufferView (glTF requires one)");
        return s;
    });
    if (st.ok) st = each("materials", [&](const nlohmann::json& material, const std::string& at) {
        auto factor = [&](const nlohmann::json& object, const std::string& where, const char* key, size_t n) {
            auto it = object.find(key);
            if (it == object.end()) return Status{};
            bool ok = it->is_array() && it->size() == n;
            for (size_t c = 0; ok && c < n; ++c) ok = (*it)[c].is_number();
            return ok ? Status{} : fail(where + "." + key, &*it, "an array of " + std::to_string(n) + " numbers");
        };
        Status s = factor(material, at, "emissiveFactor", 3);
        if (s.ok) s = need(material, at, "pbrMetallicRoughness", 'o', false, false);
        if (s.ok && material.contains("pbrMetallicRoughness"))
            s = factor(material["pbrMetallicRoughness"], at + ".pbrMetallicRoughness", "baseColorFactor", 4);
        return s;
    });
    if (st.ok) st = each("skins", [&](const nlohmann::json& skin, const std::string& at) {
        return need(skin, at, "joints", 'a', true, true);
    });
    if (st.ok) st = each("cameras", [&](const nlohmann::json& camera, const std::string& at) {
        Status s = need(camera, at, "type", 's', true, false);
        if (!s.ok) return s;
        const std::string type = camera["type"].get<std::string>();
        if (type != "perspective" && type != "orthographic")
            return fail(at + ".type", &camera["type"], "\"perspective\" or \"orthographic\"");
        s = need(camera, at, type.c_str(), 'o', true, false);
        if (!s.ok) return s;
        const nlohmann::json& c = camera[type];
        const std::string cat = at + "." + type;
        if (type == "perspective") {
            s = number(c, cat, "yfov", true, 0, false, "a number above 0");
            if (s.ok) s = number(c, cat, "znear", true, 0, false, "a number above 0");
            if (s.ok) s = number(c, cat, "aspectRatio", false, 0, false, "a number above 0");
        } else {
            s = number(c, cat, "znear", true, 0, true, "a number of at least 0");
            for (const char* mag : {"xmag", "ymag"}) {
                if (s.ok) s = need(c, cat, mag, 'n', true, false);
                if (s.ok && c[mag].get<double>() == 0) s = fail(cat + "." + mag, &c[mag], "a number other than 0");
            }
        }
        if (s.ok) s = number(c, cat, "zfar", type == "orthographic", 0, false, "a number above 0");
        if (s.ok && c.contains("zfar") && c.contains("znear") && c["zfar"].get<double>() <= c["znear"].get<double>())
            s = fail(cat + ".zfar", &c["zfar"], "a number above znear");
        return s;
    });
    return st;
}

Status loadModel(const std::string& path, const std::string& file, int64_t max_bytes, Document& doc,
                 int64_t& input_bytes, CompressedInput& compressed, std::vector<std::string>* warnings) {
    std::vector<unsigned char> bytes;
    Status st = readBytes(path, file, max_bytes, bytes);
    if (!st.ok) return st;
    std::vector<unsigned char> glb_bytes;  // the GLB tinygltf reads, when it differs from `bytes`
    if (bytes.empty()) return Status::error(file + ": empty file, expected glTF or GLB");

    const bool glb = isGlb(bytes.data(), bytes.size());
    std::string json_text;
    uint64_t glb_length = 0;
    if (glb) {
        st = checkGlb(file, bytes, glb_length, json_text);
        if (!st.ok) return st;
    } else {
        const size_t first = jsonStart(bytes.data(), bytes.size());
        if (first >= bytes.size() || bytes[first] != '{') return notGltf(file, bytes.data(), bytes.size());
        json_text.assign(reinterpret_cast<const char*>(bytes.data() + first), bytes.size() - first);
    }

    st = checkJsonDepth(file, json_text);
    if (!st.ok) return st;
    nlohmann::json root;
    try {
        root = nlohmann::json::parse(json_text);
    } catch (const std::exception& e) {
        std::string what = e.what();  // "[json.exception.parse_error.101] parse error at line 1, column 9: ..."
        if (what.rfind("[json.exception.", 0) == 0 && what.find("] ") != std::string::npos)
            what = what.substr(what.find("] ") + 2);
        return Status::error(file + ": invalid JSON: " + what);
    }
    if (!root.is_object()) return Status::error(file + ": JSON top level is not an object");
    st = checkJsonIntegers(file, root, nullptr, false);
    if (!st.ok) return st;
    st = checkJsonShape(file, root);
    if (!st.ok) return st;
    if (glb && root.contains("buffers") && !root["buffers"].empty() && !root["buffers"][0].contains("uri")) {
        // Buffer 0 without a uri is the BIN chunk (tinygltf: "Invalid binary data in `Buffer', or GLB with empty
        // BIN chunk", naming no buffer).
        const uint64_t pos = 20 + uint64_t(readU32(&bytes[12]));
        const bool has_bin = pos + 8 <= glb_length && readU32(&bytes[size_t(pos) + 4]) == 0x004E4942u;
        const uint64_t bin = has_bin ? readU32(&bytes[size_t(pos)]) : 0;
        const nlohmann::json& declared = root["buffers"][0]["byteLength"];
        if (!has_bin) return Status::error(file + ": buffers[0] has no uri, and the GLB has no BIN chunk to be it");
        if (declared.is_number_unsigned() && declared.get<uint64_t>() > bin)
            return Status::error(file + ": buffers[0].byteLength is " + std::to_string(declared.get<uint64_t>()) +
                                 ", but the GLB's BIN chunk holds " + std::to_string(bin) + " bytes");
    }
    // Compressed data is decoded after loading (import_compressed.cpp) where this build can; any other
    // required extension must be one that hyperskin reads or carries over correctly.
    auto required = root.find("extensionsRequired");
    if (required != root.end() && required->is_array())
        for (const auto& ext : *required) {
            std::string why;
            if (!ext.is_string())
                return Status::error(file + ": extensionsRequired holds " + jsonValueText(ext) +
                                     ", expected extension names");
            const std::string name = ext.get<std::string>();
            if (isCompressionExtension(name) && !canDecodeExtension(name, why))
                return Status::error(file + ": requires " + clippedName(name) + ", which this build cannot decode (" + why + ")");
            if (!isCompressionExtension(name) && !knownExtension(name))
                return Status::error(file + ": requires " + clippedName(name) +
                                     " (extensionsRequired), an extension hyperskin does not support");
        }
    st = prepareCompressed(file, root, glb, compressed);
    if (!st.ok) return st;
    if (compressed.json_changed) {
        // tinygltf reads the changed JSON (and, for a GLB, the original chunks after it).
        json_text = root.dump();
        if (glb) {
            while (json_text.size() % 4) json_text += ' ';
            const uint64_t rest_begin = 20 + uint64_t(readU32(&bytes[12]));
            const uint64_t rest = glb_length > rest_begin ? glb_length - rest_begin : 0;
            const uint64_t length = 20 + json_text.size() + rest;
            if (length > std::numeric_limits<uint32_t>::max())
                return Status::error(file + ": GLB too large after preparing its compressed data");
            std::vector<unsigned char> rebuilt(static_cast<size_t>(length));
            auto put32 = [&](size_t at, uint32_t v) {
                for (int b = 0; b < 4; ++b) rebuilt[at + size_t(b)] = static_cast<unsigned char>(v >> (8 * b));
            };
            std::memcpy(rebuilt.data(), bytes.data(), 8);  // magic and version
            put32(8, uint32_t(length));
            put32(12, uint32_t(json_text.size()));
            put32(16, 0x4E4F534Au);
            std::memcpy(rebuilt.data() + 20, json_text.data(), json_text.size());
            if (rest > 0)
                std::memcpy(rebuilt.data() + 20 + json_text.size(), bytes.data() + rest_begin, size_t(rest));
            glb_bytes = std::move(rebuilt);
            glb_length = length;
        }
    }
    doc.path = path;
    doc.base_dir = fs::path(path).parent_path().string();
    st = checkUris(file, root, fs::path(doc.base_dir), warnings);
    if (!st.ok) return st;
    ExtensionChannels extension_channels = extensionChannels(root);
    root = nlohmann::json();

    FsContext ctx;
    ctx.base = fs::path(doc.base_dir);

    tinygltf::TinyGLTF loader;
    loader.SetImageLoader(&keepEncodedImage, nullptr);
    loader.SetFsCallbacks(
        tinygltf::FsCallbacks{&fsFileExists, &fsExpandFilePath, &fsReadWholeFile, &fsWriteWholeFile, &ctx});
    std::string err, warn;
    bool loaded = false;
    if (glb)
        loaded = loader.LoadBinaryFromMemory(&doc.model, &err, &warn,
                                             glb_bytes.empty() ? bytes.data() : glb_bytes.data(), unsigned(glb_length),
                                             doc.base_dir);
    else
        loaded = loader.LoadASCIIFromString(&doc.model, &err, &warn, json_text.data(), unsigned(json_text.size()),
                                            doc.base_dir);
    if (!loaded)
        return Status::error(file + ": " +
                             (err.empty() ? std::string("tinygltf could not parse it (a property has the wrong type?)")
                                          : joinLines(err)));
    restoreExtensionChannels(extension_channels, doc.model);
    input_bytes = int64_t(bytes.size()) + ctx.external_bytes;
    return {};
}

// ---------------------------------------------------------------------------------------------
// Validation of the data layer (buffers, views, accessors) and of every object the import uses
// ---------------------------------------------------------------------------------------------

class Validator {
public:
    Validator(const std::string& file, const Model& model, int64_t max_bytes)
        : file_(file), m_(model), max_bytes_(max_bytes) {}

    Status error(const std::string& object, const std::string& expectation) const {
        return Status::error(file_ + ": " + object + ": " + expectation);
    }

    Status validateData() {
        const auto& m = m_;
        for (size_t v = 0; v < m.bufferViews.size(); ++v) {
            const auto& view = m.bufferViews[v];
            const std::string name = "buffer view " + std::to_string(v);
            if (view.buffer < 0 || size_t(view.buffer) >= m.buffers.size())
                return error(name, "buffer " + std::to_string(view.buffer) + " does not exist (" +
                                       std::to_string(m.buffers.size()) + " buffers)");
            uint64_t end = 0;
            const uint64_t length = m.buffers[size_t(view.buffer)].data.size();
            if (!byteRangeEnd(view.byteOffset, 1, 0, view.byteLength, end) || end > length)
                return error(name, "byte range " + rangeText(view.byteOffset, view.byteOffset + view.byteLength) +
                                       " exceeds buffer " + std::to_string(view.buffer) + " length " +
                                       std::to_string(length));
            if (view.byteStride != 0 && (view.byteStride < 4 || view.byteStride > 252))
                return error(name, "byteStride " + std::to_string(view.byteStride) + ", expected 4..252");
        }
        for (size_t i = 0; i < m.accessors.size(); ++i) {
            Status st = validateAccessor(int(i));
            if (!st.ok) return st;
        }
        for (size_t i = 0; i < m.images.size(); ++i) {
            const auto& image = m.images[i];
            if (image.bufferView >= 0 && size_t(image.bufferView) >= m.bufferViews.size())
                return error("image " + std::to_string(i),
                             "buffer view " + std::to_string(image.bufferView) + " does not exist");
        }
        return {};
    }

    Status validateAccessor(int index) {
        const Accessor& a = m_.accessors[size_t(index)];
        const std::string name = "accessor " + std::to_string(index);
        if (componentSize(a.componentType) == 0)
            return error(name, std::string("component type ") + componentName(a.componentType) + " (" +
                                   std::to_string(a.componentType) + ") is not allowed in glTF");
        if (componentCount(a.type) == 0) return error(name, "unknown type");
        const uint64_t element = elementSize(a.type, a.componentType);
        if (a.count > uint64_t(std::numeric_limits<int32_t>::max()) ||
            double(a.count) * double(element) > double(max_bytes_))
            return error(name, "count " + std::to_string(a.count) + " needs more than the memory limit of " +
                                   formatBytes(max_bytes_));
        if (a.bufferView >= 0) {
            if (size_t(a.bufferView) >= m_.bufferViews.size())
                return error(name, "buffer view " + std::to_string(a.bufferView) + " does not exist (" +
                                       std::to_string(m_.bufferViews.size()) + " buffer views)");
            const auto& view = m_.bufferViews[size_t(a.bufferView)];
            if (view.byteStride != 0 && view.byteStride < element)
                return error(name, "byte stride " + std::to_string(view.byteStride) + " of buffer view " +
                                       std::to_string(a.bufferView) + " is smaller than the element size " +
                                       std::to_string(element));
            const uint64_t stride = view.byteStride ? view.byteStride : element;
            uint64_t end = 0;
            if (!byteRangeEnd(a.byteOffset, a.count, stride, element, end) || end > view.byteLength)
                return error(name, "byte range " + rangeText(a.byteOffset, end) + " exceeds buffer view " +
                                       std::to_string(a.bufferView) + " length " + std::to_string(view.byteLength));
        } else if (a.bufferView != -1) {
            return error(name, "buffer view " + std::to_string(a.bufferView) + " does not exist");
        }
        if (a.sparse.isSparse) {
            const auto& s = a.sparse;
            if (s.count < 1 || uint64_t(s.count) > a.count)
                return error(name,
                             "sparse count " + std::to_string(s.count) + ", expected 1.." + std::to_string(a.count));
            const int isize = componentSize(s.indices.componentType);
            if (s.indices.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE &&
                s.indices.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
                s.indices.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT)
                return error(name, std::string("sparse indices are ") + componentName(s.indices.componentType) +
                                       ", expected unsigned byte, short or int");
            struct Part {
                const char* what;
                int view;
                int offset;
                uint64_t element;
            };
            for (const Part& part :
                 {Part{"sparse indices", s.indices.bufferView, s.indices.byteOffset, uint64_t(isize)},
                  Part{"sparse values", s.values.bufferView, s.values.byteOffset, element}}) {
                if (part.view < 0 || size_t(part.view) >= m_.bufferViews.size())
                    return error(
                        name, std::string(part.what) + " buffer view " + std::to_string(part.view) + " does not exist");
                if (part.offset < 0) return error(name, std::string(part.what) + " byte offset is negative");
                const auto& view = m_.bufferViews[size_t(part.view)];
                uint64_t end = 0;
                if (!byteRangeEnd(uint64_t(part.offset), uint64_t(s.count), part.element, part.element, end) ||
                    end > view.byteLength)
                    return error(name, std::string(part.what) + " byte range " + rangeText(uint64_t(part.offset), end) +
                                           " exceeds buffer view " + std::to_string(part.view) + " length " +
                                           std::to_string(view.byteLength));
            }
            const auto& iview = m_.bufferViews[size_t(s.indices.bufferView)];
            const unsigned char* ip =
                m_.buffers[size_t(iview.buffer)].data.data() + iview.byteOffset + size_t(s.indices.byteOffset);
            double previous = -1;
            for (int k = 0; k < s.count; ++k) {
                const double i = readComponent(ip + size_t(k) * size_t(isize), s.indices.componentType, false);
                if (i >= double(a.count))
                    return error(name, "sparse index " + std::to_string(uint64_t(i)) + " at " + std::to_string(k) +
                                           " is not below the count " + std::to_string(a.count));
                if (i <= previous) return error(name, "sparse indices not strictly increasing at " + std::to_string(k));
                previous = i;
            }
        }
        return {};
    }

    // The accessor exists and has one of `types` and one of `components` (normalized as allowed:
    // 0 = must not be normalized, 1 = must be normalized, 2 = either; floats are never normalized).
    struct Component {
        int type;
        int normalized;
    };
    Status expectAccessor(int index, const std::string& object, const std::string& what,
                          std::initializer_list<int> types, std::initializer_list<Component> components) const {
        if (index < 0 || size_t(index) >= m_.accessors.size())
            return error(object, what + " accessor " + std::to_string(index) + " does not exist (" +
                                     std::to_string(m_.accessors.size()) + " accessors)");
        const Accessor& a = m_.accessors[size_t(index)];
        const bool type_ok = std::find(types.begin(), types.end(), a.type) != types.end();
        bool component_ok = false;
        for (const Component& c : components)
            if (c.type == a.componentType && (c.normalized == 2 || (c.normalized == 1) == a.normalized ||
                                              (c.type == TINYGLTF_COMPONENT_TYPE_FLOAT && !a.normalized)))
                component_ok = true;
        if (type_ok && component_ok) return {};
        std::string expected;
        for (int t : types) expected += std::string(expected.empty() ? "" : " or ") + typeName(t);
        expected += " of ";
        bool first = true;
        for (const Component& c : components) {
            expected += std::string(first ? "" : ", ") + componentName(c.type) +
                        (c.type == TINYGLTF_COMPONENT_TYPE_FLOAT ? ""
                         : c.normalized == 1                     ? " normalized"
                         : c.normalized == 0                     ? ""
                                                                 : " (normalized or not)");
            first = false;
        }
        return error(object, what + " accessor " + std::to_string(index) + " is " + describeAccessor(a) +
                                 ", expected " + expected);
    }

    const std::string& file() const { return file_; }

private:
    std::string file_;
    const Model& m_;
    int64_t max_bytes_;
};

constexpr int kByte = TINYGLTF_COMPONENT_TYPE_BYTE;
constexpr int kUByte = TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE;
constexpr int kShort = TINYGLTF_COMPONENT_TYPE_SHORT;
constexpr int kUShort = TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT;
constexpr int kUInt = TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT;
constexpr int kFloat = TINYGLTF_COMPONENT_TYPE_FLOAT;

int attribute(const std::map<std::string, int>& attributes, const std::string& name) {
    auto it = attributes.find(name);
    return it == attributes.end() ? -1 : it->second;
}

bool allFinite(const std::vector<float>& v, size_t* where) {
    for (size_t i = 0; i < v.size(); ++i)
        if (!std::isfinite(v[i])) {
            if (where) *where = i;
            return false;
        }
    return true;
}

bool allFinite(const std::vector<double>& v) {
    return std::all_of(v.begin(), v.end(), [](double x) { return std::isfinite(x); });
}

// An index that the output carries over names an existing object (-1: none).
Status expectIndex(const Validator& val, const std::string& object, const std::string& what, int index, size_t count,
                   const char* plural) {
    if (index >= -1 && index < int64_t(count)) return {};
    return val.error(object, what + " " + std::to_string(index) + " does not exist (the file has " +
                                 std::to_string(count) + " " + plural + ")");
}

// A vertex attribute (or, in a morph target, its displacement) other than POSITION, JOINTS_n and WEIGHTS_n,
// which validateMeshes checks itself: an accessor of a type glTF allows for the name (with
// KHR_mesh_quantization's additions), `vertices` elements (0: no POSITION to compare with).
Status expectAttribute(const Validator& val, const Model& m, const std::string& object, const std::string& what,
                       const std::string& name, int index, size_t vertices, bool target) {
    constexpr int kVec2 = TINYGLTF_TYPE_VEC2, kVec3 = TINYGLTF_TYPE_VEC3, kVec4 = TINYGLTF_TYPE_VEC4;
    auto prefix = [&](const char* p) { return name.rfind(p, 0) == 0; };
    Status st;
    if (name == "NORMAL" || (name == "TANGENT" && target))
        st = val.expectAccessor(index, object, what, {kVec3}, {{kFloat, 0}, {kByte, 1}, {kShort, 1}});
    else if (name == "TANGENT")
        st = val.expectAccessor(index, object, what, {kVec4}, {{kFloat, 0}, {kByte, 1}, {kShort, 1}});
    else if (prefix("TEXCOORD_") && target)
        st = val.expectAccessor(index, object, what, {kVec2},
                                {{kFloat, 0}, {kByte, 2}, {kUByte, 1}, {kShort, 2}, {kUShort, 1}});
    else if (prefix("TEXCOORD_"))
        st = val.expectAccessor(index, object, what, {kVec2},
                                {{kFloat, 0}, {kByte, 2}, {kUByte, 2}, {kShort, 2}, {kUShort, 2}});
    else if (prefix("COLOR_") && target)
        st = val.expectAccessor(index, object, what, {kVec3, kVec4},
                                {{kFloat, 0}, {kByte, 1}, {kUByte, 1}, {kShort, 1}, {kUShort, 1}});
    else if (prefix("COLOR_"))
        st = val.expectAccessor(index, object, what, {kVec3, kVec4}, {{kFloat, 0}, {kUByte, 1}, {kUShort, 1}});
    else if (index < 0 || size_t(index) >= m.accessors.size())
        st = val.error(object, what + " accessor " + std::to_string(index) + " does not exist (" +
                                   std::to_string(m.accessors.size()) + " accessors)");
    if (!st.ok) return st;
    const size_t count = m.accessors[size_t(index)].count;
    if (vertices > 0 && count != vertices)
        return val.error(object, what + " has " + std::to_string(count) + " elements, expected " +
                                     std::to_string(vertices) + " (one per vertex)");
    return {};
}

Status validateMeshes(const Validator& val, const Model& m) {
    for (size_t mi = 0; mi < m.meshes.size(); ++mi) {
        const auto& mesh = m.meshes[mi];
        const std::string mname = meshName(m, int(mi));
        size_t target_count = mesh.primitives.empty() ? 0 : mesh.primitives[0].targets.size();
        for (size_t pi = 0; pi < mesh.primitives.size(); ++pi) {
            const auto& prim = mesh.primitives[pi];
            const std::string pname = primitiveName(m, int(mi), int(pi));
            if (prim.targets.size() != target_count)
                return val.error(pname, std::to_string(prim.targets.size()) + " morph targets, expected " +
                                            std::to_string(target_count) + " as in primitive 0");
            if (prim.mode < -1 || prim.mode > 6)
                return val.error(pname, "mode " + std::to_string(prim.mode) + ", expected 0..6");
            Status st = expectIndex(val, pname, "material", prim.material, m.materials.size(), "materials");
            if (!st.ok) return st;
            const int position = attribute(prim.attributes, "POSITION");
            // The other attributes are carried over: every one must be valid.
            const bool position_ok = position >= 0 && size_t(position) < m.accessors.size();
            const size_t vertices = position_ok ? m.accessors[size_t(position)].count : 0;
            auto joints_or_weights = [](const std::string& name) {
                return name.rfind("JOINTS_", 0) == 0 || name.rfind("WEIGHTS_", 0) == 0;
            };
            // Numbered sets start at 0 and have no gaps (the validator's MESH_PRIMITIVE_INDEXED_SEMANTIC_CONTINUITY;
            // before, TEXCOORD_1 without TEXCOORD_0 was carried over).
            for (const auto& [name, index] : prim.attributes) {
                const size_t underscore = name.rfind('_');
                if (name[0] == '_' || underscore == std::string::npos || underscore + 1 >= name.size()) continue;
                const std::string semantic = name.substr(0, underscore + 1), number = name.substr(underscore + 1);
                if (semantic != "TEXCOORD_" && semantic != "COLOR_" && semantic != "JOINTS_" && semantic != "WEIGHTS_")
                    continue;
                if (number.find_first_not_of("0123456789") != std::string::npos) continue;
                if (number.size() > 9) return val.error(pname, name + ", expected sets numbered from 0 without gaps");
                const int set = std::atoi(number.c_str());
                if (set > 0 && !prim.attributes.count(semantic + std::to_string(set - 1)))
                    return val.error(pname, name + " without " + semantic + std::to_string(set - 1) +
                                                ", expected sets numbered from 0 without gaps");
            }
            for (const auto& [name, index] : prim.attributes) {
                if (name == "POSITION" || joints_or_weights(name)) continue;
                st = expectAttribute(val, m, pname, name, name, index, vertices, false);
                if (!st.ok) return st;
            }
            for (size_t t = 0; t < prim.targets.size(); ++t)
                for (const auto& [name, index] : prim.targets[t]) {
                    if (name == "POSITION") continue;
                    st = expectAttribute(val, m, pname, "morph target " + std::to_string(t) + " " + name, name, index,
                                         vertices, true);
                    if (!st.ok) return st;
                }
            if (position < 0) continue;  // skipped with a warning where instanced
            st = val.expectAccessor(position, pname, "POSITION", {TINYGLTF_TYPE_VEC3},
                                           {{kFloat, 0}, {kByte, 2}, {kUByte, 2}, {kShort, 2}, {kUShort, 2}});
            if (!st.ok) return st;
            const size_t V = m.accessors[size_t(position)].count;
            if (prim.indices >= 0) {
                st = val.expectAccessor(prim.indices, pname, "indices", {TINYGLTF_TYPE_SCALAR},
                                        {{kUByte, 0}, {kUShort, 0}, {kUInt, 0}});
                if (!st.ok) return st;
            } else if (prim.indices < -1) {
                return val.error(pname, "indices accessor " + std::to_string(prim.indices) + " does not exist");
            }
            for (size_t t = 0; t < prim.targets.size(); ++t) {
                const int tp = attribute(prim.targets[t], "POSITION");
                if (tp < 0) continue;
                st = val.expectAccessor(tp, pname, "morph target " + std::to_string(t) + " POSITION",
                                        {TINYGLTF_TYPE_VEC3},
                                        {{kFloat, 0}, {kByte, 2}, {kUByte, 2}, {kShort, 2}, {kUShort, 2}});
                if (!st.ok) return st;
                const size_t count = m.accessors[size_t(tp)].count;
                if (count != V)
                    return val.error(pname, "morph target " + std::to_string(t) + " has " + std::to_string(count) +
                                                " positions, expected " + std::to_string(V));
            }
            for (int set = 0;; ++set) {
                const int joints = attribute(prim.attributes, "JOINTS_" + std::to_string(set));
                const int weights = attribute(prim.attributes, "WEIGHTS_" + std::to_string(set));
                if (joints < 0 && weights < 0) break;
                const std::string s = std::to_string(set);
                if (joints < 0 || weights < 0)
                    return val.error(pname, (joints < 0 ? "WEIGHTS_" : "JOINTS_") + s + " without " +
                                                (joints < 0 ? "JOINTS_" : "WEIGHTS_") + s);
                st =
                    val.expectAccessor(joints, pname, "JOINTS_" + s, {TINYGLTF_TYPE_VEC4}, {{kUByte, 0}, {kUShort, 0}});
                if (!st.ok) return st;
                st = val.expectAccessor(weights, pname, "WEIGHTS_" + s, {TINYGLTF_TYPE_VEC4},
                                        {{kFloat, 0}, {kUByte, 1}, {kUShort, 1}});
                if (!st.ok) return st;
                for (int a : {joints, weights})
                    if (m.accessors[size_t(a)].count != V)
                        return val.error(pname, std::string(a == joints ? "JOINTS_" : "WEIGHTS_") + s + " has " +
                                                    std::to_string(m.accessors[size_t(a)].count) +
                                                    " elements, expected " + std::to_string(V));
            }
        }
        if (!mesh.weights.empty() && mesh.weights.size() != target_count)
            return val.error(mname, std::to_string(mesh.weights.size()) + " default weights, expected " +
                                        std::to_string(target_count) + " (one per morph target)");
        if (!allFinite(mesh.weights)) return val.error(mname, "default weights are not finite");
    }
    return {};
}

size_t meshTargetCount(const Model& m, int mesh) {
    if (mesh < 0 || m.meshes[size_t(mesh)].primitives.empty()) return 0;
    return m.meshes[size_t(mesh)].primitives[0].targets.size();
}

// Why a node matrix (column-major) is not translation x rotation x scale, "" if it is, as the Khronos validator
// decides (NODE_MATRIX_NON_TRS): last row (0, 0, 0, 1), not singular, and recomposed from its translation, the
// rotation of its normalized columns and their lengths it keeps its norm to 5e-5. Before, a projective or zero
// matrix was evaluated as given and carried into the output (a last row of 0.5 gave a skin 35 % of the diagonal off
// and inverse bind matrices the validator rejects).
std::string matrixNotTrs(const std::vector<double>& matrix) {
    Eigen::Matrix4d M;
    for (int i = 0; i < 16; ++i) M(i % 4, i / 4) = matrix[size_t(i)];
    if (M(3, 0) != 0 || M(3, 1) != 0 || M(3, 2) != 0 || M(3, 3) != 1) {
        std::ostringstream s;
        s.precision(6);
        s << "has the last row (" << M(3, 0) << ", " << M(3, 1) << ", " << M(3, 2) << ", " << M(3, 3)
          << "), not (0, 0, 0, 1)";
        return s.str();
    }
    const Eigen::Matrix3d A = M.topLeftCorner<3, 3>();
    const double det = A.determinant();
    if (det == 0) return "is singular";
    Eigen::Vector3d scale = A.colwise().norm().transpose();
    if (det < 0) scale.x() = -scale.x();
    const Eigen::Matrix3d rotation = A * scale.cwiseInverse().asDiagonal();
    Eigen::Matrix4d composed = Eigen::Matrix4d::Identity();
    composed.topLeftCorner<3, 3>() = Eigen::Quaterniond(rotation).toRotationMatrix() * scale.asDiagonal();
    composed.topRightCorner<3, 1>() = M.topRightCorner<3, 1>();
    auto norm = [](const Eigen::Matrix4d& X) { return X.cwiseAbs().colwise().sum().maxCoeff(); };
    if (!(std::abs(norm(composed) - norm(M)) < 5e-5)) return "shears (its columns are not orthogonal)";
    return "";
}

// Node graph: indices, one parent per node, no cycles, transform property sizes. Out: parent per node
// and an order in which every parent comes before its children.
Status validateNodes(const Validator& val, const Model& m, std::vector<int>& parent, std::vector<int>& order) {
    const int N = int(m.nodes.size());
    parent.assign(size_t(N), -1);
    for (int n = 0; n < N; ++n) {
        const auto& node = m.nodes[size_t(n)];
        const std::string name = nodeName(m, n);
        if (node.mesh < -1 || node.mesh >= int(m.meshes.size()))
            return val.error(name, "mesh " + std::to_string(node.mesh) + " does not exist");
        if (node.skin < -1 || node.skin >= int(m.skins.size()))
            return val.error(name, "skin " + std::to_string(node.skin) + " does not exist");
        // glTF (the validator's NODE_SKIN_WITH_NON_SKINNED_MESH): a skin's mesh has joints; before, the skin was
        // carried over onto the unskinned mesh.
        if (node.skin >= 0 && node.mesh >= 0) {
            const auto& primitives = m.meshes[size_t(node.mesh)].primitives;
            if (std::none_of(primitives.begin(), primitives.end(),
                             [](const tinygltf::Primitive& p) { return p.attributes.count("JOINTS_0") > 0; }))
                return val.error(name, "has skin " + std::to_string(node.skin) + ", but no primitive of " +
                                           meshName(m, node.mesh) + " has JOINTS_0, expected a skinned mesh");
        }
        for (int c : node.children) {
            if (c < 0 || c >= N) return val.error(name, "child " + std::to_string(c) + " does not exist");
            if (c == n) return val.error(name, "is its own child (node graph cycle)");
            if (parent[size_t(c)] >= 0)
                return val.error(nodeName(m, c), "has two parents: " + nodeName(m, parent[size_t(c)]) + " and " + name);
            parent[size_t(c)] = n;
        }
        if (!node.matrix.empty() && node.matrix.size() != 16)
            return val.error(name, "matrix has " + std::to_string(node.matrix.size()) + " numbers, expected 16");
        if (!node.translation.empty() && node.translation.size() != 3)
            return val.error(name,
                             "translation has " + std::to_string(node.translation.size()) + " numbers, expected 3");
        if (!node.rotation.empty() && node.rotation.size() != 4)
            return val.error(name, "rotation has " + std::to_string(node.rotation.size()) + " numbers, expected 4");
        if (!node.scale.empty() && node.scale.size() != 3)
            return val.error(name, "scale has " + std::to_string(node.scale.size()) + " numbers, expected 3");
        if (!allFinite(node.matrix) || !allFinite(node.translation) || !allFinite(node.rotation) ||
            !allFinite(node.scale) || !allFinite(node.weights))
            return val.error(name, "transform or weights are not finite");
        if (node.matrix.size() == 16) {
            const std::string problem = matrixNotTrs(node.matrix);
            if (!problem.empty())
                return val.error(name, "matrix " + problem +
                                           ", expected one decomposable to translation, rotation and scale (glTF)");
        }
        if (node.rotation.size() == 4) {  // the Khronos validator's tolerance (ROTATION_NON_UNIT)
            const double length = std::sqrt(node.rotation[0] * node.rotation[0] + node.rotation[1] * node.rotation[1] +
                                            node.rotation[2] * node.rotation[2] + node.rotation[3] * node.rotation[3]);
            if (std::abs(length - 1) > 0.00769) {
                char text[32];
                std::snprintf(text, sizeof text, "%.6g", length);
                return val.error(name, std::string("rotation has length ") + text + ", expected a unit quaternion");
            }
        }
        const size_t targets = meshTargetCount(m, node.mesh);
        if (!node.weights.empty() && node.weights.size() != targets)
            return val.error(name, std::to_string(node.weights.size()) + " morph weights, expected " +
                                       std::to_string(targets) + " (one per morph target of its mesh)");
    }
    // With at most one parent each, a cycle is a loop of nodes that all have parents: walk up.
    std::vector<int> state(size_t(N), 0);  // 0 unvisited, 1 on the current path, 2 done
    for (int n = 0; n < N; ++n) {
        std::vector<int> path;
        int x = n;
        while (x >= 0 && state[size_t(x)] == 0) {
            state[size_t(x)] = 1;
            path.push_back(x);
            x = parent[size_t(x)];
        }
        if (x >= 0 && state[size_t(x)] == 1) return val.error(nodeName(m, x), "node graph has a cycle through it");
        for (int p : path) state[size_t(p)] = 2;
    }
    order.clear();
    std::vector<int> stack;
    for (int n = N - 1; n >= 0; --n)
        if (parent[size_t(n)] < 0) stack.push_back(n);
    while (!stack.empty()) {
        const int n = stack.back();
        stack.pop_back();
        order.push_back(n);
        const auto& children = m.nodes[size_t(n)].children;
        for (auto it = children.rbegin(); it != children.rend(); ++it) stack.push_back(*it);
    }
    // glTF: a scene lists root nodes, each once (export writes the list back).
    for (size_t s = 0; s < m.scenes.size(); ++s) {
        std::set<int> listed;
        for (int n : m.scenes[s].nodes) {
            const std::string sname = "scene " + std::to_string(s);
            if (n < 0 || n >= N) return val.error(sname, "node " + std::to_string(n) + " does not exist");
            if (parent[size_t(n)] >= 0)
                return val.error(sname, "lists " + nodeName(m, n) + ", a child of " + nodeName(m, parent[size_t(n)]) +
                                            " (expected root nodes only)");
            if (!listed.insert(n).second) return val.error(sname, "lists " + nodeName(m, n) + " twice");
        }
    }
    return {};
}

// Indices inside extensions that export carries over unchanged: `key` of every extension object (for example
// a texture's KHR_texture_basisu "source"), or, with key "*Texture", the "index" of every textureInfo member
// named ...Texture (KHR_materials_clearcoat's clearcoatTexture, KHR_materials_sheen's sheenColorTexture, ...).
Status expectExtensionIndices(const Validator& val, const std::string& object, const tinygltf::ExtensionMap& extensions,
                              const std::string& key, size_t count, const char* plural) {
    auto check = [&](const std::string& what, const tinygltf::Value& index) {
        const double x = index.IsNumber() ? index.GetNumberAsDouble() : -1.0;
        if (x >= 0 && x < double(count) && x == std::floor(x)) return Status{};
        if (!index.IsNumber()) return val.error(object, what + " is not an index");
        char number[32];
        std::snprintf(number, sizeof number, "%.10g", x);
        return val.error(object, what + " " + number + " does not exist (the file has " + std::to_string(count) + " " +
                                     plural + ")");
    };
    for (const auto& [extension, value] : extensions) {
        if (!value.IsObject()) continue;
        for (const std::string& member : value.Keys()) {
            const tinygltf::Value& v = value.Get(member);
            Status st;
            if (key == "*Texture") {
                const bool texture_info = member.size() > 7 && member.compare(member.size() - 7, 7, "Texture") == 0;
                if (texture_info && v.IsObject() && v.Has("index"))
                    st = check(extension + " " + member, v.Get("index"));
            } else if (member == key) {
                st = check(extension + " " + member, v);
            }
            if (!st.ok) return st;
        }
    }
    return {};
}

// Indices of the objects export carries over unchanged (materials, textures, cameras, the default
// scene); meshes, nodes, skins and animations are checked where they are read.
Status validateReferences(const Validator& val, const Model& m) {
    for (size_t i = 0; i < m.materials.size(); ++i) {
        const auto& mat = m.materials[i];
        const std::string name = quoted("material", mat.name, int(i));
        const std::pair<const char*, int> textures[] = {
            {"baseColorTexture", mat.pbrMetallicRoughness.baseColorTexture.index},
            {"metallicRoughnessTexture", mat.pbrMetallicRoughness.metallicRoughnessTexture.index},
            {"normalTexture", mat.normalTexture.index},
            {"occlusionTexture", mat.occlusionTexture.index},
            {"emissiveTexture", mat.emissiveTexture.index}};
        for (const auto& [what, index] : textures) {
            Status st = expectIndex(val, name, what, index, m.textures.size(), "textures");
            if (!st.ok) return st;
        }
        Status st = expectExtensionIndices(val, name, mat.extensions, "*Texture", m.textures.size(), "textures");
        if (!st.ok) return st;
        // Factors glTF bounds to 0..1 (export writes them back).
        std::vector<std::pair<std::string, double>> factors = {
            {"metallicFactor", mat.pbrMetallicRoughness.metallicFactor},
            {"roughnessFactor", mat.pbrMetallicRoughness.roughnessFactor},
            {"occlusionTexture strength", mat.occlusionTexture.strength}};
        for (size_t c = 0; c < mat.pbrMetallicRoughness.baseColorFactor.size(); ++c)
            factors.push_back({"baseColorFactor[" + std::to_string(c) + "]", mat.pbrMetallicRoughness.baseColorFactor[c]});
        for (size_t c = 0; c < mat.emissiveFactor.size(); ++c)
            factors.push_back({"emissiveFactor[" + std::to_string(c) + "]", mat.emissiveFactor[c]});
        for (const auto& [what, x] : factors)
            if (!(x >= 0 && x <= 1)) {
                char text[32];
                std::snprintf(text, sizeof text, "%.10g", x);
                return val.error(name, what + " is " + text + ", expected 0..1");
            }
        if (!(mat.alphaCutoff >= 0)) return val.error(name, "alphaCutoff is negative, expected at least 0");
    }
    for (size_t i = 0; i < m.textures.size(); ++i) {
        const auto& texture = m.textures[i];
        const std::string name = quoted("texture", texture.name, int(i));
        Status st = expectIndex(val, name, "source image", texture.source, m.images.size(), "images");
        if (!st.ok) return st;
        st = expectIndex(val, name, "sampler", texture.sampler, m.samplers.size(), "samplers");
        if (!st.ok) return st;
        st = expectExtensionIndices(val, name, texture.extensions, "source", m.images.size(), "images");
        if (!st.ok) return st;
    }
    for (size_t n = 0; n < m.nodes.size(); ++n) {
        Status st = expectIndex(val, nodeName(m, int(n)), "camera", m.nodes[n].camera, m.cameras.size(), "cameras");
        if (!st.ok) return st;
    }
    if (m.defaultScene < -1 || m.defaultScene >= int(m.scenes.size()))
        return Status::error(val.file() + ": default scene " + std::to_string(m.defaultScene) +
                             " does not exist (the file has " + std::to_string(m.scenes.size()) + " scenes)");
    return {};
}

Status validateSkins(const Validator& val, const Model& m) {
    for (size_t s = 0; s < m.skins.size(); ++s) {
        const auto& skin = m.skins[s];
        const std::string name = quoted("skin", skin.name, int(s));
        for (int j : skin.joints)
            if (j < 0 || j >= int(m.nodes.size()))
                return val.error(name, "joint node " + std::to_string(j) + " does not exist");
        if (skin.skeleton < -1 || skin.skeleton >= int(m.nodes.size()))
            return val.error(name, "skeleton node " + std::to_string(skin.skeleton) + " does not exist");
        if (skin.inverseBindMatrices >= 0 || skin.inverseBindMatrices < -1) {
            Status st = val.expectAccessor(skin.inverseBindMatrices, name, "inverseBindMatrices", {TINYGLTF_TYPE_MAT4},
                                           {{kFloat, 0}});
            if (!st.ok) return st;
            const size_t count = m.accessors[size_t(skin.inverseBindMatrices)].count;
            if (count < skin.joints.size())
                return val.error(name, std::to_string(count) + " inverse bind matrices, expected " +
                                           std::to_string(skin.joints.size()) + " (one per joint)");
            // Affine: the last row is (0, 0, 0, 1) (the validator's ACCESSOR_INVALID_IBM). Before, others were
            // used as given (an all-zero matrix collapsed its joint's vertices) and carried over where kept.
            std::vector<double> ibm;
            decodeAccessor(m, skin.inverseBindMatrices, ibm);
            for (size_t j = 0; j < count; ++j) {
                const double* row = ibm.data() + 16 * j;
                if (row[3] != 0 || row[7] != 0 || row[11] != 0 || row[15] != 1) {
                    std::ostringstream text;
                    text.precision(6);
                    text << "inverse bind matrix " << j << " has the last row (" << row[3] << ", " << row[7] << ", "
                         << row[11] << ", " << row[15] << "), expected (0, 0, 0, 1)";
                    return val.error(name, text.str());
                }
            }
        }
    }
    return {};
}

// ---------------------------------------------------------------------------------------------
// Animation data and the evaluator
// ---------------------------------------------------------------------------------------------

enum class Path { kTranslation, kRotation, kScale, kWeights };
enum class Interpolation { kLinear, kStep, kCubic };

struct SamplerData {
    std::vector<float> times;   // N key times, strictly increasing
    std::vector<float> values;  // N * width (3 N * width for CUBICSPLINE: in-tangent, value, out-tangent)
    Interpolation interpolation = Interpolation::kLinear;
};

struct ChannelData {
    int sampler = -1;
    int node = -1;
    Path path = Path::kTranslation;
    int width = 0;  // floats per key value: 3, 4 or the target count
};

struct AnimationData {
    std::string name;
    std::vector<SamplerData> samplers;
    std::vector<ChannelData> channels;
    std::vector<std::vector<int>> channels_of_node;  // node -> indices into channels
};

// Decodes and checks every animation: accessor types per path, counts, finite values, strictly
// increasing key times. Channels that target no node or an unknown path are skipped with a warning.
Status loadAnimations(const Validator& val, const Model& m, std::vector<AnimationData>& animations,
                      std::vector<std::string>* warnings) {
    animations.clear();
    for (size_t ai = 0; ai < m.animations.size(); ++ai) {
        const auto& anim = m.animations[ai];
        const std::string aname = animationName(m, int(ai));
        AnimationData data;
        data.name = anim.name;
        data.channels_of_node.resize(m.nodes.size());
        data.samplers.resize(anim.samplers.size());
        std::vector<int> sampler_checked(anim.samplers.size(), 0);
        std::map<std::pair<int, std::string>, size_t> channel_of_target;  // (node, path) -> first channel
        for (size_t ci = 0; ci < anim.channels.size(); ++ci) {
            const auto& ch = anim.channels[ci];
            const std::string cname = aname + " channel " + std::to_string(ci);
            if (ch.sampler < 0 || size_t(ch.sampler) >= anim.samplers.size())
                return val.error(cname, "sampler " + std::to_string(ch.sampler) + " does not exist");
            ChannelData c;
            c.sampler = ch.sampler;
            c.node = ch.target_node;
            if (ch.target_path == "translation")
                c.path = Path::kTranslation;
            else if (ch.target_path == "rotation")
                c.path = Path::kRotation;
            else if (ch.target_path == "scale")
                c.path = Path::kScale;
            else if (ch.target_path == "weights")
                c.path = Path::kWeights;
            else {
                if (warnings && ch.target_node < 0 && !ch.target_extensions.empty())
                    warnings->push_back(cname + ": path '" + clippedName(ch.target_path) + "' of extension " +
                                        clippedName(ch.target_extensions.begin()->first) +
                                        " is carried over as it is; it does not enter the solve");
                else if (warnings)
                    warnings->push_back(cname + ": ignoring path '" + ch.target_path + "'");
                continue;
            }
            if (ch.target_node < 0) {
                if (warnings) warnings->push_back(cname + ": ignoring it because it targets no node");
                continue;
            }
            if (ch.target_node >= int(m.nodes.size()))
                return val.error(cname, "target node " + std::to_string(ch.target_node) + " does not exist");
            // glTF: one channel per node and path in an animation (before: the last one was played, and a
            // duplicate on a node that is not replaced was carried into an output the validator rejects).
            const auto first = channel_of_target.emplace(std::make_pair(ch.target_node, ch.target_path), ci);
            if (!first.second)
                return val.error(cname, "animates the " + ch.target_path + " of " + nodeName(m, ch.target_node) +
                                            ", as channel " + std::to_string(first.first->second) +
                                            " does, expected one channel per node and path");
            const auto& node = m.nodes[size_t(c.node)];
            c.width = c.path == Path::kRotation ? 4 : 3;
            if (c.path == Path::kWeights) {
                c.width = int(meshTargetCount(m, node.mesh));
                if (c.width == 0)
                    return val.error(cname,
                                     "animates the weights of " + nodeName(m, c.node) + ", which has no morph targets");
            } else if (!node.matrix.empty()) {
                return val.error(cname, "animates " + ch.target_path + " of " + nodeName(m, c.node) +
                                            ", which has a matrix (glTF allows animating TRS nodes only)");
            }
            const auto& sampler = anim.samplers[size_t(ch.sampler)];
            const std::string sname = aname + " sampler " + std::to_string(ch.sampler);
            SamplerData& sd = data.samplers[size_t(ch.sampler)];
            if (sampler.interpolation == "LINEAR")
                sd.interpolation = Interpolation::kLinear;
            else if (sampler.interpolation == "STEP")
                sd.interpolation = Interpolation::kStep;
            else if (sampler.interpolation == "CUBICSPLINE")
                sd.interpolation = Interpolation::kCubic;
            else
                return val.error(sname,
                                 "interpolation '" + sampler.interpolation + "', expected LINEAR, STEP or CUBICSPLINE");
            Status st = val.expectAccessor(sampler.input, sname, "input", {TINYGLTF_TYPE_SCALAR}, {{kFloat, 0}});
            if (!st.ok) return st;
            switch (c.path) {
                case Path::kTranslation:
                case Path::kScale:
                    st = val.expectAccessor(sampler.output, cname, "output", {TINYGLTF_TYPE_VEC3}, {{kFloat, 0}});
                    break;
                case Path::kRotation:
                    st = val.expectAccessor(sampler.output, cname, "output", {TINYGLTF_TYPE_VEC4},
                                            {{kFloat, 0}, {kByte, 1}, {kUByte, 1}, {kShort, 1}, {kUShort, 1}});
                    break;
                case Path::kWeights:
                    st = val.expectAccessor(sampler.output, cname, "output", {TINYGLTF_TYPE_SCALAR},
                                            {{kFloat, 0}, {kByte, 1}, {kUByte, 1}, {kShort, 1}, {kUShort, 1}});
                    break;
            }
            if (!st.ok) return st;
            const size_t N = m.accessors[size_t(sampler.input)].count;
            const size_t per_key =
                (sd.interpolation == Interpolation::kCubic ? 3 : 1) * size_t(c.path == Path::kWeights ? c.width : 1);
            const size_t outputs = m.accessors[size_t(sampler.output)].count;
            if (N == 0) return val.error(sname, "input has no key times");
            if (sd.interpolation == Interpolation::kCubic && N < 2)
                return val.error(sname, "CUBICSPLINE needs at least 2 keys, got " + std::to_string(N));
            if (outputs != N * per_key)
                return val.error(
                    cname, "output has " + std::to_string(outputs) + " elements, expected " +
                               std::to_string(N * per_key) + " (" + std::to_string(N) + " keys" +
                               (sd.interpolation == Interpolation::kCubic ? " x 3 for CUBICSPLINE" : "") +
                               (c.path == Path::kWeights ? " x " + std::to_string(c.width) + " morph targets" : "") +
                               ")");
            if (!sampler_checked[size_t(ch.sampler)]) {
                sampler_checked[size_t(ch.sampler)] = 1;
                decodeAccessor(m, sampler.input, sd.times);
                for (size_t k = 0; k < sd.times.size(); ++k) {
                    if (!std::isfinite(sd.times[k]))
                        return val.error(sname, "key time " + std::to_string(k) + " is not finite");
                    if (sd.times[k] < 0) {  // before: carried over into an output the validator rejects
                        std::ostringstream s;
                        s.precision(9);
                        s << "key time " << k << " is " << sd.times[k] << ", expected 0 or later (glTF animation times)";
                        return val.error(sname, s.str());
                    }
                    if (k > 0 && !(sd.times[k] > sd.times[k - 1])) {
                        std::ostringstream s;
                        s.precision(9);
                        s << "key times not strictly increasing at key " << k << " (" << sd.times[k] << " after "
                          << sd.times[k - 1] << ")";
                        return val.error(sname, s.str());
                    }
                }
                decodeAccessor(m, sampler.output, sd.values);
                size_t where = 0;
                if (!allFinite(sd.values, &where))
                    return val.error(sname, "output value " + std::to_string(where) + " is not finite");
            }
            // Rotation keys are unit quaternions (the Khronos validator's tolerance; CUBICSPLINE tangents are not);
            // before, others were normalized here and carried over as they were where their node is kept.
            if (c.path == Path::kRotation)
                for (size_t k = 0; k < N; ++k) {
                    const size_t at = (sd.interpolation == Interpolation::kCubic ? 3 * k + 1 : k) * 4;
                    double length = 0;
                    for (size_t q = 0; q < 4; ++q) length += double(sd.values[at + q]) * double(sd.values[at + q]);
                    length = std::sqrt(length);
                    if (std::abs(length - 1) > 0.00769) {
                        char text[32];
                        std::snprintf(text, sizeof text, "%.6g", length);
                        return val.error(cname, "output key " + std::to_string(k) + " is a rotation of length " + text +
                                                    ", expected a unit quaternion");
                    }
                }
            data.channels_of_node[size_t(c.node)].push_back(int(data.channels.size()));
            data.channels.push_back(c);
        }
        animations.push_back(std::move(data));
    }
    return {};
}

// Value of a sampler at time t (clamped to its key range), `width` floats, written to out.
void sampleAt(const SamplerData& s, int width, bool quaternion, double t, double* out) {
    const size_t n = s.times.size();
    const bool cubic = s.interpolation == Interpolation::kCubic;
    const size_t key_stride = size_t(width) * (cubic ? 3 : 1);
    const size_t value_offset = cubic ? size_t(width) : 0;
    auto value = [&](size_t k, int c) { return double(s.values[k * key_stride + value_offset + size_t(c)]); };
    auto copyKey = [&](size_t k) {
        for (int c = 0; c < width; ++c) out[c] = value(k, c);
    };
    if (n == 1 || t <= double(s.times[0])) {
        copyKey(0);
    } else if (t >= double(s.times[n - 1])) {
        copyKey(n - 1);
    } else {
        const size_t k1 = size_t(
            std::upper_bound(s.times.begin(), s.times.end(), t, [](double a, float b) { return a < double(b); }) -
            s.times.begin());
        const size_t k = k1 - 1;
        const double t0 = s.times[k], t1 = s.times[k1];
        const double u = (t - t0) / (t1 - t0);
        if (s.interpolation == Interpolation::kStep || u <= 0) {
            copyKey(k);
        } else if (s.interpolation == Interpolation::kLinear) {
            if (quaternion) {
                // glTF reference slerp: shortest path, linear for nearly equal quaternions.
                double d = 0;
                for (int c = 0; c < 4; ++c) d += value(k, c) * value(k1, c);
                const double sign = d < 0 ? -1.0 : 1.0;
                d = std::abs(d);
                double w0 = 1 - u, w1 = u;
                if (d < 1 - 1e-9) {
                    const double angle = std::acos(std::min(d, 1.0));
                    w0 = std::sin((1 - u) * angle) / std::sin(angle);
                    w1 = std::sin(u * angle) / std::sin(angle);
                }
                for (int c = 0; c < 4; ++c) out[c] = w0 * value(k, c) + sign * w1 * value(k1, c);
            } else {
                for (int c = 0; c < width; ++c) out[c] = (1 - u) * value(k, c) + u * value(k1, c);
            }
        } else {
            const double td = t1 - t0, u2 = u * u, u3 = u2 * u;
            const double h00 = 2 * u3 - 3 * u2 + 1, h10 = u3 - 2 * u2 + u, h01 = -2 * u3 + 3 * u2, h11 = u3 - u2;
            for (int c = 0; c < width; ++c) {
                const double p0 = value(k, c), p1 = value(k1, c);
                const double m0 =
                    td * double(s.values[k * key_stride + 2 * size_t(width) + size_t(c)]);  // out-tangent of k
                const double m1 = td * double(s.values[k1 * key_stride + size_t(c)]);       // in-tangent of k+1
                out[c] = h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1;
            }
        }
    }
    if (quaternion) {
        const double norm = std::sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2] + out[3] * out[3]);
        if (norm > 0)
            for (int c = 0; c < 4; ++c) out[c] /= norm;
    }
}

// Node transforms and morph weights at a time of one animation (or at rest).
class Evaluator {
public:
    Evaluator(const Model& model, const std::vector<AnimationData>& animations, const std::vector<int>& parent)
        : m_(model),
          animations_(animations),
          parent_(parent),
          world_(model.nodes.size(), Eigen::Matrix4d::Identity()) {}

    // Poses `nodes` (every parent listed before its children, ancestors included) at time t of
    // `animation` (-1: rest, no animation).
    void pose(int animation, double t, const std::vector<int>& nodes) {
        for (int n : nodes) {
            const auto& node = m_.nodes[size_t(n)];
            Eigen::Matrix4d local = Eigen::Matrix4d::Identity();
            const std::vector<int>* channels =
                animation >= 0 ? &animations_[size_t(animation)].channels_of_node[size_t(n)] : nullptr;
            bool animated_trs = false;
            if (channels)
                for (int c : *channels)
                    if (animations_[size_t(animation)].channels[size_t(c)].path != Path::kWeights) animated_trs = true;
            if (node.matrix.size() == 16 && !animated_trs) {
                for (int i = 0; i < 16; ++i) local(i % 4, i / 4) = node.matrix[size_t(i)];
            } else {
                double t3[3] = {0, 0, 0}, r4[4] = {0, 0, 0, 1}, s3[3] = {1, 1, 1};
                if (node.translation.size() == 3) std::copy(node.translation.begin(), node.translation.end(), t3);
                if (node.rotation.size() == 4) std::copy(node.rotation.begin(), node.rotation.end(), r4);
                if (node.scale.size() == 3) std::copy(node.scale.begin(), node.scale.end(), s3);
                if (animated_trs)
                    for (int c : *channels) {
                        const AnimationData& a = animations_[size_t(animation)];
                        const ChannelData& ch = a.channels[size_t(c)];
                        const SamplerData& s = a.samplers[size_t(ch.sampler)];
                        if (ch.path == Path::kTranslation) sampleAt(s, 3, false, t, t3);
                        if (ch.path == Path::kRotation) sampleAt(s, 4, true, t, r4);
                        if (ch.path == Path::kScale) sampleAt(s, 3, false, t, s3);
                    }
                Eigen::Quaterniond q(r4[3], r4[0], r4[1], r4[2]);
                if (q.norm() > 0) q.normalize();
                local.topLeftCorner<3, 3>() = q.toRotationMatrix() * Eigen::Vector3d(s3[0], s3[1], s3[2]).asDiagonal();
                local.topRightCorner<3, 1>() = Eigen::Vector3d(t3[0], t3[1], t3[2]);
            }
            const int p = parent_[size_t(n)];
            world_[size_t(n)] = p >= 0 ? Eigen::Matrix4d(world_[size_t(p)] * local) : local;
        }
    }

    const Eigen::Matrix4d& world(int node) const { return world_[size_t(node)]; }

    // Morph weights of `node` at time t of `animation` (-1: rest): the weights channel, else
    // node.weights, else mesh.weights, else zeros.
    void morphWeights(int animation, double t, int node, std::vector<double>& w) const {
        const auto& n = m_.nodes[size_t(node)];
        const size_t T = meshTargetCount(m_, n.mesh);
        w.assign(T, 0.0);
        if (n.weights.size() == T)
            w = n.weights;
        else if (n.mesh >= 0 && m_.meshes[size_t(n.mesh)].weights.size() == T)
            w = m_.meshes[size_t(n.mesh)].weights;
        if (animation < 0 || T == 0) return;
        const AnimationData& a = animations_[size_t(animation)];
        for (int c : a.channels_of_node[size_t(node)]) {
            const ChannelData& ch = a.channels[size_t(c)];
            if (ch.path == Path::kWeights) sampleAt(a.samplers[size_t(ch.sampler)], int(T), false, t, w.data());
        }
    }

private:
    const Model& m_;
    const std::vector<AnimationData>& animations_;
    const std::vector<int>& parent_;
    std::vector<Eigen::Matrix4d> world_;
};

// ---------------------------------------------------------------------------------------------
// Primitive instances
// ---------------------------------------------------------------------------------------------

struct PrimitiveData {
    Eigen::Matrix3Xf base;                  // 3 x V, decoded POSITION
    std::vector<Eigen::Matrix3Xf> targets;  // per target 3 x V displacement (empty: no POSITION)
    Eigen::Matrix3Xf normals;                      // 3 x V decoded NORMAL; empty: none, or not asked for, or
                                                   // a target moves POSITION without NORMAL (normalsMove)
    std::vector<Eigen::Matrix3Xf> normal_targets;  // per target 3 x V NORMAL displacement (empty: none)
    Eigen::Matrix3Xi triangles;             // 3 x T
    int64_t morph_target_bytes = 0;
    int sets = 0;                  // JOINTS_n / WEIGHTS_n sets
    std::vector<uint32_t> joints;  // V * 4 * sets
    std::vector<float> weights;    // V * 4 * sets
};

struct Instance {
    int node = -1, mesh = -1, primitive = -1;
    std::string label;
    std::shared_ptr<const PrimitiveData> data;
    bool skinned = false;
    std::vector<int> joint_nodes;               // skin joints
    std::vector<Eigen::Matrix4d> inverse_bind;  // per joint
    std::vector<int> pose_nodes;                // nodes to pose, parents first
    std::vector<char> drives_trs;               // per node: its TRS channels move this instance
};

// Triangles of a primitive from its index list (or 0, 1, 2, ...) by mode; points and lines give none.
Eigen::Matrix3Xi triangulate(const std::vector<uint32_t>& indices, int mode) {
    std::vector<Eigen::Vector3i> tris;
    const size_t n = indices.size();
    auto add = [&](uint32_t a, uint32_t b, uint32_t c, bool drop_degenerate) {
        if (drop_degenerate && (a == b || b == c || a == c)) return;  // strip restarts
        tris.emplace_back(int(a), int(b), int(c));
    };
    if (mode == TINYGLTF_MODE_TRIANGLES || mode == -1) {
        for (size_t i = 0; i + 2 < n; i += 3) add(indices[i], indices[i + 1], indices[i + 2], false);
    } else if (mode == TINYGLTF_MODE_TRIANGLE_STRIP) {
        for (size_t i = 0; i + 2 < n; ++i)
            if (i % 2 == 0)
                add(indices[i], indices[i + 1], indices[i + 2], true);
            else
                add(indices[i], indices[i + 2], indices[i + 1], true);
    } else if (mode == TINYGLTF_MODE_TRIANGLE_FAN) {
        for (size_t i = 1; i + 1 < n; ++i) add(indices[i], indices[i + 1], indices[0], true);
    }
    Eigen::Matrix3Xi out(3, Eigen::Index(tris.size()));
    for (size_t t = 0; t < tris.size(); ++t) out.col(Eigen::Index(t)) = tris[t];
    return out;
}

// Bytes the input stores for an accessor: for a meshopt-compressed buffer view, its share of the
// compressed bytes (the view's compressed / decoded ratio).
int64_t accessorBytes(const Accessor& a, const std::vector<double>& ratio) {
    auto stored = [&](int view, int64_t bytes) {
        const double r = view >= 0 && size_t(view) < ratio.size() ? ratio[size_t(view)] : 1.0;
        return r == 1.0 ? bytes : int64_t(std::llround(double(bytes) * r));
    };
    const int64_t element = int64_t(elementSize(a.type, a.componentType));
    if (!a.sparse.isSparse) return stored(a.bufferView, int64_t(a.count) * element);
    int64_t bytes = stored(a.sparse.indices.bufferView,
                           int64_t(a.sparse.count) * componentSize(a.sparse.indices.componentType)) +
                    stored(a.sparse.values.bufferView, int64_t(a.sparse.count) * element);
    if (a.bufferView >= 0) bytes += stored(a.bufferView, int64_t(a.count) * element);
    return bytes;
}

// Whether the primitive's animation moves its NORMAL as it moves the surface: it has NORMAL, and every morph
// target with POSITION has NORMAL too (else engines show the rest normals on the moved surface).
bool normalsMove(const tinygltf::Primitive& prim) {
    if (attribute(prim.attributes, "NORMAL") < 0) return false;
    for (const auto& target : prim.targets)
        if (attribute(target, "POSITION") >= 0 && attribute(target, "NORMAL") < 0) return false;
    return true;
}

// `decoded_bytes` counts what the primitives decoded so far hold (POSITION, NORMAL with `normals`, and their
// targets, as float), so that a file of accessors without buffer views (zeros, no bytes in the file) is refused
// before it fills the memory.
Status decodePrimitive(const Validator& val, const Model& m, int mesh, int primitive, int64_t max_bytes,
                       const std::vector<double>& storage_ratio, bool normals, double& decoded_bytes,
                       PrimitiveData& out) {
    const auto& prim = m.meshes[size_t(mesh)].primitives[size_t(primitive)];
    const std::string pname = primitiveName(m, mesh, primitive);
    const int position = attribute(prim.attributes, "POSITION");
    const size_t V = m.accessors[size_t(position)].count;
    normals = normals && normalsMove(prim);
    const double bytes = double(prim.targets.size() + 1) * double(V) * 12.0 * (normals ? 2 : 1);
    decoded_bytes += bytes;
    if (bytes + double(V) * 12.0 > double(max_bytes) || decoded_bytes > double(max_bytes))
        return val.error(pname, "POSITION and " + std::to_string(prim.targets.size()) + " morph targets of " +
                                    std::to_string(V) + " vertices need " + formatBytes(int64_t(bytes)) +
                                    (decoded_bytes > bytes ? " (" + formatBytes(int64_t(decoded_bytes)) +
                                                                 " with the primitives before it)"
                                                           : std::string()) +
                                    ", more than the memory limit of " + formatBytes(max_bytes));
    std::vector<float> values;
    decodeAccessor(m, position, values);
    size_t where = 0;
    if (!allFinite(values, &where))
        return val.error(pname, "POSITION of vertex " + std::to_string(where / 3) + " is not finite");
    out.base = Eigen::Map<const Eigen::Matrix3Xf>(values.data(), 3, Eigen::Index(V));
    out.targets.resize(prim.targets.size());
    for (size_t t = 0; t < prim.targets.size(); ++t) {
        const int tp = attribute(prim.targets[t], "POSITION");
        if (tp < 0) continue;
        decodeAccessor(m, tp, values);
        if (!allFinite(values, &where))
            return val.error(pname, "morph target " + std::to_string(t) + " POSITION of vertex " +
                                        std::to_string(where / 3) + " is not finite");
        out.targets[t] = Eigen::Map<const Eigen::Matrix3Xf>(values.data(), 3, Eigen::Index(V));
        out.morph_target_bytes += accessorBytes(m.accessors[size_t(tp)], storage_ratio);
    }
    // Normals (the solve fits them): non-finite ones are left to validateCarriedValues, which names them.
    if (normals) {
        decodeAccessor(m, attribute(prim.attributes, "NORMAL"), values);
        bool finite = allFinite(values, &where);
        if (finite) out.normals = Eigen::Map<const Eigen::Matrix3Xf>(values.data(), 3, Eigen::Index(V));
        out.normal_targets.resize(prim.targets.size());
        for (size_t t = 0; t < prim.targets.size() && finite; ++t) {
            const int tn = attribute(prim.targets[t], "NORMAL");
            if (tn < 0) continue;
            decodeAccessor(m, tn, values);
            finite = allFinite(values, &where);
            if (finite) out.normal_targets[t] = Eigen::Map<const Eigen::Matrix3Xf>(values.data(), 3, Eigen::Index(V));
        }
        if (!finite) out.normals.resize(3, 0), out.normal_targets.clear();
    }
    std::vector<uint32_t> indices;
    if (prim.indices >= 0) {
        decodeAccessor(m, prim.indices, indices);
        for (size_t k = 0; k < indices.size(); ++k)
            if (indices[k] >= V)
                return val.error(pname, "index " + std::to_string(indices[k]) + " at position " + std::to_string(k) +
                                            " is not below the vertex count " + std::to_string(V));
    } else {
        indices.resize(V);
        for (size_t i = 0; i < V; ++i) indices[i] = uint32_t(i);
    }
    out.triangles = triangulate(indices, prim.mode);
    std::vector<uint32_t> joints;
    std::vector<float> weights;
    for (int set = 0;; ++set) {
        const int ja = attribute(prim.attributes, "JOINTS_" + std::to_string(set));
        const int wa = attribute(prim.attributes, "WEIGHTS_" + std::to_string(set));
        if (ja < 0 || wa < 0) break;
        decodeAccessor(m, ja, joints);
        decodeAccessor(m, wa, weights);
        if (!allFinite(weights, &where))
            return val.error(
                pname, "WEIGHTS_" + std::to_string(set) + " of vertex " + std::to_string(where / 4) + " is not finite");
        // Vertex-major (4 * sets values per vertex), as the skinning loop reads them.
        const size_t sets = size_t(set + 1);
        std::vector<uint32_t> all_joints(4 * sets * V);
        std::vector<float> all_weights(4 * sets * V);
        for (size_t i = 0; i < V; ++i)
            for (size_t c = 0; c < 4; ++c) {
                for (size_t q = 0; q + 1 < sets; ++q) {
                    all_joints[i * 4 * sets + 4 * q + c] = out.joints[i * 4 * (sets - 1) + 4 * q + c];
                    all_weights[i * 4 * sets + 4 * q + c] = out.weights[i * 4 * (sets - 1) + 4 * q + c];
                }
                all_joints[i * 4 * sets + 4 * (sets - 1) + c] = joints[4 * i + c];
                all_weights[i * 4 * sets + 4 * (sets - 1) + c] = weights[4 * i + c];
            }
        out.joints = std::move(all_joints);
        out.weights = std::move(all_weights);
        out.sets = set + 1;
    }
    return {};
}

// The frames an instance is evaluated at, per animation.
struct ClipPlan {
    ClipRange clip;
    std::vector<float> times;
};

// Union of the key times of the channels of `animation` that move the instance; empty if none.
ClipPlan planClip(const Instance& inst, const AnimationData& a, int animation) {
    ClipPlan plan;
    plan.clip.animation = animation;
    plan.clip.name = a.name;
    auto drives = [&](const ChannelData& ch) {
        return ch.path == Path::kWeights ? ch.node == inst.node : inst.drives_trs[size_t(ch.node)] != 0;
    };
    bool step = true;
    for (const ChannelData& ch : a.channels) {
        if (!drives(ch)) continue;
        const SamplerData& s = a.samplers[size_t(ch.sampler)];
        plan.times.insert(plan.times.end(), s.times.begin(), s.times.end());
        if (s.interpolation != Interpolation::kStep) step = false;
    }
    // A STEP channel among interpolated ones jumps at its keys, where the written joints (LINEAR) would blend
    // from the key before: a frame at the float just below each key that changes the value holds the value
    // before the jump (tests/data/inputs/step_mix.glb, compress: three.js showed 80 % of D off 10 us before a
    // jump, in the last 6 ms that the between-keys rounds leave; now 7.5e-4 of D there).
    if (!step)
        for (const ChannelData& ch : a.channels) {
            const SamplerData& s = a.samplers[size_t(ch.sampler)];
            if (!drives(ch) || s.interpolation != Interpolation::kStep) continue;
            const size_t width = size_t(ch.width);
            for (size_t k = 1; k < s.times.size(); ++k)
                if (!std::equal(s.values.begin() + (k - 1) * width, s.values.begin() + k * width,
                                s.values.begin() + k * width))
                    plan.times.push_back(std::nextafter(s.times[k], -std::numeric_limits<float>::infinity()));
        }
    std::sort(plan.times.begin(), plan.times.end());
    plan.times.erase(std::unique(plan.times.begin(), plan.times.end()), plan.times.end());
    plan.clip.frame_count = int(plan.times.size());
    plan.clip.step = step && !plan.times.empty();
    return plan;
}

// Columns of N scaled to unit length; zero where they have no direction.
void normalizeColumns(Eigen::Matrix3Xd& N) {
    for (Eigen::Index i = 0; i < N.cols(); ++i) {
        const double length = N.col(i).norm();
        N.col(i) = length > 0 && std::isfinite(length) ? Eigen::Vector3d(N.col(i) / length) : Eigen::Vector3d::Zero();
    }
}

// Normals N as a node with 3x3 part A turns them (its inverse transpose, glTF), made unit; zero where A is
// singular (a node scaled to nothing: no direction).
void turnNormals(const Eigen::Matrix3d& A, Eigen::Matrix3Xd& N) {
    const double det = A.determinant();
    if (det != 0 && std::isfinite(det))
        N = A.inverse().transpose() * N;
    else
        N.setZero();
    normalizeColumns(N);
}

// base + sum_t w[t] targets[t], in double (targets that are empty, or past w, add nothing).
Eigen::Matrix3Xd morphed(const Eigen::Matrix3Xf& base, const std::vector<Eigen::Matrix3Xf>& targets,
                         const std::vector<double>& w) {
    Eigen::Matrix3Xd out = base.cast<double>();
    for (size_t t = 0; t < targets.size() && t < w.size(); ++t)
        if (w[t] != 0 && targets[t].cols() > 0) out += w[t] * targets[t].cast<double>();
    return out;
}

// World-space positions of the instance at the evaluator's current pose with morph weights w; with N and
// normals in the data, its unit normals there too, as engines turn them: by the inverse transpose of the node's
// 3x3 part (glTF), or by the blended 3x3 part of the skin (three.js, skinnormal_vertex.glsl).
void evaluatePositions(const Instance& inst, const Evaluator& ev, const std::vector<double>& w, Eigen::Matrix3Xd& P,
                       Eigen::Matrix3Xd* N = nullptr) {
    const PrimitiveData& d = *inst.data;
    P = morphed(d.base, d.targets, w);
    if (N && d.normals.cols() != P.cols()) N = nullptr;
    if (N) *N = morphed(d.normals, d.normal_targets, w);
    if (!inst.skinned) {
        const Eigen::Matrix4d& W = ev.world(inst.node);
        if (!W.isIdentity(0)) P = (W.topLeftCorner<3, 3>() * P).colwise() + W.topRightCorner<3, 1>();
        if (N) turnNormals(W.topLeftCorner<3, 3>(), *N);
        return;
    }
    std::vector<Eigen::Matrix<double, 3, 4>> J(inst.joint_nodes.size());
    for (size_t j = 0; j < J.size(); ++j) J[j] = (ev.world(inst.joint_nodes[j]) * inst.inverse_bind[j]).topRows<3>();
    const size_t per_vertex = size_t(4 * d.sets);
    for (Eigen::Index i = 0; i < P.cols(); ++i) {
        Eigen::Matrix<double, 3, 4> M = Eigen::Matrix<double, 3, 4>::Zero();
        for (size_t c = 0; c < per_vertex; ++c) {
            const double weight = d.weights[size_t(i) * per_vertex + c];
            const uint32_t joint = d.joints[size_t(i) * per_vertex + c];
            if (weight != 0 && joint < J.size()) M += weight * J[joint];
        }
        P.col(i) = M.leftCols<3>() * P.col(i) + M.col(3);
        if (N) N->col(i) = M.leftCols<3>() * N->col(i);
    }
    if (N) normalizeColumns(*N);
}

// min/max of the accessors that read decoded data (after validation): the file's bounds describe the
// uncompressed original, the decoded (quantized) values may lie outside them, and export carries the
// accessors over. Raw component values (normalized integers unconverted), as glTF states them; only
// bounds the file gives are rewritten.
void refreshDecodedBounds(Model& m, const std::vector<char>& decoded) {
    auto isDecoded = [&](int view) { return view >= 0 && size_t(view) < decoded.size() && decoded[size_t(view)]; };
    std::vector<double> values;
    for (size_t index = 0; index < m.accessors.size(); ++index) {
        Accessor& a = m.accessors[index];
        const size_t comps = size_t(componentCount(a.type));
        if ((a.minValues.size() != comps && a.maxValues.size() != comps) || a.count == 0) continue;
        if (!isDecoded(a.bufferView) &&
            !(a.sparse.isSparse && (isDecoded(a.sparse.indices.bufferView) || isDecoded(a.sparse.values.bufferView))))
            continue;
        decodeAccessor(m, int(index), values, true);
        std::vector<double> lo(values.begin(), values.begin() + std::ptrdiff_t(comps)), hi = lo;
        for (size_t i = comps; i < values.size(); ++i) {
            lo[i % comps] = std::min(lo[i % comps], values[i]);
            hi[i % comps] = std::max(hi[i % comps], values[i]);
        }
        if (a.minValues.size() == comps) a.minValues = lo;
        if (a.maxValues.size() == comps) a.maxValues = hi;
    }
}

// Export carries every accessor it does not replace over as it is (those of static meshes, texture
// coordinates, other animations): glTF forbids NaN and infinity in any float accessor and wants each
// vertex normal of unit length (the Khronos validator's tolerance: 0.00674), and a material's textures read
// texture coordinates the primitive has. Checked last, so that the
// data hyperskin reads itself gets its more specific message first.
Status validateCarriedValues(const Validator& val, const Model& m) {
    for (size_t mi = 0; mi < m.meshes.size(); ++mi)
        for (size_t pi = 0; pi < m.meshes[mi].primitives.size(); ++pi) {
            const auto& prim = m.meshes[mi].primitives[pi];
            const std::string pname = primitiveName(m, int(mi), int(pi));
            if (prim.material >= 0) {  // each texture of its material reads a TEXCOORD_n the primitive has
                const auto& mat = m.materials[size_t(prim.material)];
                const std::pair<const char*, std::pair<int, int>> textures[] = {
                    {"baseColorTexture", {mat.pbrMetallicRoughness.baseColorTexture.index,
                                          mat.pbrMetallicRoughness.baseColorTexture.texCoord}},
                    {"metallicRoughnessTexture", {mat.pbrMetallicRoughness.metallicRoughnessTexture.index,
                                                  mat.pbrMetallicRoughness.metallicRoughnessTexture.texCoord}},
                    {"normalTexture", {mat.normalTexture.index, mat.normalTexture.texCoord}},
                    {"occlusionTexture", {mat.occlusionTexture.index, mat.occlusionTexture.texCoord}},
                    {"emissiveTexture", {mat.emissiveTexture.index, mat.emissiveTexture.texCoord}}};
                for (const auto& [what, texture] : textures)
                    if (texture.first >= 0 && !prim.attributes.count("TEXCOORD_" + std::to_string(texture.second)))
                        return val.error(pname, "its material " + std::to_string(prim.material) + "'s " + what +
                                                    " reads TEXCOORD_" + std::to_string(texture.second) +
                                                    ", which the primitive does not have");
            }
        }
    std::vector<double> values;
    for (size_t i = 0; i < m.accessors.size(); ++i) {
        const Accessor& a = m.accessors[i];
        const std::string name = "accessor " + std::to_string(i);
        const bool is_float = a.componentType == kFloat;
        if (!is_float && a.minValues.empty() && a.maxValues.empty()) continue;
        // Without a buffer view: the sparse values and zeros (before: decoded whole, 2e8 elements of an unused
        // accessor took the memory and minutes).
        if (a.bufferView < 0)
            decodeViewless(m, int(i), values, true);
        else
            decodeAccessor(m, int(i), values, true);
        if (is_float)
            for (size_t k = 0; k < values.size(); ++k)
                if (!std::isfinite(values[k]))
                    return val.error(name, "value " + std::to_string(k) + " is not finite (glTF forbids NaN and infinity)");
        // Declared bounds must be the data's (compared as the data's type; floats in single precision).
        const size_t comps = size_t(componentCount(a.type));
        for (const bool is_max : {false, true}) {
            const std::vector<double>& declared = is_max ? a.maxValues : a.minValues;
            const char* what = is_max ? "max" : "min";
            if (declared.empty()) continue;
            if (declared.size() != comps)
                return val.error(name, std::string(what) + " has " + std::to_string(declared.size()) +
                                           " numbers, expected " + std::to_string(comps) + " (" + typeName(a.type) + ")");
            for (size_t c = 0; c < comps && a.count > 0; ++c) {
                double bound = values[c];
                for (size_t k = c; k < values.size(); k += comps)
                    bound = is_max ? std::max(bound, values[k]) : std::min(bound, values[k]);
                const bool same = is_float ? float(declared[c]) == float(bound) : declared[c] == bound;
                if (!same) {
                    char text[192];
                    std::snprintf(text, sizeof text, "%s[%zu] is %.9g, but the data's %s is %.9g", what, c,
                                  declared[c], is_max ? "largest value" : "smallest value", bound);
                    return val.error(name, std::string(text) + " (glTF requires min and max to be the data's bounds)");
                }
            }
        }
    }
    // TANGENT's w is the bitangent's sign, 1 or -1 (the validator's ACCESSOR_INVALID_SIGN; before, carried over).
    for (size_t mi = 0; mi < m.meshes.size(); ++mi)
        for (size_t pi = 0; pi < m.meshes[mi].primitives.size(); ++pi) {
            const int tangent = attribute(m.meshes[mi].primitives[pi].attributes, "TANGENT");
            if (tangent < 0) continue;
            decodeAccessor(m, tangent, values);
            for (size_t v = 3; v < values.size(); v += 4)
                if (values[v] != 1 && values[v] != -1) {
                    char text[32];
                    std::snprintf(text, sizeof text, "%.6g", values[v]);
                    return val.error(primitiveName(m, int(mi), int(pi)), "TANGENT of vertex " + std::to_string(v / 4) +
                                                                            " has w " + text + ", expected 1 or -1");
                }
        }
    for (size_t mi = 0; mi < m.meshes.size(); ++mi)
        for (size_t pi = 0; pi < m.meshes[mi].primitives.size(); ++pi) {
            const int normal = attribute(m.meshes[mi].primitives[pi].attributes, "NORMAL");
            if (normal < 0) continue;
            decodeAccessor(m, normal, values);
            for (size_t v = 0; v + 2 < values.size(); v += 3) {
                const double length =
                    std::sqrt(values[v] * values[v] + values[v + 1] * values[v + 1] + values[v + 2] * values[v + 2]);
                if (!(std::abs(length - 1) <= 0.00674)) {  // NaN too
                    char text[32];
                    std::snprintf(text, sizeof text, "%.6g", length);
                    return val.error(primitiveName(m, int(mi), int(pi)), "NORMAL of vertex " + std::to_string(v / 3) +
                                                                            " has length " + text +
                                                                            ", expected unit length");
                }
            }
        }
    return {};
}

Status importGltfImpl(const std::string& path, const ImportSettings& settings, Scene& result,
                      std::vector<std::string>* warnings) {
    const std::string file = baseName(path);
    auto doc = std::make_shared<Document>();
    int64_t input_bytes = 0;
    CompressedInput compressed;
    Status st = loadModel(path, file, settings.max_bytes, *doc, input_bytes, compressed, warnings);
    if (!st.ok) return st;
    Model& m = doc->model;
    // Compressed views and primitives become plain data first, so everything below reads as usual.
    DecodedViews decoded_views;
    st = decodeCompressed(file, settings.max_bytes, compressed, m, decoded_views, warnings);
    if (!st.ok) return st;
    const std::vector<double>& storage_ratio = decoded_views.storage_ratio;

    Validator val(file, m, settings.max_bytes);
    st = val.validateData();
    if (!st.ok) return st;
    refreshDecodedBounds(m, decoded_views.decoded);
    // Images in buffer views: keep their encoded bytes (ranges are valid now).
    for (auto& image : m.images)
        if (image.bufferView >= 0 && image.image.empty()) {
            const auto& view = m.bufferViews[size_t(image.bufferView)];
            const auto& data = m.buffers[size_t(view.buffer)].data;
            image.image.assign(data.begin() + std::ptrdiff_t(view.byteOffset),
                               data.begin() + std::ptrdiff_t(view.byteOffset + view.byteLength));
            image.as_is = true;
        }
    st = validateMeshes(val, m);
    if (!st.ok) return st;
    std::vector<int> parent, order;
    st = validateNodes(val, m, parent, order);
    if (!st.ok) return st;
    st = validateSkins(val, m);
    if (!st.ok) return st;
    st = validateReferences(val, m);
    if (!st.ok) return st;
    std::vector<AnimationData> animations;
    st = loadAnimations(val, m, animations, warnings);
    if (!st.ok) return st;

    // Instances in node order, then primitive order.
    const size_t N = m.nodes.size();
    std::vector<Instance> instances;
    std::map<std::pair<int, int>, std::shared_ptr<PrimitiveData>> decoded;
    double decoded_bytes = 0;
    for (size_t n = 0; n < N; ++n) {
        const auto& node = m.nodes[n];
        if (node.mesh < 0) continue;
        const auto& mesh = m.meshes[size_t(node.mesh)];
        for (size_t p = 0; p < mesh.primitives.size(); ++p) {
            const auto& prim = mesh.primitives[p];
            if (attribute(prim.attributes, "POSITION") < 0) {
                if (warnings)
                    warnings->push_back("ignoring primitive " + std::to_string(p) + " of " + meshName(m, node.mesh) +
                                        " because it has no POSITION");
                continue;
            }
            Instance inst;
            inst.node = int(n);
            inst.mesh = node.mesh;
            inst.primitive = int(p);
            inst.label = instanceLabel(m, inst.node, inst.mesh, inst.primitive);
            auto& data = decoded[{inst.mesh, inst.primitive}];
            if (!data) {
                data = std::make_shared<PrimitiveData>();
                st = decodePrimitive(val, m, inst.mesh, inst.primitive, settings.max_bytes, storage_ratio,
                                     settings.normals, decoded_bytes, *data);
                if (!st.ok) return st;
            }
            inst.data = data;
            inst.skinned = node.skin >= 0 && data->sets > 0;
            inst.drives_trs.assign(N, 0);
            std::vector<int> roots;
            if (inst.skinned) {
                const auto& skin = m.skins[size_t(node.skin)];
                inst.joint_nodes = skin.joints;
                inst.inverse_bind.assign(skin.joints.size(), Eigen::Matrix4d::Identity());
                if (skin.inverseBindMatrices >= 0) {
                    std::vector<double> ibm;
                    decodeAccessor(m, skin.inverseBindMatrices, ibm);
                    if (!allFinite(ibm))
                        return val.error(quoted("skin", skin.name, node.skin), "inverse bind matrices are not finite");
                    for (size_t j = 0; j < skin.joints.size(); ++j)
                        inst.inverse_bind[j] = Eigen::Map<const Eigen::Matrix4d>(ibm.data() + 16 * j);
                }
                const size_t per_vertex = size_t(4 * data->sets);
                for (size_t k = 0; k < data->joints.size(); ++k)
                    if (data->weights[k] != 0 && data->joints[k] >= skin.joints.size())
                        return val.error(inst.label, "JOINTS_" + std::to_string(k % per_vertex / 4) + " of vertex " +
                                                         std::to_string(k / per_vertex) + " is joint " +
                                                         std::to_string(data->joints[k]) + ", not below the " +
                                                         std::to_string(skin.joints.size()) + " joints of its skin");
                roots = skin.joints;
            } else {
                roots = {inst.node};
            }
            for (int r : roots)
                for (int x = r; x >= 0 && !inst.drives_trs[size_t(x)]; x = parent[size_t(x)])
                    inst.drives_trs[size_t(x)] = 1;
            for (int x : order)
                if (inst.drives_trs[size_t(x)]) inst.pose_nodes.push_back(x);
            instances.push_back(std::move(inst));
        }
    }

    // Frames to evaluate per instance.
    const SampleTimes* sample = settings.sample;
    if (sample) {
        if (sample->times_per_mesh.size() != instances.size() || sample->clips_per_mesh.size() != instances.size())
            return Status::error(file + ": candidate has " + std::to_string(instances.size()) +
                                 " primitive instances, reference has " +
                                 std::to_string(sample->times_per_mesh.size()));
    }
    std::vector<std::vector<ClipPlan>> plans(instances.size());
    // Memory for the evaluation: the dense morph targets plus every instance's frames (and their normals).
    double total_bytes = 0;
    for (const auto& entry : decoded)
        total_bytes += double(entry.second->targets.size() + entry.second->normal_targets.size()) *
                       double(entry.second->base.cols()) * 12.0;
    for (size_t k = 0; k < instances.size(); ++k) {
        const Instance& inst = instances[k];
        if (sample) {
            const Eigen::VectorXf& times = sample->times_per_mesh[k];
            for (ClipRange clip : sample->clips_per_mesh[k]) {
                // A candidate that left out or reordered animations (hyperskin leaves out those that animated
                // only what the skin replaced): a clip whose index shows another name is found by its name,
                // where exactly one animation has it.
                const bool same_name = clip.animation >= 0 && clip.animation < int(animations.size()) &&
                                       animations[size_t(clip.animation)].name == clip.name;
                if (!same_name && !clip.name.empty()) {
                    int found = -1, named = 0;
                    for (size_t a = 0; a < animations.size(); ++a)
                        if (animations[a].name == clip.name) found = int(a), ++named;
                    if (named == 1) clip.animation = found;
                }
                if (clip.animation < 0 || clip.animation >= int(animations.size()))
                    return Status::error(file + ": candidate has " + std::to_string(animations.size()) +
                                         " animations, reference clip needs animation " +
                                         std::to_string(clip.animation));
                if (clip.first_frame < 0 || clip.frame_count < 0 || clip.first_frame + clip.frame_count > times.size())
                    return Status::error(file + ": " + inst.label + ": reference clip frames " +
                                         std::to_string(clip.first_frame) + ".." +
                                         std::to_string(clip.first_frame + clip.frame_count) + " exceed its " +
                                         std::to_string(times.size()) + " sample times");
                ClipPlan plan;
                plan.clip = clip;
                plan.times.assign(times.data() + clip.first_frame, times.data() + clip.first_frame + clip.frame_count);
                plans[k].push_back(std::move(plan));
            }
        } else {
            for (size_t a = 0; a < animations.size(); ++a) {
                ClipPlan plan = planClip(inst, animations[a], int(a));
                if (!plan.times.empty()) plans[k].push_back(std::move(plan));
            }
        }
        size_t F = 0;
        for (const ClipPlan& plan : plans[k]) F += plan.times.size();
        total_bytes += double(F) * double(inst.data->base.cols()) * 12.0 * (inst.data->normals.cols() ? 2 : 1);
    }
    if (total_bytes > double(settings.max_bytes))
        return Status::error(file + ": evaluating the frames needs " + formatBytes(int64_t(total_bytes)) +
                             ", more than the memory limit of " + formatBytes(settings.max_bytes));

    Evaluator ev(m, animations, parent);
    std::vector<AnimatedMesh> meshes;
    std::vector<double> w;
    Eigen::Matrix3Xd P;
    for (size_t k = 0; k < instances.size(); ++k) {
        const Instance& inst = instances[k];
        const PrimitiveData& d = *inst.data;
        const Eigen::Index V = d.base.cols();
        AnimatedMesh am;
        am.label = inst.label;
        am.node = inst.node;
        am.mesh = inst.mesh;
        am.primitive = inst.primitive;
        am.triangles = d.triangles;
        am.morph_target_bytes = d.morph_target_bytes;
        am.instanced = m.nodes[size_t(inst.node)].extensions.count("EXT_mesh_gpu_instancing") > 0;
        {
            const int mode = m.meshes[size_t(inst.mesh)].primitives[size_t(inst.primitive)].mode;
            am.points_or_lines = mode >= TINYGLTF_MODE_POINTS && mode <= TINYGLTF_MODE_LINE_STRIP;
        }
        ev.pose(-1, 0, inst.pose_nodes);
        am.bind = inst.skinned ? Eigen::Matrix4d::Identity() : ev.world(inst.node);
        if (am.bind.isIdentity(0))
            am.rest = d.base;
        else
            am.rest =
                ((am.bind.topLeftCorner<3, 3>() * d.base.cast<double>()).colwise() + am.bind.topRightCorner<3, 1>())
                    .cast<float>();
        if (!am.rest.allFinite())
            return Status::error(file + ": " + inst.label + ": rest positions are not finite in single precision");
        // What a viewer shows without animation: the default morph weights (and, skinned, the joints' rest).
        ev.morphWeights(-1, 0.0, inst.node, w);
        evaluatePositions(inst, ev, w, P);
        const Eigen::Matrix3Xf still = P.cast<float>();
        if (still.allFinite() && V > 0 &&
            (still - am.rest).cwiseAbs().maxCoeff() > 1e-7 * boundingDiagonal(am.rest))
            am.still = still;
        int F = 0;
        for (const ClipPlan& plan : plans[k]) F += int(plan.times.size());
        const bool normals = d.normals.cols() == V && V > 0 && F > 0;
        if (normals) {
            Eigen::Matrix3Xd rest_normals = d.normals.cast<double>();
            turnNormals(am.bind.topLeftCorner<3, 3>(), rest_normals);
            am.rest_normals = rest_normals.cast<float>();
            am.frame_normals.resize(3 * Eigen::Index(F), V);
        }
        am.frames.resize(3 * Eigen::Index(F), V);
        am.times.resize(F);
        int f = 0;
        Eigen::Matrix3Xd shown_normals;
        for (const ClipPlan& plan : plans[k]) {
            ClipRange clip = plan.clip;
            clip.first_frame = f;
            clip.frame_count = int(plan.times.size());
            for (float t : plan.times) {
                ev.pose(clip.animation, double(t), inst.pose_nodes);
                ev.morphWeights(clip.animation, double(t), inst.node, w);
                evaluatePositions(inst, ev, w, P, normals ? &shown_normals : nullptr);
                if (normals) am.frame_normals.middleRows(3 * Eigen::Index(f), 3) = shown_normals.cast<float>();
                // Checked after the cast: a finite double beyond the float range becomes infinite.
                am.frames.middleRows(3 * Eigen::Index(f), 3) = P.cast<float>();
                if (!am.frames.middleRows(3 * Eigen::Index(f), 3).allFinite())
                    return Status::error(file + ": " + inst.label + ": positions at time " + std::to_string(t) +
                                         " of " + animationName(m, clip.animation) +
                                         " are not finite in single precision");
                am.times(f) = t;
                ++f;
            }
            am.clips.push_back(clip);
        }
        am.animated = false;
        if (F > 0 && V > 0) {
            const double diagonal = boundingDiagonal(am.rest);
            const double tolerance = 1e-7 * diagonal;
            for (int j = 0; j < F && !am.animated; ++j)
                if ((am.frames.middleRows(3 * Eigen::Index(j), 3) - am.rest).cwiseAbs().maxCoeff() > tolerance)
                    am.animated = true;
        }
        if (!am.animated && !settings.include_static) {
            if (warnings) warnings->push_back(am.label + ": no animation moves it; passed through");
            continue;
        }
        meshes.push_back(std::move(am));
    }

    result = Scene();
    st = validateCarriedValues(val, m);
    if (!st.ok) return st;
    result.path = path;
    result.input_bytes = input_bytes;
    result.meshes = std::move(meshes);
    result.document = std::move(doc);
    return {};
}

// ---------------------------------------------------------------------------------------------
// OBJ sequences
// ---------------------------------------------------------------------------------------------

// Digit runs compare as numbers: frame2 < frame10.
bool naturalLess(const std::string& a, const std::string& b) {
    size_t i = 0, j = 0;
    while (i < a.size() && j < b.size()) {
        const bool da = std::isdigit(static_cast<unsigned char>(a[i])),
                   db = std::isdigit(static_cast<unsigned char>(b[j]));
        if (da && db) {
            size_t ie = i, je = j;
            while (ie < a.size() && std::isdigit(static_cast<unsigned char>(a[ie]))) ++ie;
            while (je < b.size() && std::isdigit(static_cast<unsigned char>(b[je]))) ++je;
            size_t is = i, js = j;
            while (is + 1 < ie && a[is] == '0') ++is;
            while (js + 1 < je && b[js] == '0') ++js;
            if (ie - is != je - js) return ie - is < je - js;
            const int c = a.compare(is, ie - is, b, js, je - js);
            if (c != 0) return c < 0;
            i = ie;
            j = je;
        } else {
            if (a[i] != b[j]) return a[i] < b[j];
            ++i;
            ++j;
        }
    }
    if (i < a.size() || j < b.size()) return a.size() - i < b.size() - j;
    return a < b;
}

struct ObjData {
    std::vector<float> positions;  // 3 V
    std::vector<Eigen::Vector3i> triangles;
};

Status parseObj(const fs::path& path, ObjData& out, int64_t& bytes) {
    const std::string name = path.filename().string();
    std::ifstream in(path, std::ios::binary);
    if (!in) return Status::error(name + ": cannot open");
    std::string line;
    int line_number = 0;
    std::vector<std::pair<long, int>> faces;  // raw index, line; resolved after reading all vertices
    std::vector<int> face_sizes;
    while (std::getline(in, line)) {
        ++line_number;
        bytes += int64_t(line.size()) + 1;
        size_t p = line.find_first_not_of(" \t");
        if (p == std::string::npos || p + 1 >= line.size()) continue;
        const char* s = line.c_str() + p;
        if (s[0] == 'v' && (s[1] == ' ' || s[1] == '\t')) {
            const char* c = s + 2;
            for (int k = 0; k < 3; ++k) {
                char* end = nullptr;
                const double x = std::strtod(c, &end);
                if (end == c || !std::isfinite(x) || !std::isfinite(float(x)))
                    return Status::error(name + " line " + std::to_string(line_number) +
                                         ": vertex needs 3 finite coordinates");
                out.positions.push_back(float(x));
                c = end;
            }
        } else if (s[0] == 'f' && (s[1] == ' ' || s[1] == '\t')) {
            const long vertex_count = long(out.positions.size() / 3);
            std::istringstream tokens(std::string(s + 2));
            std::string token;
            int size = 0;
            while (tokens >> token) {
                char* end = nullptr;
                const long k = std::strtol(token.c_str(), &end, 10);
                if (end == token.c_str() || k == 0 || (*end != '\0' && *end != '/'))
                    return Status::error(name + " line " + std::to_string(line_number) + ": face index '" + token +
                                         "' is not a valid vertex reference");
                faces.emplace_back(k < 0 ? vertex_count + k : k - 1, line_number);
                ++size;
            }
            face_sizes.push_back(size);
        }
    }
    const long V = long(out.positions.size() / 3);
    size_t at = 0;
    for (int size : face_sizes) {
        for (int k = 0; k < size; ++k)
            if (faces[at + size_t(k)].first < 0 || faces[at + size_t(k)].first >= V)
                return Status::error(name + " line " + std::to_string(faces[at + size_t(k)].second) +
                                     ": face refers to a vertex outside 1.." + std::to_string(V));
        for (int k = 1; k + 1 < size; ++k)
            out.triangles.emplace_back(int(faces[at].first), int(faces[at + size_t(k)].first),
                                       int(faces[at + size_t(k) + 1].first));
        at += size_t(size);
    }
    return {};
}

Status importObjImpl(const std::string& folder, const std::string& rest_obj, Scene& result,
                     std::vector<std::string>* warnings) {
    (void)warnings;
    const std::string folder_name = baseName(folder);
    std::error_code ec;
    if (!fs::is_directory(folder, ec)) return Status::error(folder_name + ": not a folder");
    std::vector<std::string> names;
    for (const auto& entry : fs::directory_iterator(folder, ec)) {
        if (!entry.is_regular_file(ec)) continue;
        std::string ext = entry.path().extension().string();
        std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
        if (ext == ".obj") names.push_back(entry.path().filename().string());
    }
    if (ec) return Status::error(folder_name + ": cannot list: " + ec.message());
    if (names.empty()) return Status::error(folder_name + ": no .obj files");
    std::sort(names.begin(), names.end(), naturalLess);

    int64_t bytes = 0;
    std::vector<ObjData> frames(names.size());
    for (size_t k = 0; k < names.size(); ++k) {
        Status st = parseObj(fs::path(folder) / names[k], frames[k], bytes);
        if (!st.ok) return Status::error(folder_name + "/" + st.message);
        if (frames[k].positions.size() != frames[0].positions.size())
            return Status::error(folder_name + "/" + names[k] + ": " + std::to_string(frames[k].positions.size() / 3) +
                                 " vertices, expected " + std::to_string(frames[0].positions.size() / 3) + " as in " +
                                 names[0]);
    }
    const Eigen::Index V = Eigen::Index(frames[0].positions.size() / 3);
    if (V == 0) return Status::error(folder_name + "/" + names[0] + ": no vertices");
    ObjData rest;
    if (!rest_obj.empty()) {
        Status st = parseObj(rest_obj, rest, bytes);
        if (!st.ok) return st;
        if (Eigen::Index(rest.positions.size() / 3) != V)
            return Status::error(baseName(rest_obj) + ": " + std::to_string(rest.positions.size() / 3) +
                                 " vertices, expected " + std::to_string(V) + " as in " + folder_name + "/" + names[0]);
        if (rest.triangles.empty()) rest.triangles = frames[0].triangles;
    } else {
        rest = frames[0];
    }

    AnimatedMesh am;
    am.label = folder_name;
    am.rest = Eigen::Map<const Eigen::Matrix3Xf>(rest.positions.data(), 3, V);
    const int F = int(frames.size());
    am.frames.resize(3 * Eigen::Index(F), V);
    am.times.resize(F);
    for (int k = 0; k < F; ++k) {
        am.frames.middleRows(3 * Eigen::Index(k), 3) =
            Eigen::Map<const Eigen::Matrix3Xf>(frames[size_t(k)].positions.data(), 3, V);
        am.times(k) = float(k / 30.0);
    }
    am.clips.push_back(ClipRange{0, folder_name, 0, F, false});
    am.triangles.resize(3, Eigen::Index(rest.triangles.size()));
    for (size_t t = 0; t < rest.triangles.size(); ++t) am.triangles.col(Eigen::Index(t)) = rest.triangles[t];
    const double diagonal = boundingDiagonal(am.rest);
    am.animated = false;
    for (int k = 0; k < F && !am.animated; ++k)
        if ((am.frames.middleRows(3 * Eigen::Index(k), 3) - am.rest).cwiseAbs().maxCoeff() > 1e-7 * diagonal)
            am.animated = true;

    result = Scene();
    result.path = folder;
    result.input_bytes = bytes;
    result.meshes.push_back(std::move(am));
    return {};
}

}  // namespace

Status importGltf(const std::string& path, const ImportSettings& settings, Scene& scene,
                  std::vector<std::string>* warnings) {
    try {
        return importGltfImpl(path, settings, scene, warnings);
    } catch (const std::bad_alloc&) {
        return Status::error(baseName(path) + ": out of memory while importing");
    } catch (const std::exception& e) {
        return Status::error(baseName(path) + ": " + e.what());
    } catch (...) {
        return Status::error(baseName(path) + ": unexpected error while importing");
    }
}

Status importObjSequence(const std::string& folder, const std::string& rest_obj, Scene& scene,
                         std::vector<std::string>* warnings) {
    try {
        return importObjImpl(folder, rest_obj, scene, warnings);
    } catch (const std::bad_alloc&) {
        return Status::error(baseName(folder) + ": out of memory while importing");
    } catch (const std::exception& e) {
        return Status::error(baseName(folder) + ": " + e.what());
    } catch (...) {
        return Status::error(baseName(folder) + ": unexpected error while importing");
    }
}

std::string leftAsMorphTargets(const Scene& scene, size_t m) {
    const AnimatedMesh& mesh = scene.meshes.at(m);
    if (mesh.instanced)
        return "its node has EXT_mesh_gpu_instancing, and engines do not instance a skinned mesh (three.js would draw "
               "it unskinned)";
    if (!mesh.points_or_lines) return "";
    for (size_t n = 0; n < scene.meshes.size(); ++n) {
        const AnimatedMesh& other = scene.meshes[n];
        if (n != m && mesh.node >= 0 && other.node == mesh.node && other.animated && other.frames.rows() > 0 &&
            other.rest.cols() > 0 && !other.points_or_lines)
            return "";  // its node is skinned for the other primitives, and it follows (see the header)
    }
    return "it draws points or lines, which engines do not skin (three.js draws Points and LineSegments unskinned)";
}

Status importAnimation(const std::string& path, const std::string& rest_obj, const ImportSettings& settings,
                       Scene& scene, std::vector<std::string>* warnings) {
    std::error_code ec;
    if (fs::is_directory(path, ec)) return importObjSequence(path, rest_obj, scene, warnings);
    return importGltf(path, settings, scene, warnings);
}

}  // namespace hyperskin
