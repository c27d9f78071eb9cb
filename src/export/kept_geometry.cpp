// hyperskin: the kept morph-target meshes in KHR_mesh_quantization integers, dequantized by a child node of theirs.
// API and license in hyperskin.h.
#include "export/export_internal.h"

#include "gltf/accessor_view.h"
#include "gltf/codecs.h"

#include "util/util.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <optional>
#include <tuple>

namespace hyperskin {
namespace {

using Eigen::Vector3d;

// The largest turn of a normal or tangent (or, at weight 1, of its morph extreme) by its rounding to BYTE; beyond it
// the vector is stored as SHORT. BYTE's own worst case on a unit vector is about 0.4 degrees: only short vectors
// turn more.
constexpr double kMaxTurnDegrees = 1.0;

// Whether an accessor index names an accessor of `type` (TINYGLTF_TYPE_*) with float components.
bool floatAccessor(const tinygltf::Model& model, int index, int type) {
    return index >= 0 && size_t(index) < model.accessors.size() &&
           model.accessors[size_t(index)].componentType == kFloat && model.accessors[size_t(index)].type == type;
}

// An attribute's accessor (-1: none).
int attributeOf(const std::map<std::string, int>& attributes, const std::string& name) {
    auto it = attributes.find(name);
    return it == attributes.end() ? -1 : it->second;
}

bool meshHasTargets(const tinygltf::Mesh& mesh) {
    return std::any_of(mesh.primitives.begin(), mesh.primitives.end(),
                       [](const tinygltf::Primitive& p) { return !p.targets.empty(); });
}

// Whether every value is finite.
bool finite(const std::vector<double>& values) {
    return std::all_of(values.begin(), values.end(), [](double v) { return std::isfinite(v); });
}

// A grid as short in the JSON as it is exact: the step rounded up to 5 significant digits (at most 1e-4 more) and the
// corner to the nearest multiple of a tenth of the step's decade (at most a twentieth of a step away). A position
// rounds to the nearest grid point still, and none beyond either end: the error stays half a step.
PositionGrid shortGrid(const PositionGrid& exact) {
    PositionGrid grid = exact;
    if (!(exact.step > 0) || !std::isfinite(exact.step) || !exact.lo.allFinite()) return grid;
    const int decade = int(std::floor(std::log10(exact.step)));
    char text[64];
    std::snprintf(text, sizeof text, "%.0fe%d", std::ceil(exact.step / std::pow(10.0, decade - 4)), decade - 4);
    grid.step = std::strtod(text, nullptr);
    for (int axis = 0; axis < 3; ++axis) {
        std::snprintf(text, sizeof text, "%.0fe%d", std::round(exact.lo(axis) / std::pow(10.0, decade - 1)),
                      decade - 1);
        grid.lo(axis) = std::strtod(text, nullptr);
    }
    if (!(grid.step >= exact.step) || !((grid.lo - exact.lo).cwiseAbs().maxCoeff() <= exact.step / 16)) return exact;
    return grid;
}

// The grid of a mesh's positions: over every primitive's rest POSITION and its morph extremes (rest plus each
// target's POSITION delta), so that a rest pose that the targets grow out of (all vertices at one point) still gets
// a step that resolves the motion. None where the mesh is not stored as floats that can be quantized: a primitive
// with POSITION that is not float VEC3 (quantized already) or a target POSITION that is not, values that do not
// read or are not finite, a Draco primitive.
std::optional<PositionGrid> meshGrid(const tinygltf::Model& model, const tinygltf::Mesh& mesh, int bits) {
    Vector3d lo = Vector3d::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
    std::string error;
    for (const tinygltf::Primitive& primitive : mesh.primitives) {
        const int position = attributeOf(primitive.attributes, "POSITION");
        if (position < 0) continue;
        if (primitive.extensions.count("KHR_draco_mesh_compression") ||
            !floatAccessor(model, position, TINYGLTF_TYPE_VEC3))
            return std::nullopt;
        std::vector<double> base, delta;
        int components = 0;
        if (!readAccessor(model, position, base, components, error) || !finite(base)) return std::nullopt;
        auto extend = [&](size_t e, double offset_x, double offset_y, double offset_z) {
            const Vector3d p(base[e] + offset_x, base[e + 1] + offset_y, base[e + 2] + offset_z);
            lo = lo.cwiseMin(p);
            hi = hi.cwiseMax(p);
        };
        for (size_t e = 0; e + 2 < base.size(); e += 3) extend(e, 0, 0, 0);
        for (const auto& target : primitive.targets) {
            const int t = attributeOf(target, "POSITION");
            if (t < 0) continue;
            if (!floatAccessor(model, t, TINYGLTF_TYPE_VEC3) || model.accessors[size_t(t)].count * 3 != base.size() ||
                !readAccessor(model, t, delta, components, error) || !finite(delta) || delta.size() != base.size())
                return std::nullopt;
            for (size_t e = 0; e + 2 < base.size(); e += 3) extend(e, delta[e], delta[e + 1], delta[e + 2]);
        }
    }
    if (!lo.allFinite()) lo = hi = Vector3d::Zero();  // no vertices
    return shortGrid(PositionGrid(lo, hi, bits));
}

// One mesh while it is quantized: its grid, and the accessors written so far, which primitives that share an input
// accessor share too.
struct KeptMesh {
    const PositionGrid& grid;
    int bits = 16;
    bool meshopt = false;
    std::map<std::tuple<std::string, int, int>, int> written;  // (what, accessor, base accessor) -> new accessor
    std::map<int, std::vector<double>> stored_units;           // NORMAL/TANGENT accessor -> its values as stored
    // The accessor written for (what, accessor, base accessor), or nullptr where none is yet.
    int* find(const std::string& what, int accessor, int base) {
        auto it = written.find({what, accessor, base});
        return it == written.end() ? nullptr : &it->second;
    }
    void remember(const std::string& what, int accessor, int base, int written_accessor) {
        written[{what, accessor, base}] = written_accessor;
    }
};

// Appends a new accessor of the kept geometry (roles.geometry) or targets (roles.targets, with their meshopt step).
void markGeometry(AccessorRoles& roles, int accessor) {
    roles.geometry.insert(accessor);
    roles.kept.insert(accessor);
}
void markTarget(AccessorRoles& roles, int accessor, double step) {
    roles.targets.insert(accessor);
    roles.target_steps[accessor] = step;
    roles.kept.insert(accessor);
}

// The turn of vector a (x y z) to b in degrees; 180 where b lost the direction a has.
double turn(const Vector3d& a, const Vector3d& b) {
    if (a.squaredNorm() == 0) return 0;
    return b.squaredNorm() == 0 ? 180.0 : angleDegrees(a, b);
}

// Unit vectors (NORMAL VEC3; TANGENT VEC4, w the handedness) as normalized BYTE, or as SHORT where BYTE turns one by
// more than kMaxTurnDegrees; -1 (left as they are) where a component leaves [-1, 1]. stored: the values as an
// engine reads them.
int appendUnitVectors(tinygltf::Model& model, int buffer, const std::vector<double>& values, int components,
                      std::vector<double>& stored) {
    stored = values;
    if (!std::all_of(values.begin(), values.end(), [](double v) { return std::abs(v) <= 1.0; })) return -1;
    const int type = components == 4 ? TINYGLTF_TYPE_VEC4 : TINYGLTF_TYPE_VEC3;
    for (const double units : {127.0, 32767.0}) {
        std::vector<double> rounded(values.size());
        for (size_t e = 0; e < values.size(); ++e) rounded[e] = std::round(values[e] * units);
        bool close = true;
        for (size_t e = 0; close && e + size_t(components) <= values.size(); e += size_t(components))
            close = turn(Vector3d(values[e], values[e + 1], values[e + 2]),
                         Vector3d(rounded[e], rounded[e + 1], rounded[e + 2])) <= kMaxTurnDegrees;
        if (!close && units < 32767.0) continue;
        for (size_t e = 0; e < values.size(); ++e) stored[e] = rounded[e] / units;
        if (units < 32767.0) {
            const std::vector<int8_t> q(rounded.begin(), rounded.end());
            return appendAccessor(model, buffer, q, kByte, type, true, kArrayBuffer, false);
        }
        const std::vector<int16_t> q(rounded.begin(), rounded.end());
        return appendAccessor(model, buffer, q, kShort, type, true, kArrayBuffer, false);
    }
    return -1;
}

// A NORMAL or TANGENT delta over the stored base (base: the input's, stored: as written, `components` a vertex;
// delta: 3 a vertex): the morph extreme as the input has it less the stored base, so that at weight 1 only the
// delta's own rounding remains: normalized BYTE, SHORT where BYTE turns an extreme by more than kMaxTurnDegrees,
// floats where a value leaves [-1, 1] (a flip) or SHORT turns one too.
int appendUnitDelta(tinygltf::Model& model, int buffer, const std::vector<double>& base,
                    const std::vector<double>& stored, int components, const std::vector<double>& delta,
                    bool meshopt) {
    const size_t count = delta.size() / 3;
    std::vector<double> offset(delta.size());
    for (size_t n = 0; n < count; ++n)
        for (size_t c = 0; c < 3; ++c) {
            const size_t b = n * size_t(components) + c;
            offset[3 * n + c] = base[b] + delta[3 * n + c] - stored[b];
        }
    const bool unit = std::all_of(offset.begin(), offset.end(), [](double v) { return std::abs(v) <= 1.0; });
    for (const double units : {127.0, 32767.0}) {
        if (!unit) break;
        std::vector<float> rounded(offset.size());
        for (size_t e = 0; e < offset.size(); ++e) rounded[e] = float(std::round(offset[e] * units) / units);
        bool close = true;
        for (size_t n = 0; close && n < count; ++n) {
            const size_t b = n * size_t(components);
            const Vector3d extreme(base[b] + delta[3 * n], base[b + 1] + delta[3 * n + 1],
                                   base[b + 2] + delta[3 * n + 2]);
            const Vector3d written(stored[b] + rounded[3 * n], stored[b + 1] + rounded[3 * n + 1],
                                   stored[b + 2] + rounded[3 * n + 2]);
            close = turn(extreme, written) <= kMaxTurnDegrees;
        }
        if (close) return appendNormalTarget(model, buffer, rounded, true, meshopt);
    }
    return appendNormalTarget(model, buffer, std::vector<float>(offset.begin(), offset.end()), false, meshopt);
}

// POSITION of one primitive and its targets' POSITION on the mesh's grid: the rest as unsigned integers, each
// target as the whole steps from the rest's grid point to its extreme's (BYTE, SHORT, else FLOAT: a target that
// moves a vertex more than half the box at 16 bits), so that the stored extreme is the grid point nearest the input's.
Status quantizePositions(tinygltf::Model& model, int buffer, tinygltf::Primitive& primitive, KeptMesh& kept,
                         AccessorRoles& roles, const std::string& what) {
    const int position = primitive.attributes.at("POSITION");
    std::vector<double> base, delta;
    int components = 0;
    std::string error;
    if (!readAccessor(model, position, base, components, error)) return Status::error(what + ": POSITION " + error);
    std::vector<uint16_t> q(base.size());
    for (size_t e = 0; e < base.size(); ++e) q[e] = kept.grid.index(base[e], int(e % 3));
    if (!kept.find("POSITION", position, -1)) {
        int stored = -1;
        if (kept.bits <= 8) {
            const std::vector<uint8_t> narrow(q.begin(), q.end());
            stored = appendAccessor(model, buffer, narrow, kUByte, TINYGLTF_TYPE_VEC3, false, kArrayBuffer, true);
        } else {
            stored = appendAccessor(model, buffer, q, kUShort, TINYGLTF_TYPE_VEC3, false, kArrayBuffer, true);
        }
        markGeometry(roles, stored);
        kept.remember("POSITION", position, -1, stored);
    }
    primitive.attributes["POSITION"] = *kept.find("POSITION", position, -1);
    for (size_t t = 0; t < primitive.targets.size(); ++t) {
        auto it = primitive.targets[t].find("POSITION");
        if (it == primitive.targets[t].end()) continue;
        if (!kept.find("target POSITION", it->second, position)) {
            if (!readAccessor(model, it->second, delta, components, error) || delta.size() != base.size())
                return Status::error(what + ": morph target " + std::to_string(t) + " POSITION " +
                                     (error.empty() ? "does not match the rest" : error));
            std::vector<float> steps(delta.size());
            for (size_t e = 0; e < delta.size(); ++e)
                steps[e] = float(int(kept.grid.index(base[e] + delta[e], int(e % 3))) - int(q[e]));
            const int target = appendTarget(model, buffer, steps, true, kept.meshopt);
            markTarget(roles, target, 1.0);  // whole steps: meshopt's fixed point keeps a FLOAT one exactly
            kept.remember("target POSITION", it->second, position, target);
        }
        it->second = *kept.find("target POSITION", it->second, position);
    }
    return Status{};
}

// NORMAL and TANGENT of one primitive and their targets' deltas (appendUnitVectors, appendUnitDelta); those that
// are not float stay.
Status quantizeUnitVectors(tinygltf::Model& model, int buffer, tinygltf::Primitive& primitive, KeptMesh& kept,
                           AccessorRoles& roles, const std::string& what) {
    for (const char* name : {"NORMAL", "TANGENT"}) {
        const int components = std::string(name) == "NORMAL" ? 3 : 4;
        const int index = attributeOf(primitive.attributes, name);
        if (!floatAccessor(model, index, components == 3 ? TINYGLTF_TYPE_VEC3 : TINYGLTF_TYPE_VEC4)) continue;
        std::vector<double> base, delta;
        int read_components = 0;
        std::string error;
        if (!readAccessor(model, index, base, read_components, error) || !finite(base))
            return Status::error(what + ": " + name + " " + (error.empty() ? "is not finite" : error));
        if (!kept.find(name, index, -1)) {
            const int written = appendUnitVectors(model, buffer, base, components, kept.stored_units[index]);
            if (written >= 0) markGeometry(roles, written);
            kept.remember(name, index, -1, written);
        }
        const int stored = *kept.find(name, index, -1);
        const std::vector<double>& as_stored = kept.stored_units[index];
        if (stored >= 0) primitive.attributes[name] = stored;
        for (size_t t = 0; t < primitive.targets.size(); ++t) {
            auto it = primitive.targets[t].find(name);
            if (it == primitive.targets[t].end() || !floatAccessor(model, it->second, TINYGLTF_TYPE_VEC3)) continue;
            const std::string key = std::string("target ") + name;
            if (!kept.find(key, it->second, index)) {
                if (!readAccessor(model, it->second, delta, read_components, error) || !finite(delta) ||
                    delta.size() / 3 != base.size() / size_t(components))
                    return Status::error(what + ": morph target " + std::to_string(t) + " " + name + " " +
                                         (error.empty() ? "does not match its base" : error));
                const int target = appendUnitDelta(model, buffer, base, as_stored, components, delta, kept.meshopt);
                markTarget(roles, target, 0.0);  // FLOAT ones: meshopt's fixed point at a 24-bit mantissa
                kept.remember(key, it->second, index, target);
            }
            it->second = *kept.find(key, it->second, index);
        }
    }
    return Status{};
}

// TEXCOORD_n in [0, 1] that no target moves as normalized unsigned shorts (as the skinned meshes' geometry); others
// stay float (an offset and scale would need KHR_texture_transform).
Status quantizeTexcoords(tinygltf::Model& model, int buffer, tinygltf::Primitive& primitive, KeptMesh& kept,
                         AccessorRoles& roles, const std::string& what) {
    for (auto& attribute : primitive.attributes) {
        if (attribute.first.rfind("TEXCOORD_", 0) != 0 || !floatAccessor(model, attribute.second, TINYGLTF_TYPE_VEC2))
            continue;
        if (std::any_of(primitive.targets.begin(), primitive.targets.end(),
                        [&](const std::map<std::string, int>& target) { return target.count(attribute.first) > 0; }))
            continue;
        if (!kept.find("TEXCOORD", attribute.second, -1)) {
            std::vector<double> values;
            int components = 0;
            std::string error;
            if (!readAccessor(model, attribute.second, values, components, error))
                return Status::error(what + ": " + attribute.first + " " + error);
            int written = -1;
            if (std::all_of(values.begin(), values.end(), [](double v) { return v >= 0.0 && v <= 1.0; })) {
                std::vector<uint16_t> q(values.size());
                for (size_t e = 0; e < values.size(); ++e) q[e] = uint16_t(std::round(values[e] * 65535.0));
                written = appendAccessor(model, buffer, q, kUShort, TINYGLTF_TYPE_VEC2, true, kArrayBuffer, false);
                markGeometry(roles, written);
            }
            kept.remember("TEXCOORD", attribute.second, -1, written);
        }
        const int stored = *kept.find("TEXCOORD", attribute.second, -1);
        if (stored >= 0) attribute.second = stored;
    }
    return Status{};
}

// With meshopt, a triangle list's indices in the order of the three (the input's, meshopt's vertex-cache order, its
// strip-like order) that the TRIANGLES codec stores in fewest bytes: the vertices keep their order, and with it the
// cache order is not always smaller than an exporter's.
Status orderTriangles(tinygltf::Model& model, int buffer, tinygltf::Primitive& primitive, KeptMesh& kept,
                      AccessorRoles& roles, const std::string& what) {
    if (!kept.meshopt || primitive.indices < 0 ||
        (primitive.mode != TINYGLTF_MODE_TRIANGLES && primitive.mode != -1))
        return Status{};
    const int input = primitive.indices;
    if (!kept.find("indices", input, -1)) {
        kept.remember("indices", input, -1, input);
        std::vector<double> values;
        int components = 0;
        std::string error;
        if (!readAccessor(model, input, values, components, error)) return Status::error(what + ": indices " + error);
        const size_t V = model.accessors[size_t(primitive.attributes.at("POSITION"))].count;
        if (values.empty() || values.size() % 3 != 0 ||
            !std::all_of(values.begin(), values.end(), [V](double v) { return v >= 0 && v < double(V); }))
            return Status{};  // left for the importer to judge
        const bool wide = model.accessors[size_t(input)].componentType == kUInt || V > 65535;
        auto encoded = [&](const std::vector<uint32_t>& indices) {
            std::vector<unsigned char> out;
            if (wide) {
                meshoptEncode(reinterpret_cast<const unsigned char*>(indices.data()), indices.size(), 4,
                              MeshoptMode::triangles, out);
            } else {
                const std::vector<uint16_t> narrow(indices.begin(), indices.end());
                meshoptEncode(reinterpret_cast<const unsigned char*>(narrow.data()), narrow.size(), 2,
                              MeshoptMode::triangles, out);
            }
            return out.size();
        };
        const std::vector<uint32_t> original(values.begin(), values.end());
        std::vector<uint32_t> best = original;
        size_t best_bytes = encoded(original);
        for (const bool strip : {false, true}) {
            std::vector<uint32_t> ordered = original;
            meshoptOptimizeTriangles(ordered, V, strip);
            const size_t bytes = encoded(ordered);
            if (bytes < best_bytes) best = std::move(ordered), best_bytes = bytes;
        }
        if (best != original) {
            const std::vector<uint16_t> narrow(best.begin(), best.end());
            const int written = wide ? appendAccessor(model, buffer, best, kUInt, TINYGLTF_TYPE_SCALAR, false,
                                                      kElementArrayBuffer, false)
                                     : appendAccessor(model, buffer, narrow, kUShort, TINYGLTF_TYPE_SCALAR, false,
                                                      kElementArrayBuffer, false);
            markGeometry(roles, written);
            kept.remember("indices", input, -1, written);
        }
    }
    primitive.indices = *kept.find("indices", input, -1);
    return Status{};
}

// Every primitive with POSITION of `mesh` on the grid, its vertices in the input's order.
Status quantizeMesh(tinygltf::Model& model, int buffer, tinygltf::Mesh& mesh, KeptMesh& kept, AccessorRoles& roles,
                    const std::string& label) {
    for (size_t p = 0; p < mesh.primitives.size(); ++p) {
        tinygltf::Primitive& primitive = mesh.primitives[p];
        if (!primitive.attributes.count("POSITION")) continue;
        const std::string what = label + " primitive " + std::to_string(p);
        Status status = quantizePositions(model, buffer, primitive, kept, roles, what);
        if (status.ok) status = quantizeUnitVectors(model, buffer, primitive, kept, roles, what);
        if (status.ok) status = quantizeTexcoords(model, buffer, primitive, kept, roles, what);
        if (status.ok) status = orderTriangles(model, buffer, primitive, kept, roles, what);
        if (!status.ok) return status;
    }
    return Status{};
}

// The JSON pointer of a KHR_animation_pointer channel ("" for any other channel).
std::string pointerOf(const tinygltf::AnimationChannel& channel) {
    auto it = channel.target_extensions.find("KHR_animation_pointer");
    if (it == channel.target_extensions.end() || !it->second.IsObject() || !it->second.Has("pointer") ||
        !it->second.Get("pointer").IsString())
        return "";
    return it->second.Get("pointer").Get<std::string>();
}

// Whether pointer is `path` or lies below it ("/meshes/2" holds "/meshes/2/weights", not "/meshes/21").
bool below(const std::string& pointer, const std::string& path) {
    return pointer.compare(0, path.size(), path) == 0 && (pointer.size() == path.size() || pointer[path.size()] == '/');
}

// Node `node` shows its mesh through a new child whose TRS is the dequantization (translation to the grid's corner,
// a uniform scale by its step); the node's morph weights (its weights, its weights channels, "/nodes/N/weights"
// pointers) move with the mesh, since glTF animates the weights of the node that shows the mesh.
void showThroughChild(tinygltf::Model& model, int node, int mesh, const PositionGrid& grid) {
    tinygltf::Node child;
    // Unnamed: engines and DCC tools then name the object after its mesh.
    child.mesh = mesh;
    child.translation = {grid.lo.x(), grid.lo.y(), grid.lo.z()};
    child.scale = {grid.step, grid.step, grid.step};
    child.weights = std::move(model.nodes[size_t(node)].weights);
    model.nodes.push_back(child);
    const int child_index = int(model.nodes.size()) - 1;
    tinygltf::Node& parent = model.nodes[size_t(node)];
    parent.weights.clear();
    parent.mesh = -1;
    parent.children.push_back(child_index);
    const std::string from = "/nodes/" + std::to_string(node) + "/weights";
    const std::string to = "/nodes/" + std::to_string(child_index) + "/weights";
    for (tinygltf::Animation& animation : model.animations)
        for (tinygltf::AnimationChannel& channel : animation.channels) {
            if (channel.target_node == node && channel.target_path == "weights") channel.target_node = child_index;
            const std::string pointer = pointerOf(channel);
            if (pointer.empty() || !below(pointer, from)) continue;
            tinygltf::Value::Object object =
                channel.target_extensions["KHR_animation_pointer"].Get<tinygltf::Value::Object>();
            object["pointer"] = tinygltf::Value(to + pointer.substr(from.size()));
            channel.target_extensions["KHR_animation_pointer"] = tinygltf::Value(std::move(object));
        }
}

// The nodes whose primitives an import lists as instances, in its order: those that show a mesh with a primitive
// that has POSITION.
std::vector<int> instanceNodes(const tinygltf::Model& model) {
    std::vector<int> nodes;
    for (size_t n = 0; n < model.nodes.size(); ++n) {
        const int mesh = model.nodes[n].mesh;
        if (mesh < 0 || size_t(mesh) >= model.meshes.size()) continue;
        const auto& primitives = model.meshes[size_t(mesh)].primitives;
        if (std::any_of(primitives.begin(), primitives.end(),
                        [](const tinygltf::Primitive& p) { return p.attributes.count("POSITION") > 0; }))
            nodes.push_back(int(n));
    }
    return nodes;
}

// The nodes of kept instances whose mesh can move to a child (quantizeKeptMeshes), with each one's grid.
std::map<int, PositionGrid> keptNodes(const ExportInput& input, const tinygltf::Model& model,
                                      const std::vector<InstanceSlot>& slots) {
    std::map<int, PositionGrid> nodes;
    std::set<int> refused;
    for (size_t m = 0; m < input.scene.meshes.size() && m < slots.size(); ++m) {
        const AnimatedMesh& am = input.scene.meshes[m];
        const int n = slots[m].node, mesh = slots[m].mesh;
        if (n < 0 || size_t(n) >= model.nodes.size()) continue;
        const tinygltf::Node& node = model.nodes[size_t(n)];
        // A node with a solved instance has a skin now; every instance of a node must be kept for it to move.
        if (input.solved(m) || am.skinned || am.instanced || node.skin >= 0 ||
            node.extensions.count("EXT_mesh_gpu_instancing") || node.mesh != mesh || mesh < 0 ||
            size_t(mesh) >= model.meshes.size() || !meshHasTargets(model.meshes[size_t(mesh)])) {
            refused.insert(n);
            continue;
        }
        if (nodes.count(n) || refused.count(n)) continue;
        std::optional<PositionGrid> grid =
            meshGrid(model, model.meshes[size_t(mesh)], std::clamp(input.settings.position_bits, 8, 16));
        if (grid)
            nodes.emplace(n, *grid);
        else
            refused.insert(n);
    }
    for (int n : refused) nodes.erase(n);
    return nodes;
}

// The kept nodes that move, by mesh (each mesh's nodes in node order), with their grids. The children come after
// every node of the input, and an import lists instances in node order, so only the kept nodes after the last node
// that keeps showing a mesh move: instance m of the output is still instance m of the input. A mesh that a node which
// does not move still shows (instanced, skinned in the input, not in the scene) stays as it is for all of them: a
// quantized copy beside it would only add bytes. (A solved node that shared it has a copy of its own already.)
std::map<int, std::vector<int>> movingNodes(const ExportInput& input, const tinygltf::Model& model,
                                            const std::vector<InstanceSlot>& slots,
                                            std::map<int, PositionGrid>& candidates) {
    std::map<int, std::vector<int>> moving;
    if (!input.settings.quantize_mesh || !input.scene.document) return moving;
    candidates = keptNodes(input, model, slots);
    const std::vector<int> order = instanceNodes(model);
    for (bool changed = true; changed && !candidates.empty();) {
        moving.clear();
        for (auto n = order.rbegin(); n != order.rend() && candidates.count(*n); ++n) {
            std::vector<int>& nodes = moving[model.nodes[size_t(*n)].mesh];
            nodes.insert(nodes.begin(), *n);
        }
        changed = false;
        for (const auto& [mesh, nodes] : moving)
            for (size_t n = 0; n < model.nodes.size(); ++n)
                if (model.nodes[n].mesh == mesh && !std::binary_search(nodes.begin(), nodes.end(), int(n))) {
                    for (int m : nodes) candidates.erase(m);
                    changed = true;
                    break;
                }
    }
    if (candidates.empty()) moving.clear();
    return moving;
}

}  // namespace

bool quantizesKeptMeshes(const ExportInput& input, const tinygltf::Model& model,
                         const std::vector<InstanceSlot>& slots) {
    std::map<int, PositionGrid> candidates;
    return !movingNodes(input, model, slots, candidates).empty();
}

Status quantizeKeptMeshes(const ExportInput& input, tinygltf::Model& model, int buffer,
                          const std::vector<InstanceSlot>& slots, AccessorRoles& roles) {
    std::map<int, PositionGrid> candidates;
    const std::map<int, std::vector<int>> moving = movingNodes(input, model, slots, candidates);
    const int bits = std::clamp(input.settings.position_bits, 8, 16);
    for (const auto& [mesh, nodes] : moving) {
        tinygltf::Mesh& quantized = model.meshes[size_t(mesh)];
        KeptMesh kept{candidates.at(nodes.front()), bits, input.settings.compression == Compression::meshopt, {}, {}};
        const std::string label =
            "mesh " + (quantized.name.empty() ? std::to_string(mesh) : "'" + quantized.name + "'");
        Status status = quantizeMesh(model, buffer, quantized, kept, roles, label);
        if (!status.ok) return status;
    }
    // In node order, so that the children's order is their parents'.
    std::vector<int> nodes;
    for (const auto& [mesh, shown_by] : moving) nodes.insert(nodes.end(), shown_by.begin(), shown_by.end());
    std::sort(nodes.begin(), nodes.end());
    for (int node : nodes) {
        const int mesh = model.nodes[size_t(node)].mesh;
        showThroughChild(model, node, mesh, candidates.at(node));
    }
    return Status{};
}

}  // namespace hyperskin
