// hyperskin: joint and morph-weight channels, and the animations tidied after the skin. API and license in hyperskin.h.
#include "export/export_internal.h"

#include "gltf/names.h"

#include <algorithm>
#include <cctype>
#include <map>

namespace hyperskin {
namespace {

// Scale / joint-rotation channels whose keys all lie this close to the default (1 / identity) are
// left out: the node default gives the same pose.
constexpr double kDefaultTolerance = 1e-7;

// How far Blender may show a vertex from three.js between keys (keyPieces), as a fraction of the instance's rest
// diagonal: half the 1e-4 that the engine-agreement tests allow, which leaves the rest to float rounding (Blender
// evaluates in float32: about 3e-6 at keys) and to the sampling of keyPieces.
constexpr double kEngineGap = 5e-5;

// The JSON pointer of a KHR_animation_pointer channel ("" for any other channel).
std::string animationPointer(const tinygltf::AnimationChannel& channel) {
    auto it = channel.target_extensions.find("KHR_animation_pointer");
    if (channel.target_path != "pointer" || it == channel.target_extensions.end() || !it->second.IsObject() ||
        !it->second.Has("pointer") || !it->second.Get("pointer").IsString())
        return "";
    return it->second.Get("pointer").Get<std::string>();
}

// Whether pointer is prefix + a decimal index + suffix (or suffix + "/..."), e.g. "/nodes/3/weights"; the index.
bool pointerIndex(const std::string& pointer, const std::string& prefix, const std::string& suffix, int& index) {
    if (pointer.compare(0, prefix.size(), prefix) != 0) return false;
    size_t end = prefix.size();
    while (end < pointer.size() && std::isdigit(static_cast<unsigned char>(pointer[end]))) ++end;
    if (end == prefix.size() || end - prefix.size() > 9 || pointer.compare(end, suffix.size(), suffix) != 0)
        return false;
    const size_t rest = end + suffix.size();
    if (rest != pointer.size() && pointer[rest] != '/') return false;
    index = std::stoi(pointer.substr(prefix.size(), end - prefix.size()));
    return true;
}

// Whether a mesh of the model still has morph targets.
bool meshHasTargets(const tinygltf::Model& model, int mesh) {
    if (mesh < 0 || size_t(mesh) >= model.meshes.size()) return false;
    for (const tinygltf::Primitive& primitive : model.meshes[size_t(mesh)].primitives)
        if (!primitive.targets.empty()) return true;
    return false;
}

// A sampler of `input` (key times) and `output`, and the channel that plays it on node.path.
void addChannel(tinygltf::Animation& animation, int input, int output, const std::string& interpolation, int node,
                const char* path) {
    tinygltf::AnimationSampler sampler;
    sampler.input = input;
    sampler.output = output;
    sampler.interpolation = interpolation;
    animation.samplers.push_back(sampler);
    tinygltf::AnimationChannel channel;
    channel.sampler = int(animation.samplers.size()) - 1;
    channel.target_node = node;
    channel.target_path = path;
    animation.channels.push_back(channel);
}

// The clip's key times with `pieces[k] - 1` more keys evenly between keys k and k + 1.
std::vector<float> pieceTimes(const Eigen::VectorXf& times, size_t first, size_t count,
                              const std::vector<int>& pieces) {
    std::vector<float> out;
    for (size_t k = first; k < first + count; ++k) {
        out.push_back(times(Eigen::Index(k)));
        if (k + 1 == first + count) break;
        const double t0 = times(Eigen::Index(k)), t1 = times(Eigen::Index(k + 1));
        const int n = pieces[k - first];
        for (int i = 1; i < n; ++i) out.push_back(float(t0 + (t1 - t0) * i / n));
    }
    return out;
}

// One bone's channel values over a clip: translation and scale at its keys; R1 and R2 at its keys and at the keys
// that keyPieces puts between them, on three.js's slerp (sampleBone).
struct BoneValues {
    std::vector<float> translation, scale, rotation, joint_rotation;
    bool scaled = false, twisted = false;  // scale / R2 leave the node's own value somewhere

