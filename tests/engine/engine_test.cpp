// hyperskin tests: three.js plays what hyperskin evaluates (support/three_playback.mjs). API and license in
// include/hyperskin/hyperskin.h.
// Each case runs the library pipeline as `hyperskin compress` does, has three.js play the written file, and
// checks that three's vertex positions equal importGltf's evaluation of the same file, and that the error
// three shows against the input is the error compareScenes reports. Each solve is written with one or more
// ExportSettings (compression, quantized geometry, rigid bones), each file checked on its own.
#include "support/compressed_output.h"
#include "support/helpers.h"

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>

namespace hyperskin::test {
namespace {

namespace fs = std::filesystem;

// What tests/support/three_playback.mjs wrote (format in its header).
struct ThreeMesh {
    int node = -1, mesh = -1, primitive = -1;
    int vertices = 0;
};
struct ThreeClip {
    std::vector<float> times;                           // key times, sorted
    std::vector<std::vector<Eigen::Matrix3Xf>> frames;   // [key][mesh]: 3 x V world positions
    std::vector<std::vector<Eigen::Matrix3Xf>> normals;  // [key][mesh]: 3 x V world unit normals (0: no NORMAL)
};
struct ThreePlayback {
    std::vector<ThreeMesh> meshes;  // scene traversal order
    std::vector<ThreeClip> clips;   // glTF animation order
};

bool readPlayback(const std::string& path, ThreePlayback& playback, std::string& error) {
    std::ifstream in(path, std::ios::binary);
    auto read = [&](void* data, size_t bytes) {
        return bool(in.read(static_cast<char*>(data), std::streamsize(bytes)));
    };
    uint32_t mesh_count = 0, clip_count = 0;
    if (!read(&mesh_count, 4)) return error = path + ": no mesh count", false;
    playback.meshes.resize(mesh_count);
    for (ThreeMesh& mesh : playback.meshes) {
        int32_t ids[3];
        uint32_t V = 0;
        if (!read(ids, sizeof ids) || !read(&V, 4)) return error = path + ": mesh table cut short", false;
        mesh.node = ids[0], mesh.mesh = ids[1], mesh.primitive = ids[2], mesh.vertices = int(V);
    }
    if (!read(&clip_count, 4)) return error = path + ": no clip count", false;
    playback.clips.resize(clip_count);
    for (ThreeClip& clip : playback.clips) {
        uint32_t keys = 0;
        if (!read(&keys, 4)) return error = path + ": clip cut short", false;
        clip.times.resize(keys);
        if (!read(clip.times.data(), 4 * size_t(keys))) return error = path + ": key times cut short", false;
        clip.frames.resize(keys);
        clip.normals.resize(keys);
        for (uint32_t k = 0; k < keys; ++k)
            for (const ThreeMesh& mesh : playback.meshes) {
                clip.frames[k].emplace_back(3, mesh.vertices);
                clip.normals[k].emplace_back(3, mesh.vertices);
                if (!read(clip.frames[k].back().data(), 12 * size_t(mesh.vertices)) ||
                    !read(clip.normals[k].back().data(), 12 * size_t(mesh.vertices)))
                    return error = path + ": positions or normals cut short", false;
            }
    }
    if (in.peek() != std::ifstream::traits_type::eof()) return error = path + ": bytes after the last clip", false;
    return true;
}

// Has three.js play `glb` into `playback`; false (with the script's stderr in `error`) when it fails.
bool playWithThree(const std::string& glb, const std::string& folder, ThreePlayback& playback, std::string& error) {
    const fs::path script = supportFile("three_playback.mjs");
    const std::string out = (fs::path(folder) / "three.bin").string(), log = (fs::path(folder) / "three.log").string();
    const std::string command =
        "node \"" + script.string() + "\" \"" + glb + "\" \"" + out + "\" > \"" + log + "\" 2>&1";
    if (std::system(command.c_str()) != 0) {
        std::ifstream in(log);
        error = command + "\n" + std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
        return false;
    }
    return readPlayback(out, playback, error);
}

// The instance of `scene` that shows primitive `primitive` at node `node`, or null.
const AnimatedMesh* findInstance(const Scene& scene, int node, int primitive) {
    for (const AnimatedMesh& mesh : scene.meshes)
        if (mesh.node == node && mesh.primitive == primitive) return &mesh;
    return nullptr;
}

// One written file of a case: its name and the writer's settings.
struct EngineOutput {
    std::string name = "plain";
    ExportSettings settings;
};

EngineOutput output(const std::string& name, Compression compression, bool quantize, bool binary = true) {
    EngineOutput o;
    o.name = name;
    o.settings.compression = compression;
    o.settings.quantize_mesh = quantize;
    o.settings.binary = binary;
    return o;
}

// What `hyperskin compress --compress meshopt` writes by default: vertices in their triangles' fetch order.
EngineOutput reordered(EngineOutput o) {
    o.settings.reorder_vertices = true;
    return o;
}
EngineOutput shortRotations(EngineOutput o) {
    o.settings.short_rotations = true;
    return o;
}
EngineOutput withPositionBits(EngineOutput o, int bits) {
    o.settings.position_bits = bits;
    return o;
}

struct EngineCase {
    std::string name;
    std::string input;
    int bones = 16, influences = 4;
    bool rigid = false;                              // solve and write rigid bones
    std::vector<EngineOutput> outputs = {EngineOutput{}};
    double max_normal_degrees = 0;                   // > 0: bound on three's normals against the input's
    int residual_targets = 0;                        // > 0: residual morph targets (fitResidualTargets per output)
    double max_vertex_error = 0;                     // > 0: key corrections (fitTargets per output, as compress), sparse
    int min_fallback_vertices = 0;                   // at least this many vertices fall back to the identity bone
};

// Largest angle in degrees between the columns of a and b, over the columns where both have a direction.
double largestAngle(const Eigen::Matrix3Xf& a, const Eigen::Matrix3Xf& b, Eigen::Index* where = nullptr) {
    double worst = 0;
    for (Eigen::Index i = 0; i < a.cols(); ++i) {
        const Eigen::Vector3d u = a.col(i).cast<double>(), v = b.col(i).cast<double>();
        if (u.squaredNorm() == 0 || v.squaredNorm() == 0) continue;
        const double angle = angleDegrees(u, v);
        if (angle > worst) {
            worst = angle;
            if (where) *where = i;
        }
    }
    return worst;
}

// importGltf of a written file; where the importer cannot read it (a compression it does not decode yet),
// the test-side decoding of it (compressed_output.h: the same decoders), with a note for the summary.
Status importWritten(const std::string& path, const ImportSettings& settings, Scene& scene, std::string& note) {
    Status status = importGltf(path, settings, scene, nullptr);
    if (status.ok) return status;
    const std::string plain = decompressed(path);
    scene = Scene();
    Status fallback = importGltf(plain, settings, scene, nullptr);
    if (!fallback.ok) return status;
    note = " [importGltf cannot read it (" + status.message + "): its test-side decoding was evaluated]";
    return fallback;
}

void checkOutput(const EngineCase& c, const EngineOutput& o, const Scene& input, const std::vector<Skinning>& skinnings,
                 const std::vector<QuantizedSkin>& quantized, const fs::path& folder);

void checkAgreement(const EngineCase& c) {
    const fs::path root = repositoryRoot();
    if (!haveNode())
        GTEST_SKIP() << "node not found: the three.js agreement check needs node 20+ on PATH";
    if (!fs::exists(root / "node_modules" / "three" / "package.json"))
        GTEST_SKIP() << "three.js not installed: run `npm ci` at " << root.string() << ", then re-run";

    std::random_device random;
    const fs::path folder =
        fs::temp_directory_path() / ("hyperskin_engine_test_" + c.name + "_" + std::to_string(random()));
    fs::create_directories(folder);

    // The pipeline of `hyperskin compress` (8-bit weights).
    Scene input;
    ImportSettings import_settings;
    import_settings.include_static = true;
    import_settings.normals = true;  // as `hyperskin compress`: the solve fits them
    Status status = importGltf(c.input, import_settings, input, nullptr);
    ASSERT_TRUE(status.ok) << status.message;
    std::vector<Skinning> skinnings(input.meshes.size());
    std::vector<QuantizedSkin> quantized(input.meshes.size());
    for (size_t m = 0; m < input.meshes.size(); ++m) {
        const AnimatedMesh& mesh = input.meshes[m];
        if (!mesh.animated || mesh.frames.rows() == 0) continue;
        SolveSettings settings;
        settings.bones = std::min(c.bones, int(mesh.rest.cols()));
        settings.influences = std::min(c.influences, settings.bones);
        settings.rigid = c.rigid;
        status = solveSkinning(mesh, settings, skinnings[m], nullptr, nullptr);
        ASSERT_TRUE(status.ok) << mesh.label << ": " << status.message;
        quantized[m] = quantizeSkin(mesh, 8, skinnings[m]);
        fitStillPose(mesh, skinnings[m]);                           // as compress: with the weights as stored
        skinnings[m].normals = fitRestNormals(mesh, skinnings[m]);  // as compress (checkOutput adds normal targets)
    }
    for (const EngineOutput& o : c.outputs) {
        SCOPED_TRACE(o.name);
        checkOutput(c, o, input, skinnings, quantized, folder);
    }
    if (!::testing::Test::HasFailure()) fs::remove_all(folder);
}

// Residual targets and key corrections fitted on this output's grid, as compress does (quantized: whole position
// units, BYTE or SHORT where they fit; meshopt: fixed point), into with_targets and stored.
void fitOutputTargets(const EngineCase& c, const Scene& input, const ExportSettings& settings,
                      std::vector<Skinning>& with_targets, std::vector<QuantizedSkin>& stored) {
    int fallback = 0;
    for (size_t m = 0; (c.residual_targets > 0 || c.max_vertex_error > 0) && m < input.meshes.size(); ++m) {
        if (with_targets[m].transforms.cols() == 0) continue;
        AnimatedMesh as_stored = input.meshes[m];
        as_stored.rest = storedRest(input.meshes[m], settings);
        TargetSettings target_settings;
        target_settings.residual_targets = c.residual_targets;
        target_settings.max_vertex_error = c.max_vertex_error;
        const TargetFit fit = fitTargets(as_stored, residualTargetGrid(input.meshes[m], settings), target_settings, {},
                                         with_targets[m], stored[m]);
        ASSERT_GE(fit.residual_targets, c.residual_targets) << input.meshes[m].label;  // + offset
        if (c.max_vertex_error > 0) {
            ASSERT_GT(fit.corrected, 0) << input.meshes[m].label;
        }
        fallback += fit.fallback_vertices;
    }
    EXPECT_GE(fallback, c.min_fallback_vertices);
}

// Our report: the written file `glb` at the input's key times against the input.
void reportWritten(const Scene& input, const std::string& glb, const ExportStats& stats, std::string& note,
                   Report& report) {
    SampleTimes at_input;
    for (const AnimatedMesh& mesh : input.meshes) {
        at_input.times_per_mesh.push_back(mesh.times);
        at_input.clips_per_mesh.push_back(mesh.clips);
    }
    ImportSettings reimport;
    reimport.include_static = true;
    reimport.sample = &at_input;
    Scene written;
    Status status = importWritten(glb, reimport, written, note);
    ASSERT_TRUE(status.ok) << status.message;
    status = restoreVertexOrder(stats.vertex_order, written);  // reorder_vertices: back to the input's order
    ASSERT_TRUE(status.ok) << status.message;
    status = compareScenes(input, written, report);
    ASSERT_TRUE(status.ok) << status.message;
    const double D = report.diagonal;
    ASSERT_GT(D, 0);
}

// The written file `glb` at three's key times (every clip's union of track times, for every instance, static ones
// included), with normals; checks on the way that every key time importGltf finds is one three plays.
void importAtThreeTimes(const std::string& glb, const ThreePlayback& three, std::string& note, Scene& ours) {
    ImportSettings own_settings;
    own_settings.include_static = true;
    Scene own;
    Status status = importWritten(glb, own_settings, own, note);
    ASSERT_TRUE(status.ok) << status.message;
    SampleTimes at_three;
    for (size_t m = 0; m < own.meshes.size(); ++m) {
        std::vector<float> times;
        std::vector<ClipRange> clips;
        for (size_t a = 0; a < three.clips.size(); ++a) {
            const std::vector<float>& keys = three.clips[a].times;
            if (keys.empty()) continue;
            clips.push_back(ClipRange{int(a), "", int(times.size()), int(keys.size()), false});
            times.insert(times.end(), keys.begin(), keys.end());
        }
        at_three.times_per_mesh.push_back(Eigen::Map<const Eigen::VectorXf>(times.data(), Eigen::Index(times.size())));
        at_three.clips_per_mesh.push_back(clips);
        // Every key time importGltf finds for an instance is one three plays.
        for (const ClipRange& clip : own.meshes[m].clips) {
            ASSERT_LT(size_t(clip.animation), three.clips.size()) << own.meshes[m].label;
            const std::vector<float>& keys = three.clips[size_t(clip.animation)].times;
            for (int f = clip.first_frame; f < clip.first_frame + clip.frame_count; ++f)
                EXPECT_TRUE(std::binary_search(keys.begin(), keys.end(), own.meshes[m].times(f)))
                    << own.meshes[m].label << ": key " << own.meshes[m].times(f) << " of animation " << clip.animation
                    << " is not a key time of three's clip";
        }
    }
    ImportSettings at_three_settings;
    at_three_settings.include_static = true;
    at_three_settings.sample = &at_three;
    at_three_settings.normals = true;
    status = importWritten(glb, at_three_settings, ours, note);
    ASSERT_TRUE(status.ok) << status.message;
}

// How far three.js and hyperskin are apart on the written file.
struct PlaybackAgreement {
    double worst = 0, worst_normal = 0;  // largest distance (mesh units) and normal angle (degrees)
    std::string worst_at = "nowhere", worst_normal_at = "nowhere";
    int64_t compared = 0, normals_compared = 0;  // vertex-frames
};

// 1. three.js vs hyperskin (`ours`) on the written file: every mesh three shows, every clip, key and vertex; normals
// too where it has them. D is the input's bounding-box diagonal.
void compareWithThree(const EngineCase& c, const EngineOutput& o, const ThreePlayback& three, const Scene& ours,
                      double D, PlaybackAgreement& agreement) {
    double& worst = agreement.worst;
    double& worst_normal = agreement.worst_normal;
    std::string& worst_at = agreement.worst_at;
    std::string& worst_normal_at = agreement.worst_normal_at;
    int64_t& compared = agreement.compared;
    int64_t& normals_compared = agreement.normals_compared;
    for (size_t t = 0; t < three.meshes.size(); ++t) {
        const ThreeMesh& tm = three.meshes[t];
        const AnimatedMesh* mesh = findInstance(ours, tm.node, tm.primitive);
        ASSERT_NE(mesh, nullptr) << "three shows node " << tm.node << " primitive " << tm.primitive
                                 << ", which importGltf does not";
        ASSERT_EQ(mesh->rest.cols(), tm.vertices) << mesh->label;
        for (const ClipRange& clip : mesh->clips) {
            const ThreeClip& tc = three.clips[size_t(clip.animation)];
            for (int k = 0; k < clip.frame_count; ++k) {
                const Eigen::VectorXf distance = (frameOf(*mesh, clip.first_frame + k) - tc.frames[size_t(k)][t])
                                                     .colwise()
                                                     .norm()
                                                     .transpose();
                Eigen::Index i = 0;
                const double d = distance.size() ? double(distance.maxCoeff(&i)) : 0.0;
                compared += distance.size();
                if (d > worst) {
                    worst = d;
                    worst_at = mesh->label + " animation " + std::to_string(clip.animation) + " t " +
                               std::to_string(tc.times[size_t(k)]) + " vertex " + std::to_string(i);
                }
                if (!hasFrameNormals(*mesh)) continue;
                const double angle = largestAngle(mesh->frame_normals.middleRows(3 * (clip.first_frame + k), 3),
                                                  tc.normals[size_t(k)][t], &i);
                normals_compared += mesh->rest.cols();
                if (angle > worst_normal) {
                    worst_normal = angle;
                    worst_normal_at = mesh->label + " animation " + std::to_string(clip.animation) + " t " +
                                      std::to_string(tc.times[size_t(k)]) + " vertex " + std::to_string(i);
                }
            }
        }
    }
    EXPECT_GT(compared, 0);
    // Both turn the file's NORMAL by the same blended 3x3 parts, three in double from its float data, importGltf
    // in double too: they agree to float rounding, and with short rotations to their length (below). Measured,
    // morph cube: 6.1e-6 degrees; short rotations 7.9e-4. Bounds 1e-4 and 5e-3 degrees.
    EXPECT_LE(worst_normal, o.settings.short_rotations ? 5e-3 : 1e-4) << "worst at " << worst_normal_at;
    if (c.max_normal_degrees > 0) {
        EXPECT_GT(normals_compared, 0) << "no normals compared";
    }
    // Float data plays to float rounding, and so do meshopt's default rotations (unit length to ~1e-7 on the
    // 2^-22 grid). With short_rotations meshopt stores 16-bit normalized quaternions, whose length is 1 only
    // to about 1e-5 even as meshoptQuaternionFilter picks them; three.js composes them as stored, importGltf
    // normalizes them (as Blender and the Khronos sample viewer do), and a quaternion of length l turns into
    // l^2 R + (1 - l^2) I. Measured, tentacle: float and grid rotations 6.4e-8 D; short rotations 8.3e-7 D
    // (affine), 2.7e-7 D (rigid); meshopt's own encoding gave 8.3e-6 D and 1.9e-6 D; AnimatedMorphCube (affine,
    // 4 bones) 7.8e-6 D. Bounds 2e-5 D (short), 4e-7 D (float precision: a float32 coordinate near D rounds by
    // up to 6e-8 D, and skinning adds a few).
    EXPECT_LE(worst, (o.settings.short_rotations ? 2e-5 : 4e-7) * D) << "worst at " << worst_at;
}

// Three.js against the input, with the formulas of compareScenes.
struct InputError {
    double squared = 0, max_squared = 0;  // sum and largest of the squared distances
    double input_normal_angle = 0;        // largest angle (degrees) of three's normals from the input's
    int64_t vertex_frames = 0;
    double three_rms = 0;
};

// Three's positions of vertex order[n] are its n-th (an empty order: the same order).
template <typename Matrix>
void toInputOrder(const std::vector<uint32_t>& order, Matrix& played) {
    const Matrix as_written = played;
    for (size_t n = 0; n < order.size(); ++n) played.col(order[n]) = as_written.col(Eigen::Index(n));
}

// 2. three.js vs the input, with the formulas of compareScenes: every animated input instance at its keys, against
// `report` (compareScenes of the input and the written file). D is the input's bounding-box diagonal.
void errorAgainstInput(const EngineCase& c, const Scene& input, const ThreePlayback& three, const ExportStats& stats,
                       const Report& report, double D, InputError& out) {
    double& squared = out.squared;
    double& max_squared = out.max_squared;
    double& input_normal_angle = out.input_normal_angle;
    int64_t& vertex_frames = out.vertex_frames;
    for (size_t m = 0; m < input.meshes.size(); ++m) {
        const AnimatedMesh& ref = input.meshes[m];
        if (!ref.animated || ref.frames.rows() == 0 || ref.rest.cols() == 0) continue;
        const std::vector<uint32_t>& order = m < stats.vertex_order.size() ? stats.vertex_order[m] : std::vector<uint32_t>{};
        size_t t = 0;
        while (t < three.meshes.size() &&
               (three.meshes[t].node != ref.node || three.meshes[t].primitive != ref.primitive))
            ++t;
        ASSERT_LT(t, three.meshes.size()) << ref.label << " is not in three's scene";
        for (const ClipRange& clip : ref.clips) {
            ASSERT_LT(size_t(clip.animation), three.clips.size()) << ref.label;
            const ThreeClip& tc = three.clips[size_t(clip.animation)];
            for (int f = clip.first_frame; f < clip.first_frame + clip.frame_count; ++f) {
                const auto key = std::lower_bound(tc.times.begin(), tc.times.end(), ref.times(f));
                ASSERT_TRUE(key != tc.times.end() && *key == ref.times(f))
                    << ref.label << ": three's clip " << clip.animation << " has no key at " << ref.times(f);
                Eigen::MatrixXd played = tc.frames[size_t(key - tc.times.begin())][t].cast<double>();
                if (!order.empty()) {  // three's vertex n is input vertex order[n]
                    ASSERT_EQ(order.size(), size_t(played.cols())) << ref.label;
                    toInputOrder(order, played);
                }
                if (hasFrameNormals(ref)) {
                    Eigen::Matrix3Xf shown = tc.normals[size_t(key - tc.times.begin())][t];
                    if (!order.empty()) toInputOrder(order, shown);
                    input_normal_angle =
                        std::max(input_normal_angle, largestAngle(ref.frame_normals.middleRows(3 * f, 3), shown));
                }
                const Eigen::MatrixXd diff = ref.frames.middleRows(3 * f, 3).cast<double>() - played;
                const Eigen::VectorXd distance2 = diff.colwise().squaredNorm().transpose();
                squared += distance2.sum();
                max_squared = std::max(max_squared, distance2.maxCoeff());
                vertex_frames += distance2.size();
            }
        }
    }
    ASSERT_EQ(vertex_frames, report.vertex_frames);
    const double three_rms = std::sqrt(squared / double(vertex_frames));
    out.three_rms = three_rms;
    EXPECT_LE(std::abs(three_rms - report.rms), 1e-6 * D);

    // What a user sees of the normals: three's against the input's own (LBS turns a normal by the blended 3x3
    // part, so this is the solve's figure, not float rounding).
    if (c.max_normal_degrees > 0) {
        EXPECT_LE(input_normal_angle, c.max_normal_degrees);
    }
}

void checkOutput(const EngineCase& c, const EngineOutput& o, const Scene& input, const std::vector<Skinning>& skinnings,
                 const std::vector<QuantizedSkin>& quantized, const fs::path& folder) {
    if ((o.settings.compression == Compression::meshopt && !meshoptAvailable()) ||
        (o.settings.compression == Compression::draco && !dracoAvailable())) {
        std::printf("[ engine   ] %s %s: compression not built in, skipped\n", c.name.c_str(), o.name.c_str());
        return;
    }
    const std::string glb = (folder / (o.name + (o.settings.binary ? ".glb" : ".gltf"))).string();
    ExportSettings settings = o.settings;
    settings.rigid = c.rigid;
    std::vector<Skinning> with_targets = skinnings;
    std::vector<QuantizedSkin> stored = quantized;  // the fallback to the identity bone changes the streams
    ASSERT_NO_FATAL_FAILURE(fitOutputTargets(c, input, settings, with_targets, stored));
    // As compress after the targets: the rest normals, and normal targets where they fall short (none with Draco).
    NormalTargetSettings normal_settings;
    normal_settings.small_types = settings.quantize_mesh;
    if (settings.compression == Compression::draco) normal_settings.max_targets = 0;
    for (size_t m = 0; m < input.meshes.size(); ++m)
        if (with_targets[m].transforms.cols() > 0) fitNormals(input.meshes[m], normal_settings, with_targets[m]);
    ExportStats stats;
    Status status = writeGltf(input, with_targets, stored, glb, settings, &stats, nullptr);
    ASSERT_TRUE(status.ok) << status.message;
    std::string note;
    Report report;
    ASSERT_NO_FATAL_FAILURE(reportWritten(input, glb, stats, note, report));
    const double D = report.diagonal;

    ThreePlayback three;
    std::string error;
    ASSERT_TRUE(playWithThree(glb, folder.string(), three, error)) << error;
    ASSERT_FALSE(three.meshes.empty());
    Scene ours;
    ASSERT_NO_FATAL_FAILURE(importAtThreeTimes(glb, three, note, ours));

    PlaybackAgreement agreement;
    ASSERT_NO_FATAL_FAILURE(compareWithThree(c, o, three, ours, D, agreement));

    InputError against_input;
    ASSERT_NO_FATAL_FAILURE(errorAgainstInput(c, input, three, stats, report, D, against_input));
    const double three_rms = against_input.three_rms;

    char normals[120] = "no normals";
    if (agreement.normals_compared > 0)
        std::snprintf(normals, sizeof normals, "normals max %.2g degrees apart, %.3g from the input's",
                      agreement.worst_normal, against_input.input_normal_angle);
    std::printf("[ engine   ] %s %s: three.js vs hyperskin max %.3g D (%lld vertex-frames, worst at %s), %s; error vs "
                "input: three.js rms %.6g D max %.6g D, report rms %.6g D max %.6g D, |rms difference| %.2g D "
                "(D = %.6g, %lld bytes)%s\n",
                c.name.c_str(), o.name.c_str(), agreement.worst / D, static_cast<long long>(agreement.compared),
                agreement.worst_at.c_str(), normals, three_rms / D, std::sqrt(against_input.max_squared) / D,
                report.rms_relative, report.max_error_relative, std::abs(three_rms - report.rms) / D, D,
                static_cast<long long>(fs::file_size(glb)), note.c_str());
}

TEST(EngineAgreement, CylinderFourBones) {
    checkAgreement({"cylinder", dataDir() + "/groundtruth/cylinder-poses-1.glb", 4, 4});
}

TEST(EngineAgreement, TentacleSample) { checkAgreement({"tentacle", samplesDir() + "/tentacle.glb", 16, 4}); }

// Every output option three.js decodes: EXT_meshopt_compression (MeshoptDecoder), KHR_draco_mesh_compression
// (DRACOLoader), KHR_mesh_quantization, each as .glb and .gltf, with affine and with rigid bones.
std::vector<EngineOutput> compressedOutputs() {
    return {output("meshopt", Compression::meshopt, false),
            output("meshopt-quantized", Compression::meshopt, true),
            output("draco", Compression::draco, false),
            output("draco-quantized-gltf", Compression::draco, true, false),
            output("quantized", Compression::none, true),
            output("meshopt-quantized-gltf", Compression::meshopt, true, false),
            reordered(output("meshopt-reordered", Compression::meshopt, true)),
            withPositionBits(output("quantized-8bit", Compression::none, true), 8),
            withPositionBits(reordered(output("meshopt-reordered-12bit", Compression::meshopt, true)), 12),
            shortRotations(reordered(output("meshopt-reordered-short", Compression::meshopt, true)))};
}

TEST(EngineAgreement, TentacleCompressed) {
    EngineCase c{"tentacle", samplesDir() + "/tentacle.glb", 16, 4};
    c.outputs = compressedOutputs();
    checkAgreement(c);
}

TEST(EngineAgreement, TentacleRigidCompressed) {
    EngineCase c{"tentacle-rigid", samplesDir() + "/tentacle.glb", 16, 4};
    c.rigid = true;
    c.outputs = {EngineOutput{}};
    for (const EngineOutput& o : compressedOutputs()) c.outputs.push_back(o);
    checkAgreement(c);
}

// Residual morph targets on the skinned primitive (applied before the skin, weights animated on the node), in
// every output option that takes them (not Draco).
TEST(EngineAgreement, TentacleResidualTargets) {
    EngineCase c{"tentacle-targets", samplesDir() + "/tentacle.glb", 4, 4};
    c.residual_targets = 3;
    c.outputs = {EngineOutput{},
                 output("meshopt", Compression::meshopt, false),
                 output("quantized", Compression::none, true),
                 output("meshopt-quantized-gltf", Compression::meshopt, true, false),
                 withPositionBits(reordered(output("meshopt-reordered-12bit", Compression::meshopt, true)), 12)};
    checkAgreement(c);
}

// Key corrections after the residual targets: mostly-zero morph targets written as sparse accessors (no bufferView,
// the moved vertices' indices and values), one per key, which three.js substitutes into zeros as our importer does.
TEST(EngineAgreement, TentacleKeyCorrections) {
    EngineCase c{"tentacle-corrections", samplesDir() + "/tentacle.glb", 4, 4};
    c.residual_targets = 2;
    c.max_vertex_error = 2e-3;
    c.outputs = {EngineOutput{}, output("meshopt", Compression::meshopt, false),
                 output("quantized", Compression::none, true),
                 withPositionBits(reordered(output("meshopt-reordered-12bit", Compression::meshopt, true)), 12)};
    checkAgreement(c);
}

// Key corrections over several clips (multi_clip.glb: `swing`, `late`, which starts at 1 s, and `snap`, STEP): each
// correction target is weighted 1 at its key in its own clip's weights channel and 0 in the others', STEP in `snap`.
// 2 bones, 0.02 % of D: 10 targets, 568 vertex-keys.
TEST(EngineAgreement, MultiClipKeyCorrections) {
    EngineCase c{"multi-clip-corrections", dataDir() + "/inputs/multi_clip.glb", 2, 2};
    c.max_vertex_error = 2e-4;
    c.outputs = {EngineOutput{}, output("meshopt-quantized", Compression::meshopt, true)};
    checkAgreement(c);
}

// Vertices at the identity bone (fallBackToIdentity): 3 bones leave some vertices of the tentacle collapsed at a key
// and not at the next, which no correction through those bones reaches without a spike; weighted to one more joint
// at the identity, morph targets alone place them. Plain and 12-bit meshopt + quantized.
TEST(EngineAgreement, TentacleIdentityFallback) {
    EngineCase c{"tentacle-fallback", samplesDir() + "/tentacle.glb", 3, 3};
    c.max_vertex_error = 2e-3;
    c.min_fallback_vertices = 1;
    c.outputs = {EngineOutput{}, withPositionBits(output("meshopt-quantized-12bit", Compression::meshopt, true), 12)};
    checkAgreement(c);
}

// The still pose (default_weights.glb: mesh.weights [0.6, 0.3], shown where no clip plays and in clip `bob`, which
// moves only the lamp): one bone cannot hold that blend (5.6 % of D off), so the corrections add a target at default
// weight 1 and weight 0 at every key, which three.js shows in `bob` and the clip `grow` turns off.
TEST(EngineAgreement, StillPoseCorrection) {
    EngineCase c{"still-correction", dataDir() + "/inputs/default_weights.glb", 1, 1};
    c.max_vertex_error = 1e-3;
    c.outputs = {EngineOutput{}, output("meshopt-quantized", Compression::meshopt, true)};
    checkAgreement(c);
}

// NORMAL and NORMAL targets: three's normals of the output against the input's, in every output option (quantized:
// NORMAL deltas as normalised BYTE or SHORT). With the input's NORMAL stored the largest angle would be about 48
// degrees (the solve's figure, TransformSolve.SkinnedNormalsOfTheMorphCube); with the NORMAL fitted to the skin
// (fitRestNormals) about 28; with normal targets (fitNormals) within its 30.
TEST(EngineAgreement, AnimatedMorphCube) {
    EngineCase c{"morphcube", dataDir() + "/gltf-samples/AnimatedMorphCube/AnimatedMorphCube.gltf", 4, 4};
    c.max_normal_degrees = 30;
    for (const EngineOutput& o : compressedOutputs()) c.outputs.push_back(o);
    checkAgreement(c);
}

// Affine bones with strong scale and shear (pivoted T R1 S R2 joints).
TEST(EngineAgreement, CubeAffineBones) {
    EngineCase c{"cube", dataDir() + "/groundtruth/cube-poses-1.glb", 4, 4};
    c.outputs.push_back(output("meshopt", Compression::meshopt, false));  // scales: EXPONENTIAL filter
    c.outputs.push_back(output("draco-quantized", Compression::draco, true));
    checkAgreement(c);
}

}  // namespace
}  // namespace hyperskin::test
