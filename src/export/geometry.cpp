// hyperskin: rest geometry of a solved primitive, storedRest, residualTargetGrid. API and license in hyperskin.h.
#include "export/export_internal.h"

#include "gltf/accessor_view.h"
#include "gltf/accessors.h"
#include "gltf/codecs.h"

#include "util/util.h"

#include <Eigen/Dense>
#include <Eigen/SVD>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

namespace hyperskin {
namespace {

using Eigen::Vector3d;

// An indexed triangle list's indices (empty: not one, or an index out of range, left for the importer to reject).
Status readTriangles(const tinygltf::Model& model, const tinygltf::Primitive& primitive, const std::string& what,
                     std::vector<uint32_t>& indices) {
    indices.clear();
    if (primitive.indices < 0 || (primitive.mode != TINYGLTF_MODE_TRIANGLES && primitive.mode != -1)) return Status{};
    std::vector<double> values;
    int components = 0;
    std::string error;
    if (!readAccessor(model, primitive.indices, values, components, error))
        return Status::error(what + ": indices " + error);
    if (values.size() % 3 != 0) return Status{};
    const size_t V = model.accessors[size_t(primitive.attributes.at("POSITION"))].count;
    indices.resize(values.size());
    for (size_t e = 0; e < values.size(); ++e) {
        if (!(values[e] >= 0 && values[e] < double(V))) {  // left for the importer to reject
            indices.clear();
            return Status{};
        }
        indices[e] = uint32_t(values[e]);
    }
    return Status{};
}

// The primitive's indices replaced by new ones (unsigned int where the old ones were or V > 65535).
void writeTriangles(tinygltf::Model& model, int buffer, tinygltf::Primitive& primitive,
                    const std::vector<uint32_t>& indices) {
    const size_t V = model.accessors[size_t(primitive.attributes.at("POSITION"))].count;
    if (model.accessors[size_t(primitive.indices)].componentType == kUInt || V > 65535) {
        primitive.indices = appendAccessor(model, buffer, indices, kUInt, TINYGLTF_TYPE_SCALAR, false,
                                           kElementArrayBuffer, true);
    } else {
        const std::vector<uint16_t> narrow(indices.begin(), indices.end());
        primitive.indices = appendAccessor(model, buffer, narrow, kUShort, TINYGLTF_TYPE_SCALAR, false,
                                           kElementArrayBuffer, true);
    }
}

// The rest positions in the primitive's own space as the POSITION accessor holds them (floats), which
// quantizeGeometry's grid spans; not finite for a singular bind.
Eigen::Matrix3Xd primitivePositions(const AnimatedMesh& mesh) {
    const Eigen::Matrix4d to_position = mesh.bind.inverse();
    Eigen::Matrix3Xd local(3, mesh.rest.cols());
    for (Eigen::Index i = 0; i < mesh.rest.cols(); ++i)
        local.col(i) = (to_position * mesh.rest.col(i).cast<double>().homogeneous()).hnormalized();
    return local.cast<float>().cast<double>();
}

}  // namespace

void replaceNormals(tinygltf::Model& model, int buffer, const Skinning& skinning, int V,
                    tinygltf::Primitive& primitive) {
    auto normal = primitive.attributes.find("NORMAL");
    if (skinning.normals.cols() != V || normal == primitive.attributes.end() ||
        model.accessors[size_t(normal->second)].count != size_t(V))
        return;
    std::vector<float> values(size_t(3) * size_t(V));
    Eigen::Map<Eigen::Matrix3Xf>(values.data(), 3, V) = skinning.normals;
    normal->second = appendAccessor(model, buffer, values, kFloat, TINYGLTF_TYPE_VEC3, false, kArrayBuffer, false);
}

Status quantizeGeometry(tinygltf::Model& model, int buffer, tinygltf::Primitive& primitive, const std::string& what,
                        int position_bits, Eigen::Matrix4d& dequantize) {
    std::string error;
    std::vector<double> values;
    int components = 0;
    {
        const int index = primitive.attributes.at("POSITION");
        if (!readAccessor(model, index, values, components, error)) return Status::error(what + ": POSITION " + error);
        if (components != 3) return Status::error(what + ": POSITION is not VEC3");
        Vector3d lo = Vector3d::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
        for (size_t e = 0; e + 2 < values.size(); e += 3) {
            const Vector3d p(values[e], values[e + 1], values[e + 2]);
            if (!p.allFinite()) return Status::error(what + ": POSITION " + std::to_string(e / 3) + " is not finite");
            lo = lo.cwiseMin(p);
            hi = hi.cwiseMax(p);
        }
        if (values.empty()) lo = hi = Vector3d::Zero();
        const PositionGrid grid(lo, hi, position_bits);
        const double step = grid.step;
        std::vector<uint16_t> q(values.size());
        for (size_t e = 0; e < values.size(); ++e) q[e] = grid.index(values[e], int(e % 3));
        if (position_bits <= 8) {  // unsigned bytes: half the size (4 instead of 8 with padding)
            const std::vector<uint8_t> narrow(q.begin(), q.end());
            primitive.attributes["POSITION"] =
                appendAccessor(model, buffer, narrow, kUByte, TINYGLTF_TYPE_VEC3, false, kArrayBuffer, true);
        } else {
            primitive.attributes["POSITION"] =
                appendAccessor(model, buffer, q, kUShort, TINYGLTF_TYPE_VEC3, false, kArrayBuffer, true);
        }
        Eigen::Affine3d d = Eigen::Affine3d::Identity();
        d.translate(lo);
        d.scale(step);
        dequantize = d.matrix();
    }
    // Unit vectors as normalized bytes (1/254 steps, below what shading shows).
    for (const char* name : {"NORMAL", "TANGENT"}) {
        auto it = primitive.attributes.find(name);
        if (it == primitive.attributes.end() || model.accessors[size_t(it->second)].componentType != kFloat) continue;
        const int type = model.accessors[size_t(it->second)].type;
        if (!readAccessor(model, it->second, values, components, error))
            return Status::error(what + ": " + name + " " + error);
        std::vector<int8_t> q(values.size());
        for (size_t e = 0; e < values.size(); ++e)
            q[e] = int8_t(std::clamp(std::round((std::isfinite(values[e]) ? values[e] : 0.0) * 127.0), -127.0, 127.0));
        it->second = appendAccessor(model, buffer, q, kByte, type, true, kArrayBuffer, false);
    }
    // Texture coordinates in [0, 1] as normalized unsigned shorts; others stay float (no offset/scale
    // without KHR_texture_transform).
    for (auto& attribute : primitive.attributes) {
        if (attribute.first.rfind("TEXCOORD_", 0) != 0 ||
            model.accessors[size_t(attribute.second)].componentType != kFloat)
            continue;
        if (!readAccessor(model, attribute.second, values, components, error))
            return Status::error(what + ": " + attribute.first + " " + error);
        if (!std::all_of(values.begin(), values.end(), [](double v) { return v >= 0.0 && v <= 1.0; })) continue;
        std::vector<uint16_t> q(values.size());
        for (size_t e = 0; e < values.size(); ++e) q[e] = uint16_t(std::round(values[e] * 65535.0));
        attribute.second = appendAccessor(model, buffer, q, kUShort, TINYGLTF_TYPE_VEC2, true, kArrayBuffer, false);
    }
    return Status{};
}

Status optimizeTriangles(tinygltf::Model& model, int buffer, tinygltf::Primitive& primitive, const std::string& what,
                         bool strip) {
    std::vector<uint32_t> indices;
    Status status = readTriangles(model, primitive, what, indices);
    if (!status.ok || indices.empty()) return status;
    meshoptOptimizeTriangles(indices, model.accessors[size_t(primitive.attributes.at("POSITION"))].count, strip);
    writeTriangles(model, buffer, primitive, indices);
    return Status{};
}

// Vertices in the order the (already optimised) triangles first use them, every attribute and the indices
// permuted alike, as gltfpack does: the TRIANGLES codec and the attribute deltas then compress best (the indices
// become small deltas, and neighbouring vertices are stored next to each other).
Status reorderVertices(tinygltf::Model& model, int buffer, tinygltf::Primitive& primitive, const std::string& what,
                       std::set<int>& skin_accessors, std::vector<uint32_t>& order) {
    order.clear();
    std::vector<uint32_t> indices;
    Status status = readTriangles(model, primitive, what, indices);
    if (!status.ok || indices.empty()) return status;
    const size_t V = model.accessors[size_t(primitive.attributes.at("POSITION"))].count;
    std::string error;
    order = meshoptVertexFetchOrder(indices, V);
    std::vector<uint32_t> new_index(V);
    for (size_t n = 0; n < V; ++n) new_index[order[n]] = uint32_t(n);
    for (uint32_t& index : indices) index = new_index[index];
    for (auto& attribute : primitive.attributes) {
        std::vector<unsigned char> raw;
        if (!readRawElements(model, attribute.second, raw, error))
            return Status::error(what + ": " + attribute.first + " " + error);
        tinygltf::Accessor accessor = model.accessors[size_t(attribute.second)];
        if (accessor.count != V)
            return Status::error(what + ": " + attribute.first + " does not have " + std::to_string(V) + " elements");
        const size_t element = elementSize(accessor);
        std::vector<unsigned char> permuted(raw.size());
        for (size_t n = 0; n < V; ++n) std::memcpy(&permuted[n * element], &raw[order[n] * element], element);
        accessor.bufferView = appendView(model, buffer, permuted.data(), permuted.size(), kArrayBuffer);
        accessor.byteOffset = 0;
        accessor.sparse = tinygltf::Accessor().sparse;  // substituted into the dense copy
        model.accessors.push_back(accessor);
        const int copy = int(model.accessors.size()) - 1;
        if (skin_accessors.erase(attribute.second)) skin_accessors.insert(copy);
        attribute.second = copy;
    }
    writeTriangles(model, buffer, primitive, indices);
    return Status{};
}

Status bakeStaticMorphs(tinygltf::Model& model, int buffer, tinygltf::Primitive& primitive,
                        const std::vector<double>& default_weights, const std::string& what) {
    bool any = false;
    for (size_t t = 0; t < primitive.targets.size() && t < default_weights.size(); ++t) any |= default_weights[t] != 0;
    if (!any) return Status{};
    for (const char* name : {"POSITION", "NORMAL", "TANGENT"}) {
        auto base_it = primitive.attributes.find(name);
        if (base_it == primitive.attributes.end()) continue;
        std::vector<double> base;
        int components = 0;
        std::string error;
        if (!readAccessor(model, base_it->second, base, components, error)) return Status::error(what + ": " + error);
        bool changed = false;
        for (size_t t = 0; t < primitive.targets.size() && t < default_weights.size(); ++t) {
            auto target_it = primitive.targets[t].find(name);
            if (default_weights[t] == 0 || target_it == primitive.targets[t].end()) continue;
            std::vector<double> delta;
            int delta_components = 0;
            if (!readAccessor(model, target_it->second, delta, delta_components, error))
                return Status::error(what + ": " + error);
            const size_t count = base.size() / size_t(components);
            if (delta.size() / size_t(delta_components) != count)
                return Status::error(what + ": morph target " + std::to_string(t) + " " + name + " count differs");
            for (size_t e = 0; e < count; ++e)
                for (int c = 0; c < std::min(3, delta_components); ++c)
                    base[e * size_t(components) + size_t(c)] +=
                        default_weights[t] * delta[e * size_t(delta_components) + size_t(c)];
            changed = true;
        }
        if (!changed) continue;
        if (std::string(name) != "POSITION") {
            const size_t count = base.size() / size_t(components);
            for (size_t e = 0; e < count; ++e) {
                Eigen::Map<Eigen::Vector3d> v(&base[e * size_t(components)]);
                if (v.norm() > 0) v.normalize();
            }
        }
        std::vector<float> values(base.begin(), base.end());
        base_it->second = appendAccessor(model, buffer, values, kFloat,
                                         components == 4 ? TINYGLTF_TYPE_VEC4 : TINYGLTF_TYPE_VEC3, false,
                                         kArrayBuffer, std::string(name) == "POSITION");
    }
    return Status{};
}

TargetGrid residualTargetGrid(const AnimatedMesh& mesh, const ExportSettings& settings) {
    TargetGrid grid;
    grid.to_world = mesh.bind.topLeftCorner<3, 3>();
    const int bits = std::clamp(settings.position_bits, 8, 16);
    const bool quantized = quantizesPositions(mesh, settings);
    if (quantized && mesh.rest.cols() > 0) {  // quantizeGeometry's dequantization: a scale by its step
        const Eigen::Matrix3Xd local = primitivePositions(mesh);
        if (local.allFinite())
            grid.to_world *= PositionGrid(local.rowwise().minCoeff(), local.rowwise().maxCoeff(), bits).step;
    }
    const double diagonal = boundingDiagonal(mesh.rest);
    if (quantized) {
        grid.step = 1.0;
        grid.small_types = true;
    } else if (settings.compression == Compression::meshopt && diagonal > 0 && std::isfinite(diagonal)) {
        // As meshoptFixedPointFilter stores it: the power of two at most the world step in the primitive's units.
        const double world_step = std::ldexp(1.0, int(std::floor(std::log2(diagonal))) - bits);
        const double largest_scale = Eigen::JacobiSVD<Eigen::Matrix3d>(grid.to_world).singularValues()(0);
        if (largest_scale > 0 && std::isfinite(largest_scale))
            grid.step = std::ldexp(1.0, int(std::floor(std::log2(world_step / largest_scale))));
    }
    return grid;
}

Eigen::Matrix3Xf storedRest(const AnimatedMesh& mesh, const ExportSettings& settings) {
    const bool quantized = quantizesPositions(mesh, settings);
    if ((!quantized && settings.compression != Compression::draco) || mesh.rest.cols() == 0) return mesh.rest;
    Eigen::Matrix3Xd local = primitivePositions(mesh);
    // A singular bind (a scale of 0) has no positions to store: NaN throughout, which callers refuse.
    if (!local.allFinite())
        return Eigen::Matrix3Xf::Constant(3, mesh.rest.cols(), std::numeric_limits<float>::quiet_NaN());
    const int bits = std::clamp(settings.position_bits, 8, 16);
    if (!quantized) {
        // Draco quantizes the float positions itself, in float arithmetic (draco::Quantizer and Dequantizer):
        // q = floor((v - min) * steps / range + 0.5), v' = min + q * (range / steps).
        const Eigen::Vector3f lo = local.rowwise().minCoeff().cast<float>();
        float range = (local.rowwise().maxCoeff().cast<float>() - lo).maxCoeff();
        if (!(range > 0)) range = 1;
        const float steps = float((1 << bits) - 1), inverse_delta = steps / range, delta = range / steps;
        for (Eigen::Index i = 0; i < local.cols(); ++i)
            for (int r = 0; r < 3; ++r) {
                const float q = std::floor((float(local(r, i)) - lo(r)) * inverse_delta + 0.5f);
                local(r, i) = double(q * delta + lo(r));
            }
    } else {
        const PositionGrid grid(local.rowwise().minCoeff(), local.rowwise().maxCoeff(), bits);
        for (Eigen::Index i = 0; i < local.cols(); ++i)
            for (int r = 0; r < 3; ++r) local(r, i) = grid.value(grid.index(local(r, i), r), r);
    }
    Eigen::Matrix3Xf out(3, mesh.rest.cols());
    for (Eigen::Index i = 0; i < mesh.rest.cols(); ++i)
        out.col(i) = (mesh.bind * local.col(i).homogeneous()).hnormalized().cast<float>();
    return out;
}

}  // namespace hyperskin
