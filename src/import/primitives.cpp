// hyperskin: glTF primitives decoded for evaluation: positions, morph targets, normals, triangles, joints and
// weights. API and license in hyperskin.h.
#include "import/import.h"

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

// Whether the WEIGHTS_0 sum of one vertex is 1 to float rounding, as the Khronos validator checks it
// (InfluencesChecker, lib/src/data_access/validate_accessors.dart: a float32 running sum of the nonzero weights,
// 2e-7 per weight); of their magnitudes, as three.js divides by that sum.
bool sumIsOne(const float* w, size_t count = 4) {
    float sum = 0;
    double tolerance = 0;
    for (size_t c = 0; c < count; ++c)
        if (w[c] != 0) {
            sum = float(double(sum) + std::abs(double(w[c])));
            tolerance += 2e-7;
        }
    return std::abs(double(sum) - 1) <= tolerance;
}

// One vertex's JOINTS_0 weights as SkinnedMesh.normalizeSkinWeights leaves them: x (the weights as three.js reads
// them) times 1 / (|x| + |y| + |z| + |w|), or (1, 0, 0, 0) where that is infinite (no weight); then stored back
// in the attribute's type (float32, or rounded to n / scale for normalized integers, scale 0: float).
void normalizeAsThree(double x[4], double scale, float* out) {
    const double f = 1.0 / (std::abs(x[0]) + std::abs(x[1]) + std::abs(x[2]) + std::abs(x[3]));
    for (int c = 0; c < 4; ++c) x[c] = std::isinf(f) ? (c == 0 ? 1.0 : 0.0) : x[c] * f;
    for (int c = 0; c < 4; ++c) out[c] = scale > 0 ? float(std::round(x[c] * scale) / scale) : float(x[c]);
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


void readSkinWeightsAsThree(const Model& m, const tinygltf::Primitive& prim, PrimitiveData& d,
                            SkinWeightNotes& notes) {
    if (d.sets == 0) return;
    const size_t V = size_t(d.base.cols()), per_vertex = size_t(4 * d.sets);
    // Valid weights (every vertex's sum over all sets is 1) are what the glTF specification plays, and Blender and
    // most engines with it: kept as stored, every set (three.js reads only the first). Otherwise the file is
    // invalid, and it is read as three.js shows it: the first set, normalised.
    bool valid = true;
    for (size_t i = 0; i < V && valid; ++i) valid = sumIsOne(&d.weights[i * per_vertex], per_vertex);
    if (valid) return;
    bool normalize = false;
    for (size_t i = 0; i < V; ++i) {
        const float* w = &d.weights[i * per_vertex];
        double sum = 0, beyond = 0;
        for (int c = 0; c < 4; ++c) sum += std::abs(double(w[c]));
        for (size_t c = 4; c < per_vertex; ++c) beyond += std::abs(double(w[c]));
        notes.smallest = std::min(notes.smallest, sum);
        notes.largest = std::max(notes.largest, sum);
        if (!sumIsOne(w)) ++notes.off, normalize = true;
        if (sum == 0) ++notes.unweighted;
        if (std::any_of(w, w + per_vertex, [](float x) { return x > 1; })) ++notes.above_one;
        if (beyond > 0) {
            ++notes.second_set, normalize = true;
            notes.second_share = std::max(notes.second_share, beyond / (sum + beyond));
        }
    }
    notes.vertices += int64_t(V);
    // three.js reads WEIGHTS_0 as stored: normalized integers as n / scale, in double.
    const tinygltf::Accessor& a = m.accessors[size_t(attribute(prim.attributes, "WEIGHTS_0"))];
    const double scale = a.componentType == kUByte ? 255.0 : a.componentType == kUShort ? 65535.0 : 0.0;
    std::vector<uint32_t> stored;
    if (normalize && scale > 0) decodeAccessor(m, attribute(prim.attributes, "WEIGHTS_0"), stored, true);
    std::vector<uint32_t> joints(4 * V);
    std::vector<float> weights(4 * V);
    for (size_t i = 0; i < V; ++i) {
        std::copy_n(&d.joints[i * per_vertex], 4, &joints[4 * i]);
        std::copy_n(&d.weights[i * per_vertex], 4, &weights[4 * i]);
        if (!normalize) continue;
        double x[4];
        for (int c = 0; c < 4; ++c)
            x[c] = scale > 0 ? double(stored[4 * i + size_t(c)]) / scale : double(weights[4 * i + size_t(c)]);
        normalizeAsThree(x, scale, &weights[4 * i]);
    }
    d.joints = std::move(joints);
    d.weights = std::move(weights);
    d.sets = 1;
}

std::string skinWeightWarning(const std::string& mesh, const SkinWeightNotes& notes) {
    if (notes.off == 0 && notes.second_set == 0) return "";
    auto number = [](double v) {
        char text[32];
        std::snprintf(text, sizeof text, "%.7g", v);
        return std::string(text);
    };
    const std::string sums = "sums " + number(notes.smallest) + " to " + number(notes.largest);
    const std::string of = " of " + std::to_string(notes.vertices) + " vertices";
    std::string text = mesh + ": ";
    if (notes.second_set > 0)
        text += "JOINTS_1/WEIGHTS_1 carry weight on " + std::to_string(notes.second_set) + of + " (up to " +
                number(100 * notes.second_share) +
                "% of a vertex's weight); three.js reads only JOINTS_0/WEIGHTS_0 and normalises those per vertex (" +
                sums + "), Blender uses every set: hyperskin follows three.js";
    else
        text += "skin weights of " + std::to_string(notes.off) + of + " do not sum to 1 (" + sums +
                "); they are normalised per vertex, as three.js and Blender do";
    auto vertices = [](int64_t n) { return std::to_string(n) + (n == 1 ? " vertex has" : " vertices have"); };
    if (notes.unweighted > 0)
        text += "; " + vertices(notes.unweighted) +
                " no weight in WEIGHTS_0, which three.js binds wholly to its JOINTS_0.x joint and Blender leaves "
                "unskinned: hyperskin follows three.js";
    if (notes.above_one > 0)
        text += "; " + vertices(notes.above_one) +
                " a weight above 1, which Blender clamps to 1 before it normalises (its vertex groups hold at most "
                "1): hyperskin follows three.js";
    return text;
}

}  // namespace hyperskin
