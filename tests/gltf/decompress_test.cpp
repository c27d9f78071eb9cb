// hyperskin tests: compressed and quantized input (EXT_meshopt_compression, KHR_draco_mesh_compression,
// KHR_mesh_quantization) reads like the original. API and license in include/hyperskin/hyperskin.h.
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

// ---------------------------------------------------------------------------------------------
// Compressed and quantized input (tests/data/compressed, made by gltfpack and gltf-transform from this
// repository's files; commands in its README.md)
// ---------------------------------------------------------------------------------------------

std::string compressedPath(const std::string& name) { return dataDir() + "/compressed/" + name; }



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
    // Draco's quantization leaves the Fox's float weights summing to up to 1.00012, and export writes an
    // unsolved primitive's decoded weights through (which the validator would report as
    // ACCESSOR_WEIGHTS_NON_NORMALIZED): the decoded weights are renormalised to sum to 1.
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

}  // namespace
}  // namespace hyperskin::test
