// hyperskin: checks of a glTF file's JSON (nesting, integers, required properties, extensions) before tinygltf
// reads it. API and license in hyperskin.h.
#include "gltf/json_checks.h"

#include "gltf/decompress.h"
#include "gltf/document.h"
#include "util/util.h"

#include <cstdint>
#include <limits>
#include <set>

namespace hyperskin {

bool knownExtension(const std::string& name) {
    static const std::set<std::string> kKnown = {
        "KHR_draco_mesh_compression", "EXT_meshopt_compression", "EXT_mesh_gpu_instancing", "KHR_mesh_quantization",
        "KHR_texture_transform", "KHR_texture_basisu", "EXT_texture_webp", "EXT_texture_avif", "MSFT_texture_dds",
        "KHR_lights_punctual", "KHR_materials_variants", "KHR_xmp_json_ld", "KHR_animation_pointer",
        "EXT_lights_image_based"};
    return kKnown.count(name) > 0 || name.rfind("KHR_materials_", 0) == 0;
}

namespace {

constexpr int kMaxJsonDepth = 256;  // see checkJsonDepth

enum class IntegerProperty { kNone, kIndex, kIndexArray, kIndexMap, kIndexMaps, kSize };

IntegerProperty integerProperty(const std::string& key, bool top_level) {
    static const std::set<std::string> kIndex = {
        "scene",   "camera", "skin",     "mesh",     "node",      "sampler",     "source",
        "index",   "input",  "output",   "buffer",   "bufferView", "indices",    "material",
        "skeleton", "inverseBindMatrices", "texCoord", "componentType", "mode", "magFilter", "minFilter",
        "wrapS",   "wrapT"};
    if (kIndex.count(key)) return IntegerProperty::kIndex;
    if (key == "children" || key == "joints" || (key == "nodes" && !top_level)) return IntegerProperty::kIndexArray;
    if (key == "attributes") return IntegerProperty::kIndexMap;
    if (key == "targets") return IntegerProperty::kIndexMaps;
    if (key == "byteOffset" || key == "byteLength" || key == "byteStride" || key == "count")
        return IntegerProperty::kSize;
    return IntegerProperty::kNone;
}

// A JSON location, spelled out only for a message.
struct JsonPath {
    const JsonPath* parent;
    const std::string* key;  // null: array element `index`
    size_t index;
    std::string text() const {
        std::string head = parent ? parent->text() : std::string();
        if (!key) return head + "[" + std::to_string(index) + "]";
        return head.empty() ? clippedName(*key) : head + "." + clippedName(*key);
    }
};

std::string jsonValueText(const nlohmann::json& v) {
    if (v.is_object()) return v.empty() ? "an empty object" : "an object";
    if (v.is_array()) return v.empty() ? "an empty array" : "an array";
    const std::string text = v.dump();
    return text.size() > 40 ? text.substr(0, 40) + "..." : text;
}

// JSON (an extension object, extras) as a tinygltf value, as tinygltf would have read it.
tinygltf::Value tinygltfValue(const nlohmann::json& v) {
    if (v.is_boolean()) return tinygltf::Value(v.get<bool>());
    if (v.is_number_integer() && v.get<int64_t>() >= std::numeric_limits<int>::min() &&
        v.get<int64_t>() <= std::numeric_limits<int>::max())
        return tinygltf::Value(int(v.get<int64_t>()));
    if (v.is_number()) return tinygltf::Value(v.get<double>());
    if (v.is_string()) return tinygltf::Value(v.get<std::string>());
    if (v.is_array()) {
        tinygltf::Value::Array array;
        for (const nlohmann::json& element : v) array.push_back(tinygltfValue(element));
        return tinygltf::Value(std::move(array));
    }
    if (v.is_object()) {
        tinygltf::Value::Object object;
        for (auto it = v.begin(); it != v.end(); ++it) object[it.key()] = tinygltfValue(it.value());
        return tinygltf::Value(std::move(object));
    }
    return tinygltf::Value();
}

// checkJsonIntegers below `path` (null: the top level); sparse: inside an accessor's sparse object.
Status integersAt(const std::string& file, const nlohmann::json& value, const JsonPath* path, bool sparse) {
    constexpr int64_t kIntMax = std::numeric_limits<int32_t>::max();
    auto integer = [&](const nlohmann::json& v, const JsonPath& at, bool index, bool in_sparse) -> Status {
        const int64_t limit = index || in_sparse ? kIntMax : std::numeric_limits<int64_t>::max();
        if (v.is_number_unsigned() && v.get<uint64_t>() <= uint64_t(limit)) return {};
        if (v.is_number_integer() && !v.is_number_unsigned() && v.get<int64_t>() >= 0) return {};
        return Status::error(file + ": " + at.text() + " is " + jsonValueText(v) + ", expected " +
                             (index            ? "an index 0.." + std::to_string(limit)
                              : in_sparse      ? "an integer 0.." + std::to_string(limit)
                                               : std::string("a non-negative integer")));
    };
    // An attribute map: {"NAME": accessor index, ...}.
    auto indexMap = [&](const nlohmann::json& v, const JsonPath& at) -> Status {
        if (!v.is_object())
            return Status::error(file + ": " + at.text() + " is " + jsonValueText(v) + ", expected an object");
        for (auto e = v.begin(); e != v.end(); ++e) {
            Status st = integer(e.value(), JsonPath{&at, &e.key(), 0}, true, false);
            if (!st.ok) return st;
        }
        return {};
    };
    if (value.is_array()) {
        for (size_t i = 0; i < value.size(); ++i) {
            if (!value[i].is_structured()) continue;
            const JsonPath at{path, nullptr, i};
            Status st = integersAt(file, value[i], &at, sparse);
            if (!st.ok) return st;
        }
        return {};
    }
    if (!value.is_object()) return {};
    for (auto it = value.begin(); it != value.end(); ++it) {
        const std::string& key = it.key();
        const nlohmann::json& v = it.value();
        if (key == "extras" || key == "extensions") continue;
        const JsonPath at{path, &key, 0};
        const bool in_sparse = sparse || key == "sparse";
        Status st;
        switch (integerProperty(key, path == nullptr)) {
            case IntegerProperty::kIndex:
                if (key == "indices" && v.is_object()) {  // an accessor's sparse indices
                    st = integersAt(file, v, &at, in_sparse);
                    break;
                }
                st = integer(v, at, true, in_sparse);
                break;
            case IntegerProperty::kSize: st = integer(v, at, false, in_sparse); break;
            case IntegerProperty::kIndexArray:
            case IntegerProperty::kIndexMaps:
                if (!v.is_array()) {
                    st = Status::error(file + ": " + at.text() + " is " + jsonValueText(v) + ", expected an array");
                    break;
                }
                for (size_t i = 0; i < v.size() && st.ok; ++i) {
                    const JsonPath element{&at, nullptr, i};
                    st = key == "targets" ? indexMap(v[i], element) : integer(v[i], element, true, false);
                }
                break;
            case IntegerProperty::kIndexMap: st = indexMap(v, at); break;
            case IntegerProperty::kNone:
                if (v.is_structured()) st = integersAt(file, v, &at, in_sparse);
                break;
        }
        if (!st.ok) return st;
    }
    return {};
}

// The messages of the shape checks: "FILE: accessors[0].count is missing (glTF requires it)".
struct Shape {
    const std::string& file;

