// hyperskin: JOINTS/WEIGHTS, inverse bind matrices, replaced input skins. API and license in hyperskin.h.
#include "export/export_internal.h"

#include <algorithm>
#include <cstdio>
#include <functional>
#include <map>

namespace hyperskin {
namespace {

// JOINTS/WEIGHTS sets of one primitive: joints[s] and weights[s] hold 4 values per vertex.
struct SkinStreams {
    std::vector<std::vector<uint16_t>> joints;
    std::vector<std::vector<uint16_t>> weights_int;  // normalized integers (quantized)
    std::vector<std::vector<float>> weights_float;   // float fallback
    int weight_bits = 0;                             // 8, 16, or 0 for float
};

// The streams of a solved primitive (joints numbered from joint_offset): the quantized ones, checked, where
// `quantized` has columns; else the solved weights, each vertex's largest first, renormalised in float.
Status buildStreams(const AnimatedMesh& mesh, const Skinning& skinning, const QuantizedSkin* quantized,
                    int joint_offset, SkinStreams& streams) {
    const int V = int(mesh.rest.cols());
    const int B = int(skinning.weights.rows());
    if (quantized && quantized->joints.cols() > 0) {
        const int rows = int(quantized->joints.rows());
        if (quantized->joints.cols() != V || quantized->weights.cols() != V || quantized->weights.rows() != rows ||
            rows % 4 != 0 || rows == 0)
            return Status::error(mesh.label + ": quantized skin is " + std::to_string(rows) + " x " +
                                 std::to_string(quantized->joints.cols()) + ", expected 4S x " + std::to_string(V));
        if (quantized->weight_bits != 8 && quantized->weight_bits != 16)
            return Status::error(mesh.label + ": quantized weight_bits " + std::to_string(quantized->weight_bits) +
                                 ", expected 8 or 16");
        const uint32_t full = (1u << quantized->weight_bits) - 1;
        const int sets = rows / 4;
        streams.weight_bits = quantized->weight_bits;
        streams.joints.assign(size_t(sets), std::vector<uint16_t>(size_t(4 * V)));
        streams.weights_int.assign(size_t(sets), std::vector<uint16_t>(size_t(4 * V)));
        for (int i = 0; i < V; ++i) {
            uint32_t sum = 0;
            for (int r = 0; r < rows; ++r) {
                const uint16_t w = quantized->weights(r, i);
                const uint16_t j = quantized->joints(r, i);
                if (w > full || (w > 0 && j >= B))
                    return Status::error(mesh.label + ": vertex " + std::to_string(i) + " has joint " +
                                         std::to_string(j) + " weight " + std::to_string(w) + ", expected joint < " +
                                         std::to_string(B) + " and weight <= " + std::to_string(full));
                sum += w;
                // Unused slots name joint 0, as the validator expects for zero weights.
                streams.joints[size_t(r / 4)][size_t(4 * i + r % 4)] = w > 0 ? uint16_t(j + joint_offset) : 0;
                streams.weights_int[size_t(r / 4)][size_t(4 * i + r % 4)] = w;
            }
            if (sum != full)
                return Status::error(mesh.label + ": quantized weights of vertex " + std::to_string(i) + " sum to " +
                                     std::to_string(sum) + ", expected " + std::to_string(full));
        }
        return Status{};
    }
    // Float fallback from the solved weights, renormalised in float.
    std::vector<std::vector<std::pair<int, double>>> columns{size_t(V)};
    size_t K = 1;
    for (int i = 0; i < V; ++i) {
        for (Eigen::SparseMatrix<double>::InnerIterator it(skinning.weights, i); it; ++it)
            if (it.value() > 0) columns[size_t(i)].emplace_back(int(it.row()), it.value());
        std::sort(columns[size_t(i)].begin(), columns[size_t(i)].end(), [](const auto& a, const auto& b) {
            return a.second != b.second ? a.second > b.second : a.first < b.first;
        });
        if (columns[size_t(i)].empty())
            return Status::error(mesh.label + ": vertex " + std::to_string(i) + " has no positive weight");
        K = std::max(K, columns[size_t(i)].size());
    }
    const size_t sets = (K + 3) / 4;
    streams.weight_bits = 0;
    streams.joints.assign(sets, std::vector<uint16_t>(size_t(4 * V), 0));
    streams.weights_float.assign(sets, std::vector<float>(size_t(4 * V), 0.0f));
    for (int i = 0; i < V; ++i) {
        double sum = 0;
        for (const auto& e : columns[size_t(i)]) sum += e.second;
        for (size_t r = 0; r < columns[size_t(i)].size(); ++r) {
            streams.joints[r / 4][size_t(4 * i) + r % 4] = uint16_t(columns[size_t(i)][r].first + joint_offset);
            streams.weights_float[r / 4][size_t(4 * i) + r % 4] = float(columns[size_t(i)][r].second / sum);
        }
    }
    return Status{};
}

// Weights past the first four (JOINTS_1/WEIGHTS_1, ...) are glTF, but three.js reads four influences per vertex and
// drops the rest without renormalising, so those vertices are pulled off: said, with how much.
void warnBeyondFour(const AnimatedMesh& mesh, const SkinStreams& streams, std::vector<std::string>* warnings) {
    if (streams.joints.size() <= 1) return;
    const int V = int(mesh.rest.cols());
    int beyond = 0;
    double largest = 0;
    const double full = streams.weight_bits ? double((1u << streams.weight_bits) - 1) : 1.0;
    for (int i = 0; i < V; ++i) {
        double rest = 0;
        for (size_t s = 1; s < streams.joints.size(); ++s)
            for (int c = 0; c < 4; ++c)
                rest += streams.weight_bits ? streams.weights_int[s][size_t(4 * i + c)] / full
                                            : double(streams.weights_float[s][size_t(4 * i + c)]);
        beyond += rest > 0;
        largest = std::max(largest, rest);
    }
    if (beyond == 0) return;
    char share[32];
    std::snprintf(share, sizeof share, "%.3g", 100 * largest);
    warn(warnings, mesh.label + ": " + std::to_string(beyond) + " of " + std::to_string(V) +
                       " vertices have more than 4 influences (JOINTS_1/WEIGHTS_1, up to " + share +
                       "% of a vertex's weight); three.js and other engines that read 4 per vertex ignore them and "
                       "show those vertices off (solving with at most 4 influences avoids it)");
}

// The joint indices as joint_type (UNSIGNED_BYTE or UNSIGNED_SHORT), an accessor of their own.
int appendJoints(tinygltf::Model& model, int buffer, const std::vector<uint16_t>& joints, int joint_type) {
    if (joint_type == kUByte) {
        const std::vector<uint8_t> values(joints.begin(), joints.end());
        return appendAccessor(model, buffer, values, kUByte, TINYGLTF_TYPE_VEC4, false, kArrayBuffer, false);
    }
    return appendAccessor(model, buffer, joints, kUShort, TINYGLTF_TYPE_VEC4, false, kArrayBuffer, false);
}

}  // namespace

void SkinBuild::addJoint(int node, const Eigen::Matrix4d& inverse_bind) {
    skin.joints.push_back(node);
    for (int c = 0; c < 4; ++c)
        for (int r = 0; r < 4; ++r) inverse_binds.push_back(float(inverse_bind(r, c)));
}

void SkinBuild::finish() {
    for (const auto& [node, inverse_bind] : bind_only) addJoint(node, inverse_bind);
    bind_only.clear();
}

Status addSkinAttributes(tinygltf::Model& model, int buffer, const AnimatedMesh& mesh, const Skinning& skinning,
                         const QuantizedSkin* quantized, int joint_offset, int joint_type,
                         tinygltf::Primitive& primitive, std::set<int>& skin_accessors,
                         std::vector<std::string>* warnings) {
    SkinStreams streams;
    Status status = buildStreams(mesh, skinning, quantized, joint_offset, streams);
    if (!status.ok) return status;
    warnBeyondFour(mesh, streams, warnings);
    for (auto it = primitive.attributes.begin(); it != primitive.attributes.end();)
        it = isJointsOrWeights(it->first) ? primitive.attributes.erase(it) : std::next(it);
    for (size_t s = 0; s < streams.joints.size(); ++s) {
        const int joints_accessor = appendJoints(model, buffer, streams.joints[s], joint_type);
        int weights_accessor;
        if (streams.weight_bits == 8) {
            std::vector<uint8_t> values(streams.weights_int[s].begin(), streams.weights_int[s].end());
            weights_accessor =
                appendAccessor(model, buffer, values, kUByte, TINYGLTF_TYPE_VEC4, true, kArrayBuffer, false);
        } else if (streams.weight_bits == 16) {
            weights_accessor = appendAccessor(model, buffer, streams.weights_int[s], kUShort, TINYGLTF_TYPE_VEC4, true,
                                              kArrayBuffer, false);
        } else {
            weights_accessor = appendAccessor(model, buffer, streams.weights_float[s], kFloat, TINYGLTF_TYPE_VEC4,
                                              false, kArrayBuffer, false);
        }
        primitive.attributes["JOINTS_" + std::to_string(s)] = joints_accessor;
        primitive.attributes["WEIGHTS_" + std::to_string(s)] = weights_accessor;
        skin_accessors.insert(joints_accessor);
        skin_accessors.insert(weights_accessor);
    }
    return Status{};
}

void bindToJoint(tinygltf::Model& model, int buffer, size_t count, int joint, int joint_type,
                 tinygltf::Primitive& primitive, std::set<int>& skin_accessors) {
    std::vector<uint16_t> joints(4 * count, 0);
    std::vector<uint8_t> weights(4 * count, 0);
    for (size_t i = 0; i < count; ++i) {
        joints[4 * i] = uint16_t(joint);
        weights[4 * i] = 255;
    }
    const int joints_accessor = appendJoints(model, buffer, joints, joint_type);
    const int weights_accessor =
        appendAccessor(model, buffer, weights, kUByte, TINYGLTF_TYPE_VEC4, true, kArrayBuffer, false);
    primitive.attributes["JOINTS_0"] = joints_accessor;
    primitive.attributes["WEIGHTS_0"] = weights_accessor;
    skin_accessors.insert(joints_accessor);
    skin_accessors.insert(weights_accessor);
}

// The channels of the replaced skins' joints only moved the baked skin, and on a re-solved skinned input they are
// most of the file; they stay where something else hangs below the joint.
void dropReplacedSkins(tinygltf::Model& model, const std::set<int>& replaced_skins,
                       const std::set<int>& converted_nodes) {
    std::set<int> used;
    for (const tinygltf::Node& node : model.nodes)
        if (node.skin >= 0) used.insert(node.skin);
    std::set<int> old_joints, kept_joints;
    for (size_t k = 0; k < model.skins.size(); ++k)
        for (int joint : model.skins[k].joints)
            (used.count(int(k)) || !replaced_skins.count(int(k)) ? kept_joints : old_joints).insert(joint);
    // Whether node n or a node below it shows or drives anything: an unconverted mesh, a camera, an
    // extension (a light), a joint of a skin that stays, or a converted node's children.
    std::map<int, bool> matters;
    std::function<bool(int, int)> mattersBelow = [&](int n, int depth) -> bool {
        if (n < 0 || size_t(n) >= model.nodes.size() || depth > int(model.nodes.size())) return true;
        auto it = matters.find(n);
        if (it != matters.end()) return it->second;
        const tinygltf::Node& node = model.nodes[size_t(n)];
        bool result = (node.mesh >= 0 && !converted_nodes.count(n)) || node.camera >= 0 ||
                      !node.extensions.empty() || kept_joints.count(n) > 0;
        for (int child : node.children) result = mattersBelow(child, depth + 1) || result;
        matters[n] = result;
        return result;
    };
    std::set<int> stilled;
    for (int joint : old_joints)
        if (!mattersBelow(joint, 0)) stilled.insert(joint);
    for (tinygltf::Animation& animation : model.animations)
        animation.channels.erase(std::remove_if(animation.channels.begin(), animation.channels.end(),
                                                [&](const tinygltf::AnimationChannel& channel) {
                                                    return stilled.count(channel.target_node) > 0;
                                                }),
                                 animation.channels.end());
    std::map<int, int> skin_map;
    std::vector<tinygltf::Skin> skins;
    for (size_t k = 0; k < model.skins.size(); ++k)
        if (used.count(int(k)) || !replaced_skins.count(int(k))) {
            skin_map[int(k)] = int(skins.size());
            skins.push_back(model.skins[k]);
        }
    model.skins = std::move(skins);
    for (tinygltf::Node& node : model.nodes)
        if (node.skin >= 0) node.skin = skin_map.at(node.skin);
}

}  // namespace hyperskin