    BoneValues(const BoneKeys& bone, size_t first, size_t count, const std::vector<int>& pieces) {
        for (size_t k = first; k < first + count; ++k) {
            for (int r = 0; r < 3; ++r) translation.push_back(float(bone.translation[k](r)));
            for (int r = 0; r < 3; ++r) scale.push_back(float(bone.scale[k](r)));
            const int n = k + 1 < first + count ? pieces[k - first] : 1;
            for (int i = 0; i < n; ++i) {
                const BoneSample sample = sampleBone(bone, k, double(i) / n);
                for (int r = 0; r < 4; ++r) rotation.push_back(float(sample.rotation.coeffs()(r)));  // x y z w
                for (int r = 0; r < 4; ++r) joint_rotation.push_back(float(sample.joint_rotation.coeffs()(r)));
            }
            // A channel is left out only where its keys stay at the node's own value, which engines show then.
            scaled |= (bone.scale[k] - bone.rest_scale).cwiseAbs().maxCoeff() > kDefaultTolerance;
            twisted |= (bone.rest_joint_rotation.conjugate() * bone.joint_rotation[k]).vec().norm() > kDefaultTolerance;
        }
    }
};

}  // namespace

Status addJointChannels(tinygltf::Model& model, int buffer, const AnimatedMesh& mesh, const Skinning& skinning,
                        bool from_document, const std::vector<BoneKeys>& bones, const BoneNodes& nodes, bool rigid,
                        AccessorRoles& roles) {
    const double diagonal =
        mesh.rest.cols() ? double((mesh.rest.rowwise().maxCoeff() - mesh.rest.rowwise().minCoeff()).norm()) : 0.0;
    for (const ClipRange& clip : mesh.clips) {
        if (size_t(clip.animation) >= model.animations.size()) {
            if (from_document)
                return Status::error(mesh.label + ": clip " + quote(clip.name) + " names animation " +
                                     std::to_string(clip.animation) + ", but the file has " +
                                     std::to_string(model.animations.size()));
            model.animations.resize(size_t(clip.animation) + 1);
        }
        tinygltf::Animation& animation = model.animations[size_t(clip.animation)];
        if (!from_document && animation.name.empty()) animation.name = clip.name;
        const size_t first = size_t(clip.first_frame), count = size_t(clip.frame_count);
        const std::string interpolation = clip.step ? "STEP" : "LINEAR";
        // Key times: the clip's for translation and scale, which Blender interpolates as three.js does; with the
        // keys Blender needs between them for the rotations (STEP keys jump in every engine alike).
        const std::vector<int> whole(count > 1 ? count - 1 : 0, 1);
        const std::vector<int> pieces =
            clip.step ? whole : keyPieces(mesh, skinning, bones, first, count, kEngineGap * diagonal);
        const int input = appendAccessor(model, buffer, pieceTimes(mesh.times, first, count, whole), kFloat,
                                         TINYGLTF_TYPE_SCALAR, false, -1, true);
        roles.animation.insert(input);
        int rotation_input = input;
        if (pieces != whole) {
            rotation_input = appendAccessor(model, buffer, pieceTimes(mesh.times, first, count, pieces), kFloat,
                                            TINYGLTF_TYPE_SCALAR, false, -1, true);
            roles.animation.insert(rotation_input);
        }
        auto keys = [&](int times, int node, const char* path, const std::vector<float>& values, int type,
                        std::set<int>& kind) {
            const int output = appendAccessor(model, buffer, values, kFloat, type, false, -1, false);
            roles.animation.insert(output);
            kind.insert(output);
            addChannel(animation, times, output, interpolation, node, path);
        };
        for (size_t j = 0; j < bones.size(); ++j) {
            const BoneValues values(bones[j], first, count, pieces);
            keys(input, nodes.bone[j], "translation", values.translation, TINYGLTF_TYPE_VEC3, roles.translations);
            keys(rotation_input, nodes.bone[j], "rotation", values.rotation, TINYGLTF_TYPE_VEC4, roles.rotations);
            if (values.scaled && !rigid)
                keys(input, nodes.bone[j], "scale", values.scale, TINYGLTF_TYPE_VEC3, roles.scales);
            if (values.twisted && !rigid)
                keys(rotation_input, nodes.twist[j], "rotation", values.joint_rotation, TINYGLTF_TYPE_VEC4,
                     roles.rotations);
        }
    }
    return Status{};
}

void addWeightChannel(tinygltf::Model& model, int buffer, tinygltf::Animation& animation, int node, bool step,
                      const std::vector<float>& times, const std::vector<float>& weights, AccessorRoles& roles) {
    const int input = appendAccessor(model, buffer, times, kFloat, TINYGLTF_TYPE_SCALAR, false, -1, true);
    const int output = appendAccessor(model, buffer, weights, kFloat, TINYGLTF_TYPE_SCALAR, false, -1, false);
    roles.animation.insert(input);
    roles.animation.insert(output);
    addChannel(animation, input, output, step ? "STEP" : "LINEAR", node, "weights");
}

void removeChannels(tinygltf::Model& model, int node, const std::set<std::string>& paths) {
    for (tinygltf::Animation& animation : model.animations)
        animation.channels.erase(std::remove_if(animation.channels.begin(), animation.channels.end(),
                                                [&](const tinygltf::AnimationChannel& channel) {
                                                    return channel.target_node == node &&
                                                           paths.count(channel.target_path) > 0;
                                                }),
                                 animation.channels.end());
}

// KHR_animation_pointer channels are carried over as they are (node, material, camera and light indices do not
// change), except those that animate the morph weights of a mesh that no longer has targets ("/nodes/N/weights"
// of a converted node, "/meshes/M/weights" of its mesh): they would point at nothing.
void dropDanglingPointerChannels(tinygltf::Model& model, std::vector<std::string>* warnings) {
    for (size_t a = 0; a < model.animations.size(); ++a) {
        tinygltf::Animation& animation = model.animations[a];
        for (size_t c = 0; c < animation.channels.size();) {
            const tinygltf::AnimationChannel& channel = animation.channels[c];
            const std::string pointer = animationPointer(channel);
            int index = -1;
            const bool weights_of_node = pointerIndex(pointer, "/nodes/", "/weights", index);
            const bool dangling =
                weights_of_node ? size_t(index) < model.nodes.size() &&
                                      !meshHasTargets(model, model.nodes[size_t(index)].mesh)
                                : pointerIndex(pointer, "/meshes/", "/weights", index) &&
                                      size_t(index) < model.meshes.size() && !meshHasTargets(model, index);
            if (!dangling) {
                ++c;
                continue;
            }
            warn(warnings, "animation " + std::to_string(a) + " " + quote(animation.name) +
                               ": KHR_animation_pointer channel " + quote(pointer) +
                               " animates morph weights of a mesh that has none left (the skin replaced its targets; "
                               "hyperskin does not evaluate pointer channels, so that motion is not in the skin); it "
                               "is left out");
            animation.channels.erase(animation.channels.begin() + std::ptrdiff_t(c));
        }
    }
}

// Samplers no channel uses any more (the removed weight channels) go; so do empty animations, which renumbers the
// ones after them (a counts them as they are now, input as in the input).
Status compactAnimations(tinygltf::Model& model, bool from_document, std::vector<int>& animation_index,
                         std::vector<std::string>* warnings) {
    animation_index.assign(model.animations.size(), -1);
    for (size_t a = 0, input = 0; a < model.animations.size(); ++input) {
        tinygltf::Animation& animation = model.animations[a];
        std::map<int, int> sampler_map;
        std::vector<tinygltf::AnimationSampler> samplers;
        for (tinygltf::AnimationChannel& channel : animation.channels) {
            if (!sampler_map.count(channel.sampler)) {
                if (channel.sampler < 0 || size_t(channel.sampler) >= animation.samplers.size())
                    return Status::error("animation " + quote(animation.name) + ": channel names sampler " +
                                         std::to_string(channel.sampler) + ", which does not exist");
                sampler_map[channel.sampler] = int(samplers.size());
                samplers.push_back(animation.samplers[size_t(channel.sampler)]);
            }
            channel.sampler = sampler_map[channel.sampler];
        }
        animation.samplers = std::move(samplers);
        if (animation.channels.empty()) {
            if (from_document)
                warn(warnings, "animation " + std::to_string(input) + " " + quote(animation.name) +
                                   " animated only what the skin replaced (morph weights, joints of the input skin, "
                                   "transforms of skinned nodes) and is left out");
            model.animations.erase(model.animations.begin() + std::ptrdiff_t(a));
        } else {
            animation_index[input] = int(a++);
        }
    }
    return Status{};
}

}  // namespace hyperskin
