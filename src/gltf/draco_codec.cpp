// hyperskin: KHR_draco_mesh_compression blocks (Draco); the only file that includes Draco. API and license in
// hyperskin.h; the declarations are in internal.h.
// Encoding is sequential (MESH_SEQUENTIAL_ENCODING) with identity point mapping: point i of the decoded mesh is
// vertex i of the input and faces keep their order, because the report matches vertex i to vertex i. Edgebreaker
// would reorder the points.
#include "gltf/codecs.h"

#ifdef HYPERSKIN_WITH_DRACO
#include <draco/compression/decode.h>
#include <draco/compression/expert_encode.h>
#include <draco/mesh/mesh.h>
#endif

#include <cstring>
#include <memory>

namespace hyperskin {

#ifdef HYPERSKIN_WITH_DRACO

bool dracoAvailable() { return true; }

namespace {

draco::DataType dracoType(int component_type) {
    switch (component_type) {
        case TINYGLTF_COMPONENT_TYPE_BYTE: return draco::DT_INT8;
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return draco::DT_UINT8;
        case TINYGLTF_COMPONENT_TYPE_SHORT: return draco::DT_INT16;
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: return draco::DT_UINT16;
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: return draco::DT_UINT32;
        case TINYGLTF_COMPONENT_TYPE_FLOAT: return draco::DT_FLOAT32;
        default: return draco::DT_INVALID;
    }
}

// Draco knows positions, normals, colours and texture coordinates; everything else (JOINTS_n, WEIGHTS_n,
// TANGENT, application attributes) is GENERIC, which every decoder reads back by its unique id.
draco::GeometryAttribute::Type dracoSemantic(const std::string& name) {
    if (name == "POSITION") return draco::GeometryAttribute::POSITION;
    if (name == "NORMAL") return draco::GeometryAttribute::NORMAL;
    if (name.rfind("TEXCOORD_", 0) == 0) return draco::GeometryAttribute::TEX_COORD;
    if (name.rfind("COLOR_", 0) == 0) return draco::GeometryAttribute::COLOR;
    return draco::GeometryAttribute::GENERIC;
}

template <typename T>
bool convertInto(const draco::PointAttribute& attribute, size_t vertex_count, int components, unsigned char* out) {
    T value[4] = {};
    for (size_t i = 0; i < vertex_count; ++i) {
        const draco::AttributeValueIndex index = attribute.mapped_index(draco::PointIndex(uint32_t(i)));
        if (!attribute.ConvertValue<T>(index, int8_t(components), value)) return false;
        std::memcpy(out + i * sizeof(T) * size_t(components), value, sizeof(T) * size_t(components));
    }
    return true;
}

}  // namespace

Status dracoEncode(std::vector<DracoAttribute>& attributes, const std::vector<uint32_t>& indices, size_t vertex_count,
                   bool compress_connectivity, std::vector<unsigned char>& out) {
    out.clear();
    if (indices.size() % 3 != 0)
        return Status::error("Draco: " + std::to_string(indices.size()) + " indices do not form a triangle list");
    draco::Mesh mesh;
    mesh.set_num_points(uint32_t(vertex_count));
    for (size_t f = 0; f + 2 < indices.size(); f += 3) {
        for (int c = 0; c < 3; ++c)
            if (indices[f + size_t(c)] >= vertex_count)
                return Status::error("Draco: index " + std::to_string(indices[f + size_t(c)]) + " is not below the " +
                                     std::to_string(vertex_count) + " vertices");
        mesh.AddFace(
            {draco::PointIndex(indices[f]), draco::PointIndex(indices[f + 1]), draco::PointIndex(indices[f + 2])});
    }
    std::vector<int> ids;
    for (DracoAttribute& a : attributes) {
        const draco::DataType type = dracoType(a.component_type);
        const size_t size = size_t(tinygltf::GetComponentSizeInBytes(uint32_t(a.component_type))) * size_t(a.components);
        if (type == draco::DT_INVALID || a.components < 1 || a.components > 4 || a.data.size() != size * vertex_count)
            return Status::error("Draco: attribute " + a.name + " has " + std::to_string(a.data.size()) +
                                 " bytes, expected " + std::to_string(size * vertex_count));
        auto attribute = std::make_unique<draco::PointAttribute>();
        attribute->Init(dracoSemantic(a.name), int8_t(a.components), type, a.normalized, vertex_count);
        for (size_t i = 0; i < vertex_count; ++i)
            attribute->SetAttributeValue(draco::AttributeValueIndex(uint32_t(i)), a.data.data() + i * size);
        const int id = mesh.AddAttribute(std::move(attribute));
        if (id < 0) return Status::error("Draco: attribute " + a.name + " was not accepted");
        a.unique_id = int(mesh.attribute(id)->unique_id());
        ids.push_back(id);
    }
    draco::ExpertEncoder encoder(mesh);
    encoder.SetEncodingMethod(draco::MESH_SEQUENTIAL_ENCODING);
    encoder.SetSpeedOptions(0, 5);  // smallest output; decoding speed as Draco's default
    // Delta and entropy coded point ids (sequential encoding stores them raw by default).
    if (compress_connectivity) encoder.options().SetGlobalBool("compress_connectivity", true);
    for (size_t a = 0; a < attributes.size(); ++a)
        if (attributes[a].component_type == TINYGLTF_COMPONENT_TYPE_FLOAT && attributes[a].quantization_bits > 0)
            encoder.SetAttributeQuantization(ids[a], attributes[a].quantization_bits);
    draco::EncoderBuffer buffer;
    const draco::Status status = encoder.EncodeToBuffer(&buffer);
    if (!status.ok()) return Status::error("Draco: " + status.error_msg_string());
    out.assign(buffer.data(), buffer.data() + buffer.size());
    return Status{};
}

Status dracoDecode(const unsigned char* data, size_t size, std::vector<DracoAttribute>& attributes,
                   std::vector<uint32_t>& indices, size_t& vertex_count) {
    draco::DecoderBuffer buffer;
    buffer.Init(reinterpret_cast<const char*>(data), size);
    draco::Decoder decoder;
    auto decoded = decoder.DecodeMeshFromBuffer(&buffer);
    if (!decoded.ok()) return Status::error("Draco: " + decoded.status().error_msg_string());
    const std::unique_ptr<draco::Mesh> mesh = std::move(decoded).value();
    vertex_count = mesh->num_points();
    indices.resize(size_t(mesh->num_faces()) * 3);
    for (draco::FaceIndex f(0); f < mesh->num_faces(); ++f)
        for (int c = 0; c < 3; ++c) indices[3 * size_t(f.value()) + size_t(c)] = mesh->face(f)[c].value();
    for (DracoAttribute& a : attributes) {
        const draco::PointAttribute* attribute =
            a.unique_id >= 0 ? mesh->GetAttributeByUniqueId(uint32_t(a.unique_id)) : nullptr;
        if (!attribute)
            return Status::error("Draco: no attribute with id " + std::to_string(a.unique_id) + " (" + a.name + ")");
        if (a.components < 1 || a.components > 4 || attribute->num_components() < a.components)
            return Status::error("Draco: attribute " + a.name + " has " + std::to_string(attribute->num_components()) +
                                 " components, expected " + std::to_string(a.components));
        const size_t component = size_t(tinygltf::GetComponentSizeInBytes(uint32_t(a.component_type)));
        a.data.assign(vertex_count * component * size_t(a.components), 0);
        unsigned char* out = a.data.data();
        bool ok = false;
        switch (a.component_type) {
            case TINYGLTF_COMPONENT_TYPE_BYTE: ok = convertInto<int8_t>(*attribute, vertex_count, a.components, out); break;
            case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
                ok = convertInto<uint8_t>(*attribute, vertex_count, a.components, out);
                break;
            case TINYGLTF_COMPONENT_TYPE_SHORT: ok = convertInto<int16_t>(*attribute, vertex_count, a.components, out); break;
            case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT:
                ok = convertInto<uint16_t>(*attribute, vertex_count, a.components, out);
                break;
            case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT:
                ok = convertInto<uint32_t>(*attribute, vertex_count, a.components, out);
                break;
            case TINYGLTF_COMPONENT_TYPE_FLOAT: ok = convertInto<float>(*attribute, vertex_count, a.components, out); break;
            default: break;
        }
        if (!ok) return Status::error("Draco: attribute " + a.name + " could not be converted to component type " +
                                      std::to_string(a.component_type));
    }
    return Status{};
}

#else  // !HYPERSKIN_WITH_DRACO

bool dracoAvailable() { return false; }
Status dracoEncode(std::vector<DracoAttribute>&, const std::vector<uint32_t>&, size_t, bool, std::vector<unsigned char>& out) {
    out.clear();
    return Status::error("built without Draco (HYPERSKIN_WITH_DRACO=OFF)");
}
Status dracoDecode(const unsigned char*, size_t, std::vector<DracoAttribute>&, std::vector<uint32_t>&, size_t&) {
    return Status::error("built without Draco (HYPERSKIN_WITH_DRACO=OFF)");
}

#endif

}  // namespace hyperskin
