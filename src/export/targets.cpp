// hyperskin: residual and key-correction morph targets and their weights. API and license in hyperskin.h.
#include "export/export_internal.h"

#include "gltf/names.h"

#include "util/util.h"

#include <algorithm>
#include <cmath>
#include <type_traits>

namespace hyperskin {
namespace {

using Eigen::Vector3d;

// EXT_meshopt_compression's fixed-point step for float NORMAL deltas: about 0.014 degrees of a unit normal.
constexpr double kNormalStep = 1.0 / 4096;

// Whole numbers (floats within rounding of them) as a non-normalized integer VEC3 vertex accessor of type T.
template <typename T>
int appendWholeVec3(tinygltf::Model& model, int buffer, const std::vector<float>& values, int component_type) {
    std::vector<T> units(values.size());
    for (size_t e = 0; e < values.size(); ++e) units[e] = T(std::lround(values[e]));
    return appendAccessor(model, buffer, units, component_type, TINYGLTF_TYPE_VEC3, false, kArrayBuffer, true);
}

// Whether a sparse accessor over `count` elements stores its indices as UNSIGNED_SHORT (else UNSIGNED_INT).
bool narrowSparseIndices(size_t count, bool wide_indices) { return count <= 65536 && !wide_indices; }

// The same VEC3 data as a sparse accessor over zeros (no bufferView): only the elements that are not zero, with their
// indices (UNSIGNED_SHORT up to 65536 elements unless wide_indices, else UNSIGNED_INT). T converts each value (whole
// units are rounded).
template <typename T>
int appendSparseVec3(tinygltf::Model& model, int buffer, const std::vector<float>& values, int component_type,
                     bool wide_indices) {
    auto stored = [](float v) { return std::is_floating_point<T>::value ? T(v) : T(std::lround(v)); };
    const size_t count = values.size() / 3;
    std::vector<T> all(values.size());
    std::transform(values.begin(), values.end(), all.begin(), stored);
    std::vector<uint32_t> indices;
    std::vector<T> nonzero;
    for (size_t n = 0; n < count; ++n) {
        const T x = all[3 * n], y = all[3 * n + 1], z = all[3 * n + 2];
        if (x == T(0) && y == T(0) && z == T(0)) continue;
        indices.push_back(uint32_t(n));
        nonzero.insert(nonzero.end(), {x, y, z});
    }
    tinygltf::Accessor accessor;
    accessor.bufferView = -1;  // zeros, with the sparse elements substituted
    accessor.componentType = component_type;
    accessor.type = TINYGLTF_TYPE_VEC3;
    accessor.count = count;
    setMinMax(accessor, all, 3);
    if (!indices.empty()) {
        accessor.sparse.isSparse = true;
        accessor.sparse.count = int(indices.size());
        if (narrowSparseIndices(count, wide_indices)) {
            const std::vector<uint16_t> narrow(indices.begin(), indices.end());
            accessor.sparse.indices.bufferView = appendView(
                model, buffer, reinterpret_cast<const unsigned char*>(narrow.data()), narrow.size() * 2, 0);
            accessor.sparse.indices.componentType = kUShort;
        } else {
            accessor.sparse.indices.bufferView = appendView(
                model, buffer, reinterpret_cast<const unsigned char*>(indices.data()), indices.size() * 4, 0);
            accessor.sparse.indices.componentType = kUInt;
        }
        accessor.sparse.indices.byteOffset = 0;
        accessor.sparse.values.bufferView = appendView(
            model, buffer, reinterpret_cast<const unsigned char*>(nonzero.data()), nonzero.size() * sizeof(T), 0);
        accessor.sparse.values.byteOffset = 0;
    }
    model.accessors.push_back(accessor);
    return int(model.accessors.size()) - 1;
}

// Whether instance m has residual morph targets that fit it.
bool hasResidualTargets(const AnimatedMesh& mesh, const Skinning& skinning) {
    return hasTargets(skinning, mesh.times.size(), mesh.rest.cols());
}

// Whether instance m has normal targets (Skinning::normal_targets) that fit it.
bool hasNormalTargets(const AnimatedMesh& mesh, const Skinning& skinning) {
    const Eigen::Index S = skinning.normal_target_weights.cols();
    return S > 0 && skinning.normal_target_weights.rows() == mesh.times.size() &&
           skinning.normal_targets.rows() == 3 * S && skinning.normal_targets.cols() == mesh.rest.cols() &&
           skinning.normals.cols() == mesh.rest.cols();
}

// Instance m's morph targets: its residual targets (R), then its normal targets (S).
struct TargetCounts {
    int residual = 0, normal = 0;
    int total() const { return residual + normal; }
};
TargetCounts targetCounts(const AnimatedMesh& mesh, const Skinning& skinning) {
    TargetCounts counts;
    if (hasResidualTargets(mesh, skinning)) counts.residual = int(skinning.target_weights.cols());
    if (hasNormalTargets(mesh, skinning)) counts.normal = int(skinning.normal_target_weights.cols());
    return counts;
}

// The weight at frame k of an instance's target r (its residual targets, then its normal targets).
double targetWeight(const Skinning& skinning, const TargetCounts& counts, int r, Eigen::Index k) {
    return r < counts.residual ? skinning.target_weights(k, r) : skinning.normal_target_weights(k, r - counts.residual);
}

// Where a node's targets go: instance ordered[o]'s take slots offset[o] .. offset[o] + R_o of every primitive;
// owner[p] = the o whose instance primitive p is (-1: none with targets); every instance with targets shares
// `timeline`'s key times.
struct TargetLayout {
    std::vector<int> offset, owner;
    int total = 0;
    const AnimatedMesh* timeline = nullptr;
};

Status targetLayout(const ExportInput& input, const std::vector<InstanceSlot>& slots, const NodeInstances& node,
                    const tinygltf::Mesh& mesh, TargetLayout& layout) {
    layout.offset.assign(node.ordered.size(), 0);
    layout.owner.assign(mesh.primitives.size(), -1);
    for (size_t o = 0; o < node.ordered.size(); ++o) {
        const AnimatedMesh& am = input.scene.meshes[node.ordered[o]];
        const Skinning& skinning = input.skinnings[node.ordered[o]];
        layout.offset[o] = layout.total;
        const TargetCounts counts = targetCounts(am, skinning);
        if (counts.total() == 0) continue;
        if (input.settings.compression == Compression::draco)
            return Status::error(am.label + ": residual morph targets cannot be written with Draco (it stores the "
                                            "vertices in its own order, which the targets would have to follow)");
        const AnimatedMesh* timeline = layout.timeline;
        if (timeline && (timeline->times.size() != am.times.size() || timeline->times != am.times ||
                         timeline->clips.size() != am.clips.size()))
            return Status::error(am.label + ": its key times differ from " + timeline->label +
                                 "'s; residual morph targets are animated per node, at one set of key times");
        layout.timeline = timeline ? timeline : &am;
        layout.owner[size_t(slots[node.ordered[o]].primitive)] = int(o);
        layout.total += counts.total();
    }
    return Status{};
}

}  // namespace

// A morph target's VEC3 accessor of `values` in the units of `component` (BYTE, SHORT: whole numbers; FLOAT).
// Mostly zeros (the key corrections, normal targets): a sparse accessor, where its indices and values take less than
// the dense data would (with meshopt, a quarter of it: the codec packs runs of zeros into a few bits; the sparse
// indices are then UNSIGNED_INT, whose byte columns the codec's deltas suit).
int appendTargetAccessor(tinygltf::Model& model, int buffer, const std::vector<float>& values, int component,
                         bool meshopt) {
    const size_t count = values.size() / 3;
    const size_t element = component == kByte ? 3 : component == kShort ? 6 : 12;
    size_t nonzero = 0;
    for (size_t n = 0; n < count; ++n)
        nonzero += values[3 * n] != 0 || values[3 * n + 1] != 0 || values[3 * n + 2] != 0;
    const size_t dense_bytes = count * ((element + 3) / 4 * 4);
    const size_t sparse_bytes = nonzero * (element + (narrowSparseIndices(count, meshopt) ? 2 : 4));
    const bool sparse = sparse_bytes * (meshopt ? 4 : 1) < dense_bytes;
    if (sparse)
        return component == kByte    ? appendSparseVec3<int8_t>(model, buffer, values, kByte, meshopt)
               : component == kShort ? appendSparseVec3<int16_t>(model, buffer, values, kShort, meshopt)
                                     : appendSparseVec3<float>(model, buffer, values, kFloat, meshopt);
    return component == kByte ? appendWholeVec3<int8_t>(model, buffer, values, kByte)
           : component == kShort
               ? appendWholeVec3<int16_t>(model, buffer, values, kShort)
               : appendAccessor(model, buffer, values, kFloat, TINYGLTF_TYPE_VEC3, false, kArrayBuffer, true);
}

// One morph target's POSITION accessor (values: count x 3, the primitive's units). With quantize_mesh the targets
// are whole position units (residualTargetGrid): BYTE or SHORT where they fit (KHR_mesh_quantization), else floats
// (a collapse can need rest displacements of several times the mesh's size).
int appendTarget(tinygltf::Model& model, int buffer, const std::vector<float>& values, bool quantize_mesh,
                 bool meshopt) {
    float largest = 0;
    bool whole = quantize_mesh;
    for (float v : values) {
        largest = std::max(largest, std::abs(v));
        whole = whole && std::abs(v - std::round(v)) < 1e-2f;
    }
    const int component = whole && largest <= 127.0f ? kByte : whole && largest <= 32767.0f ? kShort : kFloat;
    return appendTargetAccessor(model, buffer, values, component, meshopt);
}

namespace {

// Slot `slot` of primitive p's targets, count x 3 values in its stored units: its owner's target turned into them
// (the stored POSITION's space, vertices in their stored order), zeros where the slot is another instance's.
std::vector<float> targetValues(const ExportInput& input, const std::vector<std::vector<uint32_t>>& vertex_order,
                                const NodeInstances& node, const TargetLayout& layout, size_t p, int slot,
                                size_t count) {
    std::vector<float> values(3 * count, 0.0f);
    const int owner = layout.owner[p];
    if (owner < 0) return values;
    const size_t o = size_t(owner), m = node.ordered[o];
    const int r = slot - layout.offset[o];
    if (r < 0 || r >= targetCounts(input.scene.meshes[m], input.skinnings[m]).residual) return values;
    const Eigen::Matrix3d to_stored = (input.scene.meshes[m].bind * node.dequantize[o]).topLeftCorner<3, 3>().inverse();
    const std::vector<uint32_t>& order = vertex_order[m];
    for (size_t n = 0; n < count; ++n) {
        const Eigen::Index i = order.empty() ? Eigen::Index(n) : Eigen::Index(order[n]);
        const Vector3d t = to_stored * input.skinnings[m].targets.block<3, 1>(3 * r, i).cast<double>();
        for (int a = 0; a < 3; ++a) values[3 * n + size_t(a)] = float(t(a));
    }
    return values;
}

// Slot `slot` of primitive p's targets as a NORMAL delta, count x 3 values in the primitive's own space (vertices in
// their stored order): its owner's normal target; empty where the slot is none.
std::vector<float> normalValues(const ExportInput& input, const std::vector<std::vector<uint32_t>>& vertex_order,
                                const NodeInstances& node, const TargetLayout& layout, size_t p, int slot,
                                size_t count) {
    const int owner = layout.owner[p];
    if (owner < 0) return {};
    const size_t o = size_t(owner), m = node.ordered[o];
    const Skinning& skinning = input.skinnings[m];
    const TargetCounts counts = targetCounts(input.scene.meshes[m], skinning);
    const int s = slot - layout.offset[o] - counts.residual;
    if (s < 0 || s >= counts.normal || size_t(skinning.normal_targets.cols()) != count) return {};
    std::vector<float> values(3 * count);
    const std::vector<uint32_t>& order = vertex_order[m];
    for (size_t n = 0; n < count; ++n) {
        const Eigen::Index i = order.empty() ? Eigen::Index(n) : Eigen::Index(order[n]);
        for (int a = 0; a < 3; ++a) values[3 * n + size_t(a)] = skinning.normal_targets(3 * s + a, i);
    }
    return values;
}

}  // namespace

// A NORMAL delta accessor: with quantize_mesh, where every value is within [-1, 1], normalized BYTE where every value
// is a whole number of its steps (fitNormals rounds them to BYTE's or SHORT's), else normalized SHORT
// (KHR_mesh_quantization); floats otherwise; sparse where mostly zero, as appendTarget. No min and max (only POSITION
// needs them).
int appendNormalTarget(tinygltf::Model& model, int buffer, const std::vector<float>& values, bool quantize_mesh,
                       bool meshopt) {
    auto steps = [&](float units) {
        return std::all_of(values.begin(), values.end(), [units](float v) {
            return std::abs(v) <= 1.0f && std::abs(v * units - std::round(v * units)) < 1e-3f;
        });
    };
    const bool unit =
        quantize_mesh && std::all_of(values.begin(), values.end(), [](float v) { return std::abs(v) <= 1.0f; });
    const int component = !unit ? kFloat : steps(127.0f) ? kByte : kShort;
    const float units = component == kByte ? 127.0f : component == kShort ? 32767.0f : 1.0f;
    std::vector<float> stored = values;
    if (component != kFloat)
        for (float& v : stored) v = std::round(v * units);
    const int accessor = appendTargetAccessor(model, buffer, stored, component, meshopt);
    tinygltf::Accessor& written = model.accessors[size_t(accessor)];
    written.normalized = component != kFloat;
    written.minValues.clear();
    written.maxValues.clear();
    return accessor;
}

namespace {

// The targets' weights: the mesh's defaults (no clip playing: the skin alone, as at rest, but for targets with a
// default weight, the still pose's corrections, Skinning::target_defaults), and one weight channel per clip of
// the timeline on the node.
Status addTargetWeights(const ExportInput& input, tinygltf::Model& model, int buffer, const NodeInstances& node,
                        const TargetLayout& layout, tinygltf::Mesh& mesh, AccessorRoles& roles) {
    mesh.weights.assign(size_t(layout.total), 0.0);
    for (size_t o = 0; o < node.ordered.size(); ++o) {
        const Skinning& skinning = input.skinnings[node.ordered[o]];
        const TargetCounts counts = targetCounts(input.scene.meshes[node.ordered[o]], skinning);
        for (int r = 0; r < counts.residual; ++r)  // normal targets: 0
            mesh.weights[size_t(layout.offset[o] + r)] = targetDefault(skinning, r);
    }
    const AnimatedMesh& timeline = *layout.timeline;
    for (const ClipRange& clip : timeline.clips) {
        if (clip.animation < 0 || size_t(clip.animation) >= model.animations.size())
            return Status::error(timeline.label + ": clip " + quote(clip.name) + " names no animation of the output");
        const size_t first = size_t(clip.first_frame), frames = size_t(clip.frame_count);
        std::vector<float> times(frames), weights;
        weights.reserve(frames * size_t(layout.total));
        for (size_t k = first; k < first + frames; ++k) {
            times[k - first] = timeline.times(Eigen::Index(k));
            for (size_t m : node.ordered) {
                const TargetCounts counts = targetCounts(input.scene.meshes[m], input.skinnings[m]);
                for (int r = 0; r < counts.total(); ++r)
                    weights.push_back(float(targetWeight(input.skinnings[m], counts, r, Eigen::Index(k))));
            }
        }
        addWeightChannel(model, buffer, model.animations[size_t(clip.animation)], node.node, clip.step, times, weights,
                         roles);
    }
    return Status{};
}

}  // namespace

// Every primitive of a mesh has the same targets (glTF), so instance o's targets take slots offset_o .. offset_o +
// R_o + S_o of every primitive (its residual targets, then its normal targets, whose POSITION is zero and NORMAL the
// delta, where the primitive has NORMAL), zeros where the primitive is another's. Their weights are one channel per
// clip on the node, at the joints' key times, which the instances of a node share (they follow the node's channels).
// Positions: floats in the primitive's own space (with EXT_meshopt_compression in fixed point, residualTargetGrid).
Status addResidualTargets(const ExportInput& input, tinygltf::Model& model, int buffer,
                          const std::vector<InstanceSlot>& slots,
                          const std::vector<std::vector<uint32_t>>& vertex_order, const NodeInstances& node,
                          tinygltf::Mesh& mesh, AccessorRoles& roles) {
    TargetLayout layout;
    Status status = targetLayout(input, slots, node, mesh, layout);
    if (!status.ok || layout.total == 0) return status;
    const bool meshopt = input.settings.compression == Compression::meshopt;
    for (size_t p = 0; p < mesh.primitives.size(); ++p) {
        tinygltf::Primitive& primitive = mesh.primitives[p];
        auto position = primitive.attributes.find("POSITION");
        if (position == primitive.attributes.end())
            return Status::error(node.label + " primitive " + std::to_string(p) +
                                 ": has no POSITION, so it cannot take the other primitives' residual morph targets");
        const size_t count = model.accessors[size_t(position->second)].count;
        primitive.targets.assign(size_t(layout.total), {});
        // Meshopt stores the owner's targets in fixed point on the grid the fit rounded them to, so the filter
        // keeps them.
        const int owner = layout.owner[p];
        const double owner_step =
            owner >= 0 ? residualTargetGrid(input.scene.meshes[node.ordered[size_t(owner)]], input.settings).step : 0.0;
        for (int slot = 0; slot < layout.total; ++slot) {
            const std::vector<float> values = targetValues(input, vertex_order, node, layout, p, slot, count);
            if (!std::all_of(values.begin(), values.end(), [](float v) { return std::isfinite(v); }))
                return Status::error(node.label + " primitive " + std::to_string(p) + ": residual morph target " +
                                     std::to_string(slot) + " is not finite");
            const int accessor = appendTarget(model, buffer, values, input.settings.quantize_mesh, meshopt);
            primitive.targets[size_t(slot)]["POSITION"] = accessor;
            roles.targets.insert(accessor);
            if (owner >= 0) roles.target_steps[accessor] = owner_step;
            const std::vector<float> normals = normalValues(input, vertex_order, node, layout, p, slot, count);
            if (normals.empty() || !primitive.attributes.count("NORMAL")) continue;
            const int normal = appendNormalTarget(model, buffer, normals, input.settings.quantize_mesh, meshopt);
            primitive.targets[size_t(slot)]["NORMAL"] = normal;
            roles.targets.insert(normal);
            roles.target_steps[normal] = kNormalStep;
        }
    }
    return addTargetWeights(input, model, buffer, node, layout, mesh, roles);
}

}  // namespace hyperskin
