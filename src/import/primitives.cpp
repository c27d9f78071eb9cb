// hyperskin: glTF primitives decoded for evaluation: positions, morph targets, normals, triangles, joints and
// weights. API and license in hyperskin.h.
#include "import/import.h"

#include "gltf/accessors.h"
#include "gltf/names.h"

#include <cmath>

namespace hyperskin {

namespace {

using tinygltf::Accessor;
using tinygltf::Model;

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

// Appends JOINTS_set / WEIGHTS_set (validated, 4 per vertex) to out's joints and weights, vertex-major
// (4 * sets values per vertex), as the skinning loop reads them.
Status appendSkinSet(const Validator& val, const Model& m, const std::string& pname, int set, int ja, int wa,
                     size_t V, PrimitiveData& out) {
    std::vector<uint32_t> joints;
    std::vector<float> weights;
    decodeAccessor(m, ja, joints);
    decodeAccessor(m, wa, weights);
    size_t where = 0;
    if (!allFinite(weights, &where))
        return val.error(pname, "WEIGHTS_" + std::to_string(set) + " of vertex " + std::to_string(where / 4) +
                                    " is not finite");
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
    return {};
}

}  // namespace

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
    for (int set = 0;; ++set) {
        const int ja = attribute(prim.attributes, "JOINTS_" + std::to_string(set));
        const int wa = attribute(prim.attributes, "WEIGHTS_" + std::to_string(set));
        if (ja < 0 || wa < 0) break;
        Status st = appendSkinSet(val, m, pname, set, ja, wa, V, out);
        if (!st.ok) return st;
    }
    return {};
}

}  // namespace hyperskin
