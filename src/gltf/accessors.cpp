// hyperskin: glTF accessor layout and decoding. API and license in hyperskin.h.
#include "gltf/accessors.h"

#include <algorithm>
#include <cstring>
#include <limits>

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

uint64_t elementSize(int type, int component_type) {
    const int c = componentSize(component_type);
    if (type == TINYGLTF_TYPE_MAT2 && c == 1) return 8;
    if (type == TINYGLTF_TYPE_MAT3 && c == 1) return 12;
    if (type == TINYGLTF_TYPE_MAT3 && c == 2) return 24;
    return uint64_t(c) * uint64_t(componentCount(type));
}

uint64_t elementSize(const tinygltf::Accessor& accessor) { return elementSize(accessor.type, accessor.componentType); }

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
            // glTF 2.0 defines no normalized UNSIGNED_INT (validation refuses one wherever import reads it).
            uint32_t v;
            std::memcpy(&v, p, 4);
            return double(v);
        }
        case TINYGLTF_COMPONENT_TYPE_FLOAT: {
            float v;
            std::memcpy(&v, p, 4);
            return double(v);
        }
        default: return 0;
    }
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

std::string describeAccessor(const tinygltf::Accessor& a) {
    std::string s = std::string(typeName(a.type)) + " " + componentName(a.componentType);
    if (a.normalized) s += " normalized";
    return s;
}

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

template <typename T>
void decodeAccessor(const tinygltf::Model& model, int index, std::vector<T>& out, bool raw) {
    const tinygltf::Accessor& a = model.accessors[size_t(index)];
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

template <typename T>
void decodeViewless(const tinygltf::Model& model, int index, std::vector<T>& out, bool raw) {
    const tinygltf::Accessor& a = model.accessors[size_t(index)];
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

template void decodeAccessor<float>(const tinygltf::Model&, int, std::vector<float>&, bool);
template void decodeAccessor<double>(const tinygltf::Model&, int, std::vector<double>&, bool);
template void decodeAccessor<uint32_t>(const tinygltf::Model&, int, std::vector<uint32_t>&, bool);
template void decodeViewless<double>(const tinygltf::Model&, int, std::vector<double>&, bool);

}  // namespace hyperskin
