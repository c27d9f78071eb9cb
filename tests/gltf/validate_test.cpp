// hyperskin tests: invalid glTF input is refused with a message naming the file and the problem, never a crash.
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
