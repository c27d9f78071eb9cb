// hyperskin: one node with solved instances becomes a skinned node, step by step. API and license in hyperskin.h.
#include "export/export_internal.h"

#include "gltf/accessor_view.h"
#include "gltf/names.h"

#include <algorithm>

namespace hyperskin {
namespace {

// The joints of a node's skin: every instance's bones in primitive order, then the static joint where some
// primitive has no solve.
struct JointLayout {
    std::vector<int> offset;        // [o]: the first joint of instance ordered[o]
    std::set<int> converted_prims;  // the primitives of its solved instances
    int static_joint = -1;          // -1: every primitive is solved
    int type = kUByte;              // UNSIGNED_BYTE up to 256 joints, else UNSIGNED_SHORT
};

// One node while it becomes skinned.
struct SkinnedNode {
    NodeInstances instances;
    int mesh = -1;  // the mesh it shows (its own, or a copy)
    JointLayout joints;
    int skeleton = -1;  // the root of its bones
    SkinBuild skin;
};

// The mesh the node will show: its own, or a copy of it where another node keeps showing it or a converted node
// already owns it (the skinned mesh gets its own JOINTS/WEIGHTS and loses its morph targets). The copy is of the
// mesh as read: the owner's conversion may have quantized or reordered its vertices already.
int claimMesh(tinygltf::Model& model, int node, NodeConversion& conversion) {
    const int original_mesh = model.nodes[size_t(node)].mesh;
    bool copy = conversion.claimed_meshes.count(original_mesh) > 0;
    for (size_t n = 0; n < model.nodes.size(); ++n)
        if (int(n) != node && model.nodes[n].mesh == original_mesh && !conversion.converted_nodes.count(int(n)))
            copy = true;
    int mesh_index = original_mesh;
    if (copy) {
        model.meshes.push_back(conversion.source_meshes[size_t(original_mesh)]);
        mesh_index = int(model.meshes.size()) - 1;
    } else {
        conversion.claimed_meshes.insert(original_mesh);
    }
    model.nodes[size_t(node)].mesh = mesh_index;
    return mesh_index;
}

Status jointLayout(const ExportInput& input, const std::vector<InstanceSlot>& slots, const std::vector<size_t>& ordered,
                   const tinygltf::Mesh& mesh, JointLayout& joints) {
    joints.offset.assign(ordered.size(), 0);
    int joint_count = 0;
    for (size_t o = 0; o < ordered.size(); ++o) {
        const int prim = slots[ordered[o]].primitive;
        if (prim < 0 || size_t(prim) >= mesh.primitives.size())
            return Status::error(input.scene.meshes[ordered[o]].label + ": primitive " + std::to_string(prim) +
                                 " does not exist");
        if (!joints.converted_prims.insert(prim).second)
            return Status::error(input.scene.meshes[ordered[o]].label + ": primitive solved twice");
        joints.offset[o] = joint_count;
        joint_count += int(input.skinnings[ordered[o]].weights.rows());
    }
    if (joints.converted_prims.size() < mesh.primitives.size()) joints.static_joint = joint_count++;
    joints.type = joint_count <= 256 ? kUByte : kUShort;
    return Status{};
}

// Instance ordered[o] as a skinned primitive: its rest geometry (fitted normals, quantized, triangles and vertices
// reordered for meshopt), its bones as joints of the node's skin, JOINTS/WEIGHTS, and the bones' channels.
Status convertInstance(const ExportInput& input, tinygltf::Model& model, int buffer, size_t o, SkinnedNode& node,
                       NodeConversion& conversion, AccessorRoles& roles, std::vector<std::string>* warnings) {
    const ExportSettings& settings = input.settings;
    const size_t m = node.instances.ordered[o];
    const AnimatedMesh& am = input.scene.meshes[m];
    const Skinning& skinning = input.skinnings[m];
    const int V = int(am.rest.cols());
    const int prim = conversion.slots[m].primitive;
    tinygltf::Primitive& primitive = model.meshes[size_t(node.mesh)].primitives[size_t(prim)];
    auto position = primitive.attributes.find("POSITION");
    if (position == primitive.attributes.end() || model.accessors[size_t(position->second)].count != size_t(V))
        return Status::error(am.label + ": POSITION does not have " + std::to_string(V) + " vertices");
    // The NORMAL fitted to the skin (fitRestNormals) in place of the input's; quantized below like it.
    replaceNormals(model, buffer, skinning, V, primitive);
    // Quantized positions: POSITION = dequantize^-1 * original; the inverse bind matrices undo it (a skinned mesh
    // ignores its node's transform, so the joints are the only place for it).
    Eigen::Matrix4d dequantize = Eigen::Matrix4d::Identity();
    if (quantizesPositions(am, settings)) {
        Status status = quantizeGeometry(model, buffer, primitive, am.label, settings.position_bits, dequantize);
        if (!status.ok) return status;
    }
    node.instances.dequantize[o] = dequantize;
    const bool meshopt = settings.compression == Compression::meshopt;
    if (meshopt) {
        Status status = optimizeTriangles(model, buffer, primitive, am.label, settings.reorder_vertices);
        if (!status.ok) return status;
    }

    std::vector<BoneKeys> bones;
    Status status = boneKeys(am, skinning, settings.rigid, bones, warnings);
    if (!status.ok) return status;
    // Whether the inverse bind matrices' 3x3 part (bind * dequantize) is a rotation, which Blender takes as it is.
    const Eigen::Matrix3d bind3 = (am.bind * dequantize).topLeftCorner<3, 3>();
    const bool rigid_bind = (bind3.transpose() * bind3 - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() < 1e-6;
    const BoneNodes bone_nodes =
        addBoneNodes(model, bones, settings.rigid, rigid_bind, node.skeleton, conversion.bone_counter);
    for (size_t j = 0; j < bones.size(); ++j) {
        Eigen::Affine3d untranslate = Eigen::Affine3d::Identity();
        untranslate.translate(-bones[j].pivot);
        node.skin.addJoint(bone_nodes.joint[j], untranslate.matrix() * am.bind * dequantize);
        if (bone_nodes.joint[j] != bone_nodes.twist[j])
            node.skin.bind_only.emplace_back(bone_nodes.bone[j], bindJoint(bones[j]));
    }

    status = addSkinAttributes(model, buffer, am, skinning, m < input.quantized.size() ? &input.quantized[m] : nullptr,
                               node.joints.offset[o], node.joints.type, primitive, roles.skin, warnings);
    if (!status.ok) return status;
    // A skin moves positions, normals and tangents; a target's other attributes (UVs, colours) animate nothing it
    // could carry, so the user is told they stop moving.
    std::set<std::string> lost;
    for (const auto& target : primitive.targets)
        for (const auto& [name, accessor] : target)
            if (name != "POSITION" && name != "NORMAL" && name != "TANGENT") lost.insert(name);
    if (!lost.empty()) {
        std::string names;
        for (const std::string& name : lost) names += (names.empty() ? "" : ", ") + name;
        warn(warnings, am.label + ": the morph targets also animate " + names +
                           "; a skin moves only positions, normals and tangents, so those stay at their rest values");
    }
    primitive.targets.clear();
    if (meshopt && settings.reorder_vertices) {
        status = reorderVertices(model, buffer, primitive, am.label, roles.skin, conversion.vertex_order[m]);
        if (!status.ok) return status;
    }
    conversion.solved.push_back(SolvedPrimitive{node.mesh, prim, am.label});
    return addJointChannels(model, buffer, am, skinning, input.scene.document != nullptr, bones, bone_nodes,
                            settings.rigid, roles);
}

// Primitives without a solve: bound to the static joint (identity under the skeleton, IBM = the node's bind
// matrix), because every primitive of a skinned mesh needs JOINTS_0/WEIGHTS_0; their default morphs baked in.
Status bindStaticPrimitives(const ExportInput& input, tinygltf::Model& model, int buffer, SkinnedNode& node,
                            const std::vector<double>& default_weights, AccessorRoles& roles,
                            std::vector<std::string>* warnings) {
    tinygltf::Node static_node;
    static_node.name = "hs_static_joint";
    model.nodes.push_back(static_node);
    const int static_index = int(model.nodes.size()) - 1;
    model.nodes[size_t(node.skeleton)].children.push_back(static_index);
    node.skin.addJoint(static_index, input.scene.meshes[node.instances.ordered.front()].bind);
    tinygltf::Mesh& mesh = model.meshes[size_t(node.mesh)];
    for (size_t p = 0; p < mesh.primitives.size(); ++p) {
        if (node.joints.converted_prims.count(int(p))) continue;
        tinygltf::Primitive& primitive = mesh.primitives[p];
        const std::string what = node.instances.label + " primitive " + std::to_string(p);
        Status status = bakeStaticMorphs(model, buffer, primitive, default_weights, what);
        if (!status.ok) return status;
        primitive.targets.clear();
        for (auto it = primitive.attributes.begin(); it != primitive.attributes.end();)
            it = isJointsOrWeights(it->first) ? primitive.attributes.erase(it) : std::next(it);
        auto position = primitive.attributes.find("POSITION");
        if (position == primitive.attributes.end()) {
            warn(warnings, what + " has no POSITION; it is left without joints");
            continue;
        }
        const size_t count = model.accessors[size_t(position->second)].count;
        bindToJoint(model, buffer, count, node.joints.static_joint, node.joints.type, primitive, roles.skin);
    }
    // The static joint holds the rest pose; TRS animation of the node no longer moves these parts.
    bool node_animated = false;
    for (const tinygltf::Animation& animation : model.animations)
        for (const tinygltf::AnimationChannel& channel : animation.channels)
            node_animated |= channel.target_node == node.instances.node && channel.target_path != "weights";
    if (node_animated)
        warn(warnings, node.instances.label + ": the primitives that were not solved stay at the rest pose; "
                                              "the node's own animation no longer moves them");
    return Status{};
}

// The mesh has no morph targets left: nor default weights, target names, the node's weights or their channels.
void clearMorphTargets(tinygltf::Model& model, int node, tinygltf::Mesh& mesh) {
    for (tinygltf::Primitive& primitive : mesh.primitives) {
        primitive.targets.clear();
        if (primitive.mode < 0) primitive.mode = TINYGLTF_MODE_TRIANGLES;  // tinygltf's "unset"
    }
    mesh.weights.clear();
    if (mesh.extras.IsObject() && mesh.extras.Has("targetNames")) {
        tinygltf::Value::Object extras = mesh.extras.Get<tinygltf::Value::Object>();
        extras.erase("targetNames");
        mesh.extras = extras.empty() ? tinygltf::Value() : tinygltf::Value(std::move(extras));
    }
    model.nodes[size_t(node)].weights.clear();
    removeChannels(model, node, {"weights"});
}

// Whether the node's scale channels may mirror it: unless one is LINEAR or STEP with every key component above 0,
// some component may change sign between keys (a CUBICSPLINE tangent may overshoot through 0).
bool scaleMayMirror(const tinygltf::Model& model, int node) {
    bool may_mirror = false;
    for (const tinygltf::Animation& animation : model.animations)
        for (const tinygltf::AnimationChannel& channel : animation.channels) {
            if (channel.target_node != node || channel.target_path != "scale") continue;
            if (channel.sampler < 0 || size_t(channel.sampler) >= animation.samplers.size()) {
                may_mirror = true;
                continue;
            }
            const tinygltf::AnimationSampler& sampler = animation.samplers[size_t(channel.sampler)];
            std::vector<double> keys;
            int components = 0;
            std::string error;
            may_mirror |= sampler.interpolation == "CUBICSPLINE" ||
                          !readAccessor(model, sampler.output, keys, components, error) ||
                          !std::all_of(keys.begin(), keys.end(), [](double v) { return v > 0; });
        }
    return may_mirror;
}

// A skinned mesh ignores its node's transform (the joints carry the world pose), so a node whose transform places
// nothing else drops it and its translation, rotation and scale channels, which viewers and validators would flag.
// It stays where something else depends on it: children, a camera, an extension (a light), a skin that has the
// node as a joint; and where it mirrors (negative determinant, or a scale channel that may): engines take the
// winding order of the triangles from the sign of the node's global determinant, skinned or not, and the skin
// mirrors the vertices as the node did, so without it every face would turn inside out.
void dropNodeTransform(tinygltf::Model& model, int node_index) {
    tinygltf::Node& node = model.nodes[size_t(node_index)];
    bool mirrors = scaleMayMirror(model, node_index);
    if (node.matrix.size() == 16)
        mirrors = Eigen::Map<const Eigen::Matrix4d>(node.matrix.data()).topLeftCorner<3, 3>().determinant() < 0;
    else if (node.scale.size() == 3)
        mirrors |= node.scale[0] * node.scale[1] * node.scale[2] < 0;
    bool joint = false;
    for (const tinygltf::Skin& other : model.skins)
        joint |= std::find(other.joints.begin(), other.joints.end(), node_index) != other.joints.end();
    if (!node.children.empty() || node.camera >= 0 || !node.extensions.empty() || joint || mirrors) return;
    node.translation.clear();
    node.rotation.clear();
    node.scale.clear();
    node.matrix.clear();
    removeChannels(model, node_index, {"translation", "rotation", "scale"});
}

// Shows the skeleton in every scene that shows the node (scene 0 if none does).
void showSkeleton(tinygltf::Model& model, int node, int skeleton) {
    bool shown = false;
    for (tinygltf::Scene& gltf_scene : model.scenes) {
        std::vector<int> stack(gltf_scene.nodes.begin(), gltf_scene.nodes.end());
        std::set<int> seen;
        bool contains = false;
        while (!stack.empty() && !contains) {
            const int n = stack.back();
            stack.pop_back();
            if (n < 0 || size_t(n) >= model.nodes.size() || !seen.insert(n).second) continue;
            contains = n == node;
            for (int child : model.nodes[size_t(n)].children) stack.push_back(child);
        }
        if (contains) {
            gltf_scene.nodes.push_back(skeleton);
            shown = true;
        }
    }
    if (!shown && !model.scenes.empty()) model.scenes[0].nodes.push_back(skeleton);
}

}  // namespace

Status convertNode(const ExportInput& input, int node_index, const std::vector<size_t>& instances,
                   tinygltf::Model& model, int buffer, NodeConversion& conversion, AccessorRoles& roles,
                   std::vector<std::string>* warnings) {
    SkinnedNode node;
    const std::string& node_name = model.nodes[size_t(node_index)].name;
    node.instances.node = node_index;
    node.instances.label = "node " + quote(node_name.empty() ? std::to_string(node_index) : node_name);
    const int original_mesh = model.nodes[size_t(node_index)].mesh;
    if (original_mesh < 0 || size_t(original_mesh) >= model.meshes.size())
        return Status::error(node.instances.label + ": has no mesh");
    node.mesh = claimMesh(model, node_index, conversion);
    const std::vector<double> default_weights = !model.nodes[size_t(node_index)].weights.empty()
                                                    ? model.nodes[size_t(node_index)].weights
                                                    : model.meshes[size_t(node.mesh)].weights;
    node.instances.ordered = instances;
    std::sort(node.instances.ordered.begin(), node.instances.ordered.end(),
              [&](size_t a, size_t b) { return conversion.slots[a].primitive < conversion.slots[b].primitive; });
    node.instances.dequantize.assign(instances.size(), Eigen::Matrix4d::Identity());
    Status status = jointLayout(input, conversion.slots, node.instances.ordered, model.meshes[size_t(node.mesh)],
                                node.joints);
    if (!status.ok) return status;

    tinygltf::Node skeleton;
    skeleton.name = "hs_skeleton";
    model.nodes.push_back(skeleton);
    node.skeleton = int(model.nodes.size()) - 1;
    node.skin.skin.name = "hs_skin";
    node.skin.skin.skeleton = node.skeleton;
    for (size_t o = 0; o < node.instances.ordered.size(); ++o) {
        status = convertInstance(input, model, buffer, o, node, conversion, roles, warnings);
        if (!status.ok) return status;
    }
    if (node.joints.static_joint >= 0) {
        status = bindStaticPrimitives(input, model, buffer, node, default_weights, roles, warnings);
        if (!status.ok) return status;
    }
    tinygltf::Mesh& mesh = model.meshes[size_t(node.mesh)];  // model.meshes does not grow below
    clearMorphTargets(model, node_index, mesh);
    status = addResidualTargets(input, model, buffer, conversion.slots, conversion.vertex_order, node.instances, mesh,
                                roles);
    if (!status.ok) return status;
    dropNodeTransform(model, node_index);

    node.skin.finish();
    tinygltf::Skin& skin = node.skin.skin;
    skin.inverseBindMatrices =
        appendAccessor(model, buffer, node.skin.inverse_binds, kFloat, TINYGLTF_TYPE_MAT4, false, -1, false);
    roles.inverse_binds.insert(skin.inverseBindMatrices);
    model.skins.push_back(skin);
    model.nodes[size_t(node_index)].skin = int(model.skins.size()) - 1;
    showSkeleton(model, node_index, node.skeleton);
    return Status{};
}

}  // namespace hyperskin
