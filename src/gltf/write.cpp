// hyperskin: glTF/GLB serialisation and atomic file writes. API and license in hyperskin.h.
#include "gltf/write.h"

#include <nlohmann/json.hpp>

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

namespace hyperskin {
namespace {

namespace fs = std::filesystem;

// tinygltf image writer: images are written exactly as the model names them (uri or bufferView); their bytes
// were placed by the caller and are never re-encoded.
bool writeImageAsIs(const std::string*, const std::string*, const tinygltf::Image* image, bool, std::string* out_uri,
                    void*) {
    *out_uri = image->uri;
    return true;
}

// glTF forbids null, but Debian's tinygltf 2.7 writes an object whose fields are all defaults (an empty
// node, scene, sampler or extension such as KHR_materials_unlit) as null (tinygltf issue #457). Such nulls
// become {} again; extras are user data and stay as they are.
void replaceNulls(nlohmann::json& value) {
    if (value.is_null()) {
        value = nlohmann::json::object();
    } else if (value.is_array()) {
        for (nlohmann::json& element : value) replaceNulls(element);
    } else if (value.is_object()) {
        for (auto it = value.begin(); it != value.end(); ++it)
            if (it.key() != "extras") replaceNulls(it.value());
    }
}

// A tinygltf value (extras, extensions) as JSON.
nlohmann::json valueJson(const tinygltf::Value& value) {
    switch (value.Type()) {
        case tinygltf::REAL_TYPE: return value.Get<double>();
        case tinygltf::INT_TYPE: return value.Get<int>();
        case tinygltf::BOOL_TYPE: return value.Get<bool>();
        case tinygltf::STRING_TYPE: return value.Get<std::string>();
        case tinygltf::ARRAY_TYPE: {
            nlohmann::json array = nlohmann::json::array();
            for (int i = 0; i < int(value.ArrayLen()); ++i) array.push_back(valueJson(value.Get(i)));
            return array;
        }
        case tinygltf::OBJECT_TYPE: {
            nlohmann::json object = nlohmann::json::object();
            for (const std::string& key : value.Keys()) object[key] = valueJson(value.Get(key));
            return object;
        }
        default: return nullptr;
    }
}

// What tinygltf writes that glTF forbids or does not need: default interpolations, node -1 and a zfar of 0.
void dropDefaults(nlohmann::json& root) {
    // LINEAR is the default interpolation; tinygltf names it on every sampler (24 bytes a channel).
    if (root.contains("animations") && root["animations"].is_array())
        for (nlohmann::json& animation : root["animations"])
            if (animation.contains("samplers") && animation["samplers"].is_array())
                for (nlohmann::json& sampler : animation["samplers"])
                    if (sampler.is_object() && sampler.value("interpolation", std::string()) == "LINEAR")
                        sampler.erase("interpolation");
    // tinygltf writes target.node -1 for a channel that names no node (KHR_animation_pointer); glTF leaves it out.
    if (root.contains("animations") && root["animations"].is_array())
        for (nlohmann::json& animation : root["animations"])
            if (animation.contains("channels") && animation["channels"].is_array())
                for (nlohmann::json& channel : animation["channels"])
                    if (channel.is_object() && channel.contains("target") && channel["target"].is_object() &&
                        channel["target"].contains("node") && channel["target"]["node"].is_number_integer() &&
                        channel["target"]["node"].get<int64_t>() < 0)
                        channel["target"].erase("node");
    // tinygltf writes a perspective camera's zfar as 0 where the input had none (an infinite projection); glTF
    // forbids 0, so it is left out again.
    if (root.contains("cameras") && root["cameras"].is_array())
        for (nlohmann::json& camera : root["cameras"])
            if (camera.is_object() && camera.contains("perspective") && camera["perspective"].is_object() &&
                camera["perspective"].contains("zfar") && camera["perspective"]["zfar"] == 0)
                camera["perspective"].erase("zfar");
}

// What tinygltf 2.7 reads but does not write: the texture samplers' names and extensions, the skins' extras and
// extensions; and, since it writes neither buffer nor buffer view extensions, the EXT_meshopt_compression objects
// and the fallback buffer.
void restoreLost(nlohmann::json& root, const tinygltf::Model& model, const MeshoptViews& meshopt) {
    auto restore = [&](const char* key, size_t count, const auto& fill) {
        if (count == 0 || !root.contains(key) || !root[key].is_array() || root[key].size() != count) return;
        for (size_t k = 0; k < count; ++k)
            if (root[key][k].is_object()) fill(k, root[key][k]);
    };
    auto restoreExtensions = [](const tinygltf::ExtensionMap& extensions, nlohmann::json& object) {
        for (const auto& [name, value] : extensions) object["extensions"][name] = valueJson(value);
    };
    restore("samplers", model.samplers.size(), [&](size_t k, nlohmann::json& sampler) {
        if (!model.samplers[k].name.empty()) sampler["name"] = model.samplers[k].name;
        restoreExtensions(model.samplers[k].extensions, sampler);
    });
    restore("skins", model.skins.size(), [&](size_t k, nlohmann::json& skin) {
        if (model.skins[k].extras.Type() != tinygltf::NULL_TYPE) skin["extras"] = valueJson(model.skins[k].extras);
        restoreExtensions(model.skins[k].extensions, skin);
    });
    for (const auto& [index, mv] : meshopt.views) {
        nlohmann::json object = {{"buffer", 0},
                                 {"byteLength", mv.byte_length},
                                 {"byteStride", mv.byte_stride},
                                 {"count", mv.count},
                                 {"mode", meshoptModeName(mv.mode)}};
        if (mv.byte_offset) object["byteOffset"] = mv.byte_offset;
        if (mv.filter != MeshoptFilter::none) object["filter"] = meshoptFilterName(mv.filter);
        root["bufferViews"][size_t(index)]["extensions"]["EXT_meshopt_compression"] = object;
    }
    if (!meshopt.views.empty())
        root["buffers"][1] = {{"byteLength", meshopt.fallback_bytes},
                              {"extensions", {{"EXT_meshopt_compression", {{"fallback", true}}}}}};
}

// Edits the file that tinygltf wrote (dropDefaults, replaceNulls, restoreLost). GLB: the JSON chunk is re-padded;
// the BIN chunk is unchanged.
Status patchJson(std::string& file, bool binary, const tinygltf::Model& model, const MeshoptViews& meshopt) {
    std::string json_text, rest;
    if (binary) {
        uint32_t json_length = 0;
        if (file.size() < 20) return Status::error("GLB too short");
        std::memcpy(&json_length, file.data() + 12, 4);
        if (20 + size_t(json_length) > file.size()) return Status::error("GLB JSON chunk too long");
        json_text = file.substr(20, json_length);
        rest = file.substr(20 + size_t(json_length));
    } else {
        json_text = file;
    }
    nlohmann::json root = nlohmann::json::parse(json_text);
    replaceNulls(root);
    dropDefaults(root);
    restoreLost(root, model, meshopt);
    json_text = binary ? root.dump() : root.dump(2);
    if (!binary) {
        file = json_text;
        return Status{};
    }
    while (json_text.size() % 4) json_text += ' ';
    const uint32_t json_length = uint32_t(json_text.size());
    const uint32_t total = uint32_t(20 + json_text.size() + rest.size());
    std::string out = file.substr(0, 12);
    std::memcpy(&out[8], &total, 4);
    out.append(reinterpret_cast<const char*>(&json_length), 4);
    out.append("JSON", 4);
    out += json_text;
    out += rest;
    file = std::move(out);
    return Status{};
}

}  // namespace

Status serializeGltf(const tinygltf::Model& model, bool binary, const MeshoptViews& meshopt,
                     std::vector<unsigned char>& bytes) {
    tinygltf::TinyGLTF writer;
    writer.SetImageWriter(&writeImageAsIs, nullptr);
    std::ostringstream stream;
    if (!writer.WriteGltfSceneToStream(&model, stream, !binary, binary)) return Status::error("serialisation failed");
    std::string file = stream.str();
    Status status = patchJson(file, binary, model, meshopt);
    if (!status.ok) return status;
    bytes.assign(file.begin(), file.end());
    return Status{};
}

namespace {

// Creates a new temporary file in `folder`, open for writing: fd and temp get its descriptor and name, and the
// function returns 0, or errno. O_EXCL never opens a file that is there already, another run's included.
int createTemporary(const fs::path& folder, int& fd, fs::path& temp) {
    std::random_device random;
    int error = EEXIST;
    for (int attempt = 0; attempt < 100 && error == EEXIST; ++attempt) {
        char name[32];
        std::snprintf(name, sizeof(name), ".hyperskin-%06x.tmp", unsigned(random()) & 0xffffffu);
        temp = (folder.empty() ? fs::path(".") : folder) / name;
        fd = ::open(temp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
        error = fd < 0 ? errno : 0;
    }
    return error;
}

// Writes every byte to fd (a write may take fewer, or be interrupted by a signal) and flushes it to the disk;
// returns errno, or 0.
int writeAll(int fd, const unsigned char* data, size_t size) {
    while (size > 0) {
        const ssize_t n = ::write(fd, data, size);
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) return n < 0 ? errno : EIO;
        data += n;
        size -= size_t(n);
    }
    return ::fsync(fd) == 0 ? 0 : errno;
}

}  // namespace

Status writeFileAtomically(const std::string& path, const std::vector<unsigned char>& bytes) {
    const std::string prefix = path + ": could not write: ";
    int fd = -1;
    fs::path temp;
    int error = createTemporary(fs::path(path).parent_path(), fd, temp);
    if (error) return Status::error(prefix + std::strerror(error));
    error = writeAll(fd, bytes.data(), bytes.size());
    if (::close(fd) != 0 && !error) error = errno;
    if (!error && ::rename(temp.c_str(), path.c_str()) != 0) error = errno;
    if (error) {
        ::unlink(temp.c_str());
        return Status::error(prefix + std::strerror(error));
    }
    return Status{};
}

Status checkFolderWritable(const std::string& folder) {
    const fs::path where = folder.empty() ? fs::path(".") : fs::path(folder);
    std::error_code ec;
    if (!fs::is_directory(where, ec)) return Status::error("folder '" + where.string() + "' does not exist");
    int fd = -1;
    fs::path temp;
    const int error = createTemporary(where, fd, temp);
    if (error) return Status::error("folder '" + where.string() + "' takes no new files: " + std::strerror(error));
    ::close(fd);
    ::unlink(temp.c_str());
    return Status{};
}

}  // namespace hyperskin
