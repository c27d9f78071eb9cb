// hyperskin: glTF -> Scene: the import driver (read, decode, validate, evaluate every primitive instance per
// frame), for files and for bytes in memory. API and license in hyperskin.h.
#include "gltf/decompress.h"
#include "gltf/document.h"
#include "gltf/names.h"
#include "gltf/read.h"
#include "gltf/validate.h"
#include "import/import.h"

#include <hyperskin/stages.h>

#include <filesystem>
#include <memory>

namespace hyperskin {

namespace {

// The whole import of glTF `bytes`, in the order in which its checks name a problem: the container and JSON,
// compressed data, the data layer, meshes, nodes, skins, references, animations, primitives, frames, and last
// the values that export carries over.
Status importDocument(const std::vector<unsigned char>& bytes, const GltfSource& source,
                      const ImportSettings& settings, Scene& result, std::vector<std::string>* warnings) {
    const std::string& file = source.file;
    auto doc = std::make_shared<Document>();
    int64_t external_bytes = 0;
    CompressedInput compressed;
    Status st = loadModel(bytes, source, *doc, external_bytes, compressed, warnings);
    if (!st.ok) return st;
    tinygltf::Model& m = doc->model;
    // Compressed views and primitives become plain data first, so everything below reads as usual.
    DecodedViews decoded_views;
    st = decodeCompressed(file, settings.max_bytes, compressed, m, decoded_views, warnings);
    if (!st.ok) return st;

    const Validator val(file, m, settings.max_bytes);
    st = validateData(val);
    if (!st.ok) return st;
    refreshDecodedBounds(m, decoded_views.decoded);
    keepImageBytes(m);
    st = validateMeshes(val, m);
    if (!st.ok) return st;
    std::vector<int> parent, order;
    st = validateNodes(val, m, parent, order);
    if (!st.ok) return st;
    st = validateSkins(val, m);
    if (!st.ok) return st;
    st = validateReferences(val, m);
    if (!st.ok) return st;
    std::vector<AnimationData> animations;
    RotationLengths rotations;
    st = loadAnimations(val, m, animations, rotations, warnings);
    if (!st.ok) return st;
    const bool rotations_as_stored = readRotations(m, rotations, warnings);

    std::vector<Instance> instances;
    DecodedPrimitives decoded;
    st = buildInstances(val, m, settings, decoded_views.storage_ratio, parent, order, instances, decoded, warnings);
    if (!st.ok) return st;
    std::vector<std::vector<ClipPlan>> plans;
    st = planFrames(file, instances, animations, decoded, settings, plans);
    if (!st.ok) return st;

    Evaluator ev(m, animations, parent, rotations_as_stored);
    std::vector<AnimatedMesh> meshes;
    for (size_t k = 0; k < instances.size(); ++k) {
        AnimatedMesh am;
        st = evaluateInstance(file, m, instances[k], plans[k], ev, am);
        if (!st.ok) return st;
        if (!am.animated && !settings.include_static) {
            if (warnings) warnings->push_back(am.label + ": no animation moves it; passed through");
            continue;
        }
        meshes.push_back(std::move(am));
    }

    result = Scene();
    st = validateCarriedValues(val, m);
    if (!st.ok) return st;
    result.path = source.path;
    result.input_bytes = int64_t(bytes.size()) + external_bytes;
    result.meshes = std::move(meshes);
    result.document = std::move(doc);
    return {};
}

// Runs an import, turning any exception into an error that names the input: no exception leaves the library.
template <typename Import>
Status guarded(const std::string& file, Import&& import) {
    try {
        return import();
    } catch (const std::bad_alloc&) {
        return Status::error(file + ": out of memory while importing");
    } catch (const std::exception& e) {
        return Status::error(file + ": " + e.what());
    } catch (...) {
        return Status::error(file + ": unexpected error while importing");
    }
}

}  // namespace

Status importGltf(const std::string& path, const ImportSettings& settings, Scene& scene,
                  std::vector<std::string>* warnings) {
    const GltfSource source{baseName(path), path, true};
    return guarded(source.file, [&] {
        std::vector<unsigned char> bytes;
        Status st = readFileBytes(path, source.file, settings.max_bytes, bytes);
        return st.ok ? importDocument(bytes, source, settings, scene, warnings) : st;
    });
}

Status importGltfBytes(const std::vector<unsigned char>& bytes, const std::string& name,
                       const ImportSettings& settings, Scene& scene, std::vector<std::string>* warnings) {
    const GltfSource source{name, name, false};
    return guarded(name, [&] {
        Status st = checkInputSize(name, bytes.size(), settings.max_bytes);
        return st.ok ? importDocument(bytes, source, settings, scene, warnings) : st;
    });
}

Status importGltfBytesAt(const std::vector<unsigned char>& bytes, const std::string& path,
                         const ImportSettings& settings, Scene& scene, std::vector<std::string>* warnings) {
    const GltfSource source{baseName(path), path, true};
    return guarded(source.file, [&] {
        Status st = checkInputSize(source.file, bytes.size(), settings.max_bytes);
        return st.ok ? importDocument(bytes, source, settings, scene, warnings) : st;
    });
}

Status importAnimation(const std::string& path, const std::string& rest_obj, const ImportSettings& settings,
                       Scene& scene, std::vector<std::string>* warnings) {
    std::error_code ec;
    if (std::filesystem::is_directory(path, ec)) return importObjSequence(path, rest_obj, scene, warnings);
    return importGltf(path, settings, scene, warnings);
}

std::string leftAsMorphTargets(const Scene& scene, size_t m) {
    const AnimatedMesh& mesh = scene.meshes.at(m);
    if (mesh.instanced)
        return "its node has EXT_mesh_gpu_instancing, and engines do not instance a skinned mesh (three.js would draw "
               "it unskinned)";
    if (!mesh.points_or_lines) return "";
    for (size_t n = 0; n < scene.meshes.size(); ++n) {
        const AnimatedMesh& other = scene.meshes[n];
        if (n != m && mesh.node >= 0 && other.node == mesh.node && other.animated && other.frames.rows() > 0 &&
            other.rest.cols() > 0 && !other.points_or_lines)
            return "";  // its node is skinned for the other primitives, and it follows (see the header)
    }
    return "it draws points or lines, which engines do not skin (three.js draws Points and LineSegments unskinned)";
}

}  // namespace hyperskin
