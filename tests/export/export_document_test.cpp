// hyperskin tests: what export keeps of the input document (nodes, materials, images, extras).
// API and license in include/hyperskin/hyperskin.h.
#include "support/export_cases.h"

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include <array>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>

namespace hyperskin::test {
namespace {

namespace fs = std::filesystem;
using Eigen::Matrix3d;
using Eigen::Matrix4d;
using Eigen::Quaterniond;
using Eigen::Vector3d;

TEST(Export, MorphDocumentKeepsEverythingElse) {
    BarCase c = makeBarCase(8);
    MorphDocument d = makeMorphDocument(c);
    // The hand-built input is itself valid glTF.
    {
        tinygltf::TinyGLTF writer;
        std::ofstream out(tempPath("hand_built_input.glb"), std::ios::binary);
        ASSERT_TRUE(writer.WriteGltfSceneToStream(&d.document->model, out, false, true));
    }
    const Scene scene = sceneOf(d);
    for (bool binary : {true, false}) {
        SCOPED_TRACE(binary ? "glb" : "gltf");
        const std::string path = tempPath(binary ? "morph.glb" : "morph.gltf");
        ExportSettings settings;
        settings.binary = binary;
        std::vector<std::string> warnings;
        ExportStats stats;
        const Status status = writeGltf(scene, {c.skinning}, {c.quantized}, path, settings, &stats, &warnings);
        ASSERT_TRUE(status.ok) << status.message;
        EXPECT_TRUE(warnings.empty()) << warnings.front();
        EXPECT_EQ(stats.inverse_bind_bytes, 3 * 64);  // two bones and the static joint

        tinygltf::Model model = loadModel(path, true);
        ASSERT_EQ(model.animations.size(), 2u);
        EXPECT_EQ(model.animations[0].name, "bend");
        EXPECT_EQ(model.animations[1].name, "idle");
        // Node 1 keeps the original mesh with its targets and weight channel; node 0 has a copy.
        ASSERT_EQ(model.meshes.size(), 2u);
        EXPECT_EQ(model.nodes[1].mesh, 0);
        EXPECT_EQ(model.meshes[0].primitives[0].targets.size(), 8u);
        const tinygltf::Accessor& kept_sparse = model.accessors[size_t(model.meshes[0].primitives[1].targets[1].at("POSITION"))];
        EXPECT_TRUE(kept_sparse.sparse.isSparse);
        EXPECT_EQ(kept_sparse.bufferView, -1);
        EXPECT_EQ(model.nodes[0].mesh, 1);
        EXPECT_EQ(model.nodes[0].skin, 0);
        const tinygltf::Mesh& skinned = model.meshes[1];
        EXPECT_TRUE(skinned.weights.empty());
        EXPECT_FALSE(skinned.extras.IsObject() && skinned.extras.Has("targetNames"));
        for (const tinygltf::Primitive& primitive : skinned.primitives) {
            EXPECT_TRUE(primitive.targets.empty());
            EXPECT_EQ(primitive.attributes.count("JOINTS_0"), 1u);
            EXPECT_EQ(primitive.attributes.count("WEIGHTS_0"), 1u);
        }
        EXPECT_EQ(skinned.primitives[0].attributes.count("TEXCOORD_0"), 1u);
        EXPECT_EQ(skinned.primitives[0].material, 0);
        int weight_channels = 0;
        for (const tinygltf::AnimationChannel& channel : model.animations[0].channels)
            if (channel.target_path == "weights") {
                EXPECT_EQ(channel.target_node, 1);
                ++weight_channels;
            }
        EXPECT_EQ(weight_channels, 1);
        ASSERT_EQ(model.images.size(), 1u);
        EXPECT_GE(model.images[0].bufferView, 0);
        EXPECT_EQ(model.images[0].image.size(), 68u);
        EXPECT_EQ(model.materials.size(), 1u);
        EXPECT_EQ(model.buffers.size(), 1u);

        expectAnimationMatches(model, 0, 0, 0, d.mesh, c.expected, 1e-5);
        // The static quad stays where node 0 showed it.
        const std::vector<Matrix4d> world = worldMatrices(model, samplePose(model, 0, 0.1));
        const Eigen::Matrix3Xd quad = skinnedPositions(model, 0, 1, world);
        Eigen::Matrix3Xd want(3, 4);
        const Eigen::Affine3d bind(d.bind);
        want << bind * Vector3d(0, 0, 0.05), bind * Vector3d(1, 0, 0.05), bind * Vector3d(1, 1, 0.05),
            bind * Vector3d(0, 1, 0.05);
        expectMatrixNear(quad, want, 1e-6, "static primitive");
        expectValid({tempPath("hand_built_input.glb"), path});
    }
}

TEST(Export, ImageMimeTypeIsTheFormatOfItsBytes) {
    // The PNG of the morph document declared as a JPEG: the validator rejects that (IMAGE_MIME_TYPE_INVALID), and
    // engines that pick a decoder by it fail. The output says what the bytes are, with a warning.
    BarCase c = makeBarCase(5);
    MorphDocument d = makeMorphDocument(c);
    d.document->model.images.at(0).mimeType = "image/jpeg";
    const Scene scene = sceneOf(d);
    for (bool binary : {true, false}) {
        SCOPED_TRACE(binary ? "glb" : "gltf");
        const std::string path = tempPath(binary ? "mime.glb" : "mime.gltf");
        ExportSettings settings;
        settings.binary = binary;
        std::vector<std::string> warnings;
        const Status status = writeGltf(scene, {c.skinning}, {c.quantized}, path, settings, nullptr, &warnings);
        ASSERT_TRUE(status.ok) << status.message;
        ASSERT_EQ(warnings.size(), 1u);
        EXPECT_EQ(warnings[0], "image 0 'pixel': its mimeType is 'image/jpeg' but its data is image/png; written as image/png");
        const tinygltf::Model model = loadModel(path, true);
        ASSERT_EQ(model.images.size(), 1u);
        EXPECT_EQ(model.images[0].mimeType, "image/png");
        expectValid({path});
    }
}

TEST(Export, EmptyObjectsAreWrittenAsObjectsNotNull) {
    // Debian's tinygltf 2.7 writes an object with only default fields as null (tinygltf issue #457): here an
    // empty node in the scene, an empty scene, an empty sampler and an empty KHR_materials_unlit. glTF
    // forbids null, and tinygltf itself cannot read such a file back.
    BarCase c = makeBarCase(5);
    MorphDocument d = makeMorphDocument(c);
    tinygltf::Model& input = d.document->model;
    input.nodes.emplace_back();
    input.scenes.at(0).nodes.push_back(int(input.nodes.size()) - 1);
    input.scenes.emplace_back();
    input.samplers.emplace_back();
    input.materials.at(0).extensions["KHR_materials_unlit"] = tinygltf::Value(tinygltf::Value::Object());
    input.extensionsUsed.push_back("KHR_materials_unlit");
    const Scene scene = sceneOf(d);
    for (bool binary : {true, false}) {
        SCOPED_TRACE(binary ? "glb" : "gltf");
        const std::string path = tempPath(binary ? "empty_objects.glb" : "empty_objects.gltf");
        ExportSettings settings;
        settings.binary = binary;
        const Status status = writeGltf(scene, {c.skinning}, {c.quantized}, path, settings, nullptr, nullptr);
        ASSERT_TRUE(status.ok) << status.message;
        const tinygltf::Model model = loadModel(path, true);
        ASSERT_EQ(model.scenes.size(), 2u);
        int empty_nodes = 0;  // the one added above, still in scene 0
        for (int n : model.scenes[0].nodes) {
            const tinygltf::Node& node = model.nodes.at(size_t(n));
            empty_nodes += node.name.empty() && node.mesh < 0 && node.children.empty() && node.translation.empty() &&
                           node.rotation.empty() && node.scale.empty() && node.matrix.empty();
        }
        EXPECT_EQ(empty_nodes, 1);
        EXPECT_EQ(model.samplers.size(), input.samplers.size());
        EXPECT_EQ(model.materials.at(0).extensions.count("KHR_materials_unlit"), 1u);
        std::ifstream in(path, std::ios::binary);
        const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
        EXPECT_EQ(text.find("null"), std::string::npos);
        expectValid({path});
    }
}

TEST(Export, SamplerNamesAndSkinExtrasAreKept) {
    // Debian's tinygltf 2.7 reads a texture sampler's name and a skin's extras but does not write them.
    BarCase c = makeBarCase(5);
    MorphDocument d = makeMorphDocument(c);
    tinygltf::Model& input = d.document->model;
    tinygltf::Sampler sampler;
    sampler.name = "clamped";
    sampler.wrapS = TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE;
    sampler.extras = tinygltf::Value(tinygltf::Value::Object{{"note", tinygltf::Value(std::string("sampler"))}});
    input.samplers.push_back(sampler);
    input.textures.at(0).sampler = 0;
    tinygltf::Skin skin;  // a skin of node 'Copy' that no mesh uses: carried over as it is
    skin.name = "unused";
    skin.joints = {1};
    skin.extras = tinygltf::Value(tinygltf::Value::Object{{"level", tinygltf::Value(3)}});
    input.skins.push_back(skin);
    const Scene scene = sceneOf(d);
    for (bool binary : {true, false}) {
        SCOPED_TRACE(binary ? "glb" : "gltf");
        const std::string path = tempPath(binary ? "names_extras.glb" : "names_extras.gltf");
        ExportSettings settings;
        settings.binary = binary;
        const Status status = writeGltf(scene, {c.skinning}, {c.quantized}, path, settings, nullptr, nullptr);
        ASSERT_TRUE(status.ok) << status.message;
        const tinygltf::Model model = loadModel(path, true);
        ASSERT_EQ(model.samplers.size(), 1u);
        EXPECT_EQ(model.samplers[0].name, "clamped");
        EXPECT_EQ(model.samplers[0].wrapS, TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE);
        ASSERT_TRUE(model.samplers[0].extras.IsObject());
        EXPECT_EQ(model.samplers[0].extras.Get("note").Get<std::string>(), "sampler");
        const tinygltf::Skin* kept = nullptr;
        for (const tinygltf::Skin& s : model.skins)
            if (s.name == "unused") kept = &s;
        ASSERT_NE(kept, nullptr);
        ASSERT_TRUE(kept->extras.IsObject());
        EXPECT_EQ(kept->extras.Get("level").Get<int>(), 3);
        expectValid({path});
    }
}

}  // namespace
}  // namespace hyperskin::test
