// hyperskin tests: glTF and OBJ import (load, validate, evaluate frames). API and license in src/hyperskin.h.
#include "gltf_files.h"
#include "helpers.h"
#include "internal.h"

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

std::string samplePath(const std::string& rel) { return dataDir() + "/gltf-samples/" + rel; }

// Float accessor without sparse data, as count * components values.
std::vector<float> readFloats(const tinygltf::Model& m, int index) {
    const auto& a = m.accessors[size_t(index)];
    const auto& v = m.bufferViews[size_t(a.bufferView)];
    const int comps = tinygltf::GetNumComponentsInType(uint32_t(a.type));
    const size_t stride = v.byteStride ? v.byteStride : size_t(4 * comps);
    std::vector<float> out(a.count * size_t(comps));
    const unsigned char* p = m.buffers[size_t(v.buffer)].data.data() + v.byteOffset + a.byteOffset;
    for (size_t i = 0; i < a.count; ++i) std::memcpy(&out[i * size_t(comps)], p + i * stride, size_t(4 * comps));
    return out;
}

Eigen::Matrix3Xf readPositions(const tinygltf::Model& m, int index) {
    std::vector<float> v = readFloats(m, index);
    return Eigen::Map<Eigen::Matrix3Xf>(v.data(), 3, Eigen::Index(v.size() / 3));
}

Eigen::Matrix3Xf frameOf(const AnimatedMesh& mesh, int k) { return mesh.frames.middleRows(3 * k, 3); }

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

double diagonal(const Eigen::Matrix3Xf& p) {
    return (p.rowwise().maxCoeff() - p.rowwise().minCoeff()).cast<double>().norm();
}

