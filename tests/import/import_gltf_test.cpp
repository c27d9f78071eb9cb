// hyperskin tests: glTF import: frames evaluated from morph targets, skins and node animation.
// API and license in include/hyperskin/hyperskin.h.
#include "support/gltf_files.h"
#include "support/helpers.h"
#include "gltf/codecs.h"
#include "gltf/document.h"
#include "solve/solve_internal.h"

#include <Eigen/SVD>
#include <nlohmann/json.hpp>
#include <tiny_gltf.h>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <random>

namespace hyperskin::test {
namespace {

namespace fs = std::filesystem;

Eigen::Matrix4d nodeMatrix(const tinygltf::Node& n) {
    Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
    if (n.matrix.size() == 16) {
        for (int i = 0; i < 16; ++i) m(i % 4, i / 4) = n.matrix[size_t(i)];
        return m;
    }
    Eigen::Quaterniond q = n.rotation.size() == 4
                               ? Eigen::Quaterniond(n.rotation[3], n.rotation[0], n.rotation[1], n.rotation[2])
                               : Eigen::Quaterniond::Identity();
    Eigen::Vector3d s =
        n.scale.size() == 3 ? Eigen::Vector3d(n.scale[0], n.scale[1], n.scale[2]) : Eigen::Vector3d::Ones();
    m.topLeftCorner<3, 3>() = q.normalized().toRotationMatrix() * s.asDiagonal();
    if (n.translation.size() == 3)
        m.topRightCorner<3, 1>() = Eigen::Vector3d(n.translation[0], n.translation[1], n.translation[2]);
    return m;
}

Eigen::Matrix3Xf transformPoints(const Eigen::Matrix4d& M, const Eigen::Matrix3Xf& p) {
    return ((M.topLeftCorner<3, 3>() * p.cast<double>()).colwise() + M.topRightCorner<3, 1>()).cast<float>();
}

// ---------------------------------------------------------------------------------------------
// A small glTF builder with an embedded (data: URI) buffer, for evaluation tests with known answers
// ---------------------------------------------------------------------------------------------

std::string base64(const std::vector<unsigned char>& data) {
    static const char* kChars = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    std::string out;
    for (size_t i = 0; i < data.size(); i += 3) {
        uint32_t n = uint32_t(data[i]) << 16;
        if (i + 1 < data.size()) n |= uint32_t(data[i + 1]) << 8;
        if (i + 2 < data.size()) n |= uint32_t(data[i + 2]);
        out += kChars[(n >> 18) & 63];
        out += kChars[(n >> 12) & 63];
        out += i + 1 < data.size() ? kChars[(n >> 6) & 63] : '=';
        out += i + 2 < data.size() ? kChars[n & 63] : '=';
    }
    return out;
}

struct GltfBuilder {
    nlohmann::json j = {{"asset", {{"version", "2.0"}}}};
    std::vector<unsigned char> bin;

