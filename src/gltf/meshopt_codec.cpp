// hyperskin: EXT_meshopt_compression streams (meshoptimizer); the only file that includes meshoptimizer.
// API and license in hyperskin.h; the declarations are in internal.h.
// Bitstreams: EXT_meshopt_compression, Appendix A (modes) and B (filters), as meshoptimizer 0.18 writes them.
#include "gltf/codecs.h"

#ifdef HYPERSKIN_WITH_MESHOPT
#include <meshoptimizer.h>
#endif

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>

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

// A stored key f against the unit quaternion q it stands for, per unit distance r from the bone's pivot:
// its rotation error |R(f / l) - R(q)| <= 2 |f / l - q| plus `weight` times the engines' disagreement. For
// a key of length l != 1 three.js composes f as stored, which acts as l^2 R + (1 - l^2) I, while Blender,
// the Khronos sample viewer and importGltf normalise it first: a vertex lands |1 - l^2| |R - I| r apart,
// and |R - I| = 2 |sin(angle / 2)| = 2 |vector part|.
static double quaternionKeyCost(const double f[4], const double q[4], double weight) {
    double length2 = 0, dot = 0;
    for (int k = 0; k < 4; ++k) length2 += f[k] * f[k], dot += f[k] * q[k];
    if (!(length2 > 0)) return std::numeric_limits<double>::infinity();
    const double l = std::sqrt(length2), sign = dot < 0 ? -1.0 : 1.0;
    double rotation_error = 0, vector_part = 0;
    for (int k = 0; k < 4; ++k) rotation_error += (f[k] / l - sign * q[k]) * (f[k] / l - sign * q[k]);
    for (int k = 0; k < 3; ++k) vector_part += f[k] * f[k] / length2;
    return 2 * std::sqrt(rotation_error) + weight * std::abs(1 - length2) * 2 * std::sqrt(vector_part);
}

// Key i of `xyzw` scaled to unit length in double (identity if it is zero).
static void unitKey(const std::vector<float>& xyzw, size_t i, double q[4]) {
    double norm = 0;
    for (int k = 0; k < 4; ++k) norm += double(xyzw[i * 4 + k]) * xyzw[i * 4 + k];
    norm = std::sqrt(norm);
    for (int k = 0; k < 4; ++k) q[k] = norm > 0 ? xyzw[i * 4 + k] / norm : k == 3;
}