    Status fail(const std::string& at, const nlohmann::json* v, const std::string& expected) const {
        if (!v) return Status::error(file + ": " + at + " is missing (glTF requires it)");
        return Status::error(file + ": " + at + " is " + jsonValueText(*v) + ", expected " + expected);
    }

    // Property `key` of `object` (at `at`): 'a' array (non-empty where `nonempty`), 'o' object (non-empty
    // where `nonempty`), 's' string, 'n' number. Absent is fine unless `required`.
    Status need(const nlohmann::json& object, const std::string& at, const char* key, char kind, bool required,
                bool nonempty) const {
        const std::string where = at + "." + key;
        auto it = object.find(key);
        if (it == object.end()) return required ? fail(where, nullptr, "") : Status{};
        const nlohmann::json& v = *it;
        const bool ok = kind == 'a'   ? v.is_array() && !(nonempty && v.empty())
                        : kind == 'o' ? v.is_object() && !(nonempty && v.empty())
                        : kind == 's' ? v.is_string()
                                      : v.is_number();
        if (ok) return {};
        const char* what = kind == 'a'   ? (nonempty ? "a non-empty array" : "an array")
                           : kind == 'o' ? (nonempty ? "a non-empty object" : "an object")
                           : kind == 's' ? "a string"
                                         : "a number";
        return fail(where, &v, what);
    }