std::vector<char> readFileBytes(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    return std::vector<char>((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// A fresh empty folder under the system temp folder.
fs::path tempFolder(const std::string& name) {
    fs::path p = fs::temp_directory_path() / ("hyperskin_import_test_" + name + "_" +
                                              std::to_string(::testing::UnitTest::GetInstance()->random_seed()));
    fs::remove_all(p);
    fs::create_directories(p);
    return p;
}

void writeText(const fs::path& path, const std::string& text) {
    std::ofstream out(path, std::ios::binary);
    out << text;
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

// ---------------------------------------------------------------------------------------------
// OBJ sequences
// ---------------------------------------------------------------------------------------------

TEST(Import, ObjSequenceInNaturalOrder) {
    const fs::path folder = tempFolder("objseq");
    // A quad (fan-triangulated) and a triangle with negative (relative) indices and v/vt/vn forms.
    auto obj = [](float x) {
        std::ostringstream s;
        s << "# frame\nv " << x
          << " 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 3/1 4/1\nv 0 0 1\nf -5//1 -4//1 -1//1\n";
        return s.str();
    };
    writeText(folder / "f1.obj", obj(0.0f));
    writeText(folder / "f10.obj", obj(2.0f));
    writeText(folder / "f2.obj", obj(1.0f));
    writeText(folder / "notes.txt", "not a frame");
    Scene scene;
    Status st = importAnimation(folder.string(), "", ImportSettings{}, scene, nullptr);
    ASSERT_TRUE(st.ok) << st.message;
    ASSERT_EQ(scene.meshes.size(), 1u);
    EXPECT_EQ(scene.document, nullptr);
    const AnimatedMesh& mesh = scene.meshes[0];
    EXPECT_EQ(mesh.node, -1);
    EXPECT_EQ(mesh.mesh, -1);
    EXPECT_EQ(mesh.primitive, -1);
    ASSERT_EQ(mesh.rest.cols(), 5);
    ASSERT_EQ(mesh.frames.rows(), 9);
    EXPECT_EQ(mesh.frames(0, 0), 0.0f);  // f1
    EXPECT_EQ(mesh.frames(3, 0), 1.0f);  // f2
    EXPECT_EQ(mesh.frames(6, 0), 2.0f);  // f10
    EXPECT_EQ(mesh.rest(0, 0), 0.0f);    // rest = first file
    EXPECT_TRUE(mesh.animated);
    EXPECT_NEAR(mesh.times(2), 2 / 30.0, 1e-7);
    ASSERT_EQ(mesh.clips.size(), 1u);
    EXPECT_EQ(mesh.clips[0].animation, 0);
    EXPECT_EQ(mesh.clips[0].name, folder.filename().string());
    EXPECT_EQ(mesh.clips[0].frame_count, 3);
    Eigen::Matrix3Xi tris(3, 3);
    tris << 0, 0, 0, 1, 2, 1, 2, 3, 4;
    EXPECT_EQ(mesh.triangles, tris);

    // A separate rest pose.
    const fs::path rest = folder.parent_path() / (folder.filename().string() + "_rest.obj");
    writeText(rest, obj(-1.0f));
    st = importObjSequence(folder.string(), rest.string(), scene, nullptr);
    ASSERT_TRUE(st.ok) << st.message;
    EXPECT_EQ(scene.meshes[0].rest(0, 0), -1.0f);
    EXPECT_EQ(scene.meshes[0].frames.rows(), 9);
    fs::remove(rest);

    // A frame with a different vertex count.
    writeText(folder / "f3.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
    st = importObjSequence(folder.string(), "", scene, nullptr);
    ASSERT_FALSE(st.ok);
    EXPECT_NE(st.message.find("f3.obj: 3 vertices, expected 5 as in f1.obj"), std::string::npos) << st.message;
    writeText(folder / "f3.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n");
    st = importObjSequence(folder.string(), "", scene, nullptr);
    ASSERT_FALSE(st.ok);
    EXPECT_NE(st.message.find("f3.obj line 4"), std::string::npos) << st.message;
    fs::remove_all(folder);
}

TEST(Import, ObjSequenceRejectsEmptyFolder) {
    const fs::path folder = tempFolder("objempty");
    Scene scene;
    Status st = importObjSequence(folder.string(), "", scene, nullptr);
    ASSERT_FALSE(st.ok);
    EXPECT_NE(st.message.find("no .obj files"), std::string::npos) << st.message;
    fs::remove_all(folder);
}

// ---------------------------------------------------------------------------------------------
// Compressed and quantized input (tests/data/compressed, made by gltfpack and gltf-transform from this
// repository's files; commands in its README.md)
// ---------------------------------------------------------------------------------------------

std::string compressedPath(const std::string& name) { return dataDir() + "/compressed/" + name; }

#ifdef HYPERSKIN_WITH_MESHOPT
constexpr bool kWithMeshopt = true;
#else
constexpr bool kWithMeshopt = false;
#endif
#ifdef HYPERSKIN_WITH_DRACO
constexpr bool kWithDraco = true;
#else
constexpr bool kWithDraco = false;
#endif

// A GLB as its JSON and binary chunk, for making corrupt variants of the compressed files.
struct Glb {
    nlohmann::json json;
    std::vector<unsigned char> bin;
};

Glb readGlb(const std::string& path) {
    const std::vector<char> bytes = readFileBytes(path);
    Glb glb;
    uint32_t json_length = 0, bin_length = 0;
    EXPECT_GE(bytes.size(), 20u) << path;
    if (bytes.size() < 20) return glb;
    std::memcpy(&json_length, &bytes[12], 4);
    glb.json = nlohmann::json::parse(bytes.begin() + 20, bytes.begin() + 20 + json_length);
    const size_t bin = 20 + json_length;
    if (bin + 8 <= bytes.size()) {
        std::memcpy(&bin_length, &bytes[bin], 4);
        glb.bin.assign(bytes.begin() + std::ptrdiff_t(bin + 8), bytes.begin() + std::ptrdiff_t(bin + 8 + bin_length));
    }
    return glb;
}

std::string writeGlb(const fs::path& path, const Glb& glb) {
    std::string text = glb.json.dump();
    while (text.size() % 4) text += ' ';
    std::vector<unsigned char> bin = glb.bin;
    while (bin.size() % 4) bin.push_back(0);
    auto u32 = [](std::string& out, uint32_t v) { out.append(reinterpret_cast<const char*>(&v), 4); };
    std::string out = "glTF";
    u32(out, 2);
    u32(out, uint32_t(12 + 8 + text.size() + (bin.empty() ? 0 : 8 + bin.size())));
    u32(out, uint32_t(text.size()));
    out += "JSON" + text;
    if (!bin.empty()) {
        u32(out, uint32_t(bin.size()));
        out += std::string("BIN\0", 4);
        out.append(reinterpret_cast<const char*>(bin.data()), bin.size());
    }
    writeText(path, out);
    return path.string();
}

// How well the candidate's vertices follow the reference's.
struct Correspondence {
    double max_distance = 0;  // largest vertex distance between matched vertices, over the frames (and rest)
    int unmatched = 0;        // candidate vertices with no reference vertex within the bound
    int uncovered = 0;        // reference vertices with no candidate vertex within the bound
    bool same_order = false;  // same count and candidate vertex i follows reference vertex i
};

// The tools reorder (meshopt, Draco) and weld (Draco edgebreaker) vertices, so each candidate vertex is
// matched with the reference vertex whose trajectory is closest among those within `bound` in the first
// pose: the rest pose, or frame 0 for skinned files (whose POSITION need not be in the reference's units:
// gltfpack moves its dequantization into the inverse bind matrices). `with_rest` also compares the rest.
Correspondence correspond(const AnimatedMesh& ref, const AnimatedMesh& cand, double bound, bool with_rest) {
    Correspondence c;
    const Eigen::Index Vr = ref.rest.cols(), Vc = cand.rest.cols(), F = ref.frames.rows() / 3;
    EXPECT_EQ(cand.frames.rows(), ref.frames.rows()) << cand.label;
    if (cand.frames.rows() != ref.frames.rows() || (!with_rest && F == 0)) return c;
    const Eigen::Matrix3Xf ref_first = with_rest ? ref.rest : Eigen::Matrix3Xf(ref.frames.topRows(3));
    const Eigen::Matrix3Xf cand_first = with_rest ? cand.rest : Eigen::Matrix3Xf(cand.frames.topRows(3));
    auto distance = [&](Eigen::Index i, Eigen::Index j) {
        double d = with_rest ? (cand.rest.col(i) - ref.rest.col(j)).cast<double>().norm() : 0.0;
        for (Eigen::Index k = 0; k < F; ++k)
            d = std::max(d,
                         (cand.frames.block(3 * k, i, 3, 1) - ref.frames.block(3 * k, j, 3, 1)).cast<double>().norm());
        return d;
    };
    std::vector<char> covered(size_t(Vr), 0);
    c.same_order = Vr == Vc;
    for (Eigen::Index i = 0; i < Vc; ++i) {
        double best = std::numeric_limits<double>::infinity();
        for (Eigen::Index j = 0; j < Vr; ++j) {
            if ((cand_first.col(i) - ref_first.col(j)).cast<double>().norm() > bound) continue;
            covered[size_t(j)] = 1;
            best = std::min(best, distance(i, j));
        }
        if (std::isinf(best))
            ++c.unmatched;
        else
            c.max_distance = std::max(c.max_distance, best);
        if (c.same_order && distance(i, i) > bound) c.same_order = false;
    }
    c.uncovered = int(std::count(covered.begin(), covered.end(), 0));
    return c;
}

// Every candidate vertex follows a reference vertex within `bound` and every reference vertex is
// represented; the error is not zero (the tools are lossy, so a zero would mean the comparison saw
// the original file).
void expectFollows(const AnimatedMesh& ref, const AnimatedMesh& cand, double bound, bool with_rest,
                   Correspondence* out = nullptr) {
    const Correspondence c = correspond(ref, cand, bound, with_rest);
    EXPECT_EQ(c.unmatched, 0) << cand.label;
    EXPECT_EQ(c.uncovered, 0) << cand.label;
    EXPECT_LE(c.max_distance, bound) << cand.label << " (D " << diagonal(ref.rest) << ")";
    EXPECT_GT(c.max_distance, 0.0) << cand.label;
    if (out) *out = c;
}

// Imports the original at its key times and the compressed file at the same times (as `report` does).
void importPair(const std::string& original, const std::string& compressed, bool include_static, Scene& ref,
                Scene& cand) {
    ImportSettings settings;
    settings.include_static = include_static;
    Status st = importGltf(original, settings, ref, nullptr);
    ASSERT_TRUE(st.ok) << st.message;
    SampleTimes sample;
    for (const AnimatedMesh& mesh : ref.meshes) {
        sample.times_per_mesh.push_back(mesh.times);
        sample.clips_per_mesh.push_back(mesh.clips);
    }
    settings.sample = &sample;
    std::vector<std::string> warnings;
    st = importGltf(compressed, settings, cand, &warnings);
    ASSERT_TRUE(st.ok) << st.message;
    ASSERT_EQ(cand.meshes.size(), ref.meshes.size());
}

// Largest stretch of the bind matrix: world distance per unit of local (quantized) distance.
double bindScale(const AnimatedMesh& mesh) {
    return Eigen::JacobiSVD<Eigen::Matrix3d>(mesh.bind.topLeftCorner<3, 3>()).singularValues()(0);
}

// Base positions and morph displacements of mesh 0 primitive 0 of a (plain) original, local space.
struct MorphData {
    Eigen::Matrix3Xf base;
    std::vector<Eigen::Matrix3Xf> targets;
};

// Float VEC3 accessor, sparse or not.
Eigen::Matrix3Xf readVec3(const tinygltf::Model& m, int index) {
    const auto& a = m.accessors[size_t(index)];
    Eigen::Matrix3Xf out =
        a.bufferView >= 0 ? readPositions(m, index) : Eigen::Matrix3Xf::Zero(3, Eigen::Index(a.count));
    if (a.sparse.isSparse) {
        const auto& iv = m.bufferViews[size_t(a.sparse.indices.bufferView)];
        const auto& vv = m.bufferViews[size_t(a.sparse.values.bufferView)];
        const unsigned char* ip =
            m.buffers[size_t(iv.buffer)].data.data() + iv.byteOffset + a.sparse.indices.byteOffset;
        const unsigned char* vp =
            m.buffers[size_t(vv.buffer)].data.data() + vv.byteOffset + a.sparse.values.byteOffset;
        const size_t isize = size_t(tinygltf::GetComponentSizeInBytes(uint32_t(a.sparse.indices.componentType)));
        for (int k = 0; k < a.sparse.count; ++k) {
            uint32_t i = 0;
            std::memcpy(&i, ip + size_t(k) * isize, isize);  // little-endian
            std::memcpy(out.col(Eigen::Index(i)).data(), vp + size_t(k) * 12, 12);
        }
    }
    return out;
}

MorphData morphData(const std::string& path) {
    const tinygltf::Model model = loadModel(path);
    const auto& prim = model.meshes[0].primitives[0];
    MorphData d;
    d.base = readVec3(model, prim.attributes.at("POSITION"));
    for (const auto& target : prim.targets) d.targets.push_back(readVec3(model, target.at("POSITION")));
    return d;
}

// gltfpack -vp 14 puts base positions and displacements on one grid: its step is the largest extent of the
// base bounding box padded on each axis by the largest |displacement| of any target, over 2^14 - 1 (that
// step is the node scale gltfpack writes).
double gltfpackStep(const MorphData& d, int bits) {
    Eigen::Vector3d extent = (d.base.rowwise().maxCoeff() - d.base.rowwise().minCoeff()).cast<double>();
    Eigen::Vector3d pad = Eigen::Vector3d::Zero();
    for (const auto& t : d.targets) pad = pad.cwiseMax(t.cwiseAbs().rowwise().maxCoeff().cast<double>());
    return (extent + 2 * pad).maxCoeff() / double((1 << bits) - 1);
}

// Largest change of a morph-target displacement component (local units) when the key weights of the
// file's first animation are stored as 8-bit normalized integers (gltfpack -cc): sum over targets of
// max_k |w - round(255 w) / 255| * max |displacement|. Zero for one-hot (0 / 1) weights.
double weightRoundingError(const std::string& path, const MorphData& d) {
    const tinygltf::Model model = loadModel(path);
    const std::vector<float> w = readFloats(model, model.animations[0].samplers[0].output);
    const size_t T = d.targets.size();
    double sum = 0;
    for (size_t t = 0; t < T; ++t) {
        double worst = 0;
        for (size_t k = t; k < w.size(); k += T)
            worst = std::max(worst, std::abs(double(w[k]) - std::round(255.0 * w[k]) / 255.0));
        sum += worst * double(d.targets[t].cwiseAbs().maxCoeff());
    }
    return sum;
}

TEST(ImportCompressed, GltfpackMeshoptMorphTargetsMatchOriginalWithinQuantization) {
    if (!kWithMeshopt) GTEST_SKIP() << "built without HYPERSKIN_WITH_MESHOPT";
    struct Case {
        const char* compressed;
        std::string original;
    };
    for (const Case& c : {Case{"cylinder-poses-1.gltfpack-cc.glb", dataDir() + "/groundtruth/cylinder-poses-1.glb"},
                          Case{"tentacle.gltfpack-cc.glb", samplesDir() + "/tentacle.glb"},
                          Case{"AnimatedMorphCube.gltfpack-cc.glb",
                               samplePath("AnimatedMorphCube/AnimatedMorphCube.gltf")}}) {
        SCOPED_TRACE(c.compressed);
        Scene ref, cand;
        importPair(c.original, compressedPath(c.compressed), false, ref, cand);
        ASSERT_EQ(ref.meshes.size(), 1u);
        const AnimatedMesh& r = ref.meshes[0];
        // Per coordinate, local units: half a step for the base, half a step per unit of morph weight
        // for the displacements (the keys' weights sum to at most 1 in these files), and the 8-bit
        // weight outputs; to a world distance by sqrt(3) and the bind's stretch; float rounding.
        const MorphData d = morphData(c.original);
        const double step = gltfpackStep(d, 14);
        const double D = diagonal(r.rest);
        const double bound =
            bindScale(r) * std::sqrt(3.0) * (step + weightRoundingError(c.original, d)) + 1e-6 * D;
        Correspondence m;
        expectFollows(r, cand.meshes[0], bound, true, &m);
        EXPECT_FALSE(m.same_order);  // gltfpack reorders vertices for its codecs
    }
}

// gltf-transform quantize (and its meshopt command, which quantizes first): positions and displacements
// divided by s, the largest half extent of the mesh volume (the base bounding box widened by twice the
// displacements' range and by 0), rounded to bits - 1 magnitude bits of a signed normalized integer; reading
// it back adds the bit replication's deviation, below one unit of the S-bit storage. Per coordinate, local:
double gltfTransformQuantizeError(const MorphData& d, int bits) {
    Eigen::Vector3d lo = d.base.rowwise().minCoeff().cast<double>(), hi = d.base.rowwise().maxCoeff().cast<double>();
    for (const auto& t : d.targets) {
        lo = lo.cwiseMin((2 * t.rowwise().minCoeff().cast<double>()).cwiseMin(Eigen::Vector3d::Zero()));
        hi = hi.cwiseMax((2 * t.rowwise().maxCoeff().cast<double>()).cwiseMax(Eigen::Vector3d::Zero()));
    }
    const double s = ((hi - lo) / 2).maxCoeff();
    const int storage = bits <= 8 ? 8 : 16;
    return s * (0.5 / ((1 << (bits - 1)) - 1) + 1.0 / ((1 << (storage - 1)) - 1));
}

// Draco (gltf-transform draco, quantization volume "mesh"): a grid over the base positions' largest extent
// with 2^bits - 1 steps; half a step per coordinate. Displacements stay plain floats.
double dracoPositionError(const MorphData& d, int bits) {
    return 0.5 * (d.base.rowwise().maxCoeff() - d.base.rowwise().minCoeff()).cast<double>().maxCoeff() /
           double((1 << bits) - 1);
}

TEST(ImportCompressed, GltfpackExponentialFilterFloatPositions) {
    if (!kWithMeshopt) GTEST_SKIP() << "built without HYPERSKIN_WITH_MESHOPT";
    // gltfpack -vpf keeps float positions and -cc stores them with the EXPONENTIAL filter: a 14-bit
    // mantissa over a shared exponent, so each coordinate moves by at most 2^-13 of the largest magnitude.
    const std::string original = dataDir() + "/groundtruth/cylinder-poses-1.glb";
    const Glb glb = readGlb(compressedPath("cylinder-poses-1.gltfpack-cc-vpf.glb"));
    EXPECT_EQ(glb.json["bufferViews"][0]["extensions"]["EXT_meshopt_compression"]["filter"], "EXPONENTIAL");
    Scene ref, cand;
    importPair(original, compressedPath("cylinder-poses-1.gltfpack-cc-vpf.glb"), false, ref, cand);
    const MorphData d = morphData(original);
    double largest_delta = 0;
    for (const auto& t : d.targets) largest_delta = std::max(largest_delta, double(t.cwiseAbs().maxCoeff()));
    const double bound = std::sqrt(3.0) * std::ldexp(double(d.base.cwiseAbs().maxCoeff()) + largest_delta, -13) +
                         1e-6 * diagonal(ref.meshes[0].rest);
    expectFollows(ref.meshes[0], cand.meshes[0], bound, true);
}

TEST(ImportCompressed, GltfpackSkinWithQuaternionFilter) {
    if (!kWithMeshopt) GTEST_SKIP() << "built without HYPERSKIN_WITH_MESHOPT";
    // SimpleSkin through gltfpack -cc: meshopt inverse binds (MAT4, stride 64), rotations with the
    // QUATERNION filter (12 bits), 8-bit weights, 14-bit positions. Bounds: half a position step, the
    // weights' rounding (4 x 0.5 / 255) times the animation's extent D, and 2 joints x 1e-3 rad x D for
    // the rotations (a 12-bit quaternion component errs by 0.5 / 2047 / sqrt(2)).
    const std::string original = samplePath("SimpleSkin/SimpleSkin.gltf");
    const Glb glb = readGlb(compressedPath("SimpleSkin.gltfpack-cc.glb"));
    bool quaternion = false;
    for (const auto& view : glb.json["bufferViews"])
        quaternion |= view.contains("extensions") &&
                      view["extensions"]["EXT_meshopt_compression"].value("filter", "") == "QUATERNION";
    EXPECT_TRUE(quaternion);
    Scene ref, cand;
    importPair(original, compressedPath("SimpleSkin.gltfpack-cc.glb"), false, ref, cand);
    ASSERT_EQ(ref.meshes.size(), 1u);
    const AnimatedMesh& r = ref.meshes[0];
    const double D = (r.frames.reshaped(3, Eigen::Index(r.frames.size() / 3)).rowwise().maxCoeff() -
                      r.frames.reshaped(3, Eigen::Index(r.frames.size() / 3)).rowwise().minCoeff())
                         .cast<double>()
                         .norm();
    const double step = gltfpackStep(morphData(original), 14);
    const double bound = std::sqrt(3.0) * step / 2 + 4 * 0.5 / 255 * D + 2 * 1e-3 * D;
    expectFollows(r, cand.meshes[0], bound, false);
}

TEST(ImportCompressed, GltfpackGltfWithExternalBinReadsLikeTheGlb) {
    if (!kWithMeshopt) GTEST_SKIP() << "built without HYPERSKIN_WITH_MESHOPT";
    // gltfpack writes the same data to .gltf + .bin (the fallback buffer has no uri there either).
    Scene glb, gltf;
    ASSERT_TRUE(importGltf(compressedPath("SimpleSkin.gltfpack-cc.glb"), ImportSettings{}, glb, nullptr).ok);
    const Status st = importGltf(compressedPath("SimpleSkin.gltfpack-cc.gltf"), ImportSettings{}, gltf, nullptr);
    ASSERT_TRUE(st.ok) << st.message;
    ASSERT_EQ(gltf.meshes.size(), 1u);
    EXPECT_EQ(gltf.meshes[0].rest, glb.meshes[0].rest);
    EXPECT_EQ(gltf.meshes[0].frames, glb.meshes[0].frames);
    EXPECT_EQ(gltf.input_bytes, int64_t(fs::file_size(compressedPath("SimpleSkin.gltfpack-cc.gltf")) +
                                        fs::file_size(compressedPath("SimpleSkin.gltfpack-cc.bin"))));
}

TEST(ImportCompressed, GltfTransformMeshoptMatchesOriginal) {
    if (!kWithMeshopt) GTEST_SKIP() << "built without HYPERSKIN_WITH_MESHOPT";
    // gltf-transform meshopt: reorder, quantize (14-bit positions), EXT_meshopt_compression. A frame is
    // base + displacement (one-hot keys): twice the quantization error per coordinate.
    const std::string original = dataDir() + "/groundtruth/cylinder-poses-1.glb";
    Scene ref, cand;
    importPair(original, compressedPath("cylinder-poses-1.gltf-transform-meshopt.glb"), false, ref, cand);
    const double bound = std::sqrt(3.0) * 2 * gltfTransformQuantizeError(morphData(original), 14) +
                         1e-6 * diagonal(ref.meshes[0].rest);
    expectFollows(ref.meshes[0], cand.meshes[0], bound, true);
}

TEST(ImportCompressed, MeshQuantizationMatchesOriginal) {
    // KHR_mesh_quantization without compression (gltf-transform quantize): POSITION and the morph
    // displacements as normalized SHORT (14 bits) or BYTE (8 bits), NORMAL as BYTE, TEXCOORD as
    // UNSIGNED_BYTE; the vertex order is kept. Bounds as in gltfTransformQuantizeError, weights sum <= 1.
    struct Case {
        const char* compressed;
        std::string original;
        int bits;
        int position_type;
        bool animated;
    };
    for (const Case& c :
         {Case{"cylinder-poses-1.gltf-transform-quantize.glb", dataDir() + "/groundtruth/cylinder-poses-1.glb", 14,
               TINYGLTF_COMPONENT_TYPE_SHORT, true},
          Case{"AnimatedMorphCube.gltf-transform-quantize-8bit.glb",
               samplePath("AnimatedMorphCube/AnimatedMorphCube.gltf"), 8, TINYGLTF_COMPONENT_TYPE_BYTE, true},
          Case{"singleBlendshapeCube_sparse.gltf-transform-quantize.glb",
               samplePath("tinygltf/singleBlendshapeCube_sparse.glb"), 14, TINYGLTF_COMPONENT_TYPE_SHORT, false}}) {
        SCOPED_TRACE(c.compressed);
        const tinygltf::Model model = loadModel(compressedPath(c.compressed));
        const auto& prim = model.meshes[0].primitives[0];
        const auto& position = model.accessors[size_t(prim.attributes.at("POSITION"))];
        EXPECT_EQ(position.componentType, c.position_type);
        EXPECT_TRUE(position.normalized);
        EXPECT_EQ(model.accessors[size_t(prim.targets[0].at("POSITION"))].componentType, c.position_type);
        if (prim.attributes.count("NORMAL")) {
            EXPECT_EQ(model.accessors[size_t(prim.attributes.at("NORMAL"))].componentType,
                      TINYGLTF_COMPONENT_TYPE_BYTE);
        }
        if (prim.attributes.count("TEXCOORD_0")) {
            EXPECT_EQ(model.accessors[size_t(prim.attributes.at("TEXCOORD_0"))].componentType,
                      TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE);
        }
        Scene ref, cand;
        importPair(c.original, compressedPath(c.compressed), !c.animated, ref, cand);
        ASSERT_EQ(ref.meshes.size(), 1u);
        const AnimatedMesh& r = ref.meshes[0];
        const double bound =
            bindScale(r) * std::sqrt(3.0) * 2 * gltfTransformQuantizeError(morphData(c.original), c.bits) +
            1e-6 * diagonal(r.rest);
        Correspondence m;
        expectFollows(r, cand.meshes[0], bound, true, &m);
        EXPECT_TRUE(m.same_order);
        EXPECT_EQ(cand.meshes[0].animated, c.animated);
    }
}

TEST(ImportCompressed, DracoKeepsMorphTargetsPlain) {
    if (!kWithDraco) GTEST_SKIP() << "built without HYPERSKIN_WITH_DRACO";
    // gltf-transform draco: POSITION and indices in Draco (14-bit positions, sequential coding because
    // of the targets); the displacements stay plain float accessors in the same vertex order.
    const std::string original = dataDir() + "/groundtruth/cylinder-poses-1.glb";
    const std::string compressed = compressedPath("cylinder-poses-1.gltf-transform-draco.glb");
    const Glb glb = readGlb(compressed);
    const nlohmann::json& prim = glb.json["meshes"][0]["primitives"][0];
    ASSERT_TRUE(prim["extensions"].contains("KHR_draco_mesh_compression"));
    EXPECT_FALSE(glb.json["accessors"][prim["attributes"]["POSITION"].get<size_t>()].contains("bufferView"));
    EXPECT_TRUE(glb.json["accessors"][prim["targets"][0]["POSITION"].get<size_t>()].contains("bufferView"));
    Scene ref, cand;
    importPair(original, compressed, false, ref, cand);
    const double bound =
        std::sqrt(3.0) * dracoPositionError(morphData(original), 14) + 1e-6 * diagonal(ref.meshes[0].rest);
    expectFollows(ref.meshes[0], cand.meshes[0], bound, true);
    EXPECT_EQ(cand.meshes[0].triangles.cols(), ref.meshes[0].triangles.cols());
    EXPECT_EQ(cand.meshes[0].morph_target_bytes, ref.meshes[0].morph_target_bytes);
}

TEST(ImportCompressed, DracoSkinsDecodeJointsAndWeights) {
    if (!kWithDraco) GTEST_SKIP() << "built without HYPERSKIN_WITH_DRACO";
    // gltf-transform draco with edgebreaker: POSITION, TEXCOORD_0, JOINTS_0, WEIGHTS_0 and indices in Draco;
    // the Fox's 1728 vertices (split at UV seams) are welded to 434. Bounds: half a position step, and
    // the weights (Draco's 12-bit generic quantization, 4 x 0.5 / 4095) times the animation's extent D.
    struct Case {
        const char* compressed;
        std::string original;
        int vertices;
    };
    for (const Case& c : {Case{"SimpleSkin.gltf-transform-draco.glb", samplePath("SimpleSkin/SimpleSkin.gltf"), 10},
                          Case{"Fox.gltf-transform-draco.glb", samplePath("Fox/Fox.glb"), 434}}) {
        SCOPED_TRACE(c.compressed);
        Scene ref, cand;
        importPair(c.original, compressedPath(c.compressed), false, ref, cand);
        ASSERT_EQ(ref.meshes.size(), 1u);
        const AnimatedMesh& r = ref.meshes[0];
        EXPECT_EQ(cand.meshes[0].rest.cols(), c.vertices);
        const Eigen::Index n = r.frames.size() / 3;
        const double D =
            (r.frames.reshaped(3, n).rowwise().maxCoeff() - r.frames.reshaped(3, n).rowwise().minCoeff())
                .cast<double>()
                .norm();
        const double bound = std::sqrt(3.0) * dracoPositionError(morphData(c.original), 14) + 4 * 0.5 / 4095 * D;
        expectFollows(r, cand.meshes[0], bound, false);
    }
}

TEST(ImportCompressed, DracoFloatWeightsSumToOne) {
    if (!kWithDraco) GTEST_SKIP() << "built without HYPERSKIN_WITH_DRACO";
    // Draco's quantization left the Fox's float weights summing to up to 1.00012, and export writes an
    // unsolved primitive's decoded weights through: with its animations removed, the output had 30
    // validator errors (ACCESSOR_WEIGHTS_NON_NORMALIZED). The decoded weights now sum to 1.
    Scene scene;
    ImportSettings settings;
    settings.include_static = true;
    const Status st = importGltf(compressedPath("Fox.gltf-transform-draco.glb"), settings, scene, nullptr);
    ASSERT_TRUE(st.ok) << st.message;
    const tinygltf::Model& m = scene.document->model;
    const auto& prim = m.meshes.at(0).primitives.at(0);
    const auto& a = m.accessors.at(size_t(prim.attributes.at("WEIGHTS_0")));
    ASSERT_EQ(a.componentType, TINYGLTF_COMPONENT_TYPE_FLOAT);
    const auto& view = m.bufferViews.at(size_t(a.bufferView));
    const size_t stride = view.byteStride ? view.byteStride : 16;
    const unsigned char* data = m.buffers.at(size_t(view.buffer)).data.data() + view.byteOffset + a.byteOffset;
    for (size_t i = 0; i < a.count; ++i) {
        float w[4];
        std::memcpy(w, data + i * stride, sizeof w);
        EXPECT_NEAR(double(w[0]) + w[1] + w[2] + w[3], 1.0, 1e-6) << "vertex " << i;
    }
}

TEST(ImportCompressed, DecodedDocumentReadsAsPlainGltf) {
    // What export carries over: no compression extension left, every accessor of the decoded primitives
    // in a plain buffer view with min/max of the decoded values (the file's describe the original);
    // KHR_mesh_quantization stays (the data is still quantized).
    std::vector<std::string> files;
    if (kWithMeshopt) files.push_back("cylinder-poses-1.gltfpack-cc.glb");
    if (kWithDraco) files.push_back("Fox.gltf-transform-draco.glb");
    if (files.empty()) GTEST_SKIP() << "built without meshopt and Draco";
    for (const std::string& name : files) {
        SCOPED_TRACE(name);
        Scene scene;
        ImportSettings settings;
        settings.include_static = true;
        const Status st = importGltf(compressedPath(name), settings, scene, nullptr);
        ASSERT_TRUE(st.ok) << st.message;
        const tinygltf::Model& m = scene.document->model;
        for (const auto* list : {&m.extensionsUsed, &m.extensionsRequired})
            for (const std::string& ext : *list)
                EXPECT_TRUE(ext != "EXT_meshopt_compression" && ext != "KHR_meshopt_compression" &&
                            ext != "KHR_draco_mesh_compression")
                    << ext;
        for (const auto& view : m.bufferViews) {
            EXPECT_EQ(view.extensions.count("EXT_meshopt_compression"), 0u);
            ASSERT_GE(view.buffer, 0);
            ASSERT_LT(size_t(view.buffer), m.buffers.size());
            EXPECT_LE(view.byteOffset + view.byteLength, m.buffers[size_t(view.buffer)].data.size());
        }
        for (const auto& mesh : m.meshes)
            for (const auto& prim : mesh.primitives) {
                EXPECT_EQ(prim.extensions.count("KHR_draco_mesh_compression"), 0u);
                for (const auto& attribute : prim.attributes)
                    EXPECT_GE(m.accessors[size_t(attribute.second)].bufferView, 0) << attribute.first;
                ASSERT_GE(prim.indices, 0);
                EXPECT_GE(m.accessors[size_t(prim.indices)].bufferView, 0);
                const auto& position = m.accessors[size_t(prim.attributes.at("POSITION"))];
                if (position.componentType == TINYGLTF_COMPONENT_TYPE_FLOAT) {
                    const Eigen::Matrix3Xf p = readPositions(m, prim.attributes.at("POSITION"));
                    ASSERT_EQ(position.minValues.size(), 3u);
                    ASSERT_EQ(position.maxValues.size(), 3u);
                    for (int c = 0; c < 3; ++c) {
                        EXPECT_EQ(position.minValues[size_t(c)], double(p.row(c).minCoeff()));
                        EXPECT_EQ(position.maxValues[size_t(c)], double(p.row(c).maxCoeff()));
                    }
                }
            }
        if (name.find("gltfpack") != std::string::npos) {
            EXPECT_NE(std::find(m.extensionsRequired.begin(), m.extensionsRequired.end(), "KHR_mesh_quantization"),
                      m.extensionsRequired.end());
        }
    }
}

TEST(ImportCompressed, MorphTargetBytesAreTheCompressedShare) {
    if (!kWithMeshopt) GTEST_SKIP() << "built without HYPERSKIN_WITH_MESHOPT";
    // cylinder-poses-1.gltfpack-cc.glb: buffer view 0 decodes 8422 bytes to 16800 (2100 elements of stride 8:
    // the base and 4 targets of 420 vertices); each target's 420 x 6 bytes (VEC3 short) count
    // 2520 * 8422 / 16800, their share of the compressed view.
    Scene scene;
    const Status st = importGltf(compressedPath("cylinder-poses-1.gltfpack-cc.glb"), ImportSettings{}, scene, nullptr);
    ASSERT_TRUE(st.ok) << st.message;
    ASSERT_EQ(scene.meshes.size(), 1u);
    EXPECT_EQ(scene.meshes[0].morph_target_bytes, 4 * std::llround(2520.0 * 8422 / 16800));
}

TEST(ImportCompressed, KhrMeshoptWithVersion0DataDecodesLikeExt) {
    if (!kWithMeshopt) GTEST_SKIP() << "built without HYPERSKIN_WITH_MESHOPT";
    // KHR_meshopt_compression has the same JSON and accepts the version 0 bitstreams of EXT.
    Glb glb = readGlb(compressedPath("cylinder-poses-1.gltfpack-cc.glb"));
    std::string text = glb.json.dump();
    for (size_t at; (at = text.find("EXT_meshopt_compression")) != std::string::npos;) text.replace(at, 3, "KHR");
    glb.json = nlohmann::json::parse(text);
    const fs::path folder = tempFolder("khr_meshopt");
    const std::string path = writeGlb(folder / "khr.glb", glb);
    Scene ext, khr;
    ASSERT_TRUE(importGltf(compressedPath("cylinder-poses-1.gltfpack-cc.glb"), ImportSettings{}, ext, nullptr).ok);
    const Status st = importGltf(path, ImportSettings{}, khr, nullptr);
    ASSERT_TRUE(st.ok) << st.message;
    ASSERT_EQ(khr.meshes.size(), 1u);
    EXPECT_EQ(khr.meshes[0].rest, ext.meshes[0].rest);
    EXPECT_EQ(khr.meshes[0].frames, ext.meshes[0].frames);
    fs::remove_all(folder);
}

TEST(ImportCompressed, KhrMeshoptVersion1NeedsANewerMeshoptimizer) {
    if (!kWithMeshopt) GTEST_SKIP() << "built without HYPERSKIN_WITH_MESHOPT";
    // gltfpack -ce khr writes the version 1 vertex codec (header byte 0xA1); Debian 12's meshoptimizer
    // 0.18 decodes version 0 only, so the file is refused with that reason instead of misread.
    Scene scene;
    const Status st =
        importGltf(compressedPath("cylinder-poses-1.gltfpack-cc-khr.glb"), ImportSettings{}, scene, nullptr);
    ASSERT_FALSE(st.ok);
    EXPECT_EQ(st.message.rfind("cylinder-poses-1.gltfpack-cc-khr.glb: buffer view 0: KHR_meshopt_compression", 0), 0u)
        << st.message;
    EXPECT_NE(st.message.find("header byte 0xA1"), std::string::npos) << st.message;
}

// Writes `glb` edited by `edit` into `folder` as NAME.glb and imports it; returns the status.
Status importEdited(const fs::path& folder, const std::string& name, Glb glb,
                    const std::function<void(Glb&)>& edit, int64_t max_bytes = int64_t(4) << 30) {
    edit(glb);
    const std::string path = writeGlb(folder / (name + ".glb"), glb);
    Scene scene;
    ImportSettings settings;
    settings.include_static = true;
    settings.max_bytes = max_bytes;
    return importGltf(path, settings, scene, nullptr);
}

TEST(ImportCompressed, CorruptMeshoptViewsFailWithClearMessages) {
    if (!kWithMeshopt) GTEST_SKIP() << "built without HYPERSKIN_WITH_MESHOPT";
    // cylinder-poses-1.gltfpack-cc.glb: view 0 ATTRIBUTES (2100 x 8 bytes, 8422 compressed at 0 of buffer
    // 0), view 1 TRIANGLES (2400 x 2), buffer 1 the fallback (21616 bytes, no data).
    const Glb glb = readGlb(compressedPath("cylinder-poses-1.gltfpack-cc.glb"));
    const fs::path folder = tempFolder("corrupt_meshopt");
    auto ext = [](Glb& g, int view) -> nlohmann::json& {
        return g.json["bufferViews"][size_t(view)]["extensions"]["EXT_meshopt_compression"];
    };
    struct Case {
        const char* name;
        std::function<void(Glb&)> edit;
        const char* phrase;
    };
    const std::vector<Case> cases = {
        {"truncated", [&](Glb& g) { ext(g, 0)["byteLength"] = 4000; },
         "buffer view 0: EXT_meshopt_compression ATTRIBUTES data does not decode (meshopt_decodeVertexBuffer returned"},
        {"garbage", [&](Glb& g) { std::fill(g.bin.begin(), g.bin.begin() + 8422, 0x5A); },
         "data does not decode"},
        {"bad_mode", [&](Glb& g) { ext(g, 0)["mode"] = "VERTICES"; },
         "buffer view 0: EXT_meshopt_compression mode 'VERTICES', expected ATTRIBUTES, TRIANGLES or INDICES"},
        {"wrong_count", [&](Glb& g) { ext(g, 0)["count"] = 2099; },
         "buffer view 0: EXT_meshopt_compression count 2099 x byteStride 8 = 16792 bytes, expected the buffer "
         "view's byteLength 16800"},
        {"index_count", [&](Glb& g) { ext(g, 1)["count"] = 2401; },
         "EXT_meshopt_compression count 2401 is not a multiple of 3"},
        {"index_data", [&](Glb& g) { ext(g, 1)["count"] = 2397; g.json["bufferViews"][1]["byteLength"] = 4794; },
         "meshopt_decodeIndexBuffer returned"},
        {"bad_filter", [&](Glb& g) { ext(g, 0)["filter"] = "ZIGZAG"; }, "filter 'ZIGZAG', expected NONE"},
        {"filter_on_indices", [&](Glb& g) { ext(g, 1)["filter"] = "OCTAHEDRAL"; },
         "filter OCTAHEDRAL with mode TRIANGLES, expected NONE"},
        {"quaternion_stride", [&](Glb& g) { ext(g, 2)["filter"] = "QUATERNION"; },
         "byteStride 4, expected 8 for filter QUATERNION"},
        {"attribute_stride", [&](Glb& g) { ext(g, 0)["byteStride"] = 6; ext(g, 0)["count"] = 2800; },
         "byteStride 6, expected a multiple of 4 in 4..256"},
        {"index_stride", [&](Glb& g) { ext(g, 1)["byteStride"] = 1; ext(g, 1)["count"] = 4800; },
         "byteStride 1, expected 2 or 4 for mode TRIANGLES"},
        {"no_count", [&](Glb& g) { ext(g, 0).erase("count"); }, "EXT_meshopt_compression has no count"},
        {"float_count", [&](Glb& g) { ext(g, 0)["count"] = 2100.5; }, "count 2100.5 is not an integer"},
        {"negative_offset", [&](Glb& g) { ext(g, 0)["byteOffset"] = -4; }, "byteOffset -4 is not an integer"},
        {"huge_count", [&](Glb& g) { ext(g, 0)["count"] = uint64_t(1) << 40; },
         "count 1099511627776 x byteStride 8"},
        {"range", [&](Glb& g) { ext(g, 0)["byteOffset"] = 9000; },
         "EXT_meshopt_compression byte range 9000..17422 exceeds buffer 0 length"},
        {"no_buffer", [&](Glb& g) { ext(g, 0)["buffer"] = 7; }, "EXT_meshopt_compression buffer 7 does not exist"},
        {"from_fallback", [&](Glb& g) { ext(g, 0)["buffer"] = 1; },
         "EXT_meshopt_compression buffer 1 is a fallback buffer without data"},
        {"past_fallback", [&](Glb& g) { g.json["bufferViews"][0]["byteOffset"] = 20000; },
         "buffer view 0: byte range 20000..36800 exceeds buffer 1 length 21616"},
        {"not_object", [&](Glb& g) { ext(g, 0) = 3; }, "EXT_meshopt_compression is not a JSON object"},
        {"both", [&](Glb& g) { g.json["bufferViews"][0]["extensions"]["KHR_meshopt_compression"] = ext(g, 0); },
         "uses both EXT_meshopt_compression and KHR_meshopt_compression"},
        {"khr_color", [&](Glb& g) {
             g.json["bufferViews"][0]["extensions"]["KHR_meshopt_compression"] = ext(g, 0);
             g.json["bufferViews"][0]["extensions"].erase("EXT_meshopt_compression");
             g.json["bufferViews"][0]["extensions"]["KHR_meshopt_compression"]["filter"] = "COLOR";
         },
         "filter COLOR is not supported"},
    };
    for (const Case& c : cases) {
        const Status st = importEdited(folder, c.name, glb, c.edit);
        ASSERT_FALSE(st.ok) << c.name;
        EXPECT_EQ(st.message.rfind(std::string(c.name) + ".glb: ", 0), 0u) << st.message;
        EXPECT_NE(st.message.find(c.phrase), std::string::npos) << c.name << ": " << st.message;
    }
    // The declared decoded sizes are checked against the memory limit before decoding: the file is
    // 12 KB, its views decode to 21.6 KB (16.8 KB in view 0).
    const Status st = importEdited(folder, "limit", glb, [](Glb&) {}, 15000);
    ASSERT_FALSE(st.ok);
    EXPECT_NE(st.message.find("buffer view 0: EXT_meshopt_compression: the decoded buffer views need"),
              std::string::npos)
        << st.message;
    EXPECT_NE(st.message.find("memory limit"), std::string::npos) << st.message;
    fs::remove_all(folder);
}

TEST(ImportCompressed, CorruptDracoPrimitivesFailWithClearMessages) {
    if (!kWithDraco) GTEST_SKIP() << "built without HYPERSKIN_WITH_DRACO";
    // SimpleSkin.gltf-transform-draco.glb: primitive 0 has indices 0, POSITION 1, JOINTS_0 2, WEIGHTS_0 3, all
    // in the Draco data of buffer view 2 (ids 0, 1, 2).
    const Glb glb = readGlb(compressedPath("SimpleSkin.gltf-transform-draco.glb"));
    const fs::path folder = tempFolder("corrupt_draco");
    auto ext = [](Glb& g) -> nlohmann::json& {
        return g.json["meshes"][0]["primitives"][0]["extensions"]["KHR_draco_mesh_compression"];
    };
    const size_t draco_offset = glb.json["bufferViews"][2].value("byteOffset", size_t(0));
    const size_t draco_length = glb.json["bufferViews"][2]["byteLength"].get<size_t>();
    struct Case {
        const char* name;
        std::function<void(Glb&)> edit;
        const char* phrase;
    };
    const std::vector<Case> cases = {
        {"garbage",
         [&](Glb& g) {
             std::fill(g.bin.begin() + std::ptrdiff_t(draco_offset),
                       g.bin.begin() + std::ptrdiff_t(draco_offset + draco_length), 0x5A);
         },
         "mesh 0 primitive 0: Draco data (buffer view 2) does not decode"},
        {"truncated", [&](Glb& g) { g.json["bufferViews"][2]["byteLength"] = draco_length / 2; },
         "Draco data (buffer view 2) does not decode"},
        {"attribute_id", [&](Glb& g) { ext(g)["attributes"]["WEIGHTS_0"] = 9; },
         "KHR_draco_mesh_compression attribute WEIGHTS_0 id 9 is not in the Draco data"},
        {"position_count", [&](Glb& g) { g.json["accessors"][1]["count"] = 9; },
         "POSITION accessor 1 has count 9, the Draco data (buffer view 2) has 10 points"},
        {"indices_count", [&](Glb& g) { g.json["accessors"][0]["count"] = 21; },
         "indices accessor 0 has count 21, the Draco data (buffer view 2) has 8 triangles (24 indices)"},
        {"components", [&](Glb& g) { g.json["accessors"][1]["type"] = "VEC2"; },
         "(POSITION) has 3 components, POSITION accessor 1 has 2"},
        {"weights_type", [&](Glb& g) { g.json["accessors"][3]["componentType"] = 5121; },
         "does not fit WEIGHTS_0 accessor 3 (unsigned byte)"},
        {"mode", [&](Glb& g) { g.json["meshes"][0]["primitives"][0]["mode"] = 0; },
         "mode 0 with KHR_draco_mesh_compression, expected TRIANGLES (4) or TRIANGLE_STRIP (5)"},
        {"not_in_primitive", [&](Glb& g) { ext(g)["attributes"]["NORMAL"] = 3; },
         "attribute NORMAL is not an attribute of the primitive"},
        {"no_view", [&](Glb& g) { ext(g)["bufferView"] = 99; },
         "KHR_draco_mesh_compression buffer view 99 does not exist"},
        {"no_attributes", [&](Glb& g) { ext(g).erase("attributes"); }, "KHR_draco_mesh_compression has no attributes"},
        {"bad_id", [&](Glb& g) { ext(g)["attributes"]["POSITION"] = -1; },
         "attribute POSITION id -1 is not an integer"},
        {"sparse",
         [&](Glb& g) {
             g.json["accessors"][1]["sparse"] = {{"count", 1},
                                                 {"indices", {{"bufferView", 0}, {"componentType", 5123}}},
                                                 {"values", {{"bufferView", 0}}}};
         },
         "POSITION accessor 1 is sparse"},
        {"matrix", [&](Glb& g) { g.json["accessors"][3]["type"] = "MAT4"; },
         "expected a scalar or vector"},
    };
    for (const Case& c : cases) {
        const Status st = importEdited(folder, c.name, glb, c.edit);
        ASSERT_FALSE(st.ok) << c.name;
        EXPECT_EQ(st.message.rfind(std::string(c.name) + ".glb: ", 0), 0u) << st.message;
        EXPECT_NE(st.message.find(c.phrase), std::string::npos) << c.name << ": " << st.message;
    }
    // Declared decoded sizes against the memory limit, before decoding (the file is 2 KB).
    const Status st = importEdited(folder, "limit", glb, [](Glb& g) { g.json["accessors"][1]["count"] = 100000000; },
                                   int64_t(1) << 20);
    ASSERT_FALSE(st.ok);
    EXPECT_NE(st.message.find("memory limit"), std::string::npos) << st.message;
    fs::remove_all(folder);
}

TEST(ImportCompressed, RandomlyCorruptedCompressedFilesNeverCrash) {
    // Byte flips in the JSON and in the compressed data: ok or a clean error naming the file, never a crash.
    const fs::path folder = tempFolder("fuzz_compressed");
    std::mt19937 rng(11);
    for (const char* name : {"cylinder-poses-1.gltfpack-cc.glb", "SimpleSkin.gltfpack-cc.glb",
                             "SimpleSkin.gltf-transform-draco.glb", "AnimatedMorphCube.gltfpack-cc.glb"}) {
        const std::vector<char> original = readFileBytes(compressedPath(name));
        for (int trial = 0; trial < 60; ++trial) {
            std::vector<char> bytes = original;
            const int flips = 1 + int(rng() % 4);
            for (int f = 0; f < flips; ++f) bytes[rng() % bytes.size()] = char(rng());
            if (trial % 10 == 0) bytes.resize(rng() % bytes.size());
            const fs::path path = folder / "fuzz.glb";
            std::ofstream(path, std::ios::binary).write(bytes.data(), std::streamsize(bytes.size()));
            Scene scene;
            ImportSettings settings;
            settings.include_static = true;
            settings.max_bytes = 1 << 24;
            const Status st = importGltf(path.string(), settings, scene, nullptr);
            if (!st.ok) {
                EXPECT_EQ(st.message.rfind("fuzz.glb: ", 0), 0u) << st.message;
            }
            for (const AnimatedMesh& mesh : scene.meshes) EXPECT_TRUE(mesh.frames.allFinite());
        }
    }
    fs::remove_all(folder);
}

// ---------------------------------------------------------------------------------------------
// Broken inputs (tests/data/bad, made by make_bad.py): a clear error naming the file, no crash
// ---------------------------------------------------------------------------------------------

struct BadFile {
    const char* name;
    const char* phrase;
};

class ImportBadFile : public ::testing::TestWithParam<BadFile> {};

TEST_P(ImportBadFile, FailsWithMessageNamingFileAndProblem) {
    const BadFile& bad = GetParam();
    Scene scene;
    std::vector<std::string> warnings;
    const Status st = importGltf(dataDir() + "/bad/" + bad.name, ImportSettings{}, scene, &warnings);
    ASSERT_FALSE(st.ok) << bad.name;
    EXPECT_EQ(st.message.rfind(std::string(bad.name) + ": ", 0), 0u) << st.message;
    EXPECT_NE(st.message.find(bad.phrase), std::string::npos) << st.message;
    EXPECT_TRUE(scene.meshes.empty());
}

INSTANTIATE_TEST_SUITE_P(
    Import, ImportBadFile,
    ::testing::Values(
        BadFile{"empty.glb", "empty file"}, BadFile{"truncated.glb", "truncated GLB"},
        BadFile{"tiny.glb", "truncated GLB"}, BadFile{"bad_magic.glb", "expected the GLB magic 'glTF'"},
        BadFile{"bad_version.glb", "GLB version 1, expected 2"},
        BadFile{"json_chunk_past_end.glb", "JSON chunk length"}, BadFile{"bin_chunk_past_end.glb", "chunk 1 length"},
        BadFile{"bin_chunk_missing.glb", "buffers[0] has no uri, and the GLB has no BIN chunk to be it"},
        BadFile{"bin_chunk_short.glb", "buffers[0].byteLength is 152, but the GLB's BIN chunk holds 40 bytes"},
        BadFile{"bad_json.gltf", "invalid JSON"},
        BadFile{"buffer_view_past_buffer.glb", "buffer view 0: byte range 0..4096 exceeds buffer 0 length"},
        BadFile{"accessor_past_view.glb", "accessor 0: byte range 24..60 exceeds buffer view 0 length 36"},
        BadFile{"bounds_mismatch.glb", "accessor 0: max[1] is 0, but the data's largest value is 1 (glTF requires"},
        BadFile{"stride_too_small.glb", "is smaller than the element size 12"},
        BadFile{"sparse_past_view.glb", "sparse values byte range"},
        BadFile{"image_view_past_buffer.glb",
                "image 0: buffer view 6 byte range 152..4248 exceeds buffer 0 length 156"},
        BadFile{"sparse_index_out_of_range.glb", "sparse index 7"},
        BadFile{"position_vec2.glb", "POSITION accessor 0 is VEC2 float, expected VEC3"},
        BadFile{"indices_float.glb", "indices accessor 4 is SCALAR float"},
        BadFile{"index_out_of_range.glb", "index 3 at position 2 is not below the vertex count 3"},
        BadFile{"nan_position.glb", "POSITION of vertex 1 is not finite"},
        BadFile{"inf_target.glb", "morph target 1 POSITION of vertex 2 is not finite"},
        BadFile{"target_count_mismatch.glb", "mesh 'tri' primitive 0: morph target 1 has 2 positions, expected 3"},
        BadFile{"non_increasing_times.glb", "key times not strictly increasing at key 2"},
        BadFile{"nan_key_time.glb", "key time 1 is not finite"},
        BadFile{"nan_weight_output.glb", "output value 3 is not finite"},
        BadFile{"weights_output_count.glb", "output has 5 elements, expected 6"},
        BadFile{"cubic_output_count.glb", "x 3 for CUBICSPLINE"},
        BadFile{"input_not_float.glb", "input accessor 4 is SCALAR unsigned short"},
        BadFile{"bad_interpolation.glb", "interpolation 'SMOOTH'"}, BadFile{"node_cycle.glb", "cycle"},
        BadFile{"two_parents.glb", "has two parents"}, BadFile{"child_missing.glb", "child 9 does not exist"},
        BadFile{"scene_lists_child.glb", "scene 0: lists node 'c', a child of node 'n' (expected root nodes only)"},
        BadFile{"scene_lists_twice.glb", "scene 0: lists node 'n' twice"},
        BadFile{"rotation_not_unit.glb", "node 'n': rotation has length 2, expected a unit quaternion"},
        BadFile{"weights_without_targets.glb", "which has no morph targets"},
        BadFile{"uri_parent.gltf", "buffer 0: uri '../x.bin' points outside the input's folder"},
        BadFile{"uri_absolute.gltf", "absolute path"},
        BadFile{"image_uri_parent.gltf", "image 0: uri '..%2Fsecret.png' points outside"},
        BadFile{"missing_bin.gltf", "buffer 0: file 'missing.bin' not found"},
        // Integers tinygltf would misread, nesting beyond 256 levels, required extensions hyperskin does not know
        BadFile{"mesh_index_huge.glb", "nodes[0].mesh is 1099511627776, expected an index 0..2147483647"},
        BadFile{"channel_node_huge.glb", "animations[0].channels[0].target.node is 8589934592, expected an index"},
        BadFile{"accessor_offset_negative.glb", "accessors[0].byteOffset is -12, expected a non-negative integer"},
        BadFile{"stride_negative.glb", "bufferViews[0].byteStride is -12, expected a non-negative integer"},
        BadFile{"extension_used_twice.glb", "extensionsUsed[1] is \"KHR_materials_emissive_strength\", expected "
                                            "each extension once"},
        BadFile{"extension_required_unknown.glb",
                "requires KHR_bogus (extensionsRequired), an extension hyperskin does not support"},
        BadFile{"extension_required_long.glb", "requires KHR_xxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxx... "
                                               "(extensionsRequired)"},
        // Properties glTF requires (or requires of a type), checked in the JSON
        BadFile{"skin_without_joints.glb", "skins[0].joints is missing (glTF requires it)"},
        BadFile{"channel_without_target.glb", "animations[0].channels[0].target is missing (glTF requires it)"},
        BadFile{"channel_target_number.glb", "animations[0].channels[0].target is 1, expected an object"},
        BadFile{"animation_without_channels.glb",
                "animations[0].channels is an empty array, expected a non-empty array"},
        BadFile{"mesh_without_primitives.glb", "meshes[0].primitives is an empty array, expected a non-empty array"},
        BadFile{"primitive_without_attributes.glb", "meshes[0].primitives[0].attributes is missing"},
        BadFile{"target_empty.glb", "meshes[0].primitives[0].targets[1] is an empty object, expected a non-empty"},
        BadFile{"accessor_type_unknown.glb",
                "accessors[0].type is \"vec3\", expected SCALAR, VEC2, VEC3, VEC4, MAT2, MAT3 or MAT4"},
        BadFile{"sparse_without_indices.glb", "accessors[2].sparse.indices is missing (glTF requires it)"},
        BadFile{"image_without_source.glb", "images[0] has neither uri nor bufferView (glTF requires one)"},
        BadFile{"emissive_factor_short.glb", "materials[0].emissiveFactor is an array, expected an array of 3 numbers"},
        BadFile{"stride_odd.glb", "bufferViews[0].byteStride is 13, expected a multiple of 4 in 4..252"},
        BadFile{"stride_zero.glb", "bufferViews[0].byteStride is 0, expected a multiple of 4 in 4..252"},
        BadFile{"accessor_max_string.glb", "accessors[0].max[1] is \"x\", expected a number"},
        BadFile{"camera_znear_zero.glb", "cameras[0].perspective.znear is 0, expected a number above 0"},
        BadFile{"camera_yfov_zero.glb", "cameras[0].perspective.yfov is 0, expected a number above 0"},
        BadFile{"camera_zfar_below_znear.glb", "cameras[0].perspective.zfar is 0.5, expected a number above znear"},
        BadFile{"deep_extras.gltf", "JSON nests deeper than 256 arrays and objects"},
        BadFile{"deep_extras.glb", "JSON nests deeper than 256 arrays and objects"},
        // References the output carries over
        BadFile{"material_missing.glb",
                "mesh 'tri' primitive 0: material 9 does not exist (the file has 0 materials)"},
        BadFile{"texcoord_missing.glb",
                "primitive 0: its material 0's baseColorTexture reads TEXCOORD_0, which the primitive does not have"},
        BadFile{"texture_missing.glb", "material 0: baseColorTexture 7 does not exist (the file has 1 textures)"},
        BadFile{"texture_source_missing.glb", "texture 0: source image 9 does not exist (the file has 0 images)"},
        BadFile{"texture_sampler_missing.glb", "texture 0: sampler 4 does not exist (the file has 0 samplers)"},
        BadFile{"material_extension_texture_missing.glb",
                "material 0: KHR_materials_clearcoat clearcoatTexture 6 does not exist (the file has 1 textures)"},
        BadFile{"texture_extension_source_missing.glb",
                "texture 0: EXT_texture_webp source 3 does not exist (the file has 0 images)"},
        BadFile{"material_factor_range.glb", "material 0: baseColorFactor[2] is 2, expected 0..1"},
        BadFile{"camera_missing.glb", "node 'n': camera 3 does not exist (the file has 0 cameras)"},
        BadFile{"normal_missing.glb", "mesh 'tri' primitive 0: NORMAL accessor 99 does not exist (6 accessors)"},
        BadFile{"normal_scalar.glb", "NORMAL accessor 5 is SCALAR float, expected VEC3 of float"},
        BadFile{"normal_count_mismatch.glb", "NORMAL has 2 elements, expected 3 (one per vertex)"},
        BadFile{"nan_texcoord.glb", "accessor 6: value 2 is not finite (glTF forbids NaN and infinity)"},
        BadFile{"normal_zero_length.glb", "NORMAL of vertex 1 has length 0, expected unit length"},
        BadFile{"texcoord_vec3.glb", "TEXCOORD_0 accessor 1 is VEC3 float, expected VEC2 of"},
        BadFile{"target_normal_missing.glb", "morph target 1 NORMAL accessor 42 does not exist"},
        BadFile{"image_uri_folder.gltf", "image 0: uri '.' is a folder, expected a file"},
        // Schema-valid but inconsistent (the Khronos validator's errors beyond the schema)
        BadFile{"key_time_negative.glb", "animation 'a' sampler 0: key time 0 is -1, expected 0 or later"},
        BadFile{"channel_target_twice.glb", "animation 'a' channel 1: animates the weights of node 'n', as channel 0 "
                                            "does, expected one channel per node and path"},
        BadFile{"rotation_output_not_unit.glb",
                "animation 'a' channel 1: output key 0 is a rotation of length 2, expected a unit quaternion"},
        BadFile{"matrix_projective.glb", "node 'n': matrix has the last row (0.5, 0, 0, 1), not (0, 0, 0, 1), "
                                         "expected one decomposable to translation, rotation and scale"},
        BadFile{"matrix_shear.glb", "node 'n': matrix shears (its columns are not orthogonal), expected one"},
        BadFile{"skin_mesh_without_joints.glb",
                "node 'n': has skin 0, but no primitive of mesh 'tri' has JOINTS_0, expected a skinned mesh"},
        BadFile{"tangent_w_not_sign.glb", "primitive 0: TANGENT of vertex 1 has w 0.5, expected 1 or -1"},
        BadFile{"texcoord_set_gap.glb",
                "primitive 0: TEXCOORD_1 without TEXCOORD_0, expected sets numbered from 0 without gaps"},
        BadFile{"ibm_last_row.glb", "skin 0: inverse bind matrix 0 has the last row (0, 0, 0.25, 1), expected (0, 0, 0, 1)"},
        // Variants of tests/data/compressed files; a build without the decoder refuses them as such.
        BadFile{"meshopt_truncated.glb", kWithMeshopt ? "buffer view 0: EXT_meshopt_compression ATTRIBUTES data does "
                                                        "not decode (meshopt_decodeVertexBuffer returned -2)"
                                                      : "which this build cannot decode"},
        BadFile{"meshopt_bad_mode.glb", kWithMeshopt ? "mode 'VERTICES', expected ATTRIBUTES, TRIANGLES or INDICES"
                                                     : "which this build cannot decode"},
        BadFile{"meshopt_count_mismatch.glb", kWithMeshopt ? "count 9 x byteStride 8 = 72 bytes, expected the buffer "
                                                             "view's byteLength 80"
                                                           : "which this build cannot decode"},
        BadFile{"draco_bad_bytes.glb", kWithDraco ? "mesh 0 primitive 0: Draco data (buffer view 2) does not decode"
                                                  : "which this build cannot decode"},
        BadFile{"draco_count_mismatch.glb", kWithDraco ? "POSITION accessor 1 has count 9, the Draco data (buffer "
                                                         "view 2) has 10 points"
                                                       : "which this build cannot decode"}),
    [](const ::testing::TestParamInfo<BadFile>& param_info) {
        std::string name = param_info.param.name;
        for (char& c : name)
            if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
        return name;
    });

TEST(Import, EveryBadFileIsCoveredAndFailsCleanly) {
    // Any file added to tests/data/bad must also fail (with its name first), even without a phrase above.
    int count = 0;
    for (const auto& entry : fs::directory_iterator(dataDir() + "/bad")) {
        const std::string name = entry.path().filename().string();
        if (name == "make_bad.py" || name == "README.md" || entry.path().extension() == ".bin") continue;
        Scene scene;
        const Status st = importGltf(entry.path().string(), ImportSettings{}, scene, nullptr);
        EXPECT_FALSE(st.ok) << name;
        EXPECT_EQ(st.message.rfind(name + ": ", 0), 0u) << st.message;
        ++count;
    }
    EXPECT_GE(count, 30);
}

TEST(Import, MissingFileAndFolderAreErrors) {
    Scene scene;
    Status st = importGltf(dataDir() + "/bad/does-not-exist.glb", ImportSettings{}, scene, nullptr);
    ASSERT_FALSE(st.ok);
    EXPECT_EQ(st.message, "does-not-exist.glb: cannot open: no such file");
    st = importGltf(dataDir() + "/gltf-samples", ImportSettings{}, scene, nullptr);
    ASSERT_FALSE(st.ok);
    EXPECT_NE(st.message.find("is a folder"), std::string::npos) << st.message;
}

TEST(Import, DeepJsonIsRefusedBeforeParsing) {
    // 20000 levels overflowed the stack in tinygltf's parse; 250 (below the limit) still load.
    const fs::path folder = tempFolder("deep");
    const std::string deep = std::string(20000, '[') + std::string(20000, ']');
    writeText(folder / "deep.gltf", "{\"asset\": {\"version\": \"2.0\"}, \"extras\": " + deep + "}");
    std::string text = "{\"asset\": {\"version\": \"2.0\"}, \"nodes\": [{\"extras\": " + deep + "}]}";
    while (text.size() % 4) text += ' ';
    std::string glb = "glTF";
    for (uint32_t v : {2u, uint32_t(20 + text.size()), uint32_t(text.size()), 0x4E4F534Au})
        glb.append(reinterpret_cast<const char*>(&v), 4);
    writeText(folder / "deep.glb", glb + text);
    for (const char* name : {"deep.gltf", "deep.glb"}) {
        Scene scene;
        const Status st = importGltf((folder / name).string(), ImportSettings{}, scene, nullptr);
        ASSERT_FALSE(st.ok) << name;
        EXPECT_EQ(st.message.rfind(std::string(name) + ": JSON nests deeper than 256 arrays and objects", 0), 0u)
            << st.message;
    }
    Glb cylinder = readGlb(dataDir() + "/groundtruth/cylinder-poses-1.glb");
    cylinder.json["nodes"][0]["extras"] = nlohmann::json::parse(std::string(250, '[') + std::string(250, ']'));
    writeGlb(folder / "extras250.glb", cylinder);
    Scene scene;
    const Status st = importGltf((folder / "extras250.glb").string(), ImportSettings{}, scene, nullptr);
    EXPECT_TRUE(st.ok) << st.message;
    fs::remove_all(folder);
}

TEST(Import, RequiredExtensionsMustBeOnesHyperskinReads) {
    const fs::path folder = tempFolder("required");
    Glb cylinder = readGlb(dataDir() + "/groundtruth/cylinder-poses-1.glb");
    const std::vector<std::string> known = {"KHR_texture_transform", "KHR_materials_emissive_strength",
                                            "KHR_mesh_quantization", "EXT_mesh_gpu_instancing"};
    cylinder.json["extensionsUsed"] = known;
    cylinder.json["extensionsRequired"] = known;
    writeGlb(folder / "known.glb", cylinder);
    Scene scene;
    Status st = importGltf((folder / "known.glb").string(), ImportSettings{}, scene, nullptr);
    EXPECT_TRUE(st.ok) << st.message;
    cylinder.json["extensionsRequired"].push_back("EXT_unheard_of");
    writeGlb(folder / "unknown.glb", cylinder);
    st = importGltf((folder / "unknown.glb").string(), ImportSettings{}, scene, nullptr);
    ASSERT_FALSE(st.ok);
    EXPECT_EQ(st.message,
              "unknown.glb: requires EXT_unheard_of (extensionsRequired), an extension hyperskin does not support");
    fs::remove_all(folder);
}

// Texture references inside material and texture extensions, which export carries over unchanged, are read:
// in range they import; out of range they are refused (tests/data/bad/*extension*).
TEST(Import, TextureIndicesInsideExtensionsAreChecked) {
    const fs::path folder = tempFolder("extension-textures");
    Glb cylinder = readGlb(dataDir() + "/groundtruth/cylinder-poses-1.glb");
    cylinder.json["images"] = {{{"uri", "data:image/png;base64,iVBORw0KGgo="}}};
    cylinder.json["textures"] = {{{"extensions", {{"EXT_texture_webp", {{"source", 0}}}}}}};
    cylinder.json["materials"] = {{{"extensions",
                                    {{"KHR_materials_clearcoat", {{"clearcoatTexture", {{"index", 0}}}}},
                                     {"KHR_materials_sheen", {{"sheenColorTexture", {{"index", 0}}}}}}}}};
    cylinder.json["extensionsUsed"] = {"EXT_texture_webp", "KHR_materials_clearcoat", "KHR_materials_sheen"};
    writeGlb(folder / "in-range.glb", cylinder);
    Scene scene;
    Status st = importGltf((folder / "in-range.glb").string(), ImportSettings{}, scene, nullptr);
    EXPECT_TRUE(st.ok) << st.message;
    cylinder.json["materials"][0]["extensions"]["KHR_materials_sheen"]["sheenColorTexture"]["index"] = 1;
    writeGlb(folder / "sheen.glb", cylinder);
    st = importGltf((folder / "sheen.glb").string(), ImportSettings{}, scene, nullptr);
    ASSERT_FALSE(st.ok);
    EXPECT_NE(st.message.find("material 0: KHR_materials_sheen sheenColorTexture 1 does not exist (the file has 1 "
                              "textures)"),
              std::string::npos)
        << st.message;
    fs::remove_all(folder);
}

TEST(Import, LargeFileThatIsNotGltfIsRefusedFromItsFirstBytes) {
    // 3 GB of zeros (sparse, so the test neither writes nor reads them): refused without reading it whole.
    const fs::path folder = tempFolder("large");
    const fs::path path = folder / "zeros.glb";
    { std::ofstream(path, std::ios::binary); }
    std::error_code ec;
    fs::resize_file(path, uintmax_t(3) << 30, ec);
    if (ec) GTEST_SKIP() << "cannot make a 3 GB sparse file here: " << ec.message();
    Scene scene;
    Status st = importGltf(path.string(), ImportSettings{}, scene, nullptr);
    ASSERT_FALSE(st.ok);
    EXPECT_EQ(st.message,
              "zeros.glb: not a glTF file: starts with '\?\?\?\?', expected the GLB magic 'glTF' or a JSON object");
    // A GLB header that declares more bytes than the file has.
    {
        std::fstream out(path, std::ios::binary | std::ios::in | std::ios::out);
        const uint32_t header[3] = {0x46546C67u, 2u, 0xFFFFFFF0u};
        out.write(reinterpret_cast<const char*>(header), sizeof(header));
    }
    st = importGltf(path.string(), ImportSettings{}, scene, nullptr);
    ASSERT_FALSE(st.ok);
    EXPECT_EQ(st.message, "zeros.glb: truncated GLB: header length 4294967280 exceeds file size 3221225472");
    fs::remove_all(folder);
}

TEST(Import, RandomlyCorruptedFilesNeverCrash) {
    // Flip bytes of a valid GLB (header, JSON and binary) and import: ok or a clean error, never a crash.
    const std::vector<char> original = readFileBytes(samplePath("tinygltf/singleBlendshapeCube_sparse.glb"));
    const fs::path folder = tempFolder("fuzz");
    std::mt19937 rng(7);
    for (int trial = 0; trial < 100; ++trial) {
        std::vector<char> bytes = original;
        const int flips = 1 + int(rng() % 4);
        for (int f = 0; f < flips; ++f) bytes[rng() % bytes.size()] = char(rng());
        if (trial % 10 == 0) bytes.resize(rng() % bytes.size());
        const fs::path path = folder / "fuzz.glb";
        std::ofstream(path, std::ios::binary).write(bytes.data(), std::streamsize(bytes.size()));
        Scene scene;
        ImportSettings settings;
        settings.include_static = true;
        settings.max_bytes = 1 << 24;  // flipped counts must not allocate gigabytes
        const Status st = importGltf(path.string(), settings, scene, nullptr);
        if (!st.ok) {
            EXPECT_EQ(st.message.rfind("fuzz.glb: ", 0), 0u) << st.message;
        }
        for (const AnimatedMesh& mesh : scene.meshes) EXPECT_TRUE(mesh.frames.allFinite());
    }
    fs::remove_all(folder);
}

}  // namespace
}  // namespace hyperskin::test