std::vector<float> unitQuaternionsOnGrid(const std::vector<float>& xyzw, double step) {
    constexpr int kSearch = 3;
    constexpr int kSide = 2 * kSearch + 1, kCandidates = kSide * kSide * kSide;
    constexpr double kDisagreementWeight = 100;
    const size_t count = xyzw.size() / 4;
    std::vector<float> out(count * 4);
    parallelChunks(int(count), 256, [&](int, int begin, int end) {
        for (int i = begin; i < end; ++i) {
            double q[4];
            unitKey(xyzw, size_t(i), q);
            // The largest component follows from the other three: of the two grid values around
            // sqrt(1 - x^2 - y^2 - z^2) one makes the length a little short of 1, the other a little over.
            int largest = 0;
            for (int k = 1; k < 4; ++k)
                if (std::abs(q[k]) > std::abs(q[largest])) largest = k;
            int others[3], n = 0;
            for (int k = 0; k < 4; ++k)
                if (k != largest) others[n++] = k;
            double best_cost = std::numeric_limits<double>::infinity(), best[4] = {0, 0, 0, 1};
            for (int c = 0; c < kCandidates; ++c) {
                const int offsets[3] = {c % kSide - kSearch, (c / kSide) % kSide - kSearch, c / (kSide * kSide) - kSearch};
                double f[4], rest = 1;
                for (int k = 0; k < 3; ++k) {
                    f[others[k]] = (std::round(q[others[k]] / step) + offsets[k]) * step;  // exact: integer * 2^e
                    rest -= f[others[k]] * f[others[k]];
                }
                if (rest < 0) continue;
                const double below = std::floor(std::sqrt(rest) / step) * step;
                for (double value : {below, below + step}) {
                    f[largest] = q[largest] < 0 ? -value : value;
                    const double cost = quaternionKeyCost(f, q, kDisagreementWeight);
                    if (cost < best_cost) best_cost = cost, std::copy_n(f, 4, best);
                }
            }
            for (int k = 0; k < 4; ++k) out[size_t(i) * 4 + k] = float(best[k]);
        }
    });
    return out;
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

// Whether the QUATERNION filter's decode of one encoded quaternion (meshoptimizer's arithmetic) leaves
// every value it rounds to an integer at least `margin` from a rounding boundary.
static bool roundsSafely(const short* encoded, double margin) {
    const float scale = 1.f / std::sqrt(2.f);
    const float ss = scale / float(encoded[3] | 3);
    const float x = float(encoded[0]) * ss, y = float(encoded[1]) * ss, z = float(encoded[2]) * ss;
    const float ww = 1.f - x * x - y * y - z * z;
    const float values[4] = {x, y, z, std::sqrt(ww >= 0.f ? ww : 0.f)};
    for (float v : values) {
        const double scaled = std::abs(double(v) * 32767.0);
        if (std::abs(scaled - std::floor(scaled) - 0.5) < margin) return false;
    }
    return true;
}

// The QUATERNION filter decodes to normalized SHORT x y z w whose length is 1 only to about 3e-5 (tentacle
// sample, meshopt's own encoding: engines 8.3e-6 D apart). So each key takes, among the encodings within
// kSearch steps of meshopt's own in each stored component, the one of least quaternionKeyCost.
// Decoders round x y z w * 32767 with different float operation orders (three.js's WebAssembly decoder
// and this meshoptimizer differ by one unit on about 1 in 2500 components), so only encodings whose
// values lie at least kRoundingMargin from a rounding boundary are taken: every decoder then agrees.
std::vector<unsigned char> meshoptQuaternionFilter(const std::vector<float>& xyzw, int bits) {
    constexpr int kSearch = 2;
    constexpr int kSide = 2 * kSearch + 1, kCandidates = kSide * kSide * kSide;
    constexpr double kDisagreementWeight = 30;
    constexpr double kRoundingMargin = 0.02;  // units of 1/32767; float reorderings move them ~1e-3
    bits = std::clamp(bits, 4, 16);
    const int limit = (1 << (bits - 1)) - 1;
    const size_t count = xyzw.size() / 4;
    std::vector<unsigned char> out(count * 8);
    if (count == 0) return out;
    std::vector<short> encoded(count * 4);
    meshopt_encodeFilterQuat(encoded.data(), count, 8, bits, xyzw.data());
    parallelChunks(int(count), 256, [&](int, int begin, int end) {
        std::vector<short> candidates(size_t(kCandidates) * 4), decoded;
        for (int i = begin; i < end; ++i) {
            short* base = &encoded[size_t(i) * 4];
            for (int c = 0; c < kCandidates; ++c) {
                const int offsets[3] = {c % kSide - kSearch, (c / kSide) % kSide - kSearch, c / (kSide * kSide) - kSearch};
                for (int k = 0; k < 3; ++k)
                    candidates[size_t(c) * 4 + k] = short(std::clamp(base[k] + offsets[k], -limit, limit));
                candidates[size_t(c) * 4 + 3] = base[3];
            }
            decoded = candidates;
            meshopt_decodeFilterQuat(decoded.data(), kCandidates, 8);
            double q[4];
            unitKey(xyzw, size_t(i), q);
            double best_cost = std::numeric_limits<double>::infinity();
            int best = kCandidates / 2;  // meshopt's own encoding, if every candidate were fragile
            for (int c = 0; c < kCandidates; ++c) {
                if (!roundsSafely(&candidates[size_t(c) * 4], kRoundingMargin)) continue;
                double f[4];
                for (int k = 0; k < 4; ++k) f[k] = double(float(decoded[size_t(c) * 4 + k]) / 32767.f);  // as a loader reads it
                const double cost = quaternionKeyCost(f, q, kDisagreementWeight);
                if (cost < best_cost) best_cost = cost, best = c;
            }
            std::copy_n(&candidates[size_t(best) * 4], 4, base);
        }
    });
    std::memcpy(out.data(), encoded.data(), out.size());
    return out;
}

std::vector<unsigned char> meshoptExponentialFilter(const std::vector<float>& values, size_t components, int bits) {
    const size_t count = components > 0 ? values.size() / components : 0;
    std::vector<unsigned char> out(count * components * 4);
    // At most 23 bits: meshoptimizer 0.18 (Debian 12) encodes a value that rounds up to the next power of two at 24
    // bits as a mantissa of 2^23, which the 24-bit field reads as -2^23 (the sign flips: pdance at 128 bones had
    // joint scales of -1 where 1 was written).
    if (count > 0) meshopt_encodeFilterExp(out.data(), count, components * 4, std::clamp(bits, 1, 23), values.data());
    return out;
}

std::vector<unsigned char> meshoptFixedPointFilter(const std::vector<float>& values, double step) {
    float largest = 0;
    for (float v : values) largest = std::max(largest, std::abs(v));
    // 2^e: the largest power of two up to `step`, coarsened until the largest value's mantissa fits 24 bits
    // (what the filter stores); it must stay a normal float, as the decoder builds it from exponent bits.
    constexpr long kLimit = (1L << 23) - 1;
    auto fits = [&](int e) { return std::ldexp(double(largest), -e) < double(kLimit) + 0.5; };  // rounds to <= kLimit
    int exponent = step > 0 && std::isfinite(step) ? std::clamp(int(std::floor(std::log2(step))), -126, 127) : -126;
    while (exponent < 127 && !fits(exponent)) ++exponent;
    std::vector<unsigned char> out(values.size() * 4);
    for (size_t k = 0; k < values.size(); ++k) {
        const int32_t mantissa = int32_t(std::lround(std::ldexp(double(values[k]), -exponent)));
        const uint32_t word = (uint32_t(exponent) << 24) | (uint32_t(mantissa) & 0xffffffu);
        std::memcpy(&out[k * 4], &word, 4);
    }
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

void meshoptOptimizeTriangles(std::vector<uint32_t>& indices, size_t vertex_count, bool strip) {
    if (indices.empty() || indices.size() % 3 != 0) return;
    std::vector<unsigned int> in(indices.begin(), indices.end()), out(indices.size());
    if (strip)
        meshopt_optimizeVertexCacheStrip(out.data(), in.data(), in.size(), vertex_count);
    else
        meshopt_optimizeVertexCache(out.data(), in.data(), in.size(), vertex_count);
    indices.assign(out.begin(), out.end());
}

std::vector<uint32_t> meshoptVertexFetchOrder(const std::vector<uint32_t>& indices, size_t vertex_count) {
    std::vector<unsigned int> remap(vertex_count, ~0u);
    if (!indices.empty()) {
        const std::vector<unsigned int> in(indices.begin(), indices.end());
        meshopt_optimizeVertexFetchRemap(remap.data(), in.data(), in.size(), vertex_count);
    }
    // meshopt leaves vertices no triangle uses out (~0u); they keep their relative order at the end.
    std::vector<uint32_t> order(vertex_count);
    size_t used = 0;
    for (unsigned int r : remap) used += r != ~0u;
    size_t next_unused = used;
    for (size_t i = 0; i < vertex_count; ++i) order[remap[i] != ~0u ? remap[i] : next_unused++] = uint32_t(i);
    return order;
}

#else  // !HYPERSKIN_WITH_MESHOPT

bool meshoptAvailable() { return false; }
bool meshoptEncode(const unsigned char*, size_t, size_t, MeshoptMode, std::vector<unsigned char>& out) {
    out.clear();
    return false;
}
std::vector<unsigned char> meshoptQuaternionFilter(const std::vector<float>&, int) { return {}; }
std::vector<unsigned char> meshoptExponentialFilter(const std::vector<float>&, size_t, int) { return {}; }
std::vector<unsigned char> meshoptFixedPointFilter(const std::vector<float>&, double) { return {}; }
bool meshoptDecode(const unsigned char*, size_t, size_t, size_t, MeshoptMode, MeshoptFilter,
                   std::vector<unsigned char>& out) {
    out.clear();
    return false;
}
void meshoptOptimizeTriangles(std::vector<uint32_t>&, size_t, bool) {}
std::vector<uint32_t> meshoptVertexFetchOrder(const std::vector<uint32_t>&, size_t vertex_count) {
    std::vector<uint32_t> order(vertex_count);
    for (size_t i = 0; i < vertex_count; ++i) order[i] = uint32_t(i);
    return order;
}

#endif

}  // namespace hyperskin
