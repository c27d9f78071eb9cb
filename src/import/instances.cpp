// hyperskin: the primitive instances of a glTF scene (node, mesh primitive, skin) and the frames each is
// evaluated at. API and license in hyperskin.h.
#include "import/import.h"

#include "gltf/accessors.h"
#include "gltf/names.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>

namespace hyperskin {

namespace {

using tinygltf::Model;

// The skin of a skinned instance: its joints and inverse bind matrices (finite), and every weighted joint
// index below the joint count.
Status bindSkin(const Validator& val, const Model& m, int skin_index, Instance& inst) {
    const PrimitiveData& data = *inst.data;
    const auto& skin = m.skins[size_t(skin_index)];
    inst.joint_nodes = skin.joints;
    inst.inverse_bind.assign(skin.joints.size(), Eigen::Matrix4d::Identity());
    if (skin.inverseBindMatrices >= 0) {
        std::vector<double> ibm;
        decodeAccessor(m, skin.inverseBindMatrices, ibm);
        if (!allFinite(ibm))
            return val.error(quoted("skin", skin.name, skin_index), "inverse bind matrices are not finite");
        for (size_t j = 0; j < skin.joints.size(); ++j)
            inst.inverse_bind[j] = Eigen::Map<const Eigen::Matrix4d>(ibm.data() + 16 * j);
    }
    const size_t per_vertex = size_t(4 * data.sets);
    for (size_t k = 0; k < data.joints.size(); ++k)
        if (data.weights[k] != 0 && data.joints[k] >= skin.joints.size())
            return val.error(inst.label, "JOINTS_" + std::to_string(k % per_vertex / 4) + " of vertex " +
                                             std::to_string(k / per_vertex) + " is joint " +
                                             std::to_string(data.joints[k]) + ", not below the " +
                                             std::to_string(skin.joints.size()) + " joints of its skin");
    return {};
}

// Union of the key times of the channels of `animation` that move the instance; empty if none.
ClipPlan planClip(const Instance& inst, const AnimationData& a, int animation) {
    ClipPlan plan;
    plan.clip.animation = animation;
    plan.clip.name = a.name;
    auto drives = [&](const ChannelData& ch) {
        return ch.path == Path::kWeights ? ch.node == inst.node : inst.drives_trs[size_t(ch.node)] != 0;
    };
    bool step = true;
    for (const ChannelData& ch : a.channels) {
        if (!drives(ch)) continue;
        const SamplerData& s = a.samplers[size_t(ch.sampler)];
        plan.times.insert(plan.times.end(), s.times.begin(), s.times.end());
        if (s.interpolation != Interpolation::kStep) step = false;
    }
    // A STEP channel among interpolated ones jumps at its keys, where the written joints (LINEAR) would blend
    // from the key before: a frame at the float just below each key that changes the value holds the value
    // before the jump, so that the output jumps there too.
    if (!step)
        for (const ChannelData& ch : a.channels) {
            const SamplerData& s = a.samplers[size_t(ch.sampler)];
            if (!drives(ch) || s.interpolation != Interpolation::kStep) continue;
            const size_t width = size_t(ch.width);
            for (size_t k = 1; k < s.times.size(); ++k)
                if (!std::equal(s.values.begin() + (k - 1) * width, s.values.begin() + k * width,
                                s.values.begin() + k * width))
                    plan.times.push_back(std::nextafter(s.times[k], -std::numeric_limits<float>::infinity()));
        }
    std::sort(plan.times.begin(), plan.times.end());
    plan.times.erase(std::unique(plan.times.begin(), plan.times.end()), plan.times.end());
    plan.clip.frame_count = int(plan.times.size());
    plan.clip.step = step && !plan.times.empty();
    return plan;
}

// Instance k's plans at the reference's sample times (settings.sample), its clips matched to `animations`.
Status sampledPlans(const std::string& file, const Instance& inst, size_t k,
                    const std::vector<AnimationData>& animations, const SampleTimes& sample,
                    std::vector<ClipPlan>& plans) {
    const Eigen::VectorXf& times = sample.times_per_mesh[k];
    for (ClipRange clip : sample.clips_per_mesh[k]) {
        // A candidate that left out or reordered animations (hyperskin leaves out those that animated
        // only what the skin replaced): a clip whose index shows another name is found by its name,
        // where exactly one animation has it.
        const bool same_name = clip.animation >= 0 && clip.animation < int(animations.size()) &&
                               animations[size_t(clip.animation)].name == clip.name;
        if (!same_name && !clip.name.empty()) {
            int found = -1, named = 0;
            for (size_t a = 0; a < animations.size(); ++a)
                if (animations[a].name == clip.name) found = int(a), ++named;
            if (named == 1) clip.animation = found;
        }
        if (clip.animation < 0 || clip.animation >= int(animations.size()))
            return Status::error(file + ": candidate has " + std::to_string(animations.size()) +
                                 " animations, reference clip needs animation " + std::to_string(clip.animation));
        if (clip.first_frame < 0 || clip.frame_count < 0 || clip.first_frame + clip.frame_count > times.size())
            return Status::error(file + ": " + inst.label + ": reference clip frames " +
                                 std::to_string(clip.first_frame) + ".." +
                                 std::to_string(clip.first_frame + clip.frame_count) + " exceed its " +
                                 std::to_string(times.size()) + " sample times");
        ClipPlan plan;
        plan.clip = clip;
        plan.times.assign(times.data() + clip.first_frame, times.data() + clip.first_frame + clip.frame_count);
        plans.push_back(std::move(plan));
    }
    return {};
}

}  // namespace

Status buildInstances(const Validator& val, const Model& m, const ImportSettings& settings,
                      const std::vector<double>& storage_ratio, const std::vector<int>& parent,
                      const std::vector<int>& order, std::vector<Instance>& instances, DecodedPrimitives& decoded,
                      std::vector<std::string>* warnings) {
    const size_t N = m.nodes.size();
    double decoded_bytes = 0;
    std::map<int, SkinWeightNotes> weight_notes;  // per skinned mesh
    for (size_t n = 0; n < N; ++n) {
        const auto& node = m.nodes[n];
        if (node.mesh < 0) continue;
        const auto& mesh = m.meshes[size_t(node.mesh)];
        for (size_t p = 0; p < mesh.primitives.size(); ++p) {
            const auto& prim = mesh.primitives[p];
            if (attribute(prim.attributes, "POSITION") < 0) {
                if (warnings)
                    warnings->push_back("ignoring primitive " + std::to_string(p) + " of " + meshName(m, node.mesh) +
                                        " because it has no POSITION");
                continue;
            }
            Instance inst;
            inst.node = int(n);
            inst.mesh = node.mesh;
            inst.primitive = int(p);
            inst.label = instanceLabel(m, inst.node, inst.mesh, inst.primitive);
            auto& data = decoded[{inst.mesh, inst.primitive}];
            if (!data) {
                data = std::make_shared<PrimitiveData>();
                Status st = decodePrimitive(val, m, inst.mesh, inst.primitive, settings.max_bytes, storage_ratio,
                                            settings.normals, decoded_bytes, *data);
                if (!st.ok) return st;
            }
            inst.data = data;
            inst.skinned = node.skin >= 0 && data->sets > 0;
            if (inst.skinned && !data->weights_read) {
                readSkinWeightsAsThree(m, prim, *data, weight_notes[inst.mesh]);
                data->weights_read = true;
            }
            inst.drives_trs.assign(N, 0);
            std::vector<int> roots = {inst.node};
            if (inst.skinned) {
                Status st = bindSkin(val, m, node.skin, inst);
                if (!st.ok) return st;
                roots = inst.joint_nodes;
            }
            for (int r : roots)
                for (int x = r; x >= 0 && !inst.drives_trs[size_t(x)]; x = parent[size_t(x)])
                    inst.drives_trs[size_t(x)] = 1;
            for (int x : order)
                if (inst.drives_trs[size_t(x)]) inst.pose_nodes.push_back(x);
            instances.push_back(std::move(inst));
        }
    }
    for (const auto& [mesh, notes] : weight_notes) {
        const std::string warning = skinWeightWarning(meshName(m, mesh), notes);
        if (warnings && !warning.empty()) warnings->push_back(warning);
    }
    return {};
}

Status planFrames(const std::string& file, const std::vector<Instance>& instances,
                  const std::vector<AnimationData>& animations, const DecodedPrimitives& decoded,
                  const ImportSettings& settings, std::vector<std::vector<ClipPlan>>& plans) {
    const SampleTimes* sample = settings.sample;
    if (sample) {
        if (sample->times_per_mesh.size() != instances.size() || sample->clips_per_mesh.size() != instances.size())
            return Status::error(file + ": candidate has " + std::to_string(instances.size()) +
                                 " primitive instances, reference has " +
                                 std::to_string(sample->times_per_mesh.size()));
    }
    plans.assign(instances.size(), {});
    // Memory for the evaluation: the dense morph targets plus every instance's frames (and their normals).
    double total_bytes = 0;
    for (const auto& entry : decoded)
        total_bytes += double(entry.second->targets.size() + entry.second->normal_targets.size()) *
                       double(entry.second->base.cols()) * 12.0;
    for (size_t k = 0; k < instances.size(); ++k) {
        const Instance& inst = instances[k];
        if (sample) {
            Status st = sampledPlans(file, inst, k, animations, *sample, plans[k]);
            if (!st.ok) return st;
        } else {
            for (size_t a = 0; a < animations.size(); ++a) {
                ClipPlan plan = planClip(inst, animations[a], int(a));
                if (!plan.times.empty()) plans[k].push_back(std::move(plan));
            }
        }
        size_t F = 0;
        for (const ClipPlan& plan : plans[k]) F += plan.times.size();
        total_bytes += double(F) * double(inst.data->base.cols()) * 12.0 * (inst.data->normals.cols() ? 2 : 1);
    }
    if (total_bytes > double(settings.max_bytes))
        return Status::error(file + ": evaluating the frames needs " + formatBytes(int64_t(total_bytes)) +
                             ", more than the memory limit of " + formatBytes(settings.max_bytes));
    return {};
}

}  // namespace hyperskin
