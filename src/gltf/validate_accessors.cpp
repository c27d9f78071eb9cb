// hyperskin: validation of a glTF model's data layer (buffers, views, accessors) and of the values export
// carries over. API and license in hyperskin.h.
#include "gltf/validate.h"

#include "gltf/accessors.h"
#include "gltf/names.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

namespace hyperskin {

namespace {

using tinygltf::Accessor;
using tinygltf::Model;

// One accessor of validateData.
Status validateAccessor(const Validator& val, int index) {
    const tinygltf::Model& m = val.model();
    const Accessor& a = m.accessors[size_t(index)];
    const std::string name = "accessor " + std::to_string(index);
    if (componentSize(a.componentType) == 0)
        return val.error(name, std::string("component type ") + componentName(a.componentType) + " (" +
                               std::to_string(a.componentType) + ") is not allowed in glTF");
    if (componentCount(a.type) == 0) return val.error(name, "unknown type");
    const uint64_t element = elementSize(a.type, a.componentType);
    if (a.count > uint64_t(std::numeric_limits<int32_t>::max()) ||
        double(a.count) * double(element) > double(val.maxBytes()))
        return val.error(name, "count " + std::to_string(a.count) + " needs more than the memory limit of " +
                               formatBytes(val.maxBytes()));
    if (a.bufferView >= 0) {
        if (size_t(a.bufferView) >= m.bufferViews.size())
            return val.error(name, "buffer view " + std::to_string(a.bufferView) + " does not exist (" +
                                   std::to_string(m.bufferViews.size()) + " buffer views)");
        const auto& view = m.bufferViews[size_t(a.bufferView)];
        if (view.byteStride != 0 && view.byteStride < element)
            return val.error(name, "byte stride " + std::to_string(view.byteStride) + " of buffer view " +
                                   std::to_string(a.bufferView) + " is smaller than the element size " +
                                   std::to_string(element));
        const uint64_t stride = view.byteStride ? view.byteStride : element;
        uint64_t end = 0;
        if (!byteRangeEnd(a.byteOffset, a.count, stride, element, end) || end > view.byteLength)
            return val.error(name, "byte range " + rangeText(a.byteOffset, end) + " exceeds buffer view " +
                                   std::to_string(a.bufferView) + " length " + std::to_string(view.byteLength));
    } else if (a.bufferView != -1) {
        return val.error(name, "buffer view " + std::to_string(a.bufferView) + " does not exist");
    }
    if (a.sparse.isSparse) {
        const auto& s = a.sparse;
        if (s.count < 1 || uint64_t(s.count) > a.count)
            return val.error(name,
                         "sparse count " + std::to_string(s.count) + ", expected 1.." + std::to_string(a.count));
        const int isize = componentSize(s.indices.componentType);
        if (s.indices.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE &&
            s.indices.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
            s.indices.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT)
            return val.error(name, std::string("sparse indices are ") + componentName(s.indices.componentType) +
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
            if (part.view < 0 || size_t(part.view) >= m.bufferViews.size())
                return val.error(
                    name, std::string(part.what) + " buffer view " + std::to_string(part.view) + " does not exist");
            if (part.offset < 0) return val.error(name, std::string(part.what) + " byte offset is negative");
            const auto& view = m.bufferViews[size_t(part.view)];
            uint64_t end = 0;
            if (!byteRangeEnd(uint64_t(part.offset), uint64_t(s.count), part.element, part.element, end) ||
                end > view.byteLength)
                return val.error(name, std::string(part.what) + " byte range " + rangeText(uint64_t(part.offset), end) +
                                       " exceeds buffer view " + std::to_string(part.view) + " length " +
                                       std::to_string(view.byteLength));
        }
        const auto& iview = m.bufferViews[size_t(s.indices.bufferView)];
        const unsigned char* ip =
            m.buffers[size_t(iview.buffer)].data.data() + iview.byteOffset + size_t(s.indices.byteOffset);
        double previous = -1;
        for (int k = 0; k < s.count; ++k) {
            const double i = readComponent(ip + size_t(k) * size_t(isize), s.indices.componentType, false);
            if (i >= double(a.count))
                return val.error(name, "sparse index " + std::to_string(uint64_t(i)) + " at " + std::to_string(k) +
                                       " is not below the count " + std::to_string(a.count));
            if (i <= previous) return val.error(name, "sparse indices not strictly increasing at " + std::to_string(k));
            previous = i;
        }
    }
    return {};
}

}  // namespace

Status Validator::expectAccessor(int index, const std::string& object, const std::string& what,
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

Status validateData(const Validator& val) {
    const tinygltf::Model& m = val.model();
    for (size_t v = 0; v < m.bufferViews.size(); ++v) {
        const auto& view = m.bufferViews[v];
        const std::string name = "buffer view " + std::to_string(v);
        if (view.buffer < 0 || size_t(view.buffer) >= m.buffers.size())
            return val.error(name, "buffer " + std::to_string(view.buffer) + " does not exist (" +
                                   std::to_string(m.buffers.size()) + " buffers)");
        uint64_t end = 0;
        const uint64_t length = m.buffers[size_t(view.buffer)].data.size();
        if (!byteRangeEnd(view.byteOffset, 1, 0, view.byteLength, end) || end > length)
            return val.error(name, "byte range " + rangeText(view.byteOffset, view.byteOffset + view.byteLength) +
                                   " exceeds buffer " + std::to_string(view.buffer) + " length " +
                                   std::to_string(length));
        if (view.byteStride != 0 && (view.byteStride < 4 || view.byteStride > 252))
            return val.error(name, "byteStride " + std::to_string(view.byteStride) + ", expected 4..252");
    }
    for (size_t i = 0; i < m.accessors.size(); ++i) {
        Status st = validateAccessor(val, int(i));
        if (!st.ok) return st;
    }
    for (size_t i = 0; i < m.images.size(); ++i) {
        const auto& image = m.images[i];
        if (image.bufferView >= 0 && size_t(image.bufferView) >= m.bufferViews.size())
            return val.error("image " + std::to_string(i),
                         "buffer view " + std::to_string(image.bufferView) + " does not exist");
    }
    return {};
}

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

void keepImageBytes(Model& m) {
    for (auto& image : m.images)
        if (image.bufferView >= 0 && image.image.empty()) {
            const auto& view = m.bufferViews[size_t(image.bufferView)];
            const auto& data = m.buffers[size_t(view.buffer)].data;
            image.image.assign(data.begin() + std::ptrdiff_t(view.byteOffset),
                               data.begin() + std::ptrdiff_t(view.byteOffset + view.byteLength));
            image.as_is = true;
        }
}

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
        // Without a buffer view: the sparse values and zeros, not `count` elements (a small file can declare 2e8
        // of them for an accessor nothing uses).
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
    // TANGENT's w is the bitangent's sign, 1 or -1 (the validator's ACCESSOR_INVALID_SIGN), as export carries it over.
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

}  // namespace hyperskin