    // A number property above `above` (or equal to it where `or_equal`).
    Status number(const nlohmann::json& object, const std::string& at, const char* key, bool required, double above,
                  bool or_equal, const char* expected) const {
        Status st = need(object, at, key, 'n', required, false);
        if (!st.ok || !object.contains(key)) return st;
        const double x = object[key].get<double>();
        if (x > above || (or_equal && x == above)) return {};
        return fail(at + "." + key, &object[key], expected);
    }
};

// The top-level arrays hold objects; extensionsUsed and extensionsRequired list names, each once; asset.version.
Status topLevelShape(const Shape& shape, const nlohmann::json& root) {
    static const char* const kArrays[] = {"accessors", "animations", "buffers",  "bufferViews", "cameras",
                                          "images",    "materials",  "meshes",   "nodes",       "samplers",
                                          "scenes",    "skins",      "textures"};
    for (const char* key : kArrays) {
        auto it = root.find(key);
        if (it == root.end()) continue;
        if (!it->is_array()) return shape.fail(key, &*it, "an array");
        for (size_t i = 0; i < it->size(); ++i)
            if (!(*it)[i].is_object())
                return shape.fail(std::string(key) + "[" + std::to_string(i) + "]", &(*it)[i], "an object");
    }
    for (const char* key : {"extensionsUsed", "extensionsRequired"}) {  // names, each once
        auto it = root.find(key);
        if (it == root.end()) continue;
        if (!it->is_array()) return shape.fail(key, &*it, "an array of extension names");
        std::set<std::string> seen;
        for (size_t i = 0; i < it->size(); ++i) {
            const std::string at = std::string(key) + "[" + std::to_string(i) + "]";
            if (!(*it)[i].is_string()) return shape.fail(at, &(*it)[i], "an extension name");
            if (!seen.insert((*it)[i].get<std::string>()).second)
                return shape.fail(at, &(*it)[i], "each extension once (it is listed before)");
        }
    }
    Status st = shape.need(root, "glTF", "asset", 'o', true, false);
    if (st.ok) st = shape.need(root["asset"], "asset", "version", 's', true, false);
    return st;
}

Status accessorShape(const Shape& shape, const nlohmann::json& a, const std::string& at) {
    Status s = shape.need(a, at, "componentType", 'n', true, false);
    if (s.ok) s = shape.need(a, at, "count", 'n', true, false);
    if (s.ok) s = shape.need(a, at, "type", 's', true, false);
    static const std::set<std::string> kTypes = {"SCALAR", "VEC2", "VEC3", "VEC4", "MAT2", "MAT3", "MAT4"};
    if (s.ok && !kTypes.count(a["type"].get<std::string>()))
        s = shape.fail(at + ".type", &a["type"], "SCALAR, VEC2, VEC3, VEC4, MAT2, MAT3 or MAT4");
    static const std::set<int64_t> kComponents = {5120, 5121, 5122, 5123, 5125, 5126};
    if (s.ok && !(a["componentType"].is_number_integer() && kComponents.count(a["componentType"].get<int64_t>())))
        s = shape.fail(at + ".componentType", &a["componentType"], "5120, 5121, 5122, 5123, 5125 or 5126");
    if (s.ok) s = shape.need(a, at, "sparse", 'o', false, false);
    if (s.ok && a.contains("sparse")) {
        const nlohmann::json& sparse = a["sparse"];
        const std::string sat = at + ".sparse";
        s = shape.need(sparse, sat, "count", 'n', true, false);
        for (const char* part : {"indices", "values"}) {
            if (s.ok) s = shape.need(sparse, sat, part, 'o', true, false);
            if (s.ok) s = shape.need(sparse[part], sat + "." + part, "bufferView", 'n', true, false);
        }
        if (s.ok) s = shape.need(sparse["indices"], sat + ".indices", "componentType", 'n', true, false);
    }
    for (const char* bound : {"min", "max"}) {
        if (s.ok) s = shape.need(a, at, bound, 'a', false, true);
        if (!s.ok || !a.contains(bound)) continue;
        for (size_t c = 0; c < a[bound].size() && s.ok; ++c)
            if (!a[bound][c].is_number())
                s = shape.fail(at + "." + bound + "[" + std::to_string(c) + "]", &a[bound][c], "a number");
    }
    return s;
}

Status animationShape(const Shape& shape, const nlohmann::json& a, const std::string& at) {
    Status s = shape.need(a, at, "channels", 'a', true, true);
    if (s.ok) s = shape.need(a, at, "samplers", 'a', true, true);
    for (size_t c = 0; s.ok && c < a["channels"].size(); ++c) {
        const nlohmann::json& ch = a["channels"][c];
        const std::string cat = at + ".channels[" + std::to_string(c) + "]";
        if (!ch.is_object()) return shape.fail(cat, &ch, "an object");
        s = shape.need(ch, cat, "sampler", 'n', true, false);
        if (s.ok) s = shape.need(ch, cat, "target", 'o', true, false);
        if (s.ok) s = shape.need(ch["target"], cat + ".target", "path", 's', true, false);
    }
    for (size_t k = 0; s.ok && k < a["samplers"].size(); ++k) {
        const nlohmann::json& sampler = a["samplers"][k];
        const std::string sat = at + ".samplers[" + std::to_string(k) + "]";
        if (!sampler.is_object()) return shape.fail(sat, &sampler, "an object");
        s = shape.need(sampler, sat, "input", 'n', true, false);
        if (s.ok) s = shape.need(sampler, sat, "output", 'n', true, false);
    }
    return s;
}

Status bufferShape(const Shape& shape, const nlohmann::json& b, const std::string& at) {
    return shape.need(b, at, "byteLength", 'n', true, false);
}

Status bufferViewShape(const Shape& shape, const nlohmann::json& v, const std::string& at) {
    Status s = shape.need(v, at, "buffer", 'n', true, false);
    if (s.ok) s = shape.need(v, at, "byteLength", 'n', true, false);
    auto stride = v.find("byteStride");  // an integer, checked by checkJsonIntegers
    if (s.ok && stride != v.end() && stride->is_number_unsigned()) {
        const uint64_t x = stride->get<uint64_t>();
        if (x < 4 || x > 252 || x % 4 != 0) s = shape.fail(at + ".byteStride", &*stride, "a multiple of 4 in 4..252");
    }
    return s;
}

Status meshShape(const Shape& shape, const nlohmann::json& mesh, const std::string& at) {
    Status s = shape.need(mesh, at, "primitives", 'a', true, true);
    for (size_t p = 0; s.ok && p < mesh["primitives"].size(); ++p) {
        const nlohmann::json& prim = mesh["primitives"][p];
        const std::string pat = at + ".primitives[" + std::to_string(p) + "]";
        if (!prim.is_object()) return shape.fail(pat, &prim, "an object");
        s = shape.need(prim, pat, "attributes", 'o', true, true);
        if (s.ok && prim.contains("targets"))
            for (size_t t = 0; s.ok && t < prim["targets"].size(); ++t)
                if (prim["targets"][t].empty())
                    s = shape.fail(pat + ".targets[" + std::to_string(t) + "]", &prim["targets"][t],
                                   "a non-empty object");
    }
    return s;
}

Status imageShape(const Shape& shape, const nlohmann::json& image, const std::string& at) {
    Status s = shape.need(image, at, "uri", 's', false, false);
    if (s.ok && !image.contains("uri") && !image.contains("bufferView"))
        s = Status::error(shape.file + ": " + at + " has neither uri nor bufferView (glTF requires one)");
    return s;
}

Status materialShape(const Shape& shape, const nlohmann::json& material, const std::string& at) {
    auto factor = [&](const nlohmann::json& object, const std::string& where, const char* key, size_t n) {
        auto it = object.find(key);
        if (it == object.end()) return Status{};
        bool ok = it->is_array() && it->size() == n;
        for (size_t c = 0; ok && c < n; ++c) ok = (*it)[c].is_number();
        return ok ? Status{} : shape.fail(where + "." + key, &*it, "an array of " + std::to_string(n) + " numbers");
    };
    Status s = factor(material, at, "emissiveFactor", 3);
    if (s.ok) s = shape.need(material, at, "pbrMetallicRoughness", 'o', false, false);
    if (s.ok && material.contains("pbrMetallicRoughness"))
        s = factor(material["pbrMetallicRoughness"], at + ".pbrMetallicRoughness", "baseColorFactor", 4);
    return s;
}

Status skinShape(const Shape& shape, const nlohmann::json& skin, const std::string& at) {
    return shape.need(skin, at, "joints", 'a', true, true);
}

Status cameraShape(const Shape& shape, const nlohmann::json& camera, const std::string& at) {
    Status s = shape.need(camera, at, "type", 's', true, false);
    if (!s.ok) return s;
    const std::string type = camera["type"].get<std::string>();
    if (type != "perspective" && type != "orthographic")
        return shape.fail(at + ".type", &camera["type"], "\"perspective\" or \"orthographic\"");
    s = shape.need(camera, at, type.c_str(), 'o', true, false);
    if (!s.ok) return s;
    const nlohmann::json& c = camera[type];
    const std::string cat = at + "." + type;
    if (type == "perspective") {
        s = shape.number(c, cat, "yfov", true, 0, false, "a number above 0");
        if (s.ok) s = shape.number(c, cat, "znear", true, 0, false, "a number above 0");
        if (s.ok) s = shape.number(c, cat, "aspectRatio", false, 0, false, "a number above 0");
    } else {
        s = shape.number(c, cat, "znear", true, 0, true, "a number of at least 0");
        for (const char* mag : {"xmag", "ymag"}) {
            if (s.ok) s = shape.need(c, cat, mag, 'n', true, false);
            if (s.ok && c[mag].get<double>() == 0) s = shape.fail(cat + "." + mag, &c[mag], "a number other than 0");
        }
    }
    if (s.ok) s = shape.number(c, cat, "zfar", type == "orthographic", 0, false, "a number above 0");
    if (s.ok && c.contains("zfar") && c.contains("znear") && c["zfar"].get<double>() <= c["znear"].get<double>())
        s = shape.fail(cat + ".zfar", &c["zfar"], "a number above znear");
    return s;
}

}  // namespace

Status checkJsonShape(const std::string& file, const nlohmann::json& root) {
    const Shape shape{file};
    Status st = topLevelShape(shape, root);
    using Check = Status (*)(const Shape&, const nlohmann::json&, const std::string&);
    // Checked in this order: a file with several problems gets the message of the first one here.
    static const std::pair<const char*, Check> kChecks[] = {
        {"accessors", accessorShape}, {"animations", animationShape}, {"buffers", bufferShape},
        {"bufferViews", bufferViewShape}, {"meshes", meshShape}, {"images", imageShape},
        {"materials", materialShape}, {"skins", skinShape}, {"cameras", cameraShape}};
    for (const auto& [key, check] : kChecks) {
        auto it = root.find(key);
        if (!st.ok || it == root.end()) continue;
        for (size_t i = 0; i < it->size() && st.ok; ++i)
            st = check(shape, (*it)[i], std::string(key) + "[" + std::to_string(i) + "]");
    }
    return st;
}

Status checkJsonDepth(const std::string& file, const std::string& text) {
    int depth = 0;
    bool in_string = false;
    for (size_t i = 0; i < text.size(); ++i) {
        const char c = text[i];
        if (in_string) {
            if (c == '\\')
                ++i;
            else if (c == '"')
                in_string = false;
        } else if (c == '"') {
            in_string = true;
        } else if (c == '[' || c == '{') {
            if (++depth > kMaxJsonDepth)
                return Status::error(file + ": JSON nests deeper than " + std::to_string(kMaxJsonDepth) +
                                     " arrays and objects (at byte " + std::to_string(i) + ")");
        } else if (c == ']' || c == '}') {
            --depth;
        }
    }
    return {};
}

Status checkJsonIntegers(const std::string& file, const nlohmann::json& root) {
    return integersAt(file, root, nullptr, false);
}

ExtensionChannels extensionChannels(const nlohmann::json& root) {
    ExtensionChannels found;
    if (!root.contains("animations") || !root["animations"].is_array()) return found;
    for (const nlohmann::json& animation : root["animations"]) {
        found.emplace_back();
        if (!animation.is_object() || !animation.contains("channels") || !animation["channels"].is_array()) continue;
        const nlohmann::json& channels = animation["channels"];
        size_t kept = 0;  // channels before this one that the model will hold
        for (size_t c = 0; c < channels.size(); ++c) {
            const nlohmann::json& channel = channels[c];
            if (!channel.is_object() || !channel.contains("target") || !channel["target"].is_object()) continue;
            const nlohmann::json& target = channel["target"];
            if (target.contains("node")) {
                ++kept;
                continue;
            }
            if (!target.contains("extensions") || !target["extensions"].is_object() ||
                target["extensions"].empty() || !target.contains("path") || !target["path"].is_string() ||
                !channel.contains("sampler") || !channel["sampler"].is_number_integer())
                continue;
            tinygltf::AnimationChannel parsed;
            parsed.sampler = int(channel["sampler"].get<int64_t>());
            parsed.target_node = -1;
            parsed.target_path = target["path"].get<std::string>();
            for (auto it = target["extensions"].begin(); it != target["extensions"].end(); ++it)
                parsed.target_extensions[it.key()] = tinygltfValue(it.value());
            if (channel.contains("extras")) parsed.extras = tinygltfValue(channel["extras"]);
            if (channel.contains("extensions") && channel["extensions"].is_object())
                for (auto it = channel["extensions"].begin(); it != channel["extensions"].end(); ++it)
                    parsed.extensions[it.key()] = tinygltfValue(it.value());
            found.back().emplace_back(kept++, std::move(parsed));
        }
    }
    return found;
}

// Puts the channels of extensionChannels back where the file has them (tinygltf kept the others in file order).
void restoreExtensionChannels(ExtensionChannels& found, tinygltf::Model& model) {
    for (size_t a = 0; a < found.size() && a < model.animations.size(); ++a)
        for (auto& [index, channel] : found[a]) {
            std::vector<tinygltf::AnimationChannel>& channels = model.animations[a].channels;
            channels.insert(channels.begin() + std::ptrdiff_t(std::min(index, channels.size())), std::move(channel));
        }
}

Status checkRequiredExtensions(const std::string& file, const nlohmann::json& root) {
    auto required = root.find("extensionsRequired");
    if (required == root.end() || !required->is_array()) return {};
    for (const auto& ext : *required) {
        std::string why;
        if (!ext.is_string())
            return Status::error(file + ": extensionsRequired holds " + jsonValueText(ext) +
                                 ", expected extension names");
        const std::string name = ext.get<std::string>();
        if (isCompressionExtension(name) && !canDecodeExtension(name, why))
            return Status::error(file + ": requires " + clippedName(name) + ", which this build cannot decode (" +
                                 why + ")");
        if (!isCompressionExtension(name) && !knownExtension(name))
            return Status::error(file + ": requires " + clippedName(name) +
                                 " (extensionsRequired), an extension hyperskin does not support");
    }
    return {};
}

}  // namespace hyperskin
