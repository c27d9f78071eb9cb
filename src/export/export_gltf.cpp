// hyperskin: writeGltf and writeGltfBytes, the export passes in order. API and license in hyperskin.h.
#include "export/export_internal.h"

#include "gltf/document.h"
#include "gltf/names.h"

#include "util/util.h"

#include <algorithm>
#include <cmath>
#include <exception>
#include <iterator>

namespace hyperskin {
namespace {

namespace fs = std::filesystem;

// The inputs' shapes, clips and key times, which the passes then trust. prefix: what names the output in messages
// ("PATH: ", or "" in memory).
Status checkInputs(const ExportInput& input, const std::string& prefix) {
    const Scene& scene = input.scene;
    const ExportSettings& settings = input.settings;
    if (settings.position_bits < 8 || settings.position_bits > 16)
        return Status::error(prefix + "position bits must be 8 .. 16, not " + std::to_string(settings.position_bits));
    if (input.skinnings.size() != scene.meshes.size())
        return Status::error(prefix + std::to_string(input.skinnings.size()) + " skinnings for " +
                             std::to_string(scene.meshes.size()) + " meshes");
    for (size_t m = 0; m < scene.meshes.size(); ++m) {
        if (!input.solved(m)) continue;
        const AnimatedMesh& mesh = scene.meshes[m];
        const Skinning& skinning = input.skinnings[m];
        const Eigen::Index V = mesh.rest.cols(), F = mesh.times.size(), B = skinning.weights.rows();
        if (skinning.weights.cols() != V || skinning.transforms.cols() != 4 * B ||
            skinning.transforms.rows() != 3 * F || B < 1 || F < 1)
            return Status::error(mesh.label + ": skinning has weights " + std::to_string(B) + " x " +
                                 std::to_string(skinning.weights.cols()) + " and transforms " +
                                 std::to_string(skinning.transforms.rows()) + " x " +
                                 std::to_string(skinning.transforms.cols()) + ", expected B x " + std::to_string(V) +
                                 " and " + std::to_string(3 * F) + " x 4B");
        if (!skinning.transforms.allFinite())
            return Status::error(mesh.label + ": bone transforms are not finite");
        if (!mesh.bind.allFinite() || !mesh.rest.allFinite())
            return Status::error(mesh.label + ": bind matrix or rest pose is not finite");
        if (mesh.clips.empty()) return Status::error(mesh.label + ": no clips");
        for (const ClipRange& clip : mesh.clips) {
            if (clip.first_frame < 0 || clip.frame_count < 1 || clip.first_frame + clip.frame_count > F)
                return Status::error(mesh.label + ": clip " + quote(clip.name) + " frames [" +
                                     std::to_string(clip.first_frame) + ", " +
                                     std::to_string(clip.first_frame + clip.frame_count) + ") outside the " +
                                     std::to_string(F) + " frames");
            for (int k = clip.first_frame; k < clip.first_frame + clip.frame_count; ++k) {
                if (!std::isfinite(mesh.times(k)))
                    return Status::error(mesh.label + ": clip " + quote(clip.name) + " has a non-finite key time");
                if (k > clip.first_frame && !(mesh.times(k) > mesh.times(k - 1)))
                    return Status::error(mesh.label + ": clip " + quote(clip.name) +
                                         " key times are not increasing at frame " + std::to_string(k));
            }
            if (clip.animation < 0)
                return Status::error(mesh.label + ": clip " + quote(clip.name) + " has no animation index");
        }
    }
    return Status{};
}

// The model of an OBJ sequence: one mesh and node per instance, with its rest positions and triangles (points
// without triangles), in scene 0.
void buildObjModel(const Scene& scene, tinygltf::Model& model, std::vector<InstanceSlot>& slots) {
    model = tinygltf::Model();
    model.buffers.emplace_back();
    tinygltf::Scene root;
    root.name = "hyperskin";
    for (size_t m = 0; m < scene.meshes.size(); ++m) {
        const AnimatedMesh& mesh = scene.meshes[m];
        const int V = int(mesh.rest.cols());
        std::vector<float> positions(size_t(3 * V));
        for (int i = 0; i < V; ++i)
            for (int r = 0; r < 3; ++r) positions[size_t(3 * i + r)] = mesh.rest(r, i);
        tinygltf::Primitive primitive;
        primitive.attributes["POSITION"] =
            appendAccessor(model, 0, positions, kFloat, TINYGLTF_TYPE_VEC3, false, kArrayBuffer, true);
        if (mesh.triangles.cols() > 0) {
            primitive.mode = TINYGLTF_MODE_TRIANGLES;
            if (V <= 65535) {  // 65535 is the primitive restart value
                std::vector<uint16_t> indices(size_t(mesh.triangles.size()));
                for (Eigen::Index e = 0; e < mesh.triangles.size(); ++e)
                    indices[size_t(e)] = uint16_t(mesh.triangles(e));
                primitive.indices = appendAccessor(model, 0, indices, kUShort, TINYGLTF_TYPE_SCALAR, false,
                                                   kElementArrayBuffer, true);
            } else {
                std::vector<uint32_t> indices(size_t(mesh.triangles.size()));
                for (Eigen::Index e = 0; e < mesh.triangles.size(); ++e)
                    indices[size_t(e)] = uint32_t(mesh.triangles(e));
                primitive.indices = appendAccessor(model, 0, indices, kUInt, TINYGLTF_TYPE_SCALAR, false,
                                                   kElementArrayBuffer, true);
            }
        } else {
            primitive.mode = TINYGLTF_MODE_POINTS;
        }
        tinygltf::Mesh gltf_mesh;
        gltf_mesh.name = scene.meshes.size() == 1 ? "mesh" : "mesh_" + std::to_string(m);
        gltf_mesh.primitives.push_back(primitive);
        model.meshes.push_back(gltf_mesh);
        tinygltf::Node node;
        node.name = gltf_mesh.name;
        node.mesh = int(model.meshes.size()) - 1;
        model.nodes.push_back(node);
        root.nodes.push_back(int(model.nodes.size()) - 1);
        slots.push_back(InstanceSlot{int(model.nodes.size()) - 1, node.mesh, 0});
    }
    model.scenes.push_back(root);
    model.defaultScene = 0;
}

// The output model as it starts: a copy of the input document's (slots: where each instance is in it), or one
// built for an OBJ sequence. source_used: the extensions the input used.
Status startModel(const ExportInput& input, tinygltf::Model& model, std::vector<InstanceSlot>& slots,
                  std::string& base_dir, std::set<std::string>& source_used) {
    const Scene& scene = input.scene;
    if (!scene.document) {
        buildObjModel(scene, model, slots);
        return Status{};
    }
    model = scene.document->model;
    base_dir = scene.document->base_dir;
    source_used.insert(model.extensionsUsed.begin(), model.extensionsUsed.end());
    for (size_t m = 0; m < scene.meshes.size(); ++m) {
        const AnimatedMesh& mesh = scene.meshes[m];
        if (input.solved(m) && (mesh.node < 0 || size_t(mesh.node) >= model.nodes.size()))
            return Status::error(mesh.label + ": node " + std::to_string(mesh.node) + " does not exist");
        slots.push_back(InstanceSlot{mesh.node, mesh.mesh, mesh.primitive});
    }
    return Status{};
}

// glTF core accepts these component types for the standard attributes; anything else needs
// KHR_mesh_quantization.
bool coreAttribute(const std::string& name, const tinygltf::Accessor& accessor, bool target) {
    const int type = accessor.componentType;
    const bool normalized_int = (type == kUByte || type == kUShort) && accessor.normalized;
    if (name == "POSITION" || name == "NORMAL" || name == "TANGENT") return type == kFloat;
    if (target) return type == kFloat || name.rfind("_", 0) == 0;
    if (name.rfind("TEXCOORD_", 0) == 0 || name.rfind("COLOR_", 0) == 0 || name.rfind("WEIGHTS_", 0) == 0)
        return type == kFloat || normalized_int;
    return true;
}

// The extensions the output uses and requires: KHR_mesh_quantization and KHR_draco_mesh_compression where the
// model still needs them, EXT_meshopt_compression where views are compressed (what the writer used is required:
// no uncompressed or unquantized fallback is written); a warning for each unknown extension carried over.
void cleanExtensions(tinygltf::Model& model, bool meshopt_used, const std::set<std::string>& source_used,
                     std::vector<std::string>* warnings) {
    bool quantization = false, draco = false;
    for (const tinygltf::Mesh& mesh : model.meshes)
        for (const tinygltf::Primitive& primitive : mesh.primitives) {
            draco |= primitive.extensions.count("KHR_draco_mesh_compression") > 0;
            for (const auto& attribute : primitive.attributes)
                quantization |= !coreAttribute(attribute.first, model.accessors[size_t(attribute.second)], false);
            for (const auto& target : primitive.targets)
                for (const auto& attribute : target)
                    quantization |= !coreAttribute(attribute.first, model.accessors[size_t(attribute.second)], true);
        }
    auto gone = [&](const std::string& name) {
        return (name == "KHR_mesh_quantization" && !quantization) ||
               (name == "KHR_draco_mesh_compression" && !draco) || name == "EXT_meshopt_compression";
    };
    auto clean = [&](std::vector<std::string>& list) {
        list.erase(std::remove_if(list.begin(), list.end(), gone), list.end());
    };
    clean(model.extensionsUsed);
    clean(model.extensionsRequired);
    auto require = [&](const std::string& name) {
        for (std::vector<std::string>* list : {&model.extensionsUsed, &model.extensionsRequired})
            if (std::find(list->begin(), list->end(), name) == list->end()) list->push_back(name);
    };
    if (quantization) require("KHR_mesh_quantization");
    if (draco) require("KHR_draco_mesh_compression");
    if (meshopt_used) require("EXT_meshopt_compression");
    for (const std::string& name : source_used)
        if (!knownExtension(name))
            warn(warnings, "extension " + name + " is carried over unchanged; accessor and buffer view indices "
                           "inside it were not updated");
}

// The smallest rest diagonal of the solved instances (infinite where none has vertices), which scales the meshopt
// translations' step.
double smallestDiagonal(const ExportInput& input) {
    double smallest = std::numeric_limits<double>::infinity();
    for (size_t m = 0; m < input.scene.meshes.size(); ++m)
        if (input.solved(m) && input.scene.meshes[m].rest.cols() > 0)
            smallest = std::min(smallest, boundingDiagonal(input.scene.meshes[m].rest));
    return smallest;
}

// The rest geometry of the solved primitives (a Draco block counts as a whole, with DracoBytes).
void markGeometry(const tinygltf::Model& model, const std::vector<SolvedPrimitive>& solved, AccessorRoles& roles) {
    for (const SolvedPrimitive& s : solved) {
        const tinygltf::Primitive& primitive = model.meshes[size_t(s.mesh)].primitives[size_t(s.primitive)];
        if (primitive.extensions.count("KHR_draco_mesh_compression")) continue;
        for (const auto& attribute : primitive.attributes)
            if (!isJointsOrWeights(attribute.first)) roles.geometry.insert(attribute.second);
        if (primitive.indices >= 0) roles.geometry.insert(primitive.indices);
    }
}

// The skinned model, tidied: every node with solved instances converted, then what the skin replaced removed
// (dangling pointer channels, replaced skins, empty animations). buffer: the model's buffer of new data.
Status skinnedModel(const ExportInput& input, tinygltf::Model& model, int buffer,
                    const std::vector<InstanceSlot>& slots, AccessorRoles& roles, std::vector<SolvedPrimitive>& solved,
                    ExportStats& stats, std::vector<std::string>* warnings) {
    std::map<int, std::vector<size_t>> by_node;  // ordered: output does not depend on pointers
    for (size_t m = 0; m < input.scene.meshes.size(); ++m)
        if (input.solved(m)) by_node[slots[m].node].push_back(m);
    std::set<int> converted_nodes, replaced_skins;
    for (const auto& entry : by_node) {
        converted_nodes.insert(entry.first);
        if (model.nodes[size_t(entry.first)].skin >= 0) replaced_skins.insert(model.nodes[size_t(entry.first)].skin);
    }
    const std::vector<tinygltf::Mesh> source_meshes = model.meshes;  // as read, before any conversion edits them
    NodeConversion conversion{source_meshes, slots, converted_nodes, {}, 0, {},
                              std::vector<std::vector<uint32_t>>(input.scene.meshes.size())};
    for (const auto& [node, instances] : by_node) {
        if (model.nodes[size_t(node)].mesh != slots[instances.front()].mesh && input.scene.document)
            return Status::error(input.scene.meshes[instances.front()].label + ": node " + std::to_string(node) +
                                 " does not show mesh " + std::to_string(slots[instances.front()].mesh));
        Status status = convertNode(input, node, instances, model, buffer, conversion, roles, warnings);
        if (!status.ok) return status;
    }
    solved = std::move(conversion.solved);
    stats.vertex_order = std::move(conversion.vertex_order);
    dropDanglingPointerChannels(model, warnings);
    dropReplacedSkins(model, replaced_skins, converted_nodes);
    return compactAnimations(model, input.scene.document != nullptr, stats.animation_index, warnings);
}

// What the passes after the skins share: where the images come from, the input's extensions, the output's name in
// messages ("PATH: " or "").
struct Finish {
    const ImageSources& images;
    const std::set<std::string>& source_used;
    const std::string& prefix;
};

// The model from the skins on, written: bounds, Draco, the packed buffer, meshopt, the byte counts, the extensions,
// the bytes.
Status writeModel(const ExportInput& input, const Finish& finish, tinygltf::Model& model, int buffer,
                  AccessorRoles& roles, const std::vector<SolvedPrimitive>& solved, std::vector<unsigned char>& bytes,
                  ExportStats& stats, std::vector<std::string>* warnings) {
    const ExportSettings& settings = input.settings;
    Status status = boundPositions(model);
    if (!status.ok) return status;
    DracoBytes draco;
    if (settings.compression == Compression::draco) {
        status = compressDraco(model, buffer, solved, settings.position_bits, finish.prefix, roles, draco, warnings);
        if (!status.ok) return status;
    }
    markGeometry(model, solved, roles);
    status = rebuildBuffers(model, finish.images, roles, warnings);
    if (!status.ok) return status;
    MeshoptViews meshopt;
    if (settings.compression == Compression::meshopt) {
        status = compressMeshopt(model, roles, settings, smallestDiagonal(input), finish.prefix, meshopt);
        if (!status.ok) return status;
    }
    // What the skins add; the kept meshes' data (roles.kept) is none of it.
    auto skins = [&](const std::set<int>& accessors) {
        std::set<int> counted;
        std::set_difference(accessors.begin(), accessors.end(), roles.kept.begin(), roles.kept.end(),
                            std::inserter(counted, counted.end()));
        return storedBytes(model, counted, roles.draco, meshopt);
    };
    stats.skin_bytes = skins(roles.skin) + draco.skin;
    stats.animation_bytes = skins(roles.animation);
    stats.inverse_bind_bytes = skins(roles.inverse_binds);
    stats.geometry_bytes = skins(roles.geometry) + draco.geometry;
    stats.target_bytes = skins(roles.targets);
    cleanExtensions(model, !meshopt.views.empty(), finish.source_used, warnings);
    model.asset.version = "2.0";
    model.asset.generator = "hyperskin " HYPERSKIN_VERSION;

    status = serializeGltf(model, settings.binary, meshopt, bytes);
    if (!status.ok) return Status::error(finish.prefix + "could not write: " + status.message);
    stats.file_bytes = int64_t(bytes.size());
    return Status{};
}

// The whole export in memory (writeGltfBytes; writeGltf with ExportSettings::output_folder the file's folder). The
// kept meshes' quantized geometry costs JSON (a node, integer bounds) that a small mesh does not win back, so where
// some kept mesh was quantized, the file is also written with every kept mesh as the input has it, and the smaller
// of the two is the output (the unquantized one where they are equal).
Status exportGltf(const ExportInput& input, const std::string& prefix, std::vector<unsigned char>& bytes,
                  ExportStats& stats, std::vector<std::string>* warnings) {
    const ExportSettings& settings = input.settings;
    Status status = checkInputs(input, prefix);
    if (!status.ok) return status;
    tinygltf::Model model;  // the output, built from a copy of the source
    std::vector<InstanceSlot> slots;
    ImageSources images;
    std::set<std::string> source_used;
    status = startModel(input, model, slots, images.base_dir, source_used);
    if (!status.ok) return status;
    if (!settings.output_folder.empty()) images.output_folder = fs::path(settings.output_folder);
    images.binary = settings.binary;
    model.buffers.emplace_back();
    const int buffer = int(model.buffers.size()) - 1;  // collects the new data until rebuildBuffers

    AccessorRoles roles;
    std::vector<SolvedPrimitive> solved;
    status = skinnedModel(input, model, buffer, slots, roles, solved, stats, warnings);
    if (!status.ok) return status;
    const Finish finish{images, source_used, prefix};
    if (quantizesKeptMeshes(input, model, slots)) {
        tinygltf::Model quantized = model;
        AccessorRoles quantized_roles = roles;
        status = quantizeKeptMeshes(input, quantized, buffer, slots, quantized_roles);
        if (!status.ok) return status;
        std::vector<unsigned char> quantized_bytes;
        ExportStats quantized_stats = stats;
        std::vector<std::string> quantized_warnings;
        status = writeModel(input, finish, quantized, buffer, quantized_roles, solved, quantized_bytes,
                            quantized_stats, warnings ? &quantized_warnings : nullptr);
        if (!status.ok) return status;
        std::vector<std::string> plain_warnings;
        ExportStats plain_stats = stats;
        status = writeModel(input, finish, model, buffer, roles, solved, bytes, plain_stats,
                            warnings ? &plain_warnings : nullptr);
        if (!status.ok) return status;
        const bool smaller = quantized_bytes.size() < bytes.size();
        if (smaller) bytes = std::move(quantized_bytes);
        stats = std::move(smaller ? quantized_stats : plain_stats);
        if (warnings) {
            const std::vector<std::string>& chosen = smaller ? quantized_warnings : plain_warnings;
            warnings->insert(warnings->end(), chosen.begin(), chosen.end());
        }
        return Status{};
    }
    return writeModel(input, finish, model, buffer, roles, solved, bytes, stats, warnings);
}

}  // namespace

Status writeGltfBytes(const Scene& scene, const std::vector<Skinning>& skinnings,
                      const std::vector<QuantizedSkin>& quantized, const ExportSettings& settings,
                      std::vector<unsigned char>& bytes, ExportStats* stats, std::vector<std::string>* warnings) {
    try {
        ExportStats written;
        Status status =
            exportGltf(ExportInput{scene, skinnings, quantized, settings}, "", bytes, written, warnings);
        if (!status.ok) return status;
        if (stats) *stats = std::move(written);
        return Status{};
    } catch (const std::exception& e) {
        return Status::error(std::string("could not write: ") + e.what());
    }
}

Status writeGltf(const Scene& scene, const std::vector<Skinning>& skinnings,
                 const std::vector<QuantizedSkin>& quantized, const std::string& path, const ExportSettings& settings,
                 ExportStats* stats, std::vector<std::string>* warnings) {
    try {
        // Never replace the input.
        std::error_code ec;
        const std::string input = scene.document ? scene.document->path : scene.path;
        if (!input.empty() && fs::exists(path, ec) && fs::exists(input, ec) && fs::equivalent(path, input, ec))
            return Status::error(path + ": could not write: it is the input file");
        ExportStats written;
        std::vector<unsigned char> bytes;
        ExportSettings in_folder = settings;  // images beside the file may stay referenced
        in_folder.output_folder = fs::path(path).parent_path().string();
        if (in_folder.output_folder.empty()) in_folder.output_folder = ".";
        Status status = exportGltf(ExportInput{scene, skinnings, quantized, in_folder}, path + ": ", bytes, written,
                                   warnings);
        if (!status.ok) return status;
        status = writeFileAtomically(path, bytes);
        if (!status.ok) return status;
        if (stats) *stats = std::move(written);
        return Status{};
    } catch (const std::exception& e) {
        return Status::error(path + ": could not write: " + e.what());
    }
}

}  // namespace hyperskin
