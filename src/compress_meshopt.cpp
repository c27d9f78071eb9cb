// hyperskin: EXT_meshopt_compression streams (meshoptimizer); the only file that includes meshoptimizer.
// API and license in hyperskin.h; the declarations are in internal.h.
// Bitstreams: EXT_meshopt_compression, Appendix A (modes) and B (filters), as meshoptimizer 0.18 writes them.
#include "internal.h"

#ifdef HYPERSKIN_WITH_MESHOPT
#include <meshoptimizer.h>
#endif

#include <algorithm>
#include <cstring>

namespace hyperskin {

const char* meshoptModeName(MeshoptMode mode) {
    switch (mode) {
        case MeshoptMode::attributes: return "ATTRIBUTES";
        case MeshoptMode::triangles: return "TRIANGLES";
        case MeshoptMode::indices: return "INDICES";
    }
    return "ATTRIBUTES";
}

const char* meshoptFilterName(MeshoptFilter filter) {
    switch (filter) {
        case MeshoptFilter::none: return "NONE";
        case MeshoptFilter::octahedral: return "OCTAHEDRAL";
        case MeshoptFilter::quaternion: return "QUATERNION";
        case MeshoptFilter::exponential: return "EXPONENTIAL";
    }
    return "NONE";
}

bool meshoptLayoutAllowed(size_t count, size_t stride, MeshoptMode mode, MeshoptFilter filter) {
    if (count == 0) return false;
    switch (mode) {
        case MeshoptMode::attributes:
            if (stride == 0 || stride % 4 != 0 || stride > 256) return false;
            if (filter == MeshoptFilter::octahedral) return stride == 4 || stride == 8;
            if (filter == MeshoptFilter::quaternion) return stride == 8;
            return true;
        case MeshoptMode::triangles:
            return (stride == 2 || stride == 4) && count % 3 == 0 && filter == MeshoptFilter::none;
        case MeshoptMode::indices:
            return (stride == 2 || stride == 4) && filter == MeshoptFilter::none;
    }
    return false;
}

#ifdef HYPERSKIN_WITH_MESHOPT

bool meshoptAvailable() { return true; }

namespace {

std::vector<unsigned int> widenIndices(const unsigned char* data, size_t count, size_t stride) {
    std::vector<unsigned int> indices(count);
    for (size_t e = 0; e < count; ++e) {
        if (stride == 2) {
            uint16_t v;
            std::memcpy(&v, data + 2 * e, 2);
            indices[e] = v;
        } else {
            uint32_t v;
            std::memcpy(&v, data + 4 * e, 4);
            indices[e] = v;
        }
    }
    return indices;
}

}  // namespace

bool meshoptEncode(const unsigned char* data, size_t count, size_t stride, MeshoptMode mode,
                   std::vector<unsigned char>& out) {
    out.clear();
    if (!meshoptLayoutAllowed(count, stride, mode, MeshoptFilter::none)) return false;
    size_t size = 0;
    if (mode == MeshoptMode::attributes) {
        // Version 0 is the only vertex bitstream the extension defines (header 0xa0).
        meshopt_encodeVertexVersion(0);
        out.resize(meshopt_encodeVertexBufferBound(count, stride));
        size = meshopt_encodeVertexBuffer(out.data(), out.size(), data, count, stride);
    } else {
        const std::vector<unsigned int> indices = widenIndices(data, count, stride);
        const size_t vertex_count = size_t(*std::max_element(indices.begin(), indices.end())) + 1;
        // Index bitstream version 1 (header 0xe1 / 0xd1), the one the extension specifies.
        meshopt_encodeIndexVersion(1);
        if (mode == MeshoptMode::triangles) {
            out.resize(meshopt_encodeIndexBufferBound(count, vertex_count));
            size = meshopt_encodeIndexBuffer(out.data(), out.size(), indices.data(), count);
        } else {
            out.resize(meshopt_encodeIndexSequenceBound(count, vertex_count));
            size = meshopt_encodeIndexSequence(out.data(), out.size(), indices.data(), count);
        }
    }
    out.resize(size);
    return size > 0;
}

std::vector<unsigned char> meshoptQuaternionFilter(const std::vector<float>& xyzw, int bits) {
    const size_t count = xyzw.size() / 4;
    std::vector<unsigned char> out(count * 8);
    if (count > 0) meshopt_encodeFilterQuat(out.data(), count, 8, std::clamp(bits, 4, 16), xyzw.data());
    return out;
}

std::vector<unsigned char> meshoptExponentialFilter(const std::vector<float>& values, size_t components, int bits) {
    const size_t count = components > 0 ? values.size() / components : 0;
    std::vector<unsigned char> out(count * components * 4);
    if (count > 0) meshopt_encodeFilterExp(out.data(), count, components * 4, std::clamp(bits, 1, 24), values.data());
    return out;
}

bool meshoptDecode(const unsigned char* data, size_t size, size_t count, size_t stride, MeshoptMode mode,
                   MeshoptFilter filter, std::vector<unsigned char>& out) {
    out.assign(count * stride, 0);
    if (!meshoptLayoutAllowed(count, stride, mode, filter)) return false;
    int rc = -1;
    switch (mode) {
        case MeshoptMode::attributes: rc = meshopt_decodeVertexBuffer(out.data(), count, stride, data, size); break;
        case MeshoptMode::triangles: rc = meshopt_decodeIndexBuffer(out.data(), count, stride, data, size); break;
        case MeshoptMode::indices: rc = meshopt_decodeIndexSequence(out.data(), count, stride, data, size); break;
    }
    if (rc != 0) return false;
    switch (filter) {
        case MeshoptFilter::none: break;
        case MeshoptFilter::octahedral: meshopt_decodeFilterOct(out.data(), count, stride); break;
        case MeshoptFilter::quaternion: meshopt_decodeFilterQuat(out.data(), count, stride); break;
        case MeshoptFilter::exponential: meshopt_decodeFilterExp(out.data(), count, stride); break;
    }
    return true;
}

void meshoptOptimizeTriangles(std::vector<uint32_t>& indices, size_t vertex_count) {
    if (indices.empty() || indices.size() % 3 != 0) return;
    std::vector<unsigned int> in(indices.begin(), indices.end()), out(indices.size());
    meshopt_optimizeVertexCache(out.data(), in.data(), in.size(), vertex_count);
    indices.assign(out.begin(), out.end());
}

#else  // !HYPERSKIN_WITH_MESHOPT

bool meshoptAvailable() { return false; }
bool meshoptEncode(const unsigned char*, size_t, size_t, MeshoptMode, std::vector<unsigned char>& out) {
    out.clear();
    return false;
}
std::vector<unsigned char> meshoptQuaternionFilter(const std::vector<float>&, int) { return {}; }
std::vector<unsigned char> meshoptExponentialFilter(const std::vector<float>&, size_t, int) { return {}; }
bool meshoptDecode(const unsigned char*, size_t, size_t, size_t, MeshoptMode, MeshoptFilter,
                   std::vector<unsigned char>& out) {
    out.clear();
    return false;
}
void meshoptOptimizeTriangles(std::vector<uint32_t>&, size_t) {}

#endif

}  // namespace hyperskin
