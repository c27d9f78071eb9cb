// hyperskin tests: hyperskin's own evaluation of a glTF/GLB file written in the playback format of
// tests/support/three_playback.mjs (its header), so that tests/support/compare_playback.mjs can set it beside
// three.js's and Blender's playback of the same file (tests/engine/agreement_tests.cmake).
// Usage: hyperskin_sample_playback FILE.glb|FILE.gltf OUT.bin [--rate R] [--diagonal OUT.json]
//   --diagonal: also writes {"diagonal": D} (the key of `hyperskin compress --report`), which compare_playback.mjs
//   --report reads: D is the bounding-box diagonal of the file's animated instances together (every instance where
//   none is animated), each in the pose it shows without animation (stillPose). For a file that hyperskin wrote that
//   is the input's rest (or its still pose, where default weights hold a blend): the D of hyperskin's reports. Not
//   AnimatedMesh::rest, which for a skinned instance is its node's transform of POSITION: with --quantize-mesh, the
//   integers, whose scale the inverse bind matrices hold.
// Exits 0 on success, 1 when the library cannot read the file, 2 on bad usage or an unwritable OUT.bin.
//
// Times, per glTF animation (clip) in file order: the sorted union of the input times of its channels that target a
// node (as three.js makes tracks of those only); with --rate R also every float(i / R) from the first key to the
// last (the float rounding of three_playback.mjs, so that the lists are equal).
// Meshes: every primitive instance of importGltf with include_static (node order, then primitive order), with its
// node, mesh and primitive index, its vertices in the file's order and count; importGltf evaluates each at every
// clip's times (ImportSettings::sample), world space, with the clip's channels only (the other nodes at rest).
// Normals: AnimatedMesh::frame_normals where the file has NORMAL that its animation moves (hasFrameNormals),
// otherwise zero.
// API and license in include/hyperskin/hyperskin.h.
#include "gltf/accessors.h"
#include "gltf/document.h"

#include <hyperskin/hyperskin.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iostream>
#include <set>
#include <string>
#include <vector>

namespace {

using namespace hyperskin;

int usage() {
    std::cerr << "usage: hyperskin_sample_playback FILE.glb|FILE.gltf OUT.bin [--rate R] [--diagonal OUT.json]\n";
    return 2;
}

// A clip's times and, per time, whether it is one of its key times.
struct ClipTimes {
    std::vector<float> times;
    std::vector<uint8_t> is_key;
};

ClipTimes playTimes(const std::set<float>& keys, double rate) {
    ClipTimes clip;
    if (keys.empty()) return clip;
    std::set<float> every = keys;
    if (rate > 0) {
        const float first = *keys.begin(), last = *keys.rbegin();
        const int64_t begin = int64_t(std::floor(double(first) * rate)) - 1;
        const int64_t end = int64_t(std::ceil(double(last) * rate)) + 1;
        for (int64_t i = begin; i <= end; ++i) {
            const float t = float(double(i) / rate);
            if (t >= first && t <= last) every.insert(t);
        }
    }
    for (float t : every) {
        clip.times.push_back(t);
        clip.is_key.push_back(keys.count(t) ? 1 : 0);
    }
    return clip;
}

}  // namespace

