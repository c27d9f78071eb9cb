// hyperskin: bounds-checked accessor reads. API and license in hyperskin.h.
#include "gltf/accessor_view.h"

#include "gltf/accessors.h"

#include <cstring>

namespace hyperskin {
namespace {

// The dense part of accessor `index`: its first element and stride (p null where it has none; the view's byteStride,
// which import checks to be a multiple of 4, or tightly packed). False, with error, where its bytes do not lie
// inside its view.
bool denseBytes(const tinygltf::Model& model, int index, const unsigned char*& p, size_t& stride, std::string& error) {
    const tinygltf::Accessor& accessor = model.accessors[size_t(index)];
    p = nullptr;
    if (accessor.bufferView < 0 || accessor.count == 0) return true;
    const size_t element = size_t(elementSize(accessor));
    stride = element;
    if (size_t(accessor.bufferView) < model.bufferViews.size() &&
        model.bufferViews[size_t(accessor.bufferView)].byteStride)
        stride = model.bufferViews[size_t(accessor.bufferView)].byteStride;
    if (!viewBytes(model, accessor.bufferView, accessor.byteOffset, (accessor.count - 1) * stride + element, p)) {
        error = "accessor " + std::to_string(index) + ": data lies outside its buffer view";
        return false;
    }
    return true;
}

// The sparse part of accessor `index`: its indices and values (null where it has none), each index checked < count.
bool sparseBytes(const tinygltf::Model& model, int index, const unsigned char*& indices, const unsigned char*& values,
                 std::string& error) {
    const tinygltf::Accessor& accessor = model.accessors[size_t(index)];
    indices = values = nullptr;
    if (!accessor.sparse.isSparse || accessor.sparse.count <= 0) return true;
    const std::string name = "accessor " + std::to_string(index);
    const size_t count = size_t(accessor.sparse.count);
    const int index_type = accessor.sparse.indices.componentType;
    const size_t index_size = size_t(componentSize(index_type));
    if (!viewBytes(model, accessor.sparse.indices.bufferView, size_t(accessor.sparse.indices.byteOffset),
                   count * index_size, indices) ||
        !viewBytes(model, accessor.sparse.values.bufferView, size_t(accessor.sparse.values.byteOffset),
                   count * size_t(elementSize(accessor)), values)) {
        error = name + ": sparse data lies outside its buffer view";
        return false;
    }
    for (size_t s = 0; s < count; ++s) {
        const size_t e = size_t(readComponent(indices + s * index_size, index_type, false));
        if (e >= accessor.count) {
            error = name + ": sparse index " + std::to_string(e) + " out of range";
            return false;
        }
    }
    return true;
}

bool exists(const tinygltf::Model& model, int index, std::string& error) {
    if (index >= 0 && size_t(index) < model.accessors.size()) return true;
    error = "accessor " + std::to_string(index) + " does not exist";
    return false;
}

}  // namespace

bool viewBytes(const tinygltf::Model& model, int view_index, size_t offset, size_t size, const unsigned char*& p) {
    if (view_index < 0 || size_t(view_index) >= model.bufferViews.size()) return false;
    const tinygltf::BufferView& view = model.bufferViews[size_t(view_index)];
    if (view.buffer < 0 || size_t(view.buffer) >= model.buffers.size()) return false;
    const std::vector<unsigned char>& data = model.buffers[size_t(view.buffer)].data;
    if (offset + size > view.byteLength || view.byteOffset + view.byteLength > data.size()) return false;
    p = data.data() + view.byteOffset + offset;
    return true;
}

bool readAccessor(const tinygltf::Model& model, int index, std::vector<double>& out, int& components,
                  std::string& error, bool as_stored) {
    if (!exists(model, index, error)) return false;
    const tinygltf::Accessor& accessor = model.accessors[size_t(index)];
    components = componentCount(accessor.type);
    const bool normalized = accessor.normalized && !as_stored;
    out.assign(accessor.count * size_t(components), 0.0);
    const unsigned char* p = nullptr;
    size_t stride = 0;
    if (!denseBytes(model, index, p, stride, error)) return false;
    auto read = [&](const unsigned char* element, size_t e) {
        for (int c = 0; c < components; ++c)
            out[e * size_t(components) + size_t(c)] =
                readComponent(element + componentOffset(accessor.type, accessor.componentType, c),
                              accessor.componentType, normalized);
    };
    if (p)
        for (size_t e = 0; e < accessor.count; ++e) read(p + e * stride, e);
    const unsigned char* indices = nullptr;
    const unsigned char* values = nullptr;
    if (!sparseBytes(model, index, indices, values, error)) return false;
    if (indices) {
        const int index_type = accessor.sparse.indices.componentType;
        const size_t index_size = size_t(componentSize(index_type)), element = size_t(elementSize(accessor));
        for (size_t s = 0; s < size_t(accessor.sparse.count); ++s)
            read(values + s * element, size_t(readComponent(indices + s * index_size, index_type, false)));
    }
    return true;
}

bool readRawElements(const tinygltf::Model& model, int index, std::vector<unsigned char>& out, std::string& error) {
    if (!exists(model, index, error)) return false;
    const tinygltf::Accessor& accessor = model.accessors[size_t(index)];
    const size_t element = size_t(elementSize(accessor));
    out.assign(accessor.count * element, 0);
    const unsigned char* p = nullptr;
    size_t stride = 0;
    if (!denseBytes(model, index, p, stride, error)) return false;
    if (p)
        for (size_t e = 0; e < accessor.count; ++e) std::memcpy(&out[e * element], p + e * stride, element);
    const unsigned char* indices = nullptr;
    const unsigned char* values = nullptr;
    if (!sparseBytes(model, index, indices, values, error)) return false;
    if (indices) {
        const int index_type = accessor.sparse.indices.componentType;
        const size_t index_size = size_t(componentSize(index_type));
        for (size_t s = 0; s < size_t(accessor.sparse.count); ++s)
            std::memcpy(&out[size_t(readComponent(indices + s * index_size, index_type, false)) * element],
                        values + s * element, element);
    }
    return true;
}

}  // namespace hyperskin
