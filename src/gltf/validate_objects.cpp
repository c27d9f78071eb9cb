// hyperskin: validation of the glTF objects that import reads or export carries over: meshes, nodes, skins,
// materials, textures, cameras, scenes. API and license in hyperskin.h.
#include "gltf/validate.h"

#include "gltf/accessors.h"
#include "gltf/names.h"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <set>
#include <sstream>

namespace hyperskin {

namespace {

using tinygltf::Model;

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

// Primitive pi of mesh mi, whose primitive 0 has target_count morph targets.
Status validatePrimitive(const Validator& val, const Model& m, size_t mi, size_t pi, size_t target_count) {
    const auto& prim = m.meshes[mi].primitives[pi];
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
    // Numbered sets start at 0 and have no gaps (the validator's MESH_PRIMITIVE_INDEXED_SEMANTIC_CONTINUITY):
    // export carries them over.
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
    if (position < 0) return {};  // skipped with a warning where instanced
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
    return {};
}


// Why a node matrix (column-major) is not translation x rotation x scale, "" if it is, as the Khronos validator
// decides (NODE_MATRIX_NON_TRS): last row (0, 0, 0, 1), not singular, and recomposed from its translation, the
// rotation of its normalized columns and their lengths it keeps its norm to 5e-5. A projective or zero matrix
// would be evaluated as given and carried into the output (a skin far off, inverse bind matrices the validator
// rejects).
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

}  // namespace

Status validateMeshes(const Validator& val, const Model& m) {
    for (size_t mi = 0; mi < m.meshes.size(); ++mi) {
        const auto& mesh = m.meshes[mi];
        const std::string mname = meshName(m, int(mi));
        size_t target_count = mesh.primitives.empty() ? 0 : mesh.primitives[0].targets.size();
        for (size_t pi = 0; pi < mesh.primitives.size(); ++pi) {
            Status st = validatePrimitive(val, m, mi, pi, target_count);
            if (!st.ok) return st;
        }
        if (!mesh.weights.empty() && mesh.weights.size() != target_count)
            return val.error(mname, std::to_string(mesh.weights.size()) + " default weights, expected " +
                                        std::to_string(target_count) + " (one per morph target)");
        if (!allFinite(mesh.weights)) return val.error(mname, "default weights are not finite");
    }
    return {};
}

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

size_t meshTargetCount(const Model& m, int mesh) {
    if (mesh < 0 || m.meshes[size_t(mesh)].primitives.empty()) return 0;
    return m.meshes[size_t(mesh)].primitives[0].targets.size();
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
        // glTF (the validator's NODE_SKIN_WITH_NON_SKINNED_MESH): a skin's mesh has joints, else export would carry
        // the skin over onto the unskinned mesh.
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
            // Affine: the last row is (0, 0, 0, 1) (the validator's ACCESSOR_INVALID_IBM); others would be used as
            // given (an all-zero matrix collapses its joint's vertices) and carried over where kept.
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

}  // namespace hyperskin