int main(int argc, char** argv) {
    std::vector<std::string> args(argv + 1, argv + argc);
    double rate = 0;
    const auto at = std::find(args.begin(), args.end(), "--rate");
    if (at != args.end()) {
        if (at + 1 == args.end()) return usage();
        char* end = nullptr;
        rate = std::strtod((at + 1)->c_str(), &end);
        if (*end != '\0' || !(rate > 0 && rate <= 100000)) return usage();
        args.erase(at, at + 2);
    }
    std::string diagonal_path;
    const auto diagonal_at = std::find(args.begin(), args.end(), "--diagonal");
    if (diagonal_at != args.end()) {
        if (diagonal_at + 1 == args.end()) return usage();
        diagonal_path = *(diagonal_at + 1);
        args.erase(diagonal_at, diagonal_at + 2);
    }
    if (args.size() != 2) return usage();
    const std::string file = args[0], out_path = args[1];

    Scene plain;
    ImportSettings plain_settings;
    plain_settings.include_static = true;
    Status status = importGltf(file, plain_settings, plain, nullptr);
    if (!status.ok || !plain.document) {
        std::cerr << file << ": hyperskin could not read it: " << status.message << "\n";
        return 1;
    }
    // The decoded model (compressed views and primitives are plain data in it).
    const tinygltf::Model& model = plain.document->model;
    std::vector<ClipTimes> clips;
    for (const tinygltf::Animation& animation : model.animations) {
        std::set<float> keys;
        for (const tinygltf::AnimationChannel& channel : animation.channels) {
            if (channel.target_node < 0 || channel.sampler < 0 || size_t(channel.sampler) >= animation.samplers.size())
                continue;
            std::vector<float> input;
            decodeAccessor(model, animation.samplers[size_t(channel.sampler)].input, input);
            keys.insert(input.begin(), input.end());
        }
        clips.push_back(playTimes(keys, rate));
    }

    // Every instance at every clip's times, one after the other.
    std::vector<float> all_times;
    std::vector<ClipRange> ranges;
    for (size_t a = 0; a < clips.size(); ++a) {
        if (clips[a].times.empty()) continue;
        ranges.push_back(ClipRange{int(a), "", int(all_times.size()), int(clips[a].times.size()), false});
        all_times.insert(all_times.end(), clips[a].times.begin(), clips[a].times.end());
    }
    SampleTimes sample;
    for (size_t m = 0; m < plain.meshes.size(); ++m) {
        sample.times_per_mesh.push_back(
            Eigen::Map<const Eigen::VectorXf>(all_times.data(), Eigen::Index(all_times.size())));
        sample.clips_per_mesh.push_back(ranges);
    }
    Scene scene;
    ImportSettings settings;
    settings.include_static = true;
    settings.normals = true;
    settings.sample = &sample;
    status = importGltf(file, settings, scene, nullptr);
    if (!status.ok) {
        std::cerr << file << ": hyperskin could not evaluate it at the playback times: " << status.message << "\n";
        return 1;
    }

    std::ofstream out(out_path, std::ios::binary);
    auto u32 = [&](uint32_t v) { out.write(reinterpret_cast<const char*>(&v), 4); };
    u32(uint32_t(scene.meshes.size()));
    for (const AnimatedMesh& mesh : scene.meshes) {
        const int32_t ids[3] = {mesh.node, mesh.mesh, mesh.primitive};
        out.write(reinterpret_cast<const char*>(ids), sizeof ids);
        u32(uint32_t(mesh.rest.cols()));
    }
    u32(uint32_t(clips.size()));
    for (size_t a = 0; a < clips.size(); ++a) {
        const ClipTimes& clip = clips[a];
        u32(uint32_t(clip.times.size()));
        out.write(reinterpret_cast<const char*>(clip.times.data()), std::streamsize(4 * clip.times.size()));
        for (size_t k = 0; k < clip.times.size(); ++k)
            for (const AnimatedMesh& mesh : scene.meshes) {
                const Eigen::Index V = mesh.rest.cols();
                // This clip's frames in the mesh (frames follow the sample's clip ranges).
                const ClipRange* range = nullptr;
                for (const ClipRange& r : mesh.clips)
                    if (r.animation == int(a)) range = &r;
                Eigen::Matrix3Xf xyz = stillPose(mesh), normals = Eigen::Matrix3Xf::Zero(3, V);
                if (range && range->frame_count == int(clip.times.size()) && mesh.frames.rows() > 0) {
                    const Eigen::Index f = range->first_frame + Eigen::Index(k);
                    xyz = mesh.frames.middleRows(3 * f, 3);
                    if (hasFrameNormals(mesh)) normals = mesh.frame_normals.middleRows(3 * f, 3);
                } else if (mesh.frames.rows() > 0) {
                    std::cerr << file << ": " << mesh.label << ": no frames for animation " << a << "\n";
                    return 1;
                }
                out.write(reinterpret_cast<const char*>(xyz.data()), std::streamsize(12 * V));
                out.write(reinterpret_cast<const char*>(normals.data()), std::streamsize(12 * V));
            }
    }
    if (rate > 0) {
        u32(0x5359454bu);  // "KEYS"
        for (const ClipTimes& clip : clips)
            out.write(reinterpret_cast<const char*>(clip.is_key.data()), std::streamsize(clip.is_key.size()));
    }
    out.close();
    if (!out) {
        std::cerr << out_path << ": could not write\n";
        return 2;
    }
    if (!diagonal_path.empty()) {
        bool any_animated = false;
        for (const AnimatedMesh& mesh : plain.meshes) any_animated = any_animated || mesh.animated;
        Eigen::Vector3d lo = Eigen::Vector3d::Constant(INFINITY), hi = Eigen::Vector3d::Constant(-INFINITY);
        for (const AnimatedMesh& mesh : plain.meshes)
            if ((mesh.animated || !any_animated) && mesh.rest.cols() > 0) {
                const Eigen::Matrix3Xd pose = stillPose(mesh).cast<double>();
                lo = lo.cwiseMin(pose.rowwise().minCoeff());
                hi = hi.cwiseMax(pose.rowwise().maxCoeff());
            }
        const double D = (hi - lo).allFinite() ? (hi - lo).norm() : 0.0;
        std::ofstream json(diagonal_path);
        char text[64];
        std::snprintf(text, sizeof text, "%.17g", D);
        json << "{\"diagonal\": " << text << "}\n";
        json.close();
        if (!json) {
            std::cerr << diagonal_path << ": could not write\n";
            return 2;
        }
    }
    std::cout << "sample_playback: " << clips.size() << " clip(s), " << all_times.size() << " time(s) of "
              << scene.meshes.size() << " mesh primitive(s) written to " << out_path << "\n";
    return 0;
}