    int addRaw(const void* data, size_t bytes, int component_type, size_t count, const char* type,
               bool normalized = false) {
        while (bin.size() % 4) bin.push_back(0);
        const size_t offset = bin.size();
        bin.insert(bin.end(), static_cast<const unsigned char*>(data), static_cast<const unsigned char*>(data) + bytes);
        j["bufferViews"].push_back({{"buffer", 0}, {"byteOffset", offset}, {"byteLength", bytes}});
        nlohmann::json a = {{"bufferView", j["bufferViews"].size() - 1},
                            {"componentType", component_type},
                            {"count", count},
                            {"type", type}};
        if (normalized) a["normalized"] = true;
        j["accessors"].push_back(a);
        return int(j["accessors"].size()) - 1;
    }
    int addFloats(const std::vector<float>& v, const char* type, int comps) {
        return addRaw(v.data(), v.size() * 4, TINYGLTF_COMPONENT_TYPE_FLOAT, v.size() / size_t(comps), type);
    }
    std::string write(const fs::path& path) {
        j["buffers"] = {{{"byteLength", bin.size()}, {"uri", "data:application/octet-stream;base64," + base64(bin)}}};
        writeText(path, j.dump());
        return path.string();
    }
};

const std::vector<float> kTriangle = {0, 0, 0, 1, 0, 0, 0, 1, 0};

// ---------------------------------------------------------------------------------------------
// Ground truth and Khronos samples
// ---------------------------------------------------------------------------------------------

TEST(Import, GroundTruthCylinderFramesAreRestPlusTargets) {
    const std::string path = dataDir() + "/groundtruth/cylinder-poses-1.glb";
    Scene scene;
    std::vector<std::string> warnings;
    Status st = importGltf(path, ImportSettings{}, scene, &warnings);
    ASSERT_TRUE(st.ok) << st.message;
    ASSERT_EQ(scene.meshes.size(), 1u);
    const AnimatedMesh& mesh = scene.meshes[0];
    EXPECT_EQ(mesh.label, "node 'cylinder-poses-1' mesh 'cylinder-poses-1' primitive 0");
    EXPECT_EQ(mesh.node, 0);
    EXPECT_EQ(mesh.mesh, 0);
    EXPECT_EQ(mesh.primitive, 0);
    ASSERT_EQ(mesh.rest.cols(), 420);
    ASSERT_EQ(mesh.frames.rows(), 3 * 4);
    ASSERT_EQ(mesh.frames.cols(), 420);
    EXPECT_EQ(mesh.triangles.cols(), 800);
    EXPECT_TRUE(mesh.animated);
    EXPECT_TRUE(mesh.bind.isIdentity(0));
    EXPECT_EQ(mesh.morph_target_bytes, 4 * 420 * 12);
    EXPECT_EQ(scene.input_bytes, int64_t(fs::file_size(path)));
    ASSERT_NE(scene.document, nullptr);
    ASSERT_EQ(mesh.clips.size(), 1u);
    EXPECT_EQ(mesh.clips[0].animation, 0);
    EXPECT_EQ(mesh.clips[0].name, "cylinder-poses-1");
    EXPECT_EQ(mesh.clips[0].first_frame, 0);
    EXPECT_EQ(mesh.clips[0].frame_count, 4);
    EXPECT_FALSE(mesh.clips[0].step);
    for (int k = 0; k < 4; ++k) EXPECT_NEAR(mesh.times(k), k / 30.0, 1e-7);

    // Exactly float(base + target k), as the file defines frame k.
    tinygltf::Model model = loadModel(path);
    const auto& prim = model.meshes[0].primitives[0];
    const Eigen::Matrix3Xf base = readPositions(model, prim.attributes.at("POSITION"));
    EXPECT_EQ(mesh.rest, base);
    for (int k = 0; k < 4; ++k) {
        const Eigen::Matrix3Xf expected = base + readPositions(model, prim.targets[size_t(k)].at("POSITION"));
        EXPECT_EQ(frameOf(mesh, k), expected) << "frame " << k;
    }

    // And the published LBS ground truth within its stated accuracy (5.9e-7 of the diagonal).
    const std::vector<char> w = readFileBytes(dataDir() + "/groundtruth/cylinder.gtw.bin");
    const std::vector<char> t = readFileBytes(dataDir() + "/groundtruth/cylinder-poses-1.gtt.bin");
    const int V = 420, h = 4, F = 4;
    ASSERT_EQ(w.size(), size_t(V * h * 4));
    ASSERT_EQ(t.size(), size_t(F * h * 12 * 4));
    const float* W = reinterpret_cast<const float*>(w.data());
    const float* M = reinterpret_cast<const float*>(t.data());
    const double D = diagonal(mesh.rest);
    for (int k = 0; k < F; ++k) {
        Eigen::Matrix3Xd lbs = Eigen::Matrix3Xd::Zero(3, V);
        for (int i = 0; i < V; ++i)
            for (int j = 0; j < h; ++j) {
                Eigen::Matrix<double, 3, 4> T;
                for (int r = 0; r < 3; ++r)
                    for (int c = 0; c < 4; ++c) T(r, c) = M[((k * h + j) * 3 + r) * 4 + c];
                lbs.col(i) += W[i * h + j] * (T * mesh.rest.col(i).cast<double>().homogeneous());
            }
        expectMatrixNear(frameOf(mesh, k), lbs, 1e-5 * D, "frame " + std::to_string(k));
    }
}

TEST(Import, AnimatedMorphCubeFramesAreWorldTimesMorphBlend) {
    const std::string path = samplePath("AnimatedMorphCube/AnimatedMorphCube.gltf");
    Scene scene;
    Status st = importGltf(path, ImportSettings{}, scene, nullptr);
    ASSERT_TRUE(st.ok) << st.message;
    ASSERT_EQ(scene.meshes.size(), 1u);
    const AnimatedMesh& mesh = scene.meshes[0];
    EXPECT_EQ(mesh.label, "node 'AnimatedMorphCube' mesh 'Cube' primitive 0");

    tinygltf::Model model = loadModel(path);
    const auto& prim = model.meshes[0].primitives[0];
    const Eigen::Matrix3Xf base = readPositions(model, prim.attributes.at("POSITION"));
    const Eigen::Matrix3Xf t0 = readPositions(model, prim.targets[0].at("POSITION"));
    const Eigen::Matrix3Xf t1 = readPositions(model, prim.targets[1].at("POSITION"));
    const Eigen::Matrix4d world = nodeMatrix(model.nodes[0]);  // rotation and scale 100
    const auto& sampler = model.animations[0].samplers[0];
    const std::vector<float> times = readFloats(model, sampler.input);
    const std::vector<float> weights = readFloats(model, sampler.output);

    expectMatrixNear(mesh.bind, world, 1e-12, "bind");
    expectMatrixNear(mesh.rest, transformPoints(world, base), 1e-5, "rest");
    ASSERT_EQ(mesh.times.size(), Eigen::Index(times.size()));
    ASSERT_EQ(mesh.clips.size(), 1u);
    EXPECT_EQ(mesh.clips[0].name, "Square");
    EXPECT_EQ(mesh.clips[0].frame_count, int(times.size()));
    const double D = diagonal(mesh.rest);
    for (size_t k = 0; k < times.size(); ++k) {
        EXPECT_EQ(mesh.times(Eigen::Index(k)), times[k]);
        const Eigen::Matrix3Xf morphed = base + weights[2 * k] * t0 + weights[2 * k + 1] * t1;
        expectMatrixNear(frameOf(mesh, int(k)), transformPoints(world, morphed), 1e-6 * D,
                         "frame " + std::to_string(k));
    }
    // The .gltf's size plus its .bin.
    EXPECT_EQ(scene.input_bytes,
              int64_t(fs::file_size(path) + fs::file_size(samplePath("AnimatedMorphCube/AnimatedMorphCube.bin"))));
}

// ImportSettings::normals: the normals engines show, morphed NORMAL turned by the node's inverse transpose (here a
// rotation and scale 100, so the rotation alone) and made unit; not evaluated unless asked for.
TEST(Import, AnimatedMorphCubeNormalsAreWorldTimesMorphBlendMadeUnit) {
    const std::string path = samplePath("AnimatedMorphCube/AnimatedMorphCube.gltf");
    Scene plain;
    ASSERT_TRUE(importGltf(path, ImportSettings{}, plain, nullptr).ok);
    ASSERT_EQ(plain.meshes.size(), 1u);
    EXPECT_FALSE(hasFrameNormals(plain.meshes[0]));
    Scene scene;
    ImportSettings settings;
    settings.normals = true;
    Status st = importGltf(path, settings, scene, nullptr);
    ASSERT_TRUE(st.ok) << st.message;
    ASSERT_EQ(scene.meshes.size(), 1u);
    const AnimatedMesh& mesh = scene.meshes[0];
    ASSERT_TRUE(hasFrameNormals(mesh));

    tinygltf::Model model = loadModel(path);
    const auto& prim = model.meshes[0].primitives[0];
    const Eigen::Matrix3Xf base = readPositions(model, prim.attributes.at("NORMAL"));
    const Eigen::Matrix3Xf t0 = readPositions(model, prim.targets[0].at("NORMAL"));
    const Eigen::Matrix3Xf t1 = readPositions(model, prim.targets[1].at("NORMAL"));
    const Eigen::Matrix3f turn = nodeMatrix(model.nodes[0]).topLeftCorner<3, 3>().cast<float>() / 100.0f;
    const std::vector<float> weights = readFloats(model, model.animations[0].samplers[0].output);
    auto unit = [](Eigen::Matrix3Xf n) { return Eigen::Matrix3Xf(n.colwise().normalized()); };
    expectMatrixNear(mesh.rest_normals, unit(turn * base), 1e-6, "rest normals");
    ASSERT_EQ(mesh.frame_normals.rows(), 3 * Eigen::Index(weights.size() / 2));
    for (Eigen::Index k = 0; k < mesh.times.size(); ++k) {
        const Eigen::Matrix3Xf morphed = base + weights[2 * k] * t0 + weights[2 * k + 1] * t1;
        expectMatrixNear(mesh.frame_normals.middleRows(3 * k, 3), unit(turn * morphed), 1e-6,
                         "frame " + std::to_string(k));
    }
}

TEST(Import, SimpleMorphFramesMatchHandBlend) {
    const std::string path = samplePath("SimpleMorph/SimpleMorph.gltf");
    Scene scene;
    Status st = importGltf(path, ImportSettings{}, scene, nullptr);
    ASSERT_TRUE(st.ok) << st.message;
    ASSERT_EQ(scene.meshes.size(), 1u);
    const AnimatedMesh& mesh = scene.meshes[0];
    EXPECT_EQ(mesh.label, "node 0 mesh 0 primitive 0");
    tinygltf::Model model = loadModel(path);
    const auto& prim = model.meshes[0].primitives[0];
    const Eigen::Matrix3Xf base = readPositions(model, prim.attributes.at("POSITION"));
    const Eigen::Matrix3Xf t0 = readPositions(model, prim.targets[0].at("POSITION"));
    const Eigen::Matrix3Xf t1 = readPositions(model, prim.targets[1].at("POSITION"));
    const std::vector<float> times = readFloats(model, model.animations[0].samplers[0].input);
    const std::vector<float> weights = readFloats(model, model.animations[0].samplers[0].output);
    EXPECT_EQ(mesh.rest, base);  // un-morphed base, not the mesh.weights 0.5 / 0.5 pose
    ASSERT_EQ(mesh.frames.rows(), Eigen::Index(3 * times.size()));
    for (size_t k = 0; k < times.size(); ++k)
        expectMatrixNear(frameOf(mesh, int(k)), base + weights[2 * k] * t0 + weights[2 * k + 1] * t1, 1e-6,
                         "frame " + std::to_string(k));
    EXPECT_EQ(mesh.triangles.cols(), 1);
}

TEST(Import, SparseMorphTargetDecodes) {
    const std::string path = samplePath("tinygltf/singleBlendshapeCube_sparse.glb");
    // The file's only key sets the weight to 0: nothing moves.
    Scene scene;
    std::vector<std::string> warnings;
    Status st = importGltf(path, ImportSettings{}, scene, &warnings);
    ASSERT_TRUE(st.ok) << st.message;
    EXPECT_TRUE(scene.meshes.empty());
    ASSERT_EQ(warnings.size(), 1u);
    EXPECT_NE(warnings[0].find("no animation moves it; passed through"), std::string::npos) << warnings[0];

    ImportSettings with_static;
    with_static.include_static = true;
    st = importGltf(path, with_static, scene, nullptr);
    ASSERT_TRUE(st.ok) << st.message;
    ASSERT_EQ(scene.meshes.size(), 1u);
    EXPECT_FALSE(scene.meshes[0].animated);
    EXPECT_EQ(scene.meshes[0].morph_target_bytes, 12 * 2 + 12 * 12);  // sparse indices and values
    EXPECT_EQ(scene.meshes[0].rest.cols(), 24);

    // Patch the key's weight (buffer view 1, one float) to 1 and the sparse target shows.
    std::vector<char> bytes = readFileBytes(path);
    uint32_t json_length;
    std::memcpy(&json_length, &bytes[12], 4);
    const size_t bin = 20 + json_length + 8;
    const float one = 1.0f;
    std::memcpy(&bytes[bin + 4], &one, 4);
    const fs::path folder = tempFolder("sparse");
    const fs::path patched = folder / "sparse_weight1.glb";
    std::ofstream(patched, std::ios::binary).write(bytes.data(), std::streamsize(bytes.size()));
    st = importGltf(patched.string(), ImportSettings{}, scene, nullptr);
    ASSERT_TRUE(st.ok) << st.message;
    ASSERT_EQ(scene.meshes.size(), 1u);
    const AnimatedMesh& mesh = scene.meshes[0];
    ASSERT_EQ(mesh.frames.rows(), 3);
    const Eigen::Matrix3Xf delta = frameOf(mesh, 0) - mesh.rest;
    int moved = 0;
    for (Eigen::Index i = 0; i < delta.cols(); ++i) moved += delta.col(i).norm() > 0;
    EXPECT_EQ(moved, 12);                               // the sparse count
    EXPECT_NEAR(delta.row(0).maxCoeff(), 0.015, 1e-6);  // the accessor's max
    EXPECT_EQ(delta.bottomRows(2).cwiseAbs().maxCoeff(), 0.0f);
    fs::remove_all(folder);
}

TEST(Import, SimpleSkinKeyZeroIsBindShiftedByInverseBindMismatch) {
    // Older SimpleSkin revision: joint 1 sits at (0, 1, 0) but both inverse bind matrices translate by
    // (-0.5, -1, 0), and key 0 leaves joint 2 unrotated, so frame 0 = POSITION - (0.5, 0, 0).
    const std::string path = samplePath("SimpleSkin/SimpleSkin.gltf");
    Scene scene;
    Status st = importGltf(path, ImportSettings{}, scene, nullptr);
    ASSERT_TRUE(st.ok) << st.message;
    ASSERT_EQ(scene.meshes.size(), 1u);
    const AnimatedMesh& mesh = scene.meshes[0];
    EXPECT_TRUE(mesh.bind.isIdentity(0));
    ASSERT_EQ(mesh.rest.cols(), 10);
    ASSERT_EQ(mesh.times.size(), 12);
    EXPECT_TRUE(mesh.frames.allFinite());
    EXPECT_EQ(mesh.triangles.cols(), 8);
    Eigen::Matrix3Xf expected = mesh.rest;
    expected.row(0).array() -= 0.5f;
    expectMatrixNear(frameOf(mesh, 0), expected, 1e-6, "frame 0");
    // Vertices of the bottom row (y = 0) have weight 1 on joint 1, which never moves.
    for (int k = 0; k < 12; ++k)
        for (Eigen::Index i = 0; i < mesh.rest.cols(); ++i)
            if (mesh.rest(1, i) == 0) {
                EXPECT_NEAR((frameOf(mesh, k).col(i) - expected.col(i)).norm(), 0, 1e-6);
            }
    // Later keys bend the top.
    EXPECT_GT((frameOf(mesh, 4) - expected).cwiseAbs().maxCoeff(), 0.1);
}

TEST(Import, FoxSkinnedHasThreeClipsAtTheirKeyTimes) {
    const std::string path = samplePath("Fox/Fox.glb");
    Scene scene;
    Status st = importGltf(path, ImportSettings{}, scene, nullptr);
    ASSERT_TRUE(st.ok) << st.message;
    ASSERT_EQ(scene.meshes.size(), 1u);
    const AnimatedMesh& mesh = scene.meshes[0];
    EXPECT_EQ(mesh.label, "node 'fox' mesh 'fox1' primitive 0");
    EXPECT_EQ(mesh.rest.cols(), 1728);
    EXPECT_TRUE(mesh.frames.allFinite());
    EXPECT_EQ(mesh.triangles.cols(), 1728 / 3);
    tinygltf::Model model = loadModel(path);
    ASSERT_EQ(mesh.clips.size(), 3u);
    const char* names[] = {"Survey", "Walk", "Run"};
    int first = 0;
    for (int c = 0; c < 3; ++c) {
        EXPECT_EQ(mesh.clips[size_t(c)].name, names[c]);
        EXPECT_EQ(mesh.clips[size_t(c)].animation, c);
        EXPECT_EQ(mesh.clips[size_t(c)].first_frame, first);
        const int keys = int(model.accessors[size_t(model.animations[size_t(c)].samplers[0].input)].count);
        EXPECT_EQ(mesh.clips[size_t(c)].frame_count, keys);
        EXPECT_EQ(mesh.times(first), 0.0f);
        first += keys;
    }
    EXPECT_EQ(mesh.frames.rows(), 3 * first);
    // The fox stays about its own size: every frame's bounding box is within 2x of the rest box.
    const double D = diagonal(mesh.rest);
    for (int k = 0; k < first; ++k) {
        const double d = diagonal(frameOf(mesh, k));
        EXPECT_GT(d, 0.5 * D);
        EXPECT_LT(d, 2.0 * D);
    }
    // The embedded texture is kept encoded, byte for byte from its buffer view.
    ASSERT_EQ(scene.document->model.images.size(), 1u);
    const auto& image = scene.document->model.images[0];
    EXPECT_TRUE(image.as_is);
    const auto& view = scene.document->model.bufferViews[size_t(image.bufferView)];
    ASSERT_EQ(image.image.size(), view.byteLength);
    EXPECT_EQ(std::memcmp(image.image.data(), "\x89PNG", 4), 0);
}

TEST(Import, MorphStressTestHasThreeClipsPerPrimitive) {
    const std::string path = samplePath("MorphStressTest/MorphStressTest.gltf");
    // Primitive 0 (the base block) has all-zero targets, so only primitive 1 moves.
    Scene scene;
    std::vector<std::string> warnings;
    Status st = importGltf(path, ImportSettings{}, scene, &warnings);
    ASSERT_TRUE(st.ok) << st.message;
    ASSERT_EQ(scene.meshes.size(), 1u);
    EXPECT_EQ(scene.meshes[0].primitive, 1);
    ASSERT_EQ(warnings.size(), 1u);
    EXPECT_EQ(warnings[0], "node 'Main' mesh 'Cube' primitive 0: no animation moves it; passed through");

    ImportSettings settings;
    settings.include_static = true;
    st = importGltf(path, settings, scene, nullptr);
    ASSERT_TRUE(st.ok) << st.message;
    ASSERT_EQ(scene.meshes.size(), 2u);
    EXPECT_FALSE(scene.meshes[0].animated);
    EXPECT_TRUE(scene.meshes[1].animated);
    for (size_t p = 0; p < 2; ++p) {
        const AnimatedMesh& mesh = scene.meshes[p];
        EXPECT_EQ(mesh.primitive, int(p));
        ASSERT_EQ(mesh.clips.size(), 3u);
        EXPECT_EQ(mesh.clips[0].name, "Individuals");
        EXPECT_EQ(mesh.clips[1].name, "TheWave");
        EXPECT_EQ(mesh.clips[2].name, "Pulse");
        EXPECT_EQ(mesh.clips[0].frame_count, 281);
        EXPECT_EQ(mesh.clips[1].frame_count, 59);
        EXPECT_EQ(mesh.clips[2].frame_count, 191);
        EXPECT_EQ(mesh.clips[2].first_frame, 281 + 59);
        EXPECT_EQ(mesh.frames.rows(), 3 * (281 + 59 + 191));
        EXPECT_TRUE(mesh.frames.allFinite());
    }
    // External images are kept encoded and counted in input_bytes.
    const auto& images = scene.document->model.images;
    ASSERT_EQ(images.size(), 3u);
    int64_t expected_bytes =
        int64_t(fs::file_size(path) + fs::file_size(samplePath("MorphStressTest/MorphStressTest.bin")));
    for (const auto& image : images) {
        EXPECT_TRUE(image.as_is);
        const std::vector<char> file = readFileBytes(samplePath("MorphStressTest/" + image.uri));
        ASSERT_EQ(image.image.size(), file.size()) << image.uri;
        EXPECT_EQ(std::memcmp(image.image.data(), file.data(), file.size()), 0) << image.uri;
        expected_bytes += int64_t(file.size());
    }
    EXPECT_EQ(scene.input_bytes, expected_bytes);
}

TEST(Import, MorphPrimitivesTestWithoutAnimationIsStatic) {
    const std::string path = samplePath("MorphPrimitivesTest/MorphPrimitivesTest.gltf");
    Scene scene;
    std::vector<std::string> warnings;
    Status st = importGltf(path, ImportSettings{}, scene, &warnings);
    ASSERT_TRUE(st.ok) << st.message;
    EXPECT_TRUE(scene.meshes.empty());
    ASSERT_EQ(warnings.size(), 2u);
    EXPECT_EQ(warnings[0], "node 'mesh' mesh 'mesh' primitive 0: no animation moves it; passed through");
    ASSERT_NE(scene.document, nullptr);

    ImportSettings settings;
    settings.include_static = true;
    st = importGltf(path, settings, scene, nullptr);
    ASSERT_TRUE(st.ok) << st.message;
    ASSERT_EQ(scene.meshes.size(), 2u);
    for (size_t p = 0; p < 2; ++p) {
        const AnimatedMesh& mesh = scene.meshes[p];
        EXPECT_EQ(mesh.node, 1);
        EXPECT_EQ(mesh.primitive, int(p));
        EXPECT_FALSE(mesh.animated);
        EXPECT_EQ(mesh.frames.rows(), 0);
        EXPECT_EQ(mesh.times.size(), 0);
        EXPECT_TRUE(mesh.clips.empty());
        EXPECT_GT(mesh.rest.cols(), 0);
        EXPECT_GT(mesh.triangles.cols(), 0);
    }
}

// ---------------------------------------------------------------------------------------------
// Evaluation on synthetic files with known answers
// ---------------------------------------------------------------------------------------------

// Node 0 (parent, translation animated by CUBICSPLINE keys at 0 and 1) -> node 1 (mesh, static
// translation (0, 2, 0), rotation about z animated LINEAR at 0, 0.5, 1 from 0 to 90 to 180 degrees,
// scale animated by STEP in animation 1). Node 2: the same mesh under a fixed matrix, never animated.
std::string writeNodeAnimationFile(const fs::path& folder) {
    GltfBuilder b;
    const int pos = b.addFloats(kTriangle, "VEC3", 3);
    b.j["meshes"] = {{{"name", "tri"}, {"primitives", {{{"attributes", {{"POSITION", pos}}}}}}}};
    b.j["nodes"] = {{{"name", "parent"}, {"children", {1}}},
                    {{"name", "child"}, {"mesh", 0}, {"translation", {0, 2, 0}}},
                    {{"name", "fixed"}, {"mesh", 0}, {"matrix", {2, 0, 0, 0, 0, 2, 0, 0, 0, 0, 2, 0, 5, 6, 7, 1}}}};
    b.j["scenes"] = {{{"nodes", {0, 2}}}};
    const float s = std::sqrt(0.5f);
    const int t2 = b.addFloats({0, 1}, "SCALAR", 1);
    const int t3 = b.addFloats({0, 0.5f, 1}, "SCALAR", 1);
    // in-tangent, value, out-tangent per key
    const int cubic = b.addFloats({0, 0, 0, 0, 0, 0, 1, 0, 0, /**/ 0, 0, 0, 1, 0, 0, 0, 0, 0}, "VEC3", 3);
    const int rot = b.addFloats({0, 0, 0, 1, 0, 0, s, s, 0, 0, 1, 0}, "VEC4", 4);
    const int scale = b.addFloats({1, 1, 1, 2, 2, 2}, "VEC3", 3);
    b.j["animations"] = {
        {{"name", "move"},
         {"samplers",
          {{{"input", t2}, {"output", cubic}, {"interpolation", "CUBICSPLINE"}}, {{"input", t3}, {"output", rot}}}},
         {"channels",
          {{{"sampler", 0}, {"target", {{"node", 0}, {"path", "translation"}}}},
           {{"sampler", 1}, {"target", {{"node", 1}, {"path", "rotation"}}}}}}},
        {{"name", "grow"},
         {"samplers", {{{"input", t2}, {"output", scale}, {"interpolation", "STEP"}}}},
         {"channels", {{{"sampler", 0}, {"target", {{"node", 1}, {"path", "scale"}}}}}}}};
    return b.write(folder / "nodes.gltf");
}

// Expected world position of the triangle of node 1: T(parent x) * T(0,2,0) * Rz(angle) * S(scale).
Eigen::Matrix3Xf expectedChild(double parent_x, double angle, double scale) {
    Eigen::Affine3d m = Eigen::Translation3d(parent_x, 0, 0) * Eigen::Translation3d(0, 2, 0) *
                        Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitZ()) * Eigen::Scaling(scale);
    Eigen::Matrix3Xf tri = Eigen::Map<const Eigen::Matrix3Xf>(kTriangle.data(), 3, 3);
    return transformPoints(m.matrix(), tri);
}

TEST(Import, NodeAnimationCubicSplineSlerpAndStep) {
    const fs::path folder = tempFolder("nodes");
    const std::string path = writeNodeAnimationFile(folder);
    Scene scene;
    std::vector<std::string> warnings;
    ImportSettings settings;
    settings.include_static = true;
    Status st = importGltf(path, settings, scene, &warnings);
    ASSERT_TRUE(st.ok) << st.message;
    ASSERT_EQ(scene.meshes.size(), 2u);
    const AnimatedMesh& child = scene.meshes[0];
    EXPECT_EQ(child.label, "node 'child' mesh 'tri' primitive 0");
    // Rest: default TRS of the parent, the child's translation.
    expectMatrixNear(child.rest, expectedChild(0, 0, 1), 1e-7, "rest");
    // Animation 0: union of the parent's keys {0, 1} and the child's {0, 0.5, 1}.
    ASSERT_EQ(child.clips.size(), 2u);
    EXPECT_EQ(child.clips[0].name, "move");
    EXPECT_EQ(child.clips[0].frame_count, 3);
    EXPECT_FALSE(child.clips[0].step);
    EXPECT_EQ(child.clips[1].name, "grow");
    EXPECT_EQ(child.clips[1].first_frame, 3);
    EXPECT_EQ(child.clips[1].frame_count, 2);
    EXPECT_TRUE(child.clips[1].step);
    ASSERT_EQ(child.times.size(), 5);
    EXPECT_EQ(child.times(1), 0.5f);
    // Hermite at u = 0.5 with p0 = 0, m0 = 1, p1 = 1, m1 = 0: 0.125 + 0.5 = 0.625.
    expectMatrixNear(frameOf(child, 0), expectedChild(0, 0, 1), 1e-6, "move t=0");
    expectMatrixNear(frameOf(child, 1), expectedChild(0.625, M_PI / 2, 1), 1e-6, "move t=0.5");
    expectMatrixNear(frameOf(child, 2), expectedChild(1, M_PI, 1), 1e-6, "move t=1");
    expectMatrixNear(frameOf(child, 3), expectedChild(0, 0, 1), 1e-6, "grow t=0");
    expectMatrixNear(frameOf(child, 4), expectedChild(0, 0, 2), 1e-6, "grow t=1");

    // The fixed node: bind = its matrix, no frames.
    const AnimatedMesh& fixed = scene.meshes[1];
    EXPECT_FALSE(fixed.animated);
    EXPECT_EQ(fixed.frames.rows(), 0);
    EXPECT_DOUBLE_EQ(fixed.bind(0, 0), 2.0);
    EXPECT_DOUBLE_EQ(fixed.bind(2, 3), 7.0);
    expectMatrixNear(fixed.rest.col(1), Eigen::Vector3f(7, 6, 7), 1e-6, "fixed rest");

    // At sample times between keys: slerp to 45 degrees, Hermite at u = 0.25, STEP holds key 0.
    SampleTimes sample;
    sample.times_per_mesh = {Eigen::Vector2f(0.25f, 0.75f), Eigen::VectorXf()};
    sample.clips_per_mesh = {{ClipRange{0, "move", 0, 1, false}, ClipRange{1, "grow", 1, 1, true}}, {}};
    settings.sample = &sample;
    st = importGltf(path, settings, scene, nullptr);
    ASSERT_TRUE(st.ok) << st.message;
    ASSERT_EQ(scene.meshes.size(), 2u);
    const AnimatedMesh& sampled = scene.meshes[0];
    ASSERT_EQ(sampled.frames.rows(), 6);
    EXPECT_EQ(sampled.times(1), 0.75f);
    ASSERT_EQ(sampled.clips.size(), 2u);
    EXPECT_EQ(sampled.clips[1].first_frame, 1);
    const double h10 = 0.25 - 2 * 0.0625 + 0.015625, h01 = 3 * 0.0625 - 2 * 0.015625;
    expectMatrixNear(frameOf(sampled, 0), expectedChild(h10 + h01, M_PI / 4, 1), 1e-6, "move t=0.25");
    expectMatrixNear(frameOf(sampled, 1), expectedChild(0, 0, 1), 1e-6, "grow t=0.75");
    fs::remove_all(folder);
}

// ---------------------------------------------------------------------------------------------
// Inputs read as engines show them: skin weights as three.js normalises them, rotations as three.js uses them
// ---------------------------------------------------------------------------------------------

// A triangle skinned to joints 'root' (static, at the origin) and 'tip' (translated from 0 to (1, 0, 0) over
// t = 0..1), identity inverse bind matrices: at t = 1 a vertex moves by its tip weight along x. weights0 (and
// weights1, a second set, where not empty) are 4 per vertex, as floats or, with `bytes`, normalized UNSIGNED_BYTE
// (the values given are the stored integers).
std::string writeSkinnedTriangle(const fs::path& path, const std::vector<uint8_t>& joints0,
                                 const std::vector<float>& weights0, const std::vector<uint8_t>& joints1 = {},
                                 const std::vector<float>& weights1 = {}, bool bytes = false) {
    GltfBuilder b;
    const int pos = b.addFloats(kTriangle, "VEC3", 3);
    nlohmann::json attributes = {{"POSITION", pos}};
    auto addSet = [&](int set, const std::vector<uint8_t>& joints, const std::vector<float>& weights) {
        attributes["JOINTS_" + std::to_string(set)] =
            b.addRaw(joints.data(), joints.size(), TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE, 3, "VEC4");
        if (!bytes) {
            attributes["WEIGHTS_" + std::to_string(set)] = b.addFloats(weights, "VEC4", 4);
            return;
        }
        const std::vector<uint8_t> stored(weights.begin(), weights.end());
        attributes["WEIGHTS_" + std::to_string(set)] =
            b.addRaw(stored.data(), stored.size(), TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE, 3, "VEC4", true);
    };
    addSet(0, joints0, weights0);
    if (!weights1.empty()) addSet(1, joints1, weights1);
    b.j["meshes"] = {{{"name", "arm"}, {"primitives", {{{"attributes", attributes}}}}}};
    b.j["skins"] = {{{"joints", {1, 2}}}};
    b.j["nodes"] = {{{"name", "skinned"}, {"mesh", 0}, {"skin", 0}},
                    {{"name", "root"}, {"children", {2}}},
                    {{"name", "tip"}}};
    b.j["scenes"] = {{{"nodes", {0, 1}}}};
    const int times = b.addFloats({0, 1}, "SCALAR", 1);
    const int moves = b.addFloats({0, 0, 0, 1, 0, 0}, "VEC3", 3);
    b.j["animations"] = {{{"name", "reach"},
                          {"samplers", {{{"input", times}, {"output", moves}}}},
                          {"channels", {{{"sampler", 0}, {"target", {{"node", 2}, {"path", "translation"}}}}}}}};
    return b.write(path);
}

// The triangle at t = 1 where vertex i has tip weight tip[i] (of weights summing to 1).
Eigen::Matrix3Xf reachedTriangle(const std::vector<double>& tip) {
    Eigen::Matrix3Xf tri = Eigen::Map<const Eigen::Matrix3Xf>(kTriangle.data(), 3, 3);
    for (Eigen::Index i = 0; i < 3; ++i) tri(0, i) += float(tip[size_t(i)]);
    return tri;
}

// A robot's hand weights summing to up to 1.755 are drawn by three.js and Blender as normalised: the skin is
// evaluated with each vertex's weights divided by their sum, as SkinnedMesh.normalizeSkinWeights does (in
// double, stored back as float32), and one warning names the mesh and the range of the sums. A weight above 1
// (vertex 2's 1.2) Blender clamps to 1 first: there it shows 0.3 / 1.3 of the tip's move, three.js 0.3 / 1.5.
TEST(Import, SkinWeightsSummingToOneAndAHalfAreNormalisedAsThreeJs) {
    const fs::path folder = tempFolder("weights-sum");
    const std::string path = writeSkinnedTriangle(folder / "arm.gltf", {0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0},
                                                  {0.9f, 0.6f, 0, 0, 1, 0, 0, 0, 1.2f, 0.3f, 0, 0});
    Scene scene;
    std::vector<std::string> warnings;
    Status st = importGltf(path, ImportSettings{}, scene, &warnings);
    ASSERT_TRUE(st.ok) << st.message;
    ASSERT_EQ(scene.meshes.size(), 1u);
    const AnimatedMesh& mesh = scene.meshes[0];
    ASSERT_EQ(mesh.times.size(), 2);
    // three.js: w * (1 / (|w0| + |w1| + |w2| + |w3|)), stored as float32.
    auto three = [](float w, float a, float b) { return double(float(double(w) * (1.0 / (double(a) + double(b))))); };
    const std::vector<double> tip = {three(0.6f, 0.9f, 0.6f), 0.0, three(0.3f, 1.2f, 0.3f)};
    // At rest the weights sum to 1 again: the triangle stays as stored (as stored weights would scale it by 1.5).
    expectMatrixNear(frameOf(mesh, 0), Eigen::Map<const Eigen::Matrix3Xf>(kTriangle.data(), 3, 3), 1e-7, "t=0");
    expectMatrixNear(frameOf(mesh, 1), reachedTriangle(tip), 1e-7, "t=1");
    EXPECT_NEAR(tip[0], 0.4, 1e-7);
    ASSERT_EQ(warnings.size(), 1u);
    EXPECT_EQ(warnings[0],
              "mesh 'arm': skin weights of 2 of 3 vertices do not sum to 1 (sums 1 to 1.5); they are normalised per "
              "vertex, as three.js and Blender do; 1 vertex has a weight above 1, which Blender clamps to 1 before it "
              "normalises (its vertex groups hold at most 1): hyperskin follows three.js");
    fs::remove_all(folder);
}

// Where engines disagree, three.js is followed: a vertex without weight is wholly its JOINTS_0.x joint (Blender
// leaves it unskinned), and JOINTS_1/WEIGHTS_1 are ignored (three.js reads one set; Blender every set), the first
// set normalised alone. Normalized UNSIGNED_BYTE weights are stored back rounded to n / 255. Measured with
// tests/support/three_playback.mjs and tools/blender_playback.py on this file: three.js and importGltf agree
// exactly, Blender is 70.7 % of D off (vertex 0 left in place).
TEST(Import, SkinWeightsWithoutWeightOrInASecondSetFollowThreeJs) {
    const fs::path folder = tempFolder("weights-sets");
    // Vertex 0: no weight, JOINTS_0.x = tip. Vertex 1: 0.6 root + 0.4 tip in the second set. Vertex 2: 100 / 200
    // root / tip (sum 300 / 255), normalised to 85 / 170.
    const std::string path = writeSkinnedTriangle(folder / "arm.gltf", {1, 0, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0},
                                                  {0, 0, 0, 0, 153, 0, 0, 0, 100, 200, 0, 0},
                                                  {0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0},
                                                  {0, 0, 0, 0, 102, 0, 0, 0, 0, 0, 0, 0}, true);
    Scene scene;
    std::vector<std::string> warnings;
    Status st = importGltf(path, ImportSettings{}, scene, &warnings);
    ASSERT_TRUE(st.ok) << st.message;
    ASSERT_EQ(scene.meshes.size(), 1u);
    const AnimatedMesh& mesh = scene.meshes[0];
    ASSERT_EQ(mesh.times.size(), 2);
    // Vertex 2 at rest: (85 + 170) / 255 = 1 of its position.
    expectMatrixNear(frameOf(mesh, 0), Eigen::Map<const Eigen::Matrix3Xf>(kTriangle.data(), 3, 3), 1e-7, "t=0");
    expectMatrixNear(frameOf(mesh, 1), reachedTriangle({1.0, 0.0, double(float(170 / 255.0))}), 1e-7, "t=1");
    ASSERT_EQ(warnings.size(), 1u);
    EXPECT_EQ(warnings[0],
              "mesh 'arm': JOINTS_1/WEIGHTS_1 carry weight on 1 of 3 vertices (up to 40% of a vertex's weight); "
              "three.js reads only JOINTS_0/WEIGHTS_0 and normalises those per vertex (sums 0 to 1.176471), Blender "
              "uses every set: hyperskin follows three.js; 1 vertex has no weight in WEIGHTS_0, which three.js binds "
              "wholly to its JOINTS_0.x joint and Blender leaves unskinned: hyperskin follows three.js");
    fs::remove_all(folder);
}

// Valid weights in two sets (each vertex's sum over both is 1) are played as the glTF specification says, every set
// (Blender does; three.js reads only the first), with no warning: only an invalid file is read as three.js shows it.
TEST(Import, ValidSkinWeightsInTwoSetsAreKept) {
    const fs::path folder = tempFolder("weights-two-sets");
    // Vertex 1: 0.6 root in the first set + 0.4 tip in the second.
    const std::string path = writeSkinnedTriangle(folder / "arm.gltf", {1, 0, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0},
                                                  {255, 0, 0, 0, 153, 0, 0, 0, 85, 170, 0, 0},
                                                  {0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0},
                                                  {0, 0, 0, 0, 102, 0, 0, 0, 0, 0, 0, 0}, true);
    Scene scene;
    std::vector<std::string> warnings;
    Status st = importGltf(path, ImportSettings{}, scene, &warnings);
    ASSERT_TRUE(st.ok) << st.message;
    ASSERT_EQ(scene.meshes.size(), 1u);
    expectMatrixNear(frameOf(scene.meshes[0], 1), reachedTriangle({1.0, double(float(102 / 255.0)), double(float(170 / 255.0))}),
                     1e-6, "t=1");
    EXPECT_TRUE(warnings.empty()) << warnings[0];
    fs::remove_all(folder);
}

// Matrix4.compose of three.js, by hand, for a rotation about z by the quaternion (0, 0, z, w) as it is: x2 = y2 =
// 0, so te[0] = te[5] = 1 - 2 z^2, te[1] = -te[4] = 2 w z, te[10] = 1.
Eigen::Matrix3d threeComposeAboutZ(double z, double w) {
    Eigen::Matrix3d m = Eigen::Matrix3d::Identity();
    m(0, 0) = m(1, 1) = 1 - z * (z + z);
    m(1, 0) = w * (z + z);
    m(0, 1) = -w * (z + z);
    return m;
}

// Quaternion.slerpFlat of three.js, by hand, for two quaternions about z (0, 0, z, w) whose dot product is below
// 0.9995 (its slerp branch).
Eigen::Vector2d threeSlerpAboutZ(double z0, double w0, double z1, double w1, double t) {
    const double theta = std::acos(z0 * z1 + w0 * w1), sin = std::sin(theta);
    const double s = std::sin((1 - t) * theta) / sin, u = std::sin(t * theta) / sin;
    return {z0 * s + z1 * u, w0 * s + w1 * u};
}

// Rotation keys and a node rotation of length 1.0002 (valid for the Khronos validator, whose tolerance is 0.00769):
// three.js uses them as stored, and a quaternion of length l composes to l^2 R + (1 - l^2) I; Blender normalises
// them. The import follows three.js, between keys with its slerp, and warns once for the file. CUBICSPLINE keys
// are made unit between keys and at the first key (GLTFCubicSplineQuaternionInterpolant), as stored at the last.
TEST(Import, NonUnitRotationsComposeAsThreeJs) {
    const fs::path folder = tempFolder("rotation-length");
    const float L = 1.0002f, c8 = std::cos(float(M_PI) / 8), s8 = std::sin(float(M_PI) / 8), s4 = std::sqrt(0.5f);
    GltfBuilder b;
    const int pos = b.addFloats(kTriangle, "VEC3", 3);
    b.j["meshes"] = {{{"name", "tri"}, {"primitives", {{{"attributes", {{"POSITION", pos}}}}}}}};
    b.j["nodes"] = {{{"name", "spun"}, {"mesh", 0}},
                    {{"name", "tilted"}, {"mesh", 0}, {"rotation", {0, 0, 1.0002 * M_SQRT1_2, 1.0002 * M_SQRT1_2}}}};
    b.j["scenes"] = {{{"nodes", {0, 1}}}};
    const int times = b.addFloats({0, 1}, "SCALAR", 1);
    // 45 then 90 degrees about z, of length L; CUBICSPLINE: zero tangents.
    const int linear = b.addFloats({0, 0, L * s8, L * c8, 0, 0, L * s4, L * s4}, "VEC4", 4);
    const int cubic = b.addFloats({0, 0, 0, 0, 0, 0, L * s8, L * c8, 0, 0, 0, 0, /**/ 0, 0, 0, 0, 0, 0, L * s4,
                                   L * s4, 0, 0, 0, 0},
                                  "VEC4", 4);
    b.j["animations"] = {{{"name", "spin"},
                          {"samplers", {{{"input", times}, {"output", linear}}}},
                          {"channels", {{{"sampler", 0}, {"target", {{"node", 0}, {"path", "rotation"}}}}}}},
                         {{"name", "spline"},
                          {"samplers", {{{"input", times}, {"output", cubic}, {"interpolation", "CUBICSPLINE"}}}},
                          {"channels", {{{"sampler", 0}, {"target", {{"node", 0}, {"path", "rotation"}}}}}}}};
    const std::string path = b.write(folder / "spin.gltf");
    Scene scene;
    std::vector<std::string> warnings;
    ImportSettings settings;
    settings.include_static = true;
    Status st = importGltf(path, settings, scene, &warnings);
    ASSERT_TRUE(st.ok) << st.message;
    ASSERT_EQ(scene.meshes.size(), 2u);
    const Eigen::Matrix3Xd tri = Eigen::Map<const Eigen::Matrix3Xf>(kTriangle.data(), 3, 3).cast<double>();
    auto turned = [&](const Eigen::Matrix3d& m) { return Eigen::Matrix3Xd(m * tri); };
    const double z0 = double(L * s8), w0 = double(L * c8), z1 = double(L * s4), w1 = double(L * s4);
    // The static node: (0, 1, 0) goes to (-l^2, 1 - l^2, 0), not to (-1, 0, 0).
    const AnimatedMesh& tilted = scene.meshes[1];
    expectMatrixNear(tilted.rest, turned(threeComposeAboutZ(1.0002 * M_SQRT1_2, 1.0002 * M_SQRT1_2)), 1e-7, "node");
    EXPECT_NEAR(tilted.rest(1, 2), 1 - 1.0002 * 1.0002, 1e-7);
    // LINEAR: key 0 (slerpFlat at t = 0 leaves it as stored), key 1 (copied). CUBICSPLINE: key 0 made unit (the
    // spline at its start), key 1 as stored.
    const AnimatedMesh& spun = scene.meshes[0];
    ASSERT_EQ(spun.times.size(), 4);
    const double l0 = std::sqrt(z0 * z0 + w0 * w0);
    expectMatrixNear(frameOf(spun, 0), turned(threeComposeAboutZ(z0, w0)), 1e-7, "linear t=0");
    expectMatrixNear(frameOf(spun, 1), turned(threeComposeAboutZ(z1, w1)), 1e-7, "linear t=1");
    expectMatrixNear(frameOf(spun, 2), turned(threeComposeAboutZ(z0 * (1 / l0), w0 * (1 / l0))), 1e-7, "cubic t=0");
    expectMatrixNear(frameOf(spun, 3), turned(threeComposeAboutZ(z1, w1)), 1e-7, "cubic t=1");
    // Between keys: slerpFlat of the keys as stored, and the spline's midpoint made unit (67.5 degrees).
    SampleTimes sample;
    sample.times_per_mesh = {Eigen::Vector2f(0.25f, 0.5f), Eigen::VectorXf()};
    sample.clips_per_mesh = {{ClipRange{0, "spin", 0, 1, false}, ClipRange{1, "spline", 1, 1, false}}, {}};
    settings.sample = &sample;
    st = importGltf(path, settings, scene, nullptr);
    ASSERT_TRUE(st.ok) << st.message;
    const Eigen::Vector2d q = threeSlerpAboutZ(z0, w0, z1, w1, 0.25);
    expectMatrixNear(frameOf(scene.meshes[0], 0), turned(threeComposeAboutZ(q(0), q(1))), 1e-7, "linear t=0.25");
    const Eigen::Matrix3d spline = Eigen::AngleAxisd(67.5 * M_PI / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    expectMatrixNear(frameOf(scene.meshes[0], 1), turned(spline), 1e-7, "cubic t=0.5");
    ASSERT_EQ(warnings.size(), 1u);
    EXPECT_EQ(warnings[0],
              "5 rotations are not a unit quaternion beyond rounding (farthest: animation 'spin' channel 0 key 0, "
              "length 1.0002); three.js uses rotations as stored (a quaternion of length l turns by l^2 R + (1 - l^2) "
              "I), Blender normalises them: hyperskin follows three.js");
    fs::remove_all(folder);
}

// Valid files (weights summing to 1 to float rounding, rotations of unit length to float rounding: Fox, CesiumMan's
// keys are off by up to 2.8e-7) give no warning and are evaluated as before: unit rotations, weights as stored.
TEST(Import, ValidSkinnedInputsGiveNoWarnings) {
    for (const char* sample : {"Fox/Fox.glb", "SimpleMorph/SimpleMorph.gltf"}) {
        Scene scene;
        std::vector<std::string> warnings;
        Status st = importGltf(samplePath(sample), ImportSettings{}, scene, &warnings);
        ASSERT_TRUE(st.ok) << st.message;
        EXPECT_TRUE(warnings.empty()) << sample << ": " << warnings.front();
    }
    const fs::path folder = tempFolder("weights-valid");
    const std::string path = writeSkinnedTriangle(folder / "arm.gltf", {0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0},
                                                  {0.7f, 0.3f, 0, 0, 1, 0, 0, 0, 0.25f, 0.75f, 0, 0});
    Scene scene;
    std::vector<std::string> warnings;
    Status st = importGltf(path, ImportSettings{}, scene, &warnings);
    ASSERT_TRUE(st.ok) << st.message;
    EXPECT_TRUE(warnings.empty()) << warnings.front();
    ASSERT_EQ(scene.meshes.size(), 1u);
    expectMatrixNear(frameOf(scene.meshes[0], 1), reachedTriangle({double(0.3f), 0.0, 0.75}), 1e-7, "t=1");
    fs::remove_all(folder);
}

TEST(Import, SampleTimesMustMatchTheCandidate) {
    const std::string path = dataDir() + "/groundtruth/cylinder-poses-1.glb";
    Scene scene;
    SampleTimes sample;
    sample.times_per_mesh = {Eigen::Vector2f(1 / 60.0f, 0.0f)};
    sample.clips_per_mesh = {{ClipRange{0, "x", 0, 2, false}}};
    ImportSettings settings;
    settings.sample = &sample;
    Status st = importGltf(path, settings, scene, nullptr);
    ASSERT_TRUE(st.ok) << st.message;
    ASSERT_EQ(scene.meshes.size(), 1u);
    tinygltf::Model model = loadModel(path);
    const auto& prim = model.meshes[0].primitives[0];
    const Eigen::Matrix3Xf base = readPositions(model, prim.attributes.at("POSITION"));
    const Eigen::Matrix3Xf halfway = base + 0.5f * readPositions(model, prim.targets[0].at("POSITION")) +
                                     0.5f * readPositions(model, prim.targets[1].at("POSITION"));
    expectMatrixNear(frameOf(scene.meshes[0], 0), halfway, 1e-5, "t = 1/60");

    sample.clips_per_mesh = {{ClipRange{3, "x", 0, 2, false}}};
    st = importGltf(path, settings, scene, nullptr);
    ASSERT_FALSE(st.ok);
    EXPECT_NE(st.message.find("candidate has 1 animations, reference clip needs animation 3"), std::string::npos)
        << st.message;

    sample.times_per_mesh.push_back(Eigen::VectorXf());
    sample.clips_per_mesh = {{}, {}};
    st = importGltf(path, settings, scene, nullptr);
    ASSERT_FALSE(st.ok);
    EXPECT_NE(st.message.find("candidate has 1 primitive instances, reference has 2"), std::string::npos) << st.message;
}

TEST(Import, QuantizedPositionsAndTargetsDequantize) {
    // KHR_mesh_quantization: POSITION as unsigned short (not normalized), the morph target as
    // normalized byte (c / 127).
    GltfBuilder b;
    const uint16_t positions[] = {0, 0, 0, 10, 0, 0, 0, 10, 0, 0, 0};  // padded to 4 bytes
    const int pos = b.addRaw(positions, 20, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT, 3, "VEC3");
    const int8_t target[] = {127, 0, 0, 0, -127, 0, 0, 0, 64, 0, 0, 0};
    const int tgt = b.addRaw(target, 9, TINYGLTF_COMPONENT_TYPE_BYTE, 3, "VEC3", true);
    const int times = b.addFloats({0, 1}, "SCALAR", 1);
    const int weights = b.addFloats({0, 1}, "SCALAR", 1);
    b.j["extensionsUsed"] = {"KHR_mesh_quantization"};
    b.j["extensionsRequired"] = {"KHR_mesh_quantization"};
    b.j["meshes"] = {{{"primitives", {{{"attributes", {{"POSITION", pos}}}, {"targets", {{{"POSITION", tgt}}}}}}}}};
    b.j["nodes"] = {{{"mesh", 0}}};
    b.j["animations"] = {{{"samplers", {{{"input", times}, {"output", weights}}}},
                          {"channels", {{{"sampler", 0}, {"target", {{"node", 0}, {"path", "weights"}}}}}}}};
    const fs::path folder = tempFolder("quantized");
    const std::string path = b.write(folder / "quantized.gltf");
    Scene scene;
    Status st = importGltf(path, ImportSettings{}, scene, nullptr);
    ASSERT_TRUE(st.ok) << st.message;
    ASSERT_EQ(scene.meshes.size(), 1u);
    const AnimatedMesh& mesh = scene.meshes[0];
    Eigen::Matrix3f rest;
    rest << 0, 10, 0, 0, 0, 10, 0, 0, 0;
    expectMatrixNear(mesh.rest, rest, 0, "rest");
    Eigen::Matrix3f moved = rest;
    moved(0, 0) += 1;
    moved(1, 1) -= 1;
    moved(2, 2) += float(64 / 127.0);
    expectMatrixNear(frameOf(mesh, 1), moved, 1e-6, "frame 1");
    EXPECT_EQ(mesh.morph_target_bytes, 9);
    fs::remove_all(folder);
}

TEST(Import, MemoryLimitRefusesLargeEvaluation) {
    ImportSettings settings;
    settings.max_bytes = 10000;  // the file itself is 30 KB
    Scene scene;
    Status st = importGltf(dataDir() + "/groundtruth/cylinder-poses-1.glb", settings, scene, nullptr);
    ASSERT_FALSE(st.ok);
    EXPECT_NE(st.message.find("cylinder-poses-1.glb"), std::string::npos) << st.message;
    EXPECT_NE(st.message.find("limit"), std::string::npos) << st.message;
    settings.max_bytes = 60000;  // loads, but 4 frames x 420 vertices x 12 bytes plus targets do not fit
    st = importGltf(dataDir() + "/groundtruth/cylinder-poses-1.glb", settings, scene, nullptr);
    EXPECT_TRUE(st.ok) << st.message;
    settings.max_bytes = 35000;
    st = importGltf(dataDir() + "/groundtruth/cylinder-poses-1.glb", settings, scene, nullptr);
    ASSERT_FALSE(st.ok);
    EXPECT_NE(st.message.find("memory limit"), std::string::npos) << st.message;
}

// Accessors without a buffer view are zeros that take no bytes in the file: a million-vertex POSITION and
// target of a 1 KB file are refused before they are decoded (they filled 9 GB for 200 million vertices).
TEST(Import, AccessorsWithoutBufferViewsAreRefusedBeforeDecoding) {
    const fs::path folder = tempFolder("no-buffer-view");
    GltfBuilder b;
    const int times = b.addFloats({0, 1}, "SCALAR", 1), weights = b.addFloats({0, 1}, "SCALAR", 1);
    b.j["accessors"][times]["min"] = {0};
    b.j["accessors"][times]["max"] = {1};
    for (int k = 0; k < 2; ++k)
        b.j["accessors"].push_back(
            {{"componentType", 5126}, {"count", 1000000}, {"type", "VEC3"}, {"min", {0, 0, 0}}, {"max", {0, 0, 0}}});
    b.j.update(nlohmann::json::parse(R"({
        "meshes": [{"primitives": [{"attributes": {"POSITION": 2}, "targets": [{"POSITION": 3}]}]}],
        "nodes": [{"mesh": 0}], "scenes": [{"nodes": [0]}],
        "animations": [{"channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}],
                        "samplers": [{"input": 0, "output": 1}]}]})"));
    ASSERT_EQ(times, 0);
    ASSERT_EQ(weights, 1);
    const std::string path = b.write(folder / "zeros.gltf");
    ImportSettings settings;
    settings.max_bytes = 20 << 20;  // each accessor (12 MB) fits, POSITION and target together (24 MB) do not
    Scene scene;
    const Status st = importGltf(path, settings, scene, nullptr);
    ASSERT_FALSE(st.ok);
    EXPECT_NE(st.message.find("POSITION and 1 morph targets of 1000000 vertices need"), std::string::npos)
        << st.message;
    settings.max_bytes = 64 << 20;
    EXPECT_TRUE(importGltf(path, settings, scene, nullptr).ok);
    fs::remove_all(folder);
}

}  // namespace
}  // namespace hyperskin::test
