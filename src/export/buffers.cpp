// hyperskin: new buffer data, the rebuild into buffer 0, bounds, stored bytes. API and license in hyperskin.h.
#include "export/export_internal.h"

#include "gltf/accessor_view.h"
#include "gltf/accessors.h"

#include <cmath>
#include <cstring>
#include <functional>
#include <tuple>

namespace hyperskin {
namespace {

// The accessors the model still references, and how: vertex attributes (of primitives, targets and
// EXT_mesh_gpu_instancing) need 4-byte aligned elements; indices get the element array target.
struct LiveAccessors {
    std::set<int> live, attributes, indices;
};

Status liveAccessors(const tinygltf::Model& model, LiveAccessors& out) {
    for (const tinygltf::Mesh& mesh : model.meshes)
        for (const tinygltf::Primitive& primitive : mesh.primitives) {
            for (const auto& attribute : primitive.attributes) out.attributes.insert(attribute.second);
            for (const auto& target : primitive.targets)
                for (const auto& attribute : target) out.attributes.insert(attribute.second);
            if (primitive.indices >= 0) out.indices.insert(primitive.indices);
        }
    for (const tinygltf::Node& node : model.nodes) {
        auto it = node.extensions.find("EXT_mesh_gpu_instancing");
        if (it != node.extensions.end() && it->second.Has("attributes"))
            for (const std::string& key : it->second.Get("attributes").Keys())
                out.attributes.insert(it->second.Get("attributes").Get(key).GetNumberAsInt());
    }
    out.live.insert(out.attributes.begin(), out.attributes.end());
    out.live.insert(out.indices.begin(), out.indices.end());
    for (const tinygltf::Skin& skin : model.skins)
        if (skin.inverseBindMatrices >= 0) out.live.insert(skin.inverseBindMatrices);
    for (const tinygltf::Animation& animation : model.animations)
        for (const tinygltf::AnimationSampler& sampler : animation.samplers) {
            out.live.insert(sampler.input);
            out.live.insert(sampler.output);
        }
    for (int a : out.live)
        if (a < 0 || size_t(a) >= model.accessors.size())
            return Status::error("accessor " + std::to_string(a) + " is referenced but does not exist");
    return Status{};
}

// The joint channels' keys share one view per kind (times, translations, rotations, scales) instead of a view
// each: with hundreds of bones the views' JSON (and with meshopt each view's codec header and tail) would
// outweigh the keys themselves. Sparse accessors' indices and values share one view per kind too (key
// corrections: one sparse target per key, two views each otherwise).
enum Use { kData, kSparseIndices, kSparseValues };
struct SharedView {
    std::vector<unsigned char> bytes;
    std::vector<std::pair<size_t, Use>> users;  // indices into the new accessors, and which of its views
    size_t append(const unsigned char* p, size_t elements, size_t element, size_t stride, size_t component) {
        bytes.resize((bytes.size() + component - 1) / component * component, 0);
        const size_t offset = bytes.size();
        for (size_t e = 0; e < elements; ++e) bytes.insert(bytes.end(), p + e * stride, p + e * stride + element);
        return offset;
    }
};
// (kind, component type, type) -> view; kind: channelKind, or -1 / -2 for sparse indices / values
using SharedViews = std::map<std::tuple<int, int, int>, SharedView>;

// The new accessors: each live accessor copied, its data in a view of its own in out (or in a shared view).
// accessor_map: old index -> new.
Status copyAccessors(const tinygltf::Model& model, const LiveAccessors& live, const AccessorRoles& roles,
                     tinygltf::Model& out, std::vector<tinygltf::Accessor>& accessors,
                     std::map<int, int>& accessor_map) {
    SharedViews shared_views;
    for (int a : live.live) {
        tinygltf::Accessor accessor = model.accessors[size_t(a)];
        const std::string what = "accessor " + std::to_string(a);
        const size_t element = size_t(elementSize(accessor));
        const size_t component = size_t(componentSize(accessor.componentType));
        if (accessor.bufferView >= 0) {
            const tinygltf::BufferView& view = model.bufferViews[size_t(accessor.bufferView)];
            const size_t stride = view.byteStride ? view.byteStride : element;
            const size_t extent = accessor.count ? (accessor.count - 1) * stride + element : 0;
            const unsigned char* p = nullptr;
            Status status = viewRange(model, accessor.bufferView, accessor.byteOffset, extent, p, what);
            if (!status.ok) return status;
            if (roles.animation.count(a) && !accessor.sparse.isSparse) {
                // channelKind 0 here: key times
                SharedView& shared = shared_views[{roles.channelKind(a), accessor.componentType, accessor.type}];
                accessor.byteOffset = shared.append(p, accessor.count, element, stride, component);
                shared.users.emplace_back(accessors.size(), kData);  // its view is appended after the loop
            } else {
                const bool attribute = live.attributes.count(a) > 0;
                const size_t new_stride = attribute ? (element + 3) / 4 * 4 : element;
                std::vector<unsigned char> bytes(accessor.count * new_stride, 0);
                for (size_t e = 0; e < accessor.count; ++e)
                    std::memcpy(&bytes[e * new_stride], p + e * stride, element);
                const int target = attribute ? kArrayBuffer : live.indices.count(a) ? kElementArrayBuffer : 0;
                accessor.bufferView =
                    appendView(out, 0, bytes.data(), bytes.size(), target, new_stride != element ? new_stride : 0);
                accessor.byteOffset = 0;
            }
        }
        if (accessor.sparse.isSparse) {
            const size_t count = size_t(accessor.sparse.count);
            const size_t index_size = size_t(componentSize(accessor.sparse.indices.componentType));
            const unsigned char* p = nullptr;
            Status status = viewRange(model, accessor.sparse.indices.bufferView,
                                      size_t(accessor.sparse.indices.byteOffset), count * index_size, p,
                                      what + " sparse indices");
            if (!status.ok) return status;
            SharedView& indices_view = shared_views[{-1, accessor.sparse.indices.componentType, TINYGLTF_TYPE_SCALAR}];
            accessor.sparse.indices.byteOffset = int(indices_view.append(p, count, index_size, index_size, index_size));
            indices_view.users.emplace_back(accessors.size(), kSparseIndices);
            status = viewRange(model, accessor.sparse.values.bufferView, size_t(accessor.sparse.values.byteOffset),
                               count * element, p, what + " sparse values");
            if (!status.ok) return status;
            SharedView& values_view = shared_views[{-2, accessor.componentType, accessor.type}];
            accessor.sparse.values.byteOffset = int(values_view.append(p, count, element, element, component));
            values_view.users.emplace_back(accessors.size(), kSparseValues);
        }
        accessor_map[a] = int(accessors.size());
        accessors.push_back(accessor);
    }
    for (const auto& entry : shared_views) {
        const int view = appendView(out, 0, entry.second.bytes.data(), entry.second.bytes.size(), 0);
        for (const auto& [user, use] : entry.second.users)
            (use == kData            ? accessors[user].bufferView
             : use == kSparseIndices ? accessors[user].sparse.indices.bufferView
                                     : accessors[user].sparse.values.bufferView) = view;
    }
    return Status{};
}

// Draco-compressed primitives name their data by buffer view: each block is copied to out once.
Status copyDracoViews(tinygltf::Model& model, tinygltf::Model& out, std::map<int, int>& view_map) {
    for (tinygltf::Mesh& mesh : model.meshes)
        for (tinygltf::Primitive& primitive : mesh.primitives) {
            auto it = primitive.extensions.find("KHR_draco_mesh_compression");
            if (it == primitive.extensions.end() || !it->second.IsObject() || !it->second.Has("bufferView")) continue;
            const int old_view = it->second.Get("bufferView").GetNumberAsInt();
            if (!view_map.count(old_view)) {
                const unsigned char* p = nullptr;
                const size_t size =
                    size_t(old_view) < model.bufferViews.size() ? model.bufferViews[size_t(old_view)].byteLength : 0;
                Status status = viewRange(model, old_view, 0, size, p, "KHR_draco_mesh_compression");
                if (!status.ok) return status;
                view_map[old_view] = appendView(out, 0, p, size, 0);
            }
            tinygltf::Value::Object object = it->second.Get<tinygltf::Value::Object>();
            object["bufferView"] = tinygltf::Value(view_map[old_view]);
            it->second = tinygltf::Value(std::move(object));
        }
    return Status{};
}

// Remaps an accessor index stored in an extension value; returns the rebuilt value.
tinygltf::Value remapIndexValue(const tinygltf::Value& value, const std::function<int(int)>& remap) {
    if (value.IsInt()) return tinygltf::Value(remap(value.Get<int>()));
    if (value.IsNumber()) return tinygltf::Value(remap(int(value.GetNumberAsInt())));
    return value;
}

// Every accessor reference of the model renumbered by accessor_map (old -> new).
void renumberReferences(tinygltf::Model& model, const std::map<int, int>& accessor_map) {
    auto remap = [&](int a) { return a < 0 ? a : accessor_map.at(a); };
    for (tinygltf::Mesh& mesh : model.meshes)
        for (tinygltf::Primitive& primitive : mesh.primitives) {
            for (auto& attribute : primitive.attributes) attribute.second = remap(attribute.second);
            for (auto& target : primitive.targets)
                for (auto& attribute : target) attribute.second = remap(attribute.second);
            primitive.indices = remap(primitive.indices);
        }
    for (tinygltf::Node& node : model.nodes) {
        auto it = node.extensions.find("EXT_mesh_gpu_instancing");
        if (it == node.extensions.end() || !it->second.Has("attributes")) continue;
        tinygltf::Value::Object object = it->second.Get<tinygltf::Value::Object>();
        tinygltf::Value::Object mapped;
        for (const std::string& key : it->second.Get("attributes").Keys())
            mapped[key] = remapIndexValue(it->second.Get("attributes").Get(key), remap);
        object["attributes"] = tinygltf::Value(std::move(mapped));
        it->second = tinygltf::Value(std::move(object));
    }
    for (tinygltf::Skin& skin : model.skins) skin.inverseBindMatrices = remap(skin.inverseBindMatrices);
    for (tinygltf::Animation& animation : model.animations)
        for (tinygltf::AnimationSampler& sampler : animation.samplers) {
            sampler.input = remap(sampler.input);
            sampler.output = remap(sampler.output);
        }
}

}  // namespace

Status viewRange(const tinygltf::Model& model, int view_index, size_t offset, size_t size, const unsigned char*& p,
                 const std::string& what) {
    if (view_index < 0 || size_t(view_index) >= model.bufferViews.size())
        return Status::error(what + ": buffer view " + std::to_string(view_index) + " does not exist");
    const tinygltf::BufferView& view = model.bufferViews[size_t(view_index)];
    if (view.buffer < 0 || size_t(view.buffer) >= model.buffers.size())
        return Status::error(what + ": buffer " + std::to_string(view.buffer) + " does not exist");
    const std::vector<unsigned char>& data = model.buffers[size_t(view.buffer)].data;
    if (offset + size > view.byteLength || view.byteOffset + view.byteLength > data.size())
        return Status::error(what + ": data lies outside buffer view " + std::to_string(view_index));
    p = data.data() + view.byteOffset + offset;
    return Status{};
}

int appendView(tinygltf::Model& model, int buffer, const unsigned char* bytes, size_t size, int target,
               size_t stride) {
    std::vector<unsigned char>& data = model.buffers[size_t(buffer)].data;
    while (data.size() % 4) data.push_back(0);
    tinygltf::BufferView view;
    view.buffer = buffer;
    view.byteOffset = data.size();
    view.byteLength = size;
    view.byteStride = stride;
    view.target = target;
    data.insert(data.end(), bytes, bytes + size);
    model.bufferViews.push_back(view);
    return int(model.bufferViews.size()) - 1;
}

void AccessorRoles::renumber(const std::map<int, int>& accessor_map) {
    auto renumberSet = [&](std::set<int>& set) {
        std::set<int> mapped;
        for (int a : set)
            if (accessor_map.count(a)) mapped.insert(accessor_map.at(a));
        set = mapped;
    };
    for (std::set<int>* set :
         {&skin, &animation, &inverse_binds, &geometry, &targets, &rotations, &scales, &translations, &draco,
          &kept})
        renumberSet(*set);
    std::map<int, double> steps;
    for (const auto& [a, step] : target_steps)
        if (accessor_map.count(a)) steps[accessor_map.at(a)] = step;
    target_steps = std::move(steps);
}

Status rebuildBuffers(tinygltf::Model& model, const ImageSources& images, AccessorRoles& roles,
                      std::vector<std::string>* warnings) {
    LiveAccessors live;
    Status status = liveAccessors(model, live);
    if (!status.ok) return status;
    tinygltf::Model out;  // only buffers and views are used
    out.buffers.emplace_back();
    std::map<int, int> accessor_map, view_map;  // old -> new
    std::vector<tinygltf::Accessor> accessors;
    status = copyAccessors(model, live, roles, out, accessors, accessor_map);
    if (!status.ok) return status;
    status = copyDracoViews(model, out, view_map);
    if (!status.ok) return status;
    status = placeImages(model, images, out, view_map, warnings);
    if (!status.ok) return status;
    renumberReferences(model, accessor_map);
    roles.renumber(accessor_map);

    model.accessors = std::move(accessors);
    model.bufferViews = std::move(out.bufferViews);
    model.buffers.clear();
    if (!out.buffers[0].data.empty()) {
        while (out.buffers[0].data.size() % 4) out.buffers[0].data.push_back(0);
        model.buffers.push_back(std::move(out.buffers[0]));
    }
    return Status{};
}

Status boundPositions(tinygltf::Model& model) {
    std::set<int> positions;
    for (const tinygltf::Mesh& mesh : model.meshes)
        for (const tinygltf::Primitive& primitive : mesh.primitives) {
            auto it = primitive.attributes.find("POSITION");
            if (it != primitive.attributes.end()) positions.insert(it->second);
            for (const auto& target : primitive.targets) {
                auto t = target.find("POSITION");
                if (t != target.end()) positions.insert(t->second);
            }
        }
    for (int index : positions) {
        if (index < 0 || size_t(index) >= model.accessors.size()) continue;
        tinygltf::Accessor& accessor = model.accessors[size_t(index)];
        const size_t components = size_t(componentCount(accessor.type));
        if (accessor.minValues.size() == components && accessor.maxValues.size() == components) continue;
        std::vector<double> values;
        int read_components = 0;
        std::string error;
        if (!readAccessor(model, index, values, read_components, error, true))
            return Status::error("POSITION " + error);
        accessor.minValues.assign(components, 0.0);
        accessor.maxValues.assign(components, 0.0);
        for (size_t e = 0; e < values.size(); ++e) {
            const size_t c = e % components;
            if (e < components || values[e] < accessor.minValues[c]) accessor.minValues[c] = values[e];
            if (e < components || values[e] > accessor.maxValues[c]) accessor.maxValues[c] = values[e];
        }
    }
    return Status{};
}

int64_t storedBytes(const tinygltf::Model& model, const std::set<int>& accessors, const std::set<int>& draco,
                    const MeshoptViews& meshopt) {
    int64_t bytes = 0;
    std::map<int, size_t> compressed_elements;  // compressed view -> elements of `accessors` in it
    for (int a : accessors) {
        if (a < 0 || size_t(a) >= model.accessors.size() || draco.count(a)) continue;
        const tinygltf::Accessor& accessor = model.accessors[size_t(a)];
        const size_t element = size_t(elementSize(accessor));
        if (accessor.sparse.isSparse) {  // its indices and values; in a compressed view, their share of it
            auto share = [&](int view, size_t size) {
                auto c = meshopt.views.find(view);
                if (c == meshopt.views.end() || c->second.count == 0) return int64_t(size);
                return int64_t(std::llround(double(c->second.byte_length) * double(size) /
                                            double(c->second.count * c->second.byte_stride)));
            };
            const size_t count = size_t(accessor.sparse.count);
            bytes += share(accessor.sparse.indices.bufferView,
                           count * size_t(componentSize(accessor.sparse.indices.componentType)));
            bytes += share(accessor.sparse.values.bufferView, count * element);
        }
        if (accessor.bufferView < 0) continue;
        auto it = meshopt.views.find(accessor.bufferView);
        if (it == meshopt.views.end()) {
            bytes += int64_t(accessor.count * element);
            continue;
        }
        // A compressed view shared by several accessors: each takes its share of the elements.
        compressed_elements[accessor.bufferView] += accessor.count;
    }
    for (const auto& [view, elements] : compressed_elements) {
        const MeshoptView& mv = meshopt.views.at(view);
        bytes += mv.count ? int64_t(std::llround(double(mv.byte_length) * double(elements) / double(mv.count))) : 0;
    }
    return bytes;
}

}  // namespace hyperskin
