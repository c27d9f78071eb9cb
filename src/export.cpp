// hyperskin: skin, joints, inverse bind matrices, animation -> glTF/GLB (tinygltf). API and license in hyperskin.h.
#include "internal.h"

#include <nlohmann/json.hpp>

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <Eigen/SVD>

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <random>
#include <set>
#include <sstream>
#include <tuple>
#include <type_traits>

namespace hyperskin {
namespace {

namespace fs = std::filesystem;
using Eigen::Matrix3d;
using Eigen::Matrix4d;
using Eigen::Quaterniond;
using Eigen::Vector3d;

constexpr int kArrayBuffer = TINYGLTF_TARGET_ARRAY_BUFFER;
constexpr int kElementArrayBuffer = TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER;
constexpr int kFloat = TINYGLTF_COMPONENT_TYPE_FLOAT;
constexpr int kUByte = TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE;
constexpr int kUShort = TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT;
constexpr int kUInt = TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT;
constexpr int kByte = TINYGLTF_COMPONENT_TYPE_BYTE;
constexpr int kShort = TINYGLTF_COMPONENT_TYPE_SHORT;

// Singular values closer than this (relative to the largest) are treated as equal, so that the free
// rotation inside their subspace follows the previous frame instead of the SVD's arbitrary choice.
// Far below float precision of the stored keys' effect on positions (1e-6 of the bone's extent).
constexpr double kEqualSingularValues = 1e-6;

// Scale / joint-rotation channels whose keys all lie this close to the default (1 / identity) are
// left out: the node default gives the same pose.
constexpr double kDefaultTolerance = 1e-7;

// Rigid bones (ExportSettings::rigid): a transform whose 3x3 part differs from its nearest rotation by
// more than this (max entry) is written as that rotation, with a warning.
constexpr double kRigidTolerance = 1e-4;

// EXT_meshopt_compression filters of the joint channels: rotations in fixed point through the EXPONENTIAL
// layout, on the grid of 2^-22 at unit length to about 1e-7 (unitQuaternionsOnGrid: engines that compose a
// key as stored and engines that normalise it agree to float precision), or with ExportSettings::
// short_rotations QUATERNION keys of 16-bit components (the filter's maximum: about 2e-5 rad, half the
// bytes); EXPONENTIAL scales with a 16-bit mantissa shared by x y z (relative error 2^-16 of the largest; with
// ExportSettings::precise_scales 16 bits more the bits between the largest and the smallest component, 2^-16 of
// each, at most 23 bits (meshoptimizer's encoder overflows at 24), so 2^-22 of the largest beyond that: an affine
// bone that nearly collapses has one far below the others, whose error 2^-16 of the largest was 0.0016 % of D on
// horse-collapse with E 0.015 %); translations in fixed point through the EXPONENTIAL layout with a step of at
// most 2^-22 of the smallest solved rest diagonal D (error <= 1.2e-7 D, float32's own rounding of a coordinate near
// D; a 24-bit mantissa where the translations are too large for that step). Key times and everything else are
// stored exactly.
constexpr double kRotationStep = 1.0 / (1 << 22);
constexpr int kQuaternionBits = 16;
constexpr int kScaleMantissaBits = 16;
constexpr double kTranslationStep = 1.0 / (1 << 22);  // times D

// The shared mantissa bits for the scale keys xyz (x y z per key): kScaleMantissaBits more the bits between the
// largest and the smallest component of a key, at most 23 (meshoptExponentialFilter's most).
int scaleMantissaBits(const std::vector<float>& xyz) {
    double spread = 1;
    for (size_t n = 0; n + 2 < xyz.size(); n += 3) {
        const float* s = &xyz[n];
        const double largest = std::max({std::abs(s[0]), std::abs(s[1]), std::abs(s[2])});
        const double smallest = std::min({std::abs(s[0]), std::abs(s[1]), std::abs(s[2])});
        if (largest > 0) spread = smallest > 0 ? std::max(spread, largest / smallest) : 1e30;
    }
    return int(std::min(23.0, kScaleMantissaBits + std::ceil(std::log2(spread))));
}

// KHR_draco_mesh_compression quantization of float attributes (integer attributes, JOINTS/WEIGHTS
// among them, are stored exactly): positions ExportSettings::position_bits over the largest bounding-box
// side, normals 12, texture coordinates 14, colours 10; other float attributes exactly.
constexpr int kDracoNormalBits = 12;
constexpr int kDracoTexcoordBits = 14;
constexpr int kDracoColorBits = 10;

// KHR_mesh_quantization (ExportSettings::quantize_mesh): positions on a grid of 2^position_bits - 1 steps
// over the largest bounding-box side, stored as unsigned shorts (bytes for 8 bits; one scale for x y z, so normals stay
// unaffected by the dequantization folded into the inverse bind matrices).

// The grid of quantized positions: 2^bits - 1 steps over the largest side of the box lo .. hi.
struct PositionGrid {
    Vector3d lo;
    double steps, step;
    PositionGrid(const Vector3d& lo_, const Vector3d& hi, int bits)
        : lo(lo_), steps(double((1 << bits) - 1)), step((hi - lo_).maxCoeff() > 0 ? (hi - lo_).maxCoeff() / steps : 1.0) {}
    uint16_t index(double value, int axis) const {
        const double index = std::round((value - lo(axis)) / step);
        return index > 0 ? uint16_t(std::min(index, steps)) : 0;  // NaN -> 0: a float-to-integer cast of NaN is undefined
    }
    double value(uint16_t index, int axis) const { return lo(axis) + step * double(index); }
};

// One compressed buffer view: the EXT_meshopt_compression object of the view with the same index.
struct CompressedView {
    size_t byte_offset = 0, byte_length = 0;  // compressed bytes in buffer 0
    size_t byte_stride = 0, count = 0;
    MeshoptMode mode = MeshoptMode::attributes;
    MeshoptFilter filter = MeshoptFilter::none;
};

// ---------------------------------------------------------------------------------------------
// Buffer data
// ---------------------------------------------------------------------------------------------

// Appends bytes as a new buffer view of buffer `buffer` (4-byte aligned start).
int appendView(tinygltf::Model& model, int buffer, const unsigned char* bytes, size_t size, int target,
               size_t stride = 0) {
    std::vector<unsigned char>& data = model.buffers[size_t(buffer)].data;
    while (data.size() % 4) data.push_back(0);
    tinygltf::BufferView view;
    view.buffer = buffer;
    view.byteOffset = data.size();
    view.byteLength = size;
    view.byteStride = stride;
    view.target = target;
    data.insert(data.end(), bytes, bytes + size);
    model.bufferViews.push_back(view);
    return int(model.bufferViews.size()) - 1;
}

// The accessor's per-component min and max over `values` (count * components values).
template <typename T>
void setMinMax(tinygltf::Accessor& accessor, const std::vector<T>& values, int components) {
    accessor.minValues.assign(size_t(components), std::numeric_limits<double>::infinity());
    accessor.maxValues.assign(size_t(components), -std::numeric_limits<double>::infinity());
    for (size_t e = 0; e < values.size(); ++e) {
        const size_t c = e % size_t(components);
        accessor.minValues[c] = std::min(accessor.minValues[c], double(values[e]));
        accessor.maxValues[c] = std::max(accessor.maxValues[c], double(values[e]));
    }
}

// Appends an accessor with its own tightly packed view. `values` holds count * components values.
template <typename T>
int appendAccessor(tinygltf::Model& model, int buffer, const std::vector<T>& values, int component_type,
                   int type, bool normalized, int target, bool min_max) {
    const int components = tinygltf::GetNumComponentsInType(uint32_t(type));
    tinygltf::Accessor accessor;
    accessor.bufferView = appendView(model, buffer, reinterpret_cast<const unsigned char*>(values.data()),
                                     values.size() * sizeof(T), target);
    accessor.byteOffset = 0;
    accessor.componentType = component_type;
    accessor.type = type;
    accessor.normalized = normalized;
    accessor.count = values.size() / size_t(components);
    if (min_max && !values.empty()) setMinMax(accessor, values, components);
    model.accessors.push_back(accessor);
    return int(model.accessors.size()) - 1;
}

// Whole numbers (floats within rounding of them) as a non-normalized integer VEC3 vertex accessor of type T.
template <typename T>
int appendWholeVec3(tinygltf::Model& model, int buffer, const std::vector<float>& values, int component_type) {
    std::vector<T> units(values.size());
    for (size_t e = 0; e < values.size(); ++e) units[e] = T(std::lround(values[e]));
    return appendAccessor(model, buffer, units, component_type, TINYGLTF_TYPE_VEC3, false, kArrayBuffer, true);
}

// Whether a sparse accessor over `count` elements stores its indices as UNSIGNED_SHORT (else UNSIGNED_INT).
bool narrowSparseIndices(size_t count, bool wide_indices) { return count <= 65536 && !wide_indices; }

// The same VEC3 data as a sparse accessor over zeros (no bufferView): only the elements that are not zero, with their
// indices (UNSIGNED_SHORT up to 65536 elements unless wide_indices, else UNSIGNED_INT). T converts each value (whole
// units are rounded).
template <typename T>
int appendSparseVec3(tinygltf::Model& model, int buffer, const std::vector<float>& values, int component_type,
                     bool wide_indices) {
    auto stored = [](float v) { return std::is_floating_point<T>::value ? T(v) : T(std::lround(v)); };
    const size_t count = values.size() / 3;
    std::vector<T> all(values.size());
    std::transform(values.begin(), values.end(), all.begin(), stored);
    std::vector<uint32_t> indices;
    std::vector<T> nonzero;
    for (size_t n = 0; n < count; ++n) {
        const T x = all[3 * n], y = all[3 * n + 1], z = all[3 * n + 2];
        if (x == T(0) && y == T(0) && z == T(0)) continue;
        indices.push_back(uint32_t(n));
        nonzero.insert(nonzero.end(), {x, y, z});
    }
    tinygltf::Accessor accessor;
    accessor.bufferView = -1;  // zeros, with the sparse elements substituted
    accessor.componentType = component_type;
    accessor.type = TINYGLTF_TYPE_VEC3;
    accessor.count = count;
    setMinMax(accessor, all, 3);
    if (!indices.empty()) {
        accessor.sparse.isSparse = true;
        accessor.sparse.count = int(indices.size());
        if (narrowSparseIndices(count, wide_indices)) {
            const std::vector<uint16_t> narrow(indices.begin(), indices.end());
            accessor.sparse.indices.bufferView = appendView(
                model, buffer, reinterpret_cast<const unsigned char*>(narrow.data()), narrow.size() * 2, 0);
            accessor.sparse.indices.componentType = kUShort;
        } else {
            accessor.sparse.indices.bufferView = appendView(
                model, buffer, reinterpret_cast<const unsigned char*>(indices.data()), indices.size() * 4, 0);
            accessor.sparse.indices.componentType = kUInt;
        }
        accessor.sparse.indices.byteOffset = 0;
        accessor.sparse.values.bufferView = appendView(
            model, buffer, reinterpret_cast<const unsigned char*>(nonzero.data()), nonzero.size() * sizeof(T), 0);
        accessor.sparse.values.byteOffset = 0;
    }
    model.accessors.push_back(accessor);
    return int(model.accessors.size()) - 1;
}

size_t elementSize(const tinygltf::Accessor& accessor) {
    return size_t(tinygltf::GetComponentSizeInBytes(uint32_t(accessor.componentType))) *
           size_t(tinygltf::GetNumComponentsInType(uint32_t(accessor.type)));
}

double readComponent(const unsigned char* p, int component_type, bool normalized) {
    switch (component_type) {
        case TINYGLTF_COMPONENT_TYPE_BYTE: {
            int8_t v;
            std::memcpy(&v, p, 1);
            return normalized ? std::max(v / 127.0, -1.0) : v;
        }
        case kUByte: return normalized ? p[0] / 255.0 : p[0];
        case TINYGLTF_COMPONENT_TYPE_SHORT: {
            int16_t v;
            std::memcpy(&v, p, 2);
            return normalized ? std::max(v / 32767.0, -1.0) : v;
        }
        case kUShort: {
            uint16_t v;
            std::memcpy(&v, p, 2);
            return normalized ? v / 65535.0 : v;
        }
        case kUInt: {
            uint32_t v;
            std::memcpy(&v, p, 4);
            return v;
        }
        case kFloat: {
            float v;
            std::memcpy(&v, p, 4);
            return v;
        }
        default: return 0;
    }
}

// Points p at size bytes from offset into a buffer view; false when they do not lie inside it.
bool viewBytes(const tinygltf::Model& model, int view_index, size_t offset, size_t size, const unsigned char*& p) {
    if (view_index < 0 || size_t(view_index) >= model.bufferViews.size()) return false;
    const tinygltf::BufferView& view = model.bufferViews[size_t(view_index)];
    if (view.buffer < 0 || size_t(view.buffer) >= model.buffers.size()) return false;
    const std::vector<unsigned char>& data = model.buffers[size_t(view.buffer)].data;
    if (offset + size > view.byteLength || view.byteOffset + view.byteLength > data.size()) return false;
    p = data.data() + view.byteOffset + offset;
    return true;
}

// Reads an accessor (dense part and sparse substitution) as doubles, count x components; as_stored: integers
// as stored, not normalized (what min/max hold).
bool readAccessor(const tinygltf::Model& model, int index, std::vector<double>& out, int& components,
                  std::string& error, bool as_stored = false) {
    if (index < 0 || size_t(index) >= model.accessors.size()) {
        error = "accessor " + std::to_string(index) + " does not exist";
        return false;
    }
    const tinygltf::Accessor& accessor = model.accessors[size_t(index)];
    components = tinygltf::GetNumComponentsInType(uint32_t(accessor.type));
    const size_t component_size = size_t(tinygltf::GetComponentSizeInBytes(uint32_t(accessor.componentType)));
    out.assign(accessor.count * size_t(components), 0.0);
    const std::string name = "accessor " + std::to_string(index);
    if (accessor.bufferView >= 0 && accessor.count > 0) {
        const size_t element = elementSize(accessor);
        const size_t stride = accessor.ByteStride(model.bufferViews[size_t(accessor.bufferView)]) > 0
                                  ? size_t(accessor.ByteStride(model.bufferViews[size_t(accessor.bufferView)]))
                                  : element;
        const unsigned char* p = nullptr;
        if (!viewBytes(model, accessor.bufferView, accessor.byteOffset, (accessor.count - 1) * stride + element, p)) {
            error = name + ": data lies outside its buffer view";
            return false;
        }
        for (size_t e = 0; e < accessor.count; ++e)
            for (int c = 0; c < components; ++c)
                out[e * size_t(components) + size_t(c)] =
                    readComponent(p + e * stride + size_t(c) * component_size, accessor.componentType,
                                  accessor.normalized && !as_stored);
    }
    if (accessor.sparse.isSparse && accessor.sparse.count > 0) {
        const size_t count = size_t(accessor.sparse.count);
        const int index_type = accessor.sparse.indices.componentType;
        const size_t index_size = size_t(tinygltf::GetComponentSizeInBytes(uint32_t(index_type)));
        const unsigned char* indices = nullptr;
        const unsigned char* values = nullptr;
        if (!viewBytes(model, accessor.sparse.indices.bufferView, size_t(accessor.sparse.indices.byteOffset),
                       count * index_size, indices) ||
            !viewBytes(model, accessor.sparse.values.bufferView, size_t(accessor.sparse.values.byteOffset),
                       count * elementSize(accessor), values)) {
            error = name + ": sparse data lies outside its buffer view";
            return false;
        }
        for (size_t s = 0; s < count; ++s) {
            const size_t e = size_t(readComponent(indices + s * index_size, index_type, false));
            if (e >= accessor.count) {
                error = name + ": sparse index " + std::to_string(e) + " out of range";
                return false;
            }
            for (int c = 0; c < components; ++c)
                out[e * size_t(components) + size_t(c)] =
                    readComponent(values + (s * size_t(components) + size_t(c)) * component_size,
                                  accessor.componentType, accessor.normalized && !as_stored);
        }
    }
    return true;
}

// Reads an accessor's elements as stored (count x element size bytes, tightly packed; sparse values
// substituted).
bool readRawElements(const tinygltf::Model& model, int index, std::vector<unsigned char>& out, std::string& error) {
    if (index < 0 || size_t(index) >= model.accessors.size()) {
        error = "accessor " + std::to_string(index) + " does not exist";
        return false;
    }
    const tinygltf::Accessor& accessor = model.accessors[size_t(index)];
    const size_t element = elementSize(accessor);
    out.assign(accessor.count * element, 0);
    const std::string name = "accessor " + std::to_string(index);
    if (accessor.bufferView >= 0 && accessor.count > 0) {
        const tinygltf::BufferView& view = model.bufferViews.at(size_t(accessor.bufferView));
        const size_t stride = view.byteStride ? view.byteStride : element;
        const unsigned char* p = nullptr;
        if (!viewBytes(model, accessor.bufferView, accessor.byteOffset, (accessor.count - 1) * stride + element, p)) {
            error = name + ": data lies outside its buffer view";
            return false;
        }
        for (size_t e = 0; e < accessor.count; ++e) std::memcpy(&out[e * element], p + e * stride, element);
    }
    if (accessor.sparse.isSparse && accessor.sparse.count > 0) {
        const size_t count = size_t(accessor.sparse.count);
        const int index_type = accessor.sparse.indices.componentType;
        const size_t index_size = size_t(tinygltf::GetComponentSizeInBytes(uint32_t(index_type)));
        const unsigned char* indices = nullptr;
        const unsigned char* values = nullptr;
        if (!viewBytes(model, accessor.sparse.indices.bufferView, size_t(accessor.sparse.indices.byteOffset),
                       count * index_size, indices) ||
            !viewBytes(model, accessor.sparse.values.bufferView, size_t(accessor.sparse.values.byteOffset), count * element,
                       values)) {
            error = name + ": sparse data lies outside its buffer view";
            return false;
        }
        for (size_t s = 0; s < count; ++s) {
            const size_t e = size_t(readComponent(indices + s * index_size, index_type, false));
            if (e >= accessor.count) {
                error = name + ": sparse index " + std::to_string(e) + " out of range";
                return false;
            }
            std::memcpy(&out[e * element], values + s * element, element);
        }
    }
    return true;
}

// ---------------------------------------------------------------------------------------------
// Bones: pivot, affine decomposition A = R1 diag(s) R2, continuous over frames
// ---------------------------------------------------------------------------------------------

struct Decomposition {
    Matrix3d R1 = Matrix3d::Identity();
    Vector3d s = Vector3d::Ones();
    Matrix3d R2 = Matrix3d::Identity();
};

// SVD A = U S V^T with proper U and V, among its 6 x 4 x 4 equivalent forms (axis permutations, sign
// flips of column pairs) the one nearest `previous`; singular values that coincide get the rotation
// inside their subspace from `previous` as well. Without `previous`: prefer positive scales, R2 = I.
Decomposition decomposeAffine(const Matrix3d& A, const Decomposition* previous) {
    Eigen::JacobiSVD<Matrix3d> svd(A, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Matrix3d U = svd.matrixU(), V = svd.matrixV();
    Vector3d sigma = svd.singularValues();
    if (U.determinant() < 0) {
        U.col(2) *= -1;
        sigma(2) = -sigma(2);
    }
    if (V.determinant() < 0) {
        V.col(2) *= -1;
        sigma(2) = -sigma(2);
    }
    const Decomposition reference;  // identity rotations, unit scale
    const Decomposition& ref = previous ? *previous : reference;
    const double scale_norm = std::max(ref.s.squaredNorm() / 3.0, 1e-300);

    static const int kPermutations[6][3] = {{0, 1, 2}, {1, 2, 0}, {2, 0, 1}, {0, 2, 1}, {2, 1, 0}, {1, 0, 2}};
    static const int kPermutationSign[6] = {1, 1, 1, -1, -1, -1};
    double best_cost = std::numeric_limits<double>::infinity();
    Decomposition best;
    for (int p = 0; p < 6; ++p)
        for (int d1 = 0; d1 < 8; ++d1)
            for (int d2 = 0; d2 < 8; ++d2) {
                Vector3d sign1, sign2;
                for (int a = 0; a < 3; ++a) {
                    sign1(a) = (d1 >> a) & 1 ? -1.0 : 1.0;
                    sign2(a) = (d2 >> a) & 1 ? -1.0 : 1.0;
                }
                if (kPermutationSign[p] * sign1.prod() < 0 || kPermutationSign[p] * sign2.prod() < 0) continue;
                Decomposition c;
                Matrix3d Vc;
                for (int a = 0; a < 3; ++a) {
                    c.R1.col(a) = sign1(a) * U.col(kPermutations[p][a]);
                    Vc.col(a) = sign2(a) * V.col(kPermutations[p][a]);
                    c.s(a) = sign1(a) * sign2(a) * sigma(kPermutations[p][a]);
                }
                c.R2 = Vc.transpose();
                double cost;
                if (previous) {
                    cost = (c.R1 - ref.R1).squaredNorm() + (c.R2 - ref.R2).squaredNorm() +
                           (c.s - ref.s).squaredNorm() / scale_norm;
                } else {
                    cost = 10.0 * double((c.s.array() < 0).count()) + (c.R2 - ref.R2).squaredNorm() +
                           1e-3 * (c.R1 - ref.R1).squaredNorm();
                }
                if (cost < best_cost) {
                    best_cost = cost;
                    best = c;
                }
            }

    // Coinciding singular values: the SVD's rotation inside their subspace is arbitrary.
    const double tolerance = kEqualSingularValues * std::max(best.s.cwiseAbs().maxCoeff(), 1e-300);
    auto same = [&](int a, int b) { return std::abs(best.s(a) - best.s(b)) <= tolerance; };
    if (same(0, 1) && same(1, 2) && same(0, 2)) {
        const double mean = best.s.mean();
        best.s.setConstant(mean);
        best.R2 = ref.R2;
        if (mean != 0) best.R1 = projectToRotation(A * ref.R2.transpose() / mean);
    } else {
        for (int a = 0; a < 3; ++a)
            for (int b = a + 1; b < 3; ++b) {
                if (!same(a, b)) continue;
                const double mean = 0.5 * (best.s(a) + best.s(b));
                best.s(a) = best.s(b) = mean;
                // Rotate columns a, b of R1 and of V = R2^T by the same plane rotation Q (keeps the
                // product), maximising tr(Q^T M) for the match to the reference.
                Eigen::Matrix<double, 3, 2> U2, V2, RU, RV;
                U2 << best.R1.col(a), best.R1.col(b);
                V2 << best.R2.row(a).transpose(), best.R2.row(b).transpose();
                RU << ref.R1.col(a), ref.R1.col(b);
                RV << ref.R2.row(a).transpose(), ref.R2.row(b).transpose();
                const Eigen::Matrix2d M = U2.transpose() * RU + V2.transpose() * RV;
                const double angle = std::atan2(M(1, 0) - M(0, 1), M(0, 0) + M(1, 1));
                Eigen::Matrix2d Q;
                Q << std::cos(angle), -std::sin(angle), std::sin(angle), std::cos(angle);
                U2 = U2 * Q;
                V2 = V2 * Q;
                best.R1.col(a) = U2.col(0);
                best.R1.col(b) = U2.col(1);
                best.R2.row(a) = V2.col(0).transpose();
                best.R2.row(b) = V2.col(1).transpose();
            }
    }
    return best;
}

// Keys of one bone over all frames of an instance (double, world space).
struct BoneKeys {
    Vector3d pivot = Vector3d::Zero();       // c_j: rest translation of the bone node
    std::vector<Vector3d> translation;       // F; A c_j + t
    std::vector<Quaterniond> rotation;       // F; R1
    std::vector<Vector3d> scale;             // F; s
    std::vector<Quaterniond> joint_rotation; // F; R2
    // The nodes' own TRS, which engines show where no channel animates them: at the pivot, or the still pose.
    Vector3d rest_translation = Vector3d::Zero(), rest_scale = Vector3d::Ones();
    Quaterniond rest_rotation = Quaterniond::Identity(), rest_joint_rotation = Quaterniond::Identity();
};

Quaterniond toQuaternion(const Matrix3d& R, const Quaterniond* previous) {
    Quaterniond q(R);
    q.normalize();
    const double dot = previous ? previous->coeffs().dot(q.coeffs()) : q.w();
    if (dot < 0) q.coeffs() = -q.coeffs();
    return q;
}

// One key of a bone (or its still pose) as its nodes store it: T = A c + t at the pivot c, R1, s and R2, each
// continuous with `previous` (the bone's key before; null: none).
struct BonePose {
    Decomposition d;
    Vector3d translation = Vector3d::Zero();
    Quaterniond rotation = Quaterniond::Identity(), joint_rotation = Quaterniond::Identity();
    bool finite() const {
        return translation.allFinite() && d.s.allFinite() && rotation.coeffs().allFinite() &&
               joint_rotation.coeffs().allFinite();
    }
};

BonePose bonePose(const Eigen::Matrix<double, 3, 4>& T, const Vector3d& pivot, bool rigid, const BonePose* previous) {
    BonePose pose;
    const Matrix3d A = T.leftCols<3>();
    if (rigid)
        pose.d.R1 = projectToRotation(A);
    else
        pose.d = decomposeAffine(A, previous ? &previous->d : nullptr);
    pose.translation = A * pivot + T.col(3);
    pose.rotation = toQuaternion(pose.d.R1, previous ? &previous->rotation : nullptr);
    pose.joint_rotation = toQuaternion(pose.d.R2, previous ? &previous->joint_rotation : nullptr);
    return pose;
}

// ---------------------------------------------------------------------------------------------
// Images
// ---------------------------------------------------------------------------------------------

// The image format its first bytes show ("" when they show none of these).
std::string mimeOfBytes(const unsigned char* bytes, size_t size) {
    auto starts = [&](const char* magic, size_t n) { return size >= n && std::memcmp(bytes, magic, n) == 0; };
    if (starts("\x89PNG", 4)) return "image/png";
    if (starts("\xFF\xD8\xFF", 3)) return "image/jpeg";
    if (size >= 12 && std::memcmp(bytes, "RIFF", 4) == 0 && std::memcmp(bytes + 8, "WEBP", 4) == 0) return "image/webp";
    if (starts("\xABKTX 20", 7)) return "image/ktx2";
    if (starts("DDS ", 4)) return "image/vnd-ms.dds";
    return "";
}

std::string mimeFromBytes(const std::vector<unsigned char>& bytes, const std::string& uri) {
    const std::string shown = mimeOfBytes(bytes.data(), bytes.size());
    if (!shown.empty()) return shown;
    std::string ext = fs::path(uri).extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
    if (ext == ".png") return "image/png";
    if (ext == ".jpg" || ext == ".jpeg") return "image/jpeg";
    if (ext == ".webp") return "image/webp";
    if (ext == ".ktx2") return "image/ktx2";
    return "application/octet-stream";
}

std::string base64(const std::vector<unsigned char>& bytes) {
    static const char kTable[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    std::string out;
    out.reserve((bytes.size() + 2) / 3 * 4);
    for (size_t i = 0; i < bytes.size(); i += 3) {
        const uint32_t n = uint32_t(bytes[i]) << 16 | (i + 1 < bytes.size() ? uint32_t(bytes[i + 1]) << 8 : 0) |
                           (i + 2 < bytes.size() ? uint32_t(bytes[i + 2]) : 0);
        out += kTable[(n >> 18) & 63];
        out += kTable[(n >> 12) & 63];
        out += i + 1 < bytes.size() ? kTable[(n >> 6) & 63] : '=';
        out += i + 2 < bytes.size() ? kTable[n & 63] : '=';
    }
    return out;
}

std::string percentDecode(const std::string& uri) {
    std::string out;
    for (size_t i = 0; i < uri.size(); ++i) {
        if (uri[i] == '%' && i + 2 < uri.size() && std::isxdigit(uri[i + 1]) && std::isxdigit(uri[i + 2])) {
            out += char(std::stoi(uri.substr(i + 1, 2), nullptr, 16));
            i += 2;
        } else {
            out += uri[i];
        }
    }
    return out;
}

bool readFile(const fs::path& path, std::vector<unsigned char>& bytes) {
    std::ifstream in(path, std::ios::binary);
    if (!in) return false;
    bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    return !in.bad();
}

// tinygltf image writer: images are written exactly as the model names them (uri or bufferView);
// their bytes were placed by writeGltf and are never re-encoded.
bool writeImageAsIs(const std::string*, const std::string*, const tinygltf::Image* image, bool, std::string* out_uri,
                    void*) {
    *out_uri = image->uri;
    return true;
}

// ---------------------------------------------------------------------------------------------
// Model helpers
// ---------------------------------------------------------------------------------------------

bool isJointsOrWeights(const std::string& name) {
    return name.rfind("JOINTS_", 0) == 0 || name.rfind("WEIGHTS_", 0) == 0;
}

std::string quote(const std::string& name) { return "'" + clippedName(name) + "'"; }

// Remaps an accessor index stored in an extension value; returns the rebuilt value.
// The JSON pointer of a KHR_animation_pointer channel ("" for any other channel).
std::string animationPointer(const tinygltf::AnimationChannel& channel) {
    auto it = channel.target_extensions.find("KHR_animation_pointer");
    if (channel.target_path != "pointer" || it == channel.target_extensions.end() || !it->second.IsObject() ||
        !it->second.Has("pointer") || !it->second.Get("pointer").IsString())
        return "";
    return it->second.Get("pointer").Get<std::string>();
}

// Whether pointer is prefix + a decimal index + suffix (or suffix + "/..."), e.g. "/nodes/3/weights"; the index.
bool pointerIndex(const std::string& pointer, const std::string& prefix, const std::string& suffix, int& index) {
    if (pointer.compare(0, prefix.size(), prefix) != 0) return false;
    size_t end = prefix.size();
    while (end < pointer.size() && std::isdigit(static_cast<unsigned char>(pointer[end]))) ++end;
    if (end == prefix.size() || end - prefix.size() > 9 || pointer.compare(end, suffix.size(), suffix) != 0) return false;
    const size_t rest = end + suffix.size();
    if (rest != pointer.size() && pointer[rest] != '/') return false;
    index = std::stoi(pointer.substr(prefix.size(), end - prefix.size()));
    return true;
}

tinygltf::Value remapIndexValue(const tinygltf::Value& value, const std::function<int(int)>& remap) {
    if (value.IsInt()) return tinygltf::Value(remap(value.Get<int>()));
    if (value.IsNumber()) return tinygltf::Value(remap(int(value.GetNumberAsInt())));
    return value;
}

// ---------------------------------------------------------------------------------------------
// Skin streams of one instance
// ---------------------------------------------------------------------------------------------

// JOINTS/WEIGHTS sets of one primitive: joints[s] and weights[s] hold 4 values per vertex.
struct SkinStreams {
    std::vector<std::vector<uint16_t>> joints;
    std::vector<std::vector<uint16_t>> weights_int;  // normalized integers (quantized)
    std::vector<std::vector<float>> weights_float;   // float fallback
    int weight_bits = 0;                             // 8, 16, or 0 for float
};

Status buildStreams(const AnimatedMesh& mesh, const Skinning& skinning, const QuantizedSkin* quantized,
                    int joint_offset, SkinStreams& streams) {
    const int V = int(mesh.rest.cols());
    const int B = int(skinning.weights.rows());
    if (quantized && quantized->joints.cols() > 0) {
        const int rows = int(quantized->joints.rows());
        if (quantized->joints.cols() != V || quantized->weights.cols() != V || quantized->weights.rows() != rows ||
            rows % 4 != 0 || rows == 0)
            return Status::error(mesh.label + ": quantized skin is " + std::to_string(rows) + " x " +
                                 std::to_string(quantized->joints.cols()) + ", expected 4S x " + std::to_string(V));
        if (quantized->weight_bits != 8 && quantized->weight_bits != 16)
            return Status::error(mesh.label + ": quantized weight_bits " + std::to_string(quantized->weight_bits) +
                                 ", expected 8 or 16");
        const uint32_t full = (1u << quantized->weight_bits) - 1;
        const int sets = rows / 4;
        streams.weight_bits = quantized->weight_bits;
        streams.joints.assign(size_t(sets), std::vector<uint16_t>(size_t(4 * V)));
        streams.weights_int.assign(size_t(sets), std::vector<uint16_t>(size_t(4 * V)));
        for (int i = 0; i < V; ++i) {
            uint32_t sum = 0;
            for (int r = 0; r < rows; ++r) {
                const uint16_t w = quantized->weights(r, i);
                const uint16_t j = quantized->joints(r, i);
                if (w > full || (w > 0 && j >= B))
                    return Status::error(mesh.label + ": vertex " + std::to_string(i) + " has joint " +
                                         std::to_string(j) + " weight " + std::to_string(w) + ", expected joint < " +
                                         std::to_string(B) + " and weight <= " + std::to_string(full));
                sum += w;
                // Unused slots name joint 0, as the validator expects for zero weights.
                streams.joints[size_t(r / 4)][size_t(4 * i + r % 4)] = w > 0 ? uint16_t(j + joint_offset) : 0;
                streams.weights_int[size_t(r / 4)][size_t(4 * i + r % 4)] = w;
            }
            if (sum != full)
                return Status::error(mesh.label + ": quantized weights of vertex " + std::to_string(i) + " sum to " +
                                     std::to_string(sum) + ", expected " + std::to_string(full));
        }
        return Status{};
    }
    // Float fallback from the solved weights, renormalised in float.
    std::vector<std::vector<std::pair<int, double>>> columns{size_t(V)};
    size_t K = 1;
    for (int i = 0; i < V; ++i) {
        for (Eigen::SparseMatrix<double>::InnerIterator it(skinning.weights, i); it; ++it)
            if (it.value() > 0) columns[size_t(i)].emplace_back(int(it.row()), it.value());
        std::sort(columns[size_t(i)].begin(), columns[size_t(i)].end(),
                  [](const auto& a, const auto& b) { return a.second != b.second ? a.second > b.second : a.first < b.first; });
        if (columns[size_t(i)].empty())
            return Status::error(mesh.label + ": vertex " + std::to_string(i) + " has no positive weight");
        K = std::max(K, columns[size_t(i)].size());
    }
    const size_t sets = (K + 3) / 4;
    streams.weight_bits = 0;
    streams.joints.assign(sets, std::vector<uint16_t>(size_t(4 * V), 0));
    streams.weights_float.assign(sets, std::vector<float>(size_t(4 * V), 0.0f));
    for (int i = 0; i < V; ++i) {
        double sum = 0;
        for (const auto& e : columns[size_t(i)]) sum += e.second;
        for (size_t r = 0; r < columns[size_t(i)].size(); ++r) {
            streams.joints[r / 4][size_t(4 * i) + r % 4] = uint16_t(columns[size_t(i)][r].first + joint_offset);
            streams.weights_float[r / 4][size_t(4 * i) + r % 4] = float(columns[size_t(i)][r].second / sum);
        }
    }
    return Status{};
}

// ---------------------------------------------------------------------------------------------
// The writer
// ---------------------------------------------------------------------------------------------

struct Exporter {
    Exporter(const Scene& scene_, const std::vector<Skinning>& skinnings_, const std::vector<QuantizedSkin>& quantized_,
             const std::string& path_, const ExportSettings& settings_, std::vector<std::string>* warnings_)
        : scene(scene_), skinnings(skinnings_), quantized(quantized_), path(path_), settings(settings_),
          warnings(warnings_) {}

    const Scene& scene;
    const std::vector<Skinning>& skinnings;
    const std::vector<QuantizedSkin>& quantized;
    const std::string& path;
    const ExportSettings& settings;
    ExportStats stats;
    std::vector<std::string>* warnings;

    tinygltf::Model model;            // the output, built from a copy of the source
    std::vector<tinygltf::Mesh> source_meshes;  // the meshes as read, before any node's conversion edits them
    int pending_buffer = -1;          // buffer that collects the new data until the rebuild
    std::vector<int> inst_node, inst_mesh, inst_prim;  // per scene.meshes[m], in `model`
    std::set<int> skin_accessors, animation_accessors, ibm_accessors;
    std::set<int> geometry_accessors;             // rest geometry of the solved primitives (not JOINTS/WEIGHTS)
    std::set<int> target_accessors;               // residual morph targets (Skinning::targets)
    std::map<int, double> target_steps;           // their EXT_meshopt_compression fixed-point step, in their units
    std::set<int> rotation_accessors, scale_accessors, translation_accessors;  // joint channel outputs
    // Which of those sets holds accessor a (they are disjoint): 1 rotation, 2 scale, 3 translation, 0 none.
    int channelKind(int a) const {
        return rotation_accessors.count(a) ? 1 : scale_accessors.count(a) ? 2 : translation_accessors.count(a) ? 3 : 0;
    }
    std::set<int> draco_accessors;                // data inside a Draco block (no buffer view)
    int64_t draco_geometry_bytes = 0, draco_skin_bytes = 0;
    std::map<int, CompressedView> meshopt_views;  // compressed buffer views (final indices)
    size_t meshopt_fallback_bytes = 0;            // byteLength of the fallback buffer (index 1)
    struct SolvedPrimitive {
        int mesh = -1, primitive = -1;
        std::string label;
    };
    std::vector<SolvedPrimitive> solved_primitives;
    std::string base_dir;
    int bone_counter = 0;             // running bone number over all skins, for unique node names

    void warn(const std::string& text) {
        if (warnings) warnings->push_back(text);
    }

    // The image's mimeType is the format its bytes show (the validator rejects a declared one that differs);
    // where they show none it stays as declared, or comes from the URI's extension.
    void settleMimeType(tinygltf::Image& image, const std::vector<unsigned char>& bytes, const std::string& what) {
        const std::string shown = mimeOfBytes(bytes.data(), bytes.size());
        if (image.mimeType.empty()) {
            image.mimeType = mimeFromBytes(bytes, image.uri);
        } else if (!shown.empty() && shown != image.mimeType) {
            warn(what + ": its mimeType is " + quote(image.mimeType) + " but its data is " + shown + "; written as " +
                 shown);
            image.mimeType = shown;
        }
    }

    bool solved(size_t m) const {
        return m < skinnings.size() && skinnings[m].transforms.cols() > 0 && skinnings[m].weights.cols() > 0;
    }

    Status run(std::string& file);
    Status buildObjModel();
    Status checkInputs();
    Status convertNode(int node, const std::vector<size_t>& instances, const std::set<int>& converted_nodes,
                       std::set<int>& claimed_meshes);
    Status bakeStaticMorphs(tinygltf::Primitive& primitive, const std::vector<double>& default_weights,
                            const std::string& what);
    Status addAnimation(size_t m, const std::vector<BoneKeys>& bones, const std::vector<int>& bone_nodes,
                        const std::vector<int>& joint_nodes);
    Status addResidualTargets(int node_index, tinygltf::Mesh& mesh, const std::vector<size_t>& ordered,
                              const std::vector<Matrix4d>& dequantize, const std::string& node_label);
    Status quantizeGeometry(tinygltf::Primitive& primitive, const std::string& what, Matrix4d& dequantize);
    // An indexed triangle list's indices (empty: not one, or an index out of range, left for the importer to
    // reject), and its replacement by new indices (unsigned int where the old ones were or V > 65535).
    Status readTriangles(const tinygltf::Primitive& primitive, const std::string& what, std::vector<uint32_t>& indices);
    void writeTriangles(tinygltf::Primitive& primitive, const std::vector<uint32_t>& indices);
    Status optimizeTriangles(tinygltf::Primitive& primitive, const std::string& what);
    Status reorderVertices(tinygltf::Primitive& primitive, const std::string& what, std::vector<uint32_t>& order);
    Status boundPositions();
    Status compressDraco();
    Status rebuildBuffers();
    Status compressMeshopt();
    int64_t storedBytes(const std::set<int>& accessors) const;
    void cleanExtensions(const std::set<std::string>& source_used);
};

Status Exporter::buildObjModel() {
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
                for (Eigen::Index e = 0; e < mesh.triangles.size(); ++e) indices[size_t(e)] = uint16_t(mesh.triangles(e));
                primitive.indices = appendAccessor(model, 0, indices, kUShort, TINYGLTF_TYPE_SCALAR, false,
                                                   kElementArrayBuffer, true);
            } else {
                std::vector<uint32_t> indices(size_t(mesh.triangles.size()));
                for (Eigen::Index e = 0; e < mesh.triangles.size(); ++e) indices[size_t(e)] = uint32_t(mesh.triangles(e));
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
        inst_node.push_back(int(model.nodes.size()) - 1);
        inst_mesh.push_back(node.mesh);
        inst_prim.push_back(0);
    }
    model.scenes.push_back(root);
    model.defaultScene = 0;
    return Status{};
}

Status Exporter::checkInputs() {
    if (settings.position_bits < 8 || settings.position_bits > 16)
        return Status::error(path + ": position bits must be 8 .. 16, not " + std::to_string(settings.position_bits));
    if (skinnings.size() != scene.meshes.size())
        return Status::error(path + ": " + std::to_string(skinnings.size()) + " skinnings for " +
                             std::to_string(scene.meshes.size()) + " meshes");
    for (size_t m = 0; m < scene.meshes.size(); ++m) {
        if (!solved(m)) continue;
        const AnimatedMesh& mesh = scene.meshes[m];
        const Skinning& skinning = skinnings[m];
        const Eigen::Index V = mesh.rest.cols(), F = mesh.times.size(), B = skinning.weights.rows();
        if (skinning.weights.cols() != V || skinning.transforms.cols() != 4 * B || skinning.transforms.rows() != 3 * F ||
            B < 1 || F < 1)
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
                    return Status::error(mesh.label + ": clip " + quote(clip.name) + " key times are not increasing at frame " +
                                         std::to_string(k));
            }
            if (clip.animation < 0) return Status::error(mesh.label + ": clip " + quote(clip.name) + " has no animation index");
        }
    }
    return Status{};
}

Status Exporter::bakeStaticMorphs(tinygltf::Primitive& primitive, const std::vector<double>& default_weights,
                                  const std::string& what) {
    bool any = false;
    for (size_t t = 0; t < primitive.targets.size() && t < default_weights.size(); ++t) any |= default_weights[t] != 0;
    if (!any) return Status{};
    for (const char* name : {"POSITION", "NORMAL", "TANGENT"}) {
        auto base_it = primitive.attributes.find(name);
        if (base_it == primitive.attributes.end()) continue;
        std::vector<double> base;
        int components = 0;
        std::string error;
        if (!readAccessor(model, base_it->second, base, components, error)) return Status::error(what + ": " + error);
        bool changed = false;
        for (size_t t = 0; t < primitive.targets.size() && t < default_weights.size(); ++t) {
            auto target_it = primitive.targets[t].find(name);
            if (default_weights[t] == 0 || target_it == primitive.targets[t].end()) continue;
            std::vector<double> delta;
            int delta_components = 0;
            if (!readAccessor(model, target_it->second, delta, delta_components, error))
                return Status::error(what + ": " + error);
            const size_t count = base.size() / size_t(components);
            if (delta.size() / size_t(delta_components) != count)
                return Status::error(what + ": morph target " + std::to_string(t) + " " + name + " count differs");
            for (size_t e = 0; e < count; ++e)
                for (int c = 0; c < std::min(3, delta_components); ++c)
                    base[e * size_t(components) + size_t(c)] += default_weights[t] * delta[e * size_t(delta_components) + size_t(c)];
            changed = true;
        }
        if (!changed) continue;
        if (std::string(name) != "POSITION") {
            const size_t count = base.size() / size_t(components);
            for (size_t e = 0; e < count; ++e) {
                Eigen::Map<Eigen::Vector3d> v(&base[e * size_t(components)]);
                if (v.norm() > 0) v.normalize();
            }
        }
        std::vector<float> values(base.begin(), base.end());
        base_it->second = appendAccessor(model, pending_buffer, values, kFloat,
                                         components == 4 ? TINYGLTF_TYPE_VEC4 : TINYGLTF_TYPE_VEC3, false,
                                         kArrayBuffer, std::string(name) == "POSITION");
    }
    return Status{};
}

Status Exporter::convertNode(int node_index, const std::vector<size_t>& instances, const std::set<int>& converted_nodes,
                             std::set<int>& claimed_meshes) {
    const std::string& node_name = model.nodes[size_t(node_index)].name;
    const std::string node_label = "node " + quote(node_name.empty() ? std::to_string(node_index) : node_name);
    const int original_mesh = model.nodes[size_t(node_index)].mesh;
    if (original_mesh < 0 || size_t(original_mesh) >= model.meshes.size())
        return Status::error(node_label + ": has no mesh");

    // A mesh that another node keeps showing, or that a converted node already owns, is copied:
    // the skinned mesh gets its own JOINTS/WEIGHTS and loses its morph targets. The copy is of the mesh as
    // read: the owner's conversion may have quantized or reordered its vertices already.
    bool copy = claimed_meshes.count(original_mesh) > 0;
    for (size_t n = 0; n < model.nodes.size(); ++n)
        if (int(n) != node_index && model.nodes[n].mesh == original_mesh && !converted_nodes.count(int(n))) copy = true;
    int mesh_index = original_mesh;
    if (copy) {
        model.meshes.push_back(source_meshes[size_t(original_mesh)]);
        mesh_index = int(model.meshes.size()) - 1;
    } else {
        claimed_meshes.insert(original_mesh);
    }
    model.nodes[size_t(node_index)].mesh = mesh_index;
    tinygltf::Mesh& mesh = model.meshes[size_t(mesh_index)];  // model.meshes does not grow below
    const std::vector<double> default_weights =
        !model.nodes[size_t(node_index)].weights.empty() ? model.nodes[size_t(node_index)].weights : mesh.weights;

    // Joint list: every instance's bones in primitive order, then the static joint if needed.
    std::vector<size_t> ordered = instances;
    std::sort(ordered.begin(), ordered.end(), [&](size_t a, size_t b) { return inst_prim[a] < inst_prim[b]; });
    std::vector<int> joint_offset(ordered.size());
    int joint_count = 0;
    std::set<int> converted_prims;
    for (size_t o = 0; o < ordered.size(); ++o) {
        const int prim = inst_prim[ordered[o]];
        if (prim < 0 || size_t(prim) >= mesh.primitives.size())
            return Status::error(scene.meshes[ordered[o]].label + ": primitive " + std::to_string(prim) + " does not exist");
        if (!converted_prims.insert(prim).second)
            return Status::error(scene.meshes[ordered[o]].label + ": primitive solved twice");
        joint_offset[o] = joint_count;
        joint_count += int(skinnings[ordered[o]].weights.rows());
    }
    const bool needs_static = converted_prims.size() < mesh.primitives.size();
    const int static_joint = needs_static ? joint_count++ : -1;
    const int joint_type = joint_count <= 256 ? kUByte : kUShort;

    // Skeleton root.
    tinygltf::Node skeleton;
    skeleton.name = "hs_skeleton";
    model.nodes.push_back(skeleton);
    const int skeleton_index = int(model.nodes.size()) - 1;
    tinygltf::Skin skin;
    skin.name = "hs_skin";
    skin.skeleton = skeleton_index;
    std::vector<float> ibm_values;
    auto pushMatrix = [&](const Matrix4d& m) {
        for (int c = 0; c < 4; ++c)
            for (int r = 0; r < 4; ++r) ibm_values.push_back(float(m(r, c)));
    };

    std::vector<Matrix4d> dequantizes(ordered.size(), Matrix4d::Identity());  // per instance, for its targets
    for (size_t o = 0; o < ordered.size(); ++o) {
        const size_t m = ordered[o];
        const AnimatedMesh& am = scene.meshes[m];
        const Skinning& skinning = skinnings[m];
        const int B = int(skinning.weights.rows());
        const int V = int(am.rest.cols());
        const int F = int(am.times.size());
        tinygltf::Primitive& primitive = mesh.primitives[size_t(inst_prim[m])];
        auto position = primitive.attributes.find("POSITION");
        if (position == primitive.attributes.end() || model.accessors[size_t(position->second)].count != size_t(V))
            return Status::error(am.label + ": POSITION does not have " + std::to_string(V) + " vertices");
        // The NORMAL fitted to the skin (fitRestNormals) in place of the input's; quantized below like it.
        auto normal = primitive.attributes.find("NORMAL");
        if (skinning.normals.cols() == V && normal != primitive.attributes.end() &&
            model.accessors[size_t(normal->second)].count == size_t(V)) {
            std::vector<float> values(size_t(3) * size_t(V));
            Eigen::Map<Eigen::Matrix3Xf>(values.data(), 3, V) = skinning.normals;
            normal->second =
                appendAccessor(model, pending_buffer, values, kFloat, TINYGLTF_TYPE_VEC3, false, kArrayBuffer, false);
        }
        // Quantized positions: POSITION = dequantize^-1 * original; the inverse bind matrices undo it (a
        // skinned mesh ignores its node's transform, so the joints are the only place for it).
        Matrix4d dequantize = Matrix4d::Identity();
        if (settings.quantize_mesh) {
            Status status = quantizeGeometry(primitive, am.label, dequantize);
            if (!status.ok) return status;
        }
        dequantizes[o] = dequantize;
        if (settings.compression == Compression::meshopt) {
            Status status = optimizeTriangles(primitive, am.label);
            if (!status.ok) return status;
        }

        // Pivots: weighted centroid of the driven rest vertices.
        Vector3d centroid = am.rest.cast<double>().rowwise().mean();
        std::vector<Vector3d> sum(size_t(B), Vector3d::Zero());
        std::vector<double> total(size_t(B), 0.0);
        for (int i = 0; i < V; ++i)
            for (Eigen::SparseMatrix<double>::InnerIterator it(skinning.weights, i); it; ++it) {
                sum[size_t(it.row())] += it.value() * am.rest.col(i).cast<double>();
                total[size_t(it.row())] += it.value();
            }
        std::vector<BoneKeys> bones(static_cast<size_t>(B));
        std::vector<int> bone_nodes(static_cast<size_t>(B)), joint_nodes(static_cast<size_t>(B));
        double rigid_deviation = 0;  // rigid: largest |A - nearest rotation| over bones and frames
        std::string rigid_worst;
        for (int j = 0; j < B; ++j) {
            BoneKeys& bone = bones[size_t(j)];
            bone.pivot = total[size_t(j)] > 1e-12 ? Vector3d(sum[size_t(j)] / total[size_t(j)]) : centroid;
            bone.rest_translation = bone.pivot;
            if (skinning.still.cols() == skinning.transforms.cols() && skinning.still.rows() == 3) {
                // A mesh whose default morph weights are not zero: the joints rest where they show that pose.
                const BonePose still = bonePose(skinning.still.block<3, 4>(0, 4 * j), bone.pivot, settings.rigid, nullptr);
                if (!still.finite())
                    return Status::error(am.label + ": bone " + std::to_string(j) + ": still pose is not finite");
                bone.rest_translation = still.translation;
                bone.rest_rotation = still.rotation;
                bone.rest_scale = still.d.s;
                bone.rest_joint_rotation = still.joint_rotation;
            }
            BonePose previous;
            for (int k = 0; k < F; ++k) {
                const Eigen::Matrix<double, 3, 4> T = skinning.transforms.block<3, 4>(3 * k, 4 * j);
                const BonePose pose = bonePose(T, bone.pivot, settings.rigid, k > 0 ? &previous : nullptr);
                if (settings.rigid) {
                    const double deviation = (T.leftCols<3>() - pose.d.R1).cwiseAbs().maxCoeff();
                    if (!(deviation <= rigid_deviation)) {
                        rigid_deviation = deviation;
                        rigid_worst = "bone " + std::to_string(j) + " frame " + std::to_string(k);
                    }
                }
                if (!pose.finite())
                    return Status::error(am.label + ": bone " + std::to_string(j) + " frame " + std::to_string(k) +
                                         ": transform is not finite");
                bone.translation.push_back(pose.translation);
                bone.scale.push_back(pose.d.s);
                bone.rotation.push_back(pose.rotation);
                bone.joint_rotation.push_back(pose.joint_rotation);
                previous = pose;
            }
            // Nodes: hs_bone_j (T R1 S, default = rest pose at the pivot) -> hs_joint_j (R2); a rigid bone
            // is hs_bone_j alone (T R), which is also its joint.
            tinygltf::Node bone_node, joint_node;
            bone_node.name = "hs_bone_" + std::to_string(bone_counter);
            joint_node.name = "hs_joint_" + std::to_string(bone_counter);
            ++bone_counter;
            bone_node.translation = {bone.rest_translation.x(), bone.rest_translation.y(), bone.rest_translation.z()};
            if (bone.rest_rotation.coeffs() != Quaterniond::Identity().coeffs()) {
                const Eigen::Vector4d q = bone.rest_rotation.coeffs();  // x y z w
                bone_node.rotation = {q.x(), q.y(), q.z(), q.w()};
            }
            if (bone.rest_scale != Vector3d::Ones() && !settings.rigid)
                bone_node.scale = {bone.rest_scale.x(), bone.rest_scale.y(), bone.rest_scale.z()};
            if (bone.rest_joint_rotation.coeffs() != Quaterniond::Identity().coeffs() && !settings.rigid) {
                const Eigen::Vector4d q = bone.rest_joint_rotation.coeffs();
                joint_node.rotation = {q.x(), q.y(), q.z(), q.w()};
            }
            if (settings.rigid) {
                model.nodes.push_back(bone_node);
                bone_nodes[size_t(j)] = joint_nodes[size_t(j)] = int(model.nodes.size()) - 1;
            } else {
                model.nodes.push_back(joint_node);
                joint_nodes[size_t(j)] = int(model.nodes.size()) - 1;
                bone_node.children.push_back(joint_nodes[size_t(j)]);
                model.nodes.push_back(bone_node);
                bone_nodes[size_t(j)] = int(model.nodes.size()) - 1;
            }
            model.nodes[size_t(skeleton_index)].children.push_back(bone_nodes[size_t(j)]);
            skin.joints.push_back(joint_nodes[size_t(j)]);
            Eigen::Affine3d untranslate = Eigen::Affine3d::Identity();
            untranslate.translate(-bone.pivot);
            pushMatrix(untranslate.matrix() * am.bind * dequantize);
        }
        if (settings.rigid && rigid_deviation > kRigidTolerance) {
            char text[64];
            std::snprintf(text, sizeof text, "%.3g", rigid_deviation);
            warn(am.label + ": --transforms rigid, but " + rigid_worst + " is not a rotation (largest difference " +
                 text + "); the nearest rotation is written");
        }

        // Mesh attributes.
        SkinStreams streams;
        Status status = buildStreams(am, skinning, m < quantized.size() ? &quantized[m] : nullptr, joint_offset[o], streams);
        if (!status.ok) return status;
        // Weights past the first four (JOINTS_1/WEIGHTS_1, ...) are glTF, but three.js reads four influences per
        // vertex and drops the rest without renormalising, so those vertices are pulled off: said, with how much.
        if (streams.joints.size() > 1) {
            int beyond = 0;
            double largest = 0;
            const double full = streams.weight_bits ? double((1u << streams.weight_bits) - 1) : 1.0;
            for (int i = 0; i < V; ++i) {
                double rest = 0;
                for (size_t s = 1; s < streams.joints.size(); ++s)
                    for (int c = 0; c < 4; ++c)
                        rest += streams.weight_bits ? streams.weights_int[s][size_t(4 * i + c)] / full
                                                    : double(streams.weights_float[s][size_t(4 * i + c)]);
                beyond += rest > 0;
                largest = std::max(largest, rest);
            }
            if (beyond > 0) {
                char share[32];
                std::snprintf(share, sizeof share, "%.3g", 100 * largest);
                warn(am.label + ": " + std::to_string(beyond) + " of " + std::to_string(V) +
                     " vertices have more than 4 influences (JOINTS_1/WEIGHTS_1, up to " + share +
                     "% of a vertex's weight); three.js and other engines that read 4 per vertex ignore them and "
                     "show those vertices off (--influences 4 avoids it)");
            }
        }
        for (auto it = primitive.attributes.begin(); it != primitive.attributes.end();)
            it = isJointsOrWeights(it->first) ? primitive.attributes.erase(it) : std::next(it);
        for (size_t s = 0; s < streams.joints.size(); ++s) {
            int joints_accessor;
            if (joint_type == kUByte) {
                std::vector<uint8_t> values(streams.joints[s].begin(), streams.joints[s].end());
                joints_accessor = appendAccessor(model, pending_buffer, values, kUByte, TINYGLTF_TYPE_VEC4, false,
                                                 kArrayBuffer, false);
            } else {
                joints_accessor = appendAccessor(model, pending_buffer, streams.joints[s], kUShort, TINYGLTF_TYPE_VEC4,
                                                 false, kArrayBuffer, false);
            }
            int weights_accessor;
            if (streams.weight_bits == 8) {
                std::vector<uint8_t> values(streams.weights_int[s].begin(), streams.weights_int[s].end());
                weights_accessor = appendAccessor(model, pending_buffer, values, kUByte, TINYGLTF_TYPE_VEC4, true,
                                                  kArrayBuffer, false);
            } else if (streams.weight_bits == 16) {
                weights_accessor = appendAccessor(model, pending_buffer, streams.weights_int[s], kUShort,
                                                  TINYGLTF_TYPE_VEC4, true, kArrayBuffer, false);
            } else {
                weights_accessor = appendAccessor(model, pending_buffer, streams.weights_float[s], kFloat,
                                                  TINYGLTF_TYPE_VEC4, false, kArrayBuffer, false);
            }
            primitive.attributes["JOINTS_" + std::to_string(s)] = joints_accessor;
            primitive.attributes["WEIGHTS_" + std::to_string(s)] = weights_accessor;
            skin_accessors.insert(joints_accessor);
            skin_accessors.insert(weights_accessor);
        }
        // A skin moves positions, normals and tangents; a target's other attributes (UVs, colours) animate
        // nothing it could carry, so the user is told they stop moving.
        std::set<std::string> lost;
        for (const auto& target : primitive.targets)
            for (const auto& [name, accessor] : target)
                if (name != "POSITION" && name != "NORMAL" && name != "TANGENT") lost.insert(name);
        if (!lost.empty()) {
            std::string names;
            for (const std::string& name : lost) names += (names.empty() ? "" : ", ") + name;
            warn(am.label + ": the morph targets also animate " + names +
                 "; a skin moves only positions, normals and tangents, so those stay at their rest values");
        }
        primitive.targets.clear();
        if (settings.compression == Compression::meshopt && settings.reorder_vertices) {
            status = reorderVertices(primitive, am.label, stats.vertex_order[m]);
            if (!status.ok) return status;
        }
        solved_primitives.push_back(SolvedPrimitive{mesh_index, inst_prim[m], am.label});

        status = addAnimation(m, bones, bone_nodes, joint_nodes);
        if (!status.ok) return status;
    }

    // Primitives without a solve: bound to the static joint (identity under the skeleton, IBM = the
    // node's bind matrix), because every primitive of a skinned mesh needs JOINTS_0/WEIGHTS_0.
    if (needs_static) {
        tinygltf::Node static_node;
        static_node.name = "hs_static_joint";
        model.nodes.push_back(static_node);
        const int static_index = int(model.nodes.size()) - 1;
        model.nodes[size_t(skeleton_index)].children.push_back(static_index);
        skin.joints.push_back(static_index);
        pushMatrix(scene.meshes[ordered.front()].bind);
        for (size_t p = 0; p < mesh.primitives.size(); ++p) {
            if (converted_prims.count(int(p))) continue;
            tinygltf::Primitive& primitive = mesh.primitives[p];
            const std::string what = node_label + " primitive " + std::to_string(p);
            Status status = bakeStaticMorphs(primitive, default_weights, what);
            if (!status.ok) return status;
            primitive.targets.clear();
            for (auto it = primitive.attributes.begin(); it != primitive.attributes.end();)
                it = isJointsOrWeights(it->first) ? primitive.attributes.erase(it) : std::next(it);
            auto position = primitive.attributes.find("POSITION");
            if (position == primitive.attributes.end()) {
                warn(what + " has no POSITION; it is left without joints");
                continue;
            }
            const size_t count = model.accessors[size_t(position->second)].count;
            std::vector<uint8_t> weights(4 * count, 0);
            for (size_t i = 0; i < count; ++i) weights[4 * i] = 255;
            int joints_accessor;
            if (joint_type == kUByte) {
                std::vector<uint8_t> joints(4 * count, 0);
                for (size_t i = 0; i < count; ++i) joints[4 * i] = uint8_t(static_joint);
                joints_accessor = appendAccessor(model, pending_buffer, joints, kUByte, TINYGLTF_TYPE_VEC4, false,
                                                 kArrayBuffer, false);
            } else {
                std::vector<uint16_t> joints(4 * count, 0);
                for (size_t i = 0; i < count; ++i) joints[4 * i] = uint16_t(static_joint);
                joints_accessor = appendAccessor(model, pending_buffer, joints, kUShort, TINYGLTF_TYPE_VEC4, false,
                                                 kArrayBuffer, false);
            }
            const int weights_accessor =
                appendAccessor(model, pending_buffer, weights, kUByte, TINYGLTF_TYPE_VEC4, true, kArrayBuffer, false);
            primitive.attributes["JOINTS_0"] = joints_accessor;
            primitive.attributes["WEIGHTS_0"] = weights_accessor;
            skin_accessors.insert(joints_accessor);
            skin_accessors.insert(weights_accessor);
        }
        // The static joint holds the rest pose; TRS animation of the node no longer moves these parts.
        bool node_animated = false;
        for (const tinygltf::Animation& animation : model.animations)
            for (const tinygltf::AnimationChannel& channel : animation.channels)
                node_animated |= channel.target_node == node_index && channel.target_path != "weights";
        if (node_animated)
            warn(node_label + ": the primitives that were not solved stay at the rest pose; "
                 "the node's own animation no longer moves them");
    }

    // The mesh has no morph targets left.
    for (tinygltf::Primitive& primitive : mesh.primitives) {
        primitive.targets.clear();
        if (primitive.mode < 0) primitive.mode = TINYGLTF_MODE_TRIANGLES;  // tinygltf's "unset"
    }
    mesh.weights.clear();
    if (mesh.extras.IsObject() && mesh.extras.Has("targetNames")) {
        tinygltf::Value::Object extras = mesh.extras.Get<tinygltf::Value::Object>();
        extras.erase("targetNames");
        mesh.extras = extras.empty() ? tinygltf::Value() : tinygltf::Value(std::move(extras));
    }
    model.nodes[size_t(node_index)].weights.clear();
    for (tinygltf::Animation& animation : model.animations)
        animation.channels.erase(std::remove_if(animation.channels.begin(), animation.channels.end(),
                                                [&](const tinygltf::AnimationChannel& channel) {
                                                    return channel.target_node == node_index &&
                                                           channel.target_path == "weights";
                                                }),
                                 animation.channels.end());
    {
        Status status = addResidualTargets(node_index, mesh, ordered, dequantizes, node_label);
        if (!status.ok) return status;
    }

    // A skinned mesh ignores its node's transform (the joints carry the world pose), so a node whose transform
    // places nothing else drops it and its translation, rotation and scale channels, which viewers and validators
    // would flag. It stays where something else depends on it: children, a camera, an extension (a light), a skin
    // that has the node as a joint; and where it mirrors (negative determinant, or a scale channel that may):
    // engines take the winding order of the triangles from the sign of the node's global determinant, skinned
    // or not, and the skin mirrors the vertices as the node did, so without it every face would turn inside out.
    {
        tinygltf::Node& node = model.nodes[size_t(node_index)];
        // A scale channel may mirror, unless it is LINEAR or STEP with every key component above 0: then no
        // component changes sign between keys (a CUBICSPLINE tangent may overshoot through 0).
        bool scale_may_mirror = false;
        for (const tinygltf::Animation& animation : model.animations)
            for (const tinygltf::AnimationChannel& channel : animation.channels) {
                if (channel.target_node != node_index || channel.target_path != "scale") continue;
                if (channel.sampler < 0 || size_t(channel.sampler) >= animation.samplers.size()) {
                    scale_may_mirror = true;
                    continue;
                }
                const tinygltf::AnimationSampler& sampler = animation.samplers[size_t(channel.sampler)];
                std::vector<double> keys;
                int components = 0;
                std::string error;
                scale_may_mirror |= sampler.interpolation == "CUBICSPLINE" ||
                                    !readAccessor(model, sampler.output, keys, components, error) ||
                                    !std::all_of(keys.begin(), keys.end(), [](double v) { return v > 0; });
            }
        bool mirrors = scale_may_mirror;
        if (node.matrix.size() == 16)
            mirrors = Eigen::Map<const Eigen::Matrix4d>(node.matrix.data()).topLeftCorner<3, 3>().determinant() < 0;
        else if (node.scale.size() == 3)
            mirrors |= node.scale[0] * node.scale[1] * node.scale[2] < 0;
        bool joint = false;
        for (const tinygltf::Skin& other : model.skins)
            joint |= std::find(other.joints.begin(), other.joints.end(), node_index) != other.joints.end();
        if (node.children.empty() && node.camera < 0 && node.extensions.empty() && !joint && !mirrors) {
            node.translation.clear();
            node.rotation.clear();
            node.scale.clear();
            node.matrix.clear();
            for (tinygltf::Animation& animation : model.animations)
                animation.channels.erase(
                    std::remove_if(animation.channels.begin(), animation.channels.end(),
                                   [&](const tinygltf::AnimationChannel& channel) {
                                       return channel.target_node == node_index &&
                                              (channel.target_path == "translation" || channel.target_path == "rotation" ||
                                               channel.target_path == "scale");
                                   }),
                    animation.channels.end());
        }
    }

    skin.inverseBindMatrices = appendAccessor(model, pending_buffer, ibm_values, kFloat, TINYGLTF_TYPE_MAT4, false, -1, false);
    ibm_accessors.insert(skin.inverseBindMatrices);
    model.skins.push_back(skin);
    model.nodes[size_t(node_index)].skin = int(model.skins.size()) - 1;

    // Show the skeleton in every scene that shows the node (scene 0 if none does).
    bool shown = false;
    for (tinygltf::Scene& gltf_scene : model.scenes) {
        std::vector<int> stack(gltf_scene.nodes.begin(), gltf_scene.nodes.end());
        std::set<int> seen;
        bool contains = false;
        while (!stack.empty() && !contains) {
            const int n = stack.back();
            stack.pop_back();
            if (n < 0 || size_t(n) >= model.nodes.size() || !seen.insert(n).second) continue;
            contains = n == node_index;
            for (int child : model.nodes[size_t(n)].children) stack.push_back(child);
        }
        if (contains) {
            gltf_scene.nodes.push_back(skeleton_index);
            shown = true;
        }
    }
    if (!shown && !model.scenes.empty()) model.scenes[0].nodes.push_back(skeleton_index);
    return Status{};
}

Status Exporter::addAnimation(size_t m, const std::vector<BoneKeys>& bones, const std::vector<int>& bone_nodes,
                              const std::vector<int>& joint_nodes) {
    const AnimatedMesh& mesh = scene.meshes[m];
    for (const ClipRange& clip : mesh.clips) {
        if (size_t(clip.animation) >= model.animations.size()) {
            if (scene.document)
                return Status::error(mesh.label + ": clip " + quote(clip.name) + " names animation " +
                                     std::to_string(clip.animation) + ", but the file has " +
                                     std::to_string(model.animations.size()));
            model.animations.resize(size_t(clip.animation) + 1);
        }
        tinygltf::Animation& animation = model.animations[size_t(clip.animation)];
        if (!scene.document && animation.name.empty()) animation.name = clip.name;
        const size_t first = size_t(clip.first_frame), count = size_t(clip.frame_count);
        std::vector<float> times(count);
        for (size_t k = 0; k < count; ++k) times[k] = mesh.times(Eigen::Index(first + k));
        const int input = appendAccessor(model, pending_buffer, times, kFloat, TINYGLTF_TYPE_SCALAR, false, -1, true);
        animation_accessors.insert(input);
        const std::string interpolation = clip.step ? "STEP" : "LINEAR";
        auto addChannel = [&](int node, const char* path_name, const std::vector<float>& values, int type) {
            const int output = appendAccessor(model, pending_buffer, values, kFloat, type, false, -1, false);
            animation_accessors.insert(output);
            if (std::string(path_name) == "rotation") rotation_accessors.insert(output);
            if (std::string(path_name) == "scale") scale_accessors.insert(output);
            if (std::string(path_name) == "translation") translation_accessors.insert(output);
            tinygltf::AnimationSampler sampler;
            sampler.input = input;
            sampler.output = output;
            sampler.interpolation = interpolation;
            animation.samplers.push_back(sampler);
            tinygltf::AnimationChannel channel;
            channel.sampler = int(animation.samplers.size()) - 1;
            channel.target_node = node;
            channel.target_path = path_name;
            animation.channels.push_back(channel);
        };
        for (size_t j = 0; j < bones.size(); ++j) {
            const BoneKeys& bone = bones[j];
            std::vector<float> translation, rotation, scale, joint_rotation;
            bool scaled = false, twisted = false;
            for (size_t k = first; k < first + count; ++k) {
                for (int r = 0; r < 3; ++r) translation.push_back(float(bone.translation[k](r)));
                for (int r = 0; r < 4; ++r) rotation.push_back(float(bone.rotation[k].coeffs()(r)));  // x y z w
                for (int r = 0; r < 3; ++r) scale.push_back(float(bone.scale[k](r)));
                for (int r = 0; r < 4; ++r) joint_rotation.push_back(float(bone.joint_rotation[k].coeffs()(r)));
                // A channel is left out only where its keys stay at the node's own value, which engines show then.
                scaled |= (bone.scale[k] - bone.rest_scale).cwiseAbs().maxCoeff() > kDefaultTolerance;
                twisted |= (bone.rest_joint_rotation.conjugate() * bone.joint_rotation[k]).vec().norm() > kDefaultTolerance;
            }
            addChannel(bone_nodes[j], "translation", translation, TINYGLTF_TYPE_VEC3);
            addChannel(bone_nodes[j], "rotation", rotation, TINYGLTF_TYPE_VEC4);
            if (scaled && !settings.rigid) addChannel(bone_nodes[j], "scale", scale, TINYGLTF_TYPE_VEC3);
            if (twisted && !settings.rigid) addChannel(joint_nodes[j], "rotation", joint_rotation, TINYGLTF_TYPE_VEC4);
        }
    }
    return Status{};
}

// Whether instance m has residual morph targets that fit it.
bool hasResidualTargets(const AnimatedMesh& mesh, const Skinning& skinning) {
    return hasTargets(skinning, mesh.times.size(), mesh.rest.cols());
}

// The residual morph targets of the node's solved instances (`ordered`, in primitive order; dequantize[o] maps
// instance o's stored POSITION to its original one): every primitive of a mesh has the same targets (glTF), so
// instance o's targets take slots offset_o .. offset_o + R_o of every primitive, zeros where the primitive is
// another's. Their weights are one channel per clip on the node, at the joints' key times, which the instances
// of a node share (they follow the node's channels). Positions: floats in the primitive's own space (with
// EXT_meshopt_compression in fixed point, residualTargetGrid).
Status Exporter::addResidualTargets(int node_index, tinygltf::Mesh& mesh, const std::vector<size_t>& ordered,
                                    const std::vector<Matrix4d>& dequantize, const std::string& node_label) {
    std::vector<int> offset(ordered.size(), 0), owner(mesh.primitives.size(), -1);
    int total = 0;
    const AnimatedMesh* timeline = nullptr;
    for (size_t o = 0; o < ordered.size(); ++o) {
        const AnimatedMesh& am = scene.meshes[ordered[o]];
        const Skinning& skinning = skinnings[ordered[o]];
        offset[o] = total;
        if (!hasResidualTargets(am, skinning)) continue;
        if (settings.compression == Compression::draco)
            return Status::error(am.label + ": residual morph targets cannot be written with Draco (it stores the "
                                            "vertices in its own order, which the targets would have to follow)");
        if (timeline && (timeline->times.size() != am.times.size() || timeline->times != am.times ||
                         timeline->clips.size() != am.clips.size()))
            return Status::error(am.label + ": its key times differ from " + timeline->label +
                                 "'s; residual morph targets are animated per node, at one set of key times");
        timeline = timeline ? timeline : &am;
        owner[size_t(inst_prim[ordered[o]])] = int(o);
        total += int(skinning.target_weights.cols());
    }
    if (total == 0) return Status{};
    for (size_t p = 0; p < mesh.primitives.size(); ++p) {
        tinygltf::Primitive& primitive = mesh.primitives[p];
        auto position = primitive.attributes.find("POSITION");
        if (position == primitive.attributes.end())
            return Status::error(node_label + " primitive " + std::to_string(p) +
                                 ": has no POSITION, so it cannot take the other primitives' residual morph targets");
        const size_t count = model.accessors[size_t(position->second)].count;
        primitive.targets.assign(size_t(total), {});
        // Meshopt stores the owner's targets in fixed point on the grid the fit rounded them to, so the filter
        // keeps them.
        const double owner_step =
            owner[p] >= 0 ? residualTargetGrid(scene.meshes[ordered[size_t(owner[p])]], settings).step : 0.0;
        for (int slot = 0; slot < total; ++slot) {
            std::vector<float> values(3 * count, 0.0f);
            if (owner[p] >= 0 && slot >= offset[size_t(owner[p])] &&
                slot < offset[size_t(owner[p])] + int(skinnings[ordered[size_t(owner[p])]].target_weights.cols())) {
                const size_t o = size_t(owner[p]), m = ordered[o];
                const Eigen::Matrix3d to_stored =
                    (scene.meshes[m].bind * dequantize[o]).topLeftCorner<3, 3>().inverse();
                const std::vector<uint32_t>& order = stats.vertex_order[m];
                const int r = slot - offset[o];
                for (size_t n = 0; n < count; ++n) {
                    const Eigen::Index i = order.empty() ? Eigen::Index(n) : Eigen::Index(order[n]);
                    const Vector3d t = to_stored * skinnings[m].targets.block<3, 1>(3 * r, i).cast<double>();
                    for (int a = 0; a < 3; ++a) values[3 * n + size_t(a)] = float(t(a));
                }
            }
            if (!std::all_of(values.begin(), values.end(), [](float v) { return std::isfinite(v); }))
                return Status::error(node_label + " primitive " + std::to_string(p) + ": residual morph target " +
                                     std::to_string(slot) + " is not finite");
            // With --quantize-mesh the targets are whole position units (residualTargetGrid): BYTE or SHORT where
            // they fit (KHR_mesh_quantization), else floats (a collapse can need rest displacements of several
            // times the mesh's size).
            float largest = 0;
            bool whole = settings.quantize_mesh;
            for (float v : values) {
                largest = std::max(largest, std::abs(v));
                whole = whole && std::abs(v - std::round(v)) < 1e-2f;
            }
            const int component = whole && largest <= 127.0f ? kByte : whole && largest <= 32767.0f ? kShort : kFloat;
            // Mostly zeros (the key corrections): a sparse accessor, where its indices and values take less than the
            // dense data would (with meshopt, a quarter of it: the codec packs runs of zeros into a few bits; the
            // sparse indices are then UNSIGNED_INT, whose byte columns the codec's deltas suit).
            const bool meshopt = settings.compression == Compression::meshopt;
            const size_t element = component == kByte ? 3 : component == kShort ? 6 : 12;
            size_t nonzero = 0;
            for (size_t n = 0; n < count; ++n)
                nonzero += values[3 * n] != 0 || values[3 * n + 1] != 0 || values[3 * n + 2] != 0;
            const size_t dense_bytes = count * ((element + 3) / 4 * 4);
            const size_t sparse_bytes = nonzero * (element + (narrowSparseIndices(count, meshopt) ? 2 : 4));
            const bool sparse = sparse_bytes * (meshopt ? 4 : 1) < dense_bytes;
            const int accessor =
                sparse ? (component == kByte    ? appendSparseVec3<int8_t>(model, pending_buffer, values, kByte, meshopt)
                          : component == kShort ? appendSparseVec3<int16_t>(model, pending_buffer, values, kShort, meshopt)
                                                : appendSparseVec3<float>(model, pending_buffer, values, kFloat, meshopt))
                : component == kByte  ? appendWholeVec3<int8_t>(model, pending_buffer, values, kByte)
                : component == kShort ? appendWholeVec3<int16_t>(model, pending_buffer, values, kShort)
                : appendAccessor(model, pending_buffer, values, kFloat, TINYGLTF_TYPE_VEC3, false, kArrayBuffer, true);
            primitive.targets[size_t(slot)]["POSITION"] = accessor;
            target_accessors.insert(accessor);
            if (owner[p] >= 0) target_steps[accessor] = owner_step;
        }
    }
    // No clip playing: the skin alone, as at rest, but for targets with a default weight (the still pose's
    // corrections, Skinning::target_defaults).
    mesh.weights.assign(size_t(total), 0.0);
    for (size_t o = 0; o < ordered.size(); ++o) {
        const Skinning& skinning = skinnings[ordered[o]];
        if (!hasResidualTargets(scene.meshes[ordered[o]], skinning)) continue;
        for (Eigen::Index r = 0; r < skinning.target_weights.cols(); ++r)
            mesh.weights[size_t(offset[o] + r)] = targetDefault(skinning, r);
    }
    for (const ClipRange& clip : timeline->clips) {
        if (clip.animation < 0 || size_t(clip.animation) >= model.animations.size())
            return Status::error(timeline->label + ": clip " + quote(clip.name) + " names no animation of the output");
        tinygltf::Animation& animation = model.animations[size_t(clip.animation)];
        const size_t first = size_t(clip.first_frame), frames = size_t(clip.frame_count);
        std::vector<float> times(frames), weights;
        weights.reserve(frames * size_t(total));
        for (size_t k = first; k < first + frames; ++k) {
            times[k - first] = timeline->times(Eigen::Index(k));
            for (size_t o = 0; o < ordered.size(); ++o) {
                const size_t m = ordered[o];
                if (!hasResidualTargets(scene.meshes[m], skinnings[m])) continue;
                for (Eigen::Index r = 0; r < skinnings[m].target_weights.cols(); ++r)
                    weights.push_back(float(skinnings[m].target_weights(Eigen::Index(k), r)));
            }
        }
        tinygltf::AnimationSampler sampler;
        sampler.input = appendAccessor(model, pending_buffer, times, kFloat, TINYGLTF_TYPE_SCALAR, false, -1, true);
        sampler.output = appendAccessor(model, pending_buffer, weights, kFloat, TINYGLTF_TYPE_SCALAR, false, -1, false);
        sampler.interpolation = clip.step ? "STEP" : "LINEAR";
        animation_accessors.insert(sampler.input);
        animation_accessors.insert(sampler.output);
        animation.samplers.push_back(sampler);
        tinygltf::AnimationChannel channel;
        channel.sampler = int(animation.samplers.size()) - 1;
        channel.target_node = node_index;
        channel.target_path = "weights";
        animation.channels.push_back(channel);
    }
    return Status{};
}

Status Exporter::rebuildBuffers() {
    // Every accessor still referenced, and how: vertex attributes need 4-byte aligned elements.
    std::set<int> live, attributes, indices;
    for (const tinygltf::Mesh& mesh : model.meshes)
        for (const tinygltf::Primitive& primitive : mesh.primitives) {
            for (const auto& attribute : primitive.attributes) attributes.insert(attribute.second);
            for (const auto& target : primitive.targets)
                for (const auto& attribute : target) attributes.insert(attribute.second);
            if (primitive.indices >= 0) indices.insert(primitive.indices);
        }
    for (const tinygltf::Node& node : model.nodes) {
        auto it = node.extensions.find("EXT_mesh_gpu_instancing");
        if (it != node.extensions.end() && it->second.Has("attributes"))
            for (const std::string& key : it->second.Get("attributes").Keys())
                attributes.insert(it->second.Get("attributes").Get(key).GetNumberAsInt());
    }
    live.insert(attributes.begin(), attributes.end());
    live.insert(indices.begin(), indices.end());
    for (const tinygltf::Skin& skin : model.skins)
        if (skin.inverseBindMatrices >= 0) live.insert(skin.inverseBindMatrices);
    for (const tinygltf::Animation& animation : model.animations)
        for (const tinygltf::AnimationSampler& sampler : animation.samplers) {
            live.insert(sampler.input);
            live.insert(sampler.output);
        }
    for (int a : live)
        if (a < 0 || size_t(a) >= model.accessors.size())
            return Status::error("accessor " + std::to_string(a) + " is referenced but does not exist");

    tinygltf::Model out_data;  // only buffers and views are used
    out_data.buffers.emplace_back();
    auto viewRange = [&](int view_index, size_t offset, size_t size, const unsigned char*& p,
                         const std::string& what) -> Status {
        if (view_index < 0 || size_t(view_index) >= model.bufferViews.size())
            return Status::error(what + ": buffer view " + std::to_string(view_index) + " does not exist");
        const tinygltf::BufferView& view = model.bufferViews[size_t(view_index)];
        if (view.buffer < 0 || size_t(view.buffer) >= model.buffers.size())
            return Status::error(what + ": buffer " + std::to_string(view.buffer) + " does not exist");
        const std::vector<unsigned char>& data = model.buffers[size_t(view.buffer)].data;
        if (offset + size > view.byteLength || view.byteOffset + view.byteLength > data.size())
            return Status::error(what + ": data lies outside buffer view " + std::to_string(view_index));
        p = data.data() + view.byteOffset + offset;
        return Status{};
    };

    std::map<int, int> accessor_map, view_map;  // old -> new
    std::vector<tinygltf::Accessor> accessors;
    // The joint channels' keys share one view per kind (times, translations, rotations, scales) instead of
    // a view each: with hundreds of bones the views' JSON (and with meshopt each view's codec header and
    // tail) outweighed the keys themselves (horse-collapse at 256 bones: 211 KB of views for 393 KB of keys).
    // Sparse accessors' indices and values share one view per kind too (key corrections: one sparse target per key,
    // two views each otherwise).
    enum Use { kData, kSparseIndices, kSparseValues };
    struct SharedView {
        std::vector<unsigned char> bytes;
        std::vector<std::pair<size_t, Use>> users;  // indices into `accessors`, and which of its views
        size_t append(const unsigned char* p, size_t elements, size_t element, size_t stride, size_t component) {
            bytes.resize((bytes.size() + component - 1) / component * component, 0);
            const size_t offset = bytes.size();
            for (size_t e = 0; e < elements; ++e) bytes.insert(bytes.end(), p + e * stride, p + e * stride + element);
            return offset;
        }
    };
    // (kind, component type, type) -> view; kind: channelKind, or -1 / -2 for sparse indices / values
    std::map<std::tuple<int, int, int>, SharedView> shared_views;
    for (int a : live) {
        tinygltf::Accessor accessor = model.accessors[size_t(a)];
        const std::string what = "accessor " + std::to_string(a);
        const size_t element = elementSize(accessor);
        if (accessor.bufferView >= 0) {
            const tinygltf::BufferView& view = model.bufferViews[size_t(accessor.bufferView)];
            const size_t stride = view.byteStride ? view.byteStride : element;
            const size_t extent = accessor.count ? (accessor.count - 1) * stride + element : 0;
            const unsigned char* p = nullptr;
            Status status = viewRange(accessor.bufferView, accessor.byteOffset, extent, p, what);
            if (!status.ok) return status;
            if (animation_accessors.count(a) && !accessor.sparse.isSparse) {
                // channelKind 0 here: key times
                SharedView& shared = shared_views[{channelKind(a), accessor.componentType, accessor.type}];
                const size_t component = size_t(tinygltf::GetComponentSizeInBytes(uint32_t(accessor.componentType)));
                accessor.byteOffset = shared.append(p, accessor.count, element, stride, component);
                shared.users.emplace_back(accessors.size(), kData);  // its view is appended after the loop
            } else {
                const bool attribute = attributes.count(a) > 0;
                const size_t new_stride = attribute ? (element + 3) / 4 * 4 : element;
                std::vector<unsigned char> bytes(accessor.count * new_stride, 0);
                for (size_t e = 0; e < accessor.count; ++e) std::memcpy(&bytes[e * new_stride], p + e * stride, element);
                const int target = attribute ? kArrayBuffer : indices.count(a) ? kElementArrayBuffer : 0;
                accessor.bufferView = appendView(out_data, 0, bytes.data(), bytes.size(), target,
                                                 new_stride != element ? new_stride : 0);
                accessor.byteOffset = 0;
            }
        }
        if (accessor.sparse.isSparse) {
            const size_t count = size_t(accessor.sparse.count);
            const size_t index_size =
                size_t(tinygltf::GetComponentSizeInBytes(uint32_t(accessor.sparse.indices.componentType)));
            const unsigned char* p = nullptr;
            Status status = viewRange(accessor.sparse.indices.bufferView, size_t(accessor.sparse.indices.byteOffset),
                                      count * index_size, p, what + " sparse indices");
            if (!status.ok) return status;
            SharedView& indices_view = shared_views[{-1, accessor.sparse.indices.componentType, TINYGLTF_TYPE_SCALAR}];
            accessor.sparse.indices.byteOffset = int(indices_view.append(p, count, index_size, index_size, index_size));
            indices_view.users.emplace_back(accessors.size(), kSparseIndices);
            status = viewRange(accessor.sparse.values.bufferView, size_t(accessor.sparse.values.byteOffset),
                               count * element, p, what + " sparse values");
            if (!status.ok) return status;
            SharedView& values_view = shared_views[{-2, accessor.componentType, accessor.type}];
            const size_t component = size_t(tinygltf::GetComponentSizeInBytes(uint32_t(accessor.componentType)));
            accessor.sparse.values.byteOffset = int(values_view.append(p, count, element, element, component));
            values_view.users.emplace_back(accessors.size(), kSparseValues);
        }
        accessor_map[a] = int(accessors.size());
        accessors.push_back(accessor);
    }
    for (const auto& entry : shared_views) {
        const int view = appendView(out_data, 0, entry.second.bytes.data(), entry.second.bytes.size(), 0);
        for (const auto& [user, use] : entry.second.users)
            (use == kData ? accessors[user].bufferView
                          : use == kSparseIndices ? accessors[user].sparse.indices.bufferView
                                                  : accessors[user].sparse.values.bufferView) = view;
    }

    // Draco-compressed primitives name their data by buffer view.
    for (tinygltf::Mesh& mesh : model.meshes)
        for (tinygltf::Primitive& primitive : mesh.primitives) {
            auto it = primitive.extensions.find("KHR_draco_mesh_compression");
            if (it == primitive.extensions.end() || !it->second.IsObject() || !it->second.Has("bufferView")) continue;
            const int old_view = it->second.Get("bufferView").GetNumberAsInt();
            if (!view_map.count(old_view)) {
                const unsigned char* p = nullptr;
                const size_t size = size_t(old_view) < model.bufferViews.size() ? model.bufferViews[size_t(old_view)].byteLength : 0;
                Status status = viewRange(old_view, 0, size, p, "KHR_draco_mesh_compression");
                if (!status.ok) return status;
                view_map[old_view] = appendView(out_data, 0, p, size, 0);
            }
            tinygltf::Value::Object object = it->second.Get<tinygltf::Value::Object>();
            object["bufferView"] = tinygltf::Value(view_map[old_view]);
            it->second = tinygltf::Value(std::move(object));
        }

    // Images: bytes of buffer-view images are copied; external and data: images are embedded when
    // the output must be self-contained (GLB) or when the URI would not resolve next to the output.
    const fs::path out_folder = fs::path(path).parent_path();
    for (size_t i = 0; i < model.images.size(); ++i) {
        tinygltf::Image& image = model.images[i];
        const std::string what = "image " + std::to_string(i) + (image.name.empty() ? "" : " " + quote(image.name));
        const bool data_uri = image.uri.rfind("data:", 0) == 0;
        if (image.bufferView >= 0) {
            const int old_view = image.bufferView;
            if (!view_map.count(old_view)) {
                const unsigned char* p = nullptr;
                const size_t size = size_t(old_view) < model.bufferViews.size() ? model.bufferViews[size_t(old_view)].byteLength : 0;
                Status status = viewRange(old_view, 0, size, p, what);
                if (!status.ok) return status;
                view_map[old_view] = appendView(out_data, 0, p, size, 0);
                settleMimeType(image, std::vector<unsigned char>(p, p + std::min<size_t>(size, 16)), what);
            }
            image.bufferView = view_map[old_view];
            image.uri.clear();
            continue;
        }
        if (data_uri) continue;  // self-contained already
        std::vector<unsigned char> bytes;
        if (image.as_is && !image.image.empty()) bytes = image.image;
        if (!image.uri.empty()) {
            const std::string decoded = percentDecode(image.uri);
            std::error_code ec;
            if (!settings.binary && fs::exists(out_folder / decoded, ec)) {
                // Resolves next to the output (the same file when writing into the input folder).
                continue;
            }
            if (bytes.empty() && !readFile(fs::path(base_dir) / decoded, bytes)) bytes.clear();
            if (bytes.empty()) {
                warn(what + ": cannot read " + quote(image.uri) + "; the output refers to it unchanged");
                continue;
            }
        }
        if (bytes.empty()) {
            warn(what + " has no data; it is written without a source");
            continue;
        }
        settleMimeType(image, bytes, what);
        if (settings.binary) {
            image.bufferView = appendView(out_data, 0, bytes.data(), bytes.size(), 0);
            image.uri.clear();
        } else {
            image.uri = "data:" + image.mimeType + ";base64," + base64(bytes);
        }
    }

    // Re-index the references.
    auto remap = [&](int a) { return a < 0 ? a : accessor_map.at(a); };
    for (tinygltf::Mesh& mesh : model.meshes)
        for (tinygltf::Primitive& primitive : mesh.primitives) {
            for (auto& attribute : primitive.attributes) attribute.second = remap(attribute.second);
            for (auto& target : primitive.targets)
                for (auto& attribute : target) attribute.second = remap(attribute.second);
            primitive.indices = remap(primitive.indices);
        }
    for (tinygltf::Node& node : model.nodes) {
        auto it = node.extensions.find("EXT_mesh_gpu_instancing");
        if (it == node.extensions.end() || !it->second.Has("attributes")) continue;
        tinygltf::Value::Object object = it->second.Get<tinygltf::Value::Object>();
        tinygltf::Value::Object mapped;
        for (const std::string& key : it->second.Get("attributes").Keys())
            mapped[key] = remapIndexValue(it->second.Get("attributes").Get(key), remap);
        object["attributes"] = tinygltf::Value(std::move(mapped));
        it->second = tinygltf::Value(std::move(object));
    }
    for (tinygltf::Skin& skin : model.skins) skin.inverseBindMatrices = remap(skin.inverseBindMatrices);
    for (tinygltf::Animation& animation : model.animations)
        for (tinygltf::AnimationSampler& sampler : animation.samplers) {
            sampler.input = remap(sampler.input);
            sampler.output = remap(sampler.output);
        }
    auto remapSet = [&](std::set<int>& set) {
        std::set<int> mapped;
        for (int a : set)
            if (accessor_map.count(a)) mapped.insert(accessor_map.at(a));
        set = mapped;
    };
    for (std::set<int>* set : {&skin_accessors, &animation_accessors, &ibm_accessors, &geometry_accessors,
                               &target_accessors, &rotation_accessors, &scale_accessors, &translation_accessors, &draco_accessors})
        remapSet(*set);
    std::map<int, double> steps;
    for (const auto& [a, step] : target_steps)
        if (accessor_map.count(a)) steps[accessor_map.at(a)] = step;
    target_steps = std::move(steps);

    model.accessors = std::move(accessors);
    model.bufferViews = std::move(out_data.bufferViews);
    model.buffers.clear();
    if (!out_data.buffers[0].data.empty()) {
        while (out_data.buffers[0].data.size() % 4) out_data.buffers[0].data.push_back(0);
        model.buffers.push_back(std::move(out_data.buffers[0]));
    }
    return Status{};
}

// POSITION accessors (of primitives and morph targets) must have min and max. An input may lack them (tinygltf
// and three.js read it anyway); the output gets the bounds of its data, so that it passes the validator.
Status Exporter::boundPositions() {
    std::set<int> positions;
    for (const tinygltf::Mesh& mesh : model.meshes)
        for (const tinygltf::Primitive& primitive : mesh.primitives) {
            auto it = primitive.attributes.find("POSITION");
            if (it != primitive.attributes.end()) positions.insert(it->second);
            for (const auto& target : primitive.targets) {
                auto t = target.find("POSITION");
                if (t != target.end()) positions.insert(t->second);
            }
        }
    for (int index : positions) {
        if (index < 0 || size_t(index) >= model.accessors.size()) continue;
        tinygltf::Accessor& accessor = model.accessors[size_t(index)];
        const size_t components = size_t(tinygltf::GetNumComponentsInType(uint32_t(accessor.type)));
        if (accessor.minValues.size() == components && accessor.maxValues.size() == components) continue;
        std::vector<double> values;
        int read_components = 0;
        std::string error;
        if (!readAccessor(model, index, values, read_components, error, true))
            return Status::error("POSITION " + error);
        accessor.minValues.assign(components, 0.0);
        accessor.maxValues.assign(components, 0.0);
        for (size_t e = 0; e < values.size(); ++e) {
            const size_t c = e % components;
            if (e < components || values[e] < accessor.minValues[c]) accessor.minValues[c] = values[e];
            if (e < components || values[e] > accessor.maxValues[c]) accessor.maxValues[c] = values[e];
        }
    }
    return Status{};
}

// ---------------------------------------------------------------------------------------------
// KHR_mesh_quantization, triangle order, Draco
// ---------------------------------------------------------------------------------------------

Status Exporter::quantizeGeometry(tinygltf::Primitive& primitive, const std::string& what, Matrix4d& dequantize) {
    std::string error;
    std::vector<double> values;
    int components = 0;
    {
        const int index = primitive.attributes.at("POSITION");
        if (!readAccessor(model, index, values, components, error)) return Status::error(what + ": POSITION " + error);
        if (components != 3) return Status::error(what + ": POSITION is not VEC3");
        Vector3d lo = Vector3d::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
        for (size_t e = 0; e + 2 < values.size(); e += 3) {
            const Vector3d p(values[e], values[e + 1], values[e + 2]);
            if (!p.allFinite()) return Status::error(what + ": POSITION " + std::to_string(e / 3) + " is not finite");
            lo = lo.cwiseMin(p);
            hi = hi.cwiseMax(p);
        }
        if (values.empty()) lo = hi = Vector3d::Zero();
        const PositionGrid grid(lo, hi, settings.position_bits);
        const double step = grid.step;
        std::vector<uint16_t> q(values.size());
        for (size_t e = 0; e < values.size(); ++e) q[e] = grid.index(values[e], int(e % 3));
        if (settings.position_bits <= 8) {  // unsigned bytes: half the size (4 instead of 8 with padding)
            const std::vector<uint8_t> narrow(q.begin(), q.end());
            primitive.attributes["POSITION"] =
                appendAccessor(model, pending_buffer, narrow, kUByte, TINYGLTF_TYPE_VEC3, false, kArrayBuffer, true);
        } else {
            primitive.attributes["POSITION"] =
                appendAccessor(model, pending_buffer, q, kUShort, TINYGLTF_TYPE_VEC3, false, kArrayBuffer, true);
        }
        Eigen::Affine3d d = Eigen::Affine3d::Identity();
        d.translate(lo);
        d.scale(step);
        dequantize = d.matrix();
    }
    // Unit vectors as normalized bytes (1/254 steps, below what shading shows).
    for (const char* name : {"NORMAL", "TANGENT"}) {
        auto it = primitive.attributes.find(name);
        if (it == primitive.attributes.end() || model.accessors[size_t(it->second)].componentType != kFloat) continue;
        const int type = model.accessors[size_t(it->second)].type;
        if (!readAccessor(model, it->second, values, components, error)) return Status::error(what + ": " + name + " " + error);
        std::vector<int8_t> q(values.size());
        for (size_t e = 0; e < values.size(); ++e)
            q[e] = int8_t(std::clamp(std::round((std::isfinite(values[e]) ? values[e] : 0.0) * 127.0), -127.0, 127.0));
        it->second = appendAccessor(model, pending_buffer, q, kByte, type, true, kArrayBuffer, false);
    }
    // Texture coordinates in [0, 1] as normalized unsigned shorts; others stay float (no offset/scale
    // without KHR_texture_transform).
    for (auto& attribute : primitive.attributes) {
        if (attribute.first.rfind("TEXCOORD_", 0) != 0 || model.accessors[size_t(attribute.second)].componentType != kFloat)
            continue;
        if (!readAccessor(model, attribute.second, values, components, error))
            return Status::error(what + ": " + attribute.first + " " + error);
        if (!std::all_of(values.begin(), values.end(), [](double v) { return v >= 0.0 && v <= 1.0; })) continue;
        std::vector<uint16_t> q(values.size());
        for (size_t e = 0; e < values.size(); ++e) q[e] = uint16_t(std::round(values[e] * 65535.0));
        attribute.second = appendAccessor(model, pending_buffer, q, kUShort, TINYGLTF_TYPE_VEC2, true, kArrayBuffer, false);
    }
    return Status{};
}

Status Exporter::readTriangles(const tinygltf::Primitive& primitive, const std::string& what,
                               std::vector<uint32_t>& indices) {
    indices.clear();
    if (primitive.indices < 0 || (primitive.mode != TINYGLTF_MODE_TRIANGLES && primitive.mode != -1)) return Status{};
    std::vector<double> values;
    int components = 0;
    std::string error;
    if (!readAccessor(model, primitive.indices, values, components, error)) return Status::error(what + ": indices " + error);
    if (values.size() % 3 != 0) return Status{};
    const size_t V = model.accessors[size_t(primitive.attributes.at("POSITION"))].count;
    indices.resize(values.size());
    for (size_t e = 0; e < values.size(); ++e) {
        if (!(values[e] >= 0 && values[e] < double(V))) {  // left for the importer to reject
            indices.clear();
            return Status{};
        }
        indices[e] = uint32_t(values[e]);
    }
    return Status{};
}

void Exporter::writeTriangles(tinygltf::Primitive& primitive, const std::vector<uint32_t>& indices) {
    const size_t V = model.accessors[size_t(primitive.attributes.at("POSITION"))].count;
    if (model.accessors[size_t(primitive.indices)].componentType == kUInt || V > 65535) {
        primitive.indices = appendAccessor(model, pending_buffer, indices, kUInt, TINYGLTF_TYPE_SCALAR, false,
                                           kElementArrayBuffer, true);
    } else {
        const std::vector<uint16_t> narrow(indices.begin(), indices.end());
        primitive.indices = appendAccessor(model, pending_buffer, narrow, kUShort, TINYGLTF_TYPE_SCALAR, false,
                                           kElementArrayBuffer, true);
    }
}

Status Exporter::optimizeTriangles(tinygltf::Primitive& primitive, const std::string& what) {
    std::vector<uint32_t> indices;
    Status status = readTriangles(primitive, what, indices);
    if (!status.ok || indices.empty()) return status;
    meshoptOptimizeTriangles(indices, model.accessors[size_t(primitive.attributes.at("POSITION"))].count,
                             settings.reorder_vertices);
    writeTriangles(primitive, indices);
    return Status{};
}

// Vertices in the order the (already optimised) triangles first use them, every attribute and the indices
// permuted alike, as gltfpack does: the TRIANGLES codec and the attribute deltas then compress best
// (face-poses, 16 bones, --quantize-mesh, compressed bytes: indices 118 -> 59 KB, positions 124 -> 119,
// joints 34 -> 29, weights 63 -> 60). order[n] = the input vertex of output vertex n.
Status Exporter::reorderVertices(tinygltf::Primitive& primitive, const std::string& what, std::vector<uint32_t>& order) {
    order.clear();
    std::vector<uint32_t> indices;
    Status status = readTriangles(primitive, what, indices);
    if (!status.ok || indices.empty()) return status;
    const size_t V = model.accessors[size_t(primitive.attributes.at("POSITION"))].count;
    std::string error;
    order = meshoptVertexFetchOrder(indices, V);
    std::vector<uint32_t> new_index(V);
    for (size_t n = 0; n < V; ++n) new_index[order[n]] = uint32_t(n);
    for (uint32_t& index : indices) index = new_index[index];
    for (auto& attribute : primitive.attributes) {
        std::vector<unsigned char> raw;
        if (!readRawElements(model, attribute.second, raw, error))
            return Status::error(what + ": " + attribute.first + " " + error);
        tinygltf::Accessor accessor = model.accessors[size_t(attribute.second)];
        if (accessor.count != V) return Status::error(what + ": " + attribute.first + " does not have " + std::to_string(V) + " elements");
        const size_t element = elementSize(accessor);
        std::vector<unsigned char> permuted(raw.size());
        for (size_t n = 0; n < V; ++n) std::memcpy(&permuted[n * element], &raw[order[n] * element], element);
        accessor.bufferView = appendView(model, pending_buffer, permuted.data(), permuted.size(), kArrayBuffer);
        accessor.byteOffset = 0;
        accessor.sparse = tinygltf::Accessor().sparse;  // substituted into the dense copy
        model.accessors.push_back(accessor);
        const int copy = int(model.accessors.size()) - 1;
        if (skin_accessors.erase(attribute.second)) skin_accessors.insert(copy);
        attribute.second = copy;
    }
    writeTriangles(primitive, indices);
    return Status{};
}

// Draco quantization bits of a float attribute (0 = exact).
int dracoBits(const std::string& name, int position_bits) {
    if (name == "POSITION") return position_bits;
    if (name == "NORMAL") return kDracoNormalBits;
    if (name.rfind("TEXCOORD_", 0) == 0) return kDracoTexcoordBits;
    if (name.rfind("COLOR_", 0) == 0) return kDracoColorBits;
    return 0;
}

Status Exporter::compressDraco() {
    if (!dracoAvailable())
        return Status::error(path + ": could not write: --compress draco needs Draco (built with HYPERSKIN_WITH_DRACO=OFF)");
    for (const SolvedPrimitive& solved : solved_primitives) {
        tinygltf::Primitive& primitive = model.meshes[size_t(solved.mesh)].primitives[size_t(solved.primitive)];
        const std::string& what = solved.label;
        if (primitive.mode != TINYGLTF_MODE_TRIANGLES && primitive.mode != -1) {
            warn(what + ": not a triangle list; written without Draco compression (KHR_draco_mesh_compression "
                        "compresses triangles only)");
            continue;
        }
        const size_t V = model.accessors[size_t(primitive.attributes.at("POSITION"))].count;
        std::vector<uint32_t> indices;
        if (primitive.indices >= 0) {
            std::vector<double> values;
            int components = 0;
            std::string error;
            if (!readAccessor(model, primitive.indices, values, components, error))
                return Status::error(what + ": indices " + error);
            indices.assign(values.begin(), values.end());
        } else if (V % 3 == 0) {
            indices.resize(V);
            for (size_t i = 0; i < V; ++i) indices[i] = uint32_t(i);
        }
        if (indices.empty() || indices.size() % 3 != 0) {
            warn(what + ": no triangles; written without Draco compression");
            continue;
        }
        std::vector<DracoAttribute> attributes;
        bool encodable = true;
        for (const auto& [name, index] : primitive.attributes) {  // by name: deterministic ids
            const tinygltf::Accessor& accessor = model.accessors[size_t(index)];
            DracoAttribute a;
            a.name = name;
            a.component_type = accessor.componentType;
            a.components = tinygltf::GetNumComponentsInType(uint32_t(accessor.type));
            a.normalized = accessor.normalized;
            if (a.components < 1 || a.components > 4 || accessor.count != V) {
                warn(what + ": attribute " + name + " cannot be stored in Draco; the primitive is written uncompressed");
                encodable = false;
                break;
            }
            std::string error;
            if (!readRawElements(model, index, a.data, error)) return Status::error(what + ": " + name + " " + error);
            if (a.component_type == kFloat) a.quantization_bits = dracoBits(name, settings.position_bits);
            attributes.push_back(std::move(a));
        }
        if (!encodable) continue;
        // Compressed connectivity first; where Draco cannot decode what it wrote (a Draco 1.5.5 defect with
        // compressed connectivity and quantized attributes on some meshes), raw indices.
        std::vector<unsigned char> block, geometry_block;
        std::vector<DracoAttribute> decoded;
        Status status;
        for (bool compress_connectivity : {true, false}) {
            status = dracoEncode(attributes, indices, V, compress_connectivity, block);
            if (!status.ok) return Status::error(what + ": " + status.message);
            // Decode what is written: the accessors must describe the decoded data (count, min/max), and
            // vertex i must still be vertex i (the report compares vertex by vertex).
            decoded = attributes;
            for (DracoAttribute& a : decoded) a.data.clear();
            std::vector<uint32_t> decoded_indices;
            size_t decoded_count = 0;
            status = dracoDecode(block.data(), block.size(), decoded, decoded_indices, decoded_count);
            if (status.ok && (decoded_count != V || decoded_indices != indices))
                status = Status::error("Draco changed the vertex or triangle order (" + std::to_string(decoded_count) +
                                       " vertices, expected " + std::to_string(V) + ")");
            for (size_t a = 0; a < attributes.size() && status.ok; ++a)
                if (attributes[a].quantization_bits == 0 && decoded[a].data != attributes[a].data)
                    status = Status::error("Draco did not keep " + attributes[a].name + " exactly");
            if (!status.ok) continue;
            // The skin's share of the block: what JOINTS/WEIGHTS add to the same encoding without them.
            std::vector<DracoAttribute> geometry_only;
            for (const DracoAttribute& a : attributes)
                if (!isJointsOrWeights(a.name)) geometry_only.push_back(a);
            status = dracoEncode(geometry_only, indices, V, compress_connectivity, geometry_block);
            if (!status.ok) return Status::error(what + ": " + status.message);
            break;
        }
        if (!status.ok) return Status::error(what + ": the Draco block does not decode as written: " + status.message);

        const int view = appendView(model, pending_buffer, block.data(), block.size(), 0);
        tinygltf::Value::Object ids;
        for (size_t a = 0; a < attributes.size(); ++a) {
            const DracoAttribute& d = decoded[a];
            const int old_index = primitive.attributes.at(d.name);
            tinygltf::Accessor accessor = model.accessors[size_t(old_index)];
            accessor.bufferView = -1;
            accessor.byteOffset = 0;
            accessor.sparse = tinygltf::Accessor().sparse;
            if (!accessor.minValues.empty() || d.name == "POSITION") {
                const size_t component = size_t(tinygltf::GetComponentSizeInBytes(uint32_t(d.component_type)));
                accessor.minValues.assign(size_t(d.components), std::numeric_limits<double>::infinity());
                accessor.maxValues.assign(size_t(d.components), -std::numeric_limits<double>::infinity());
                for (size_t e = 0; e < V * size_t(d.components); ++e) {
                    const double v = readComponent(&d.data[e * component], d.component_type, false);
                    const size_t c = e % size_t(d.components);
                    accessor.minValues[c] = std::min(accessor.minValues[c], v);
                    accessor.maxValues[c] = std::max(accessor.maxValues[c], v);
                }
            }
            model.accessors.push_back(accessor);
            const int new_index = int(model.accessors.size()) - 1;
            skin_accessors.erase(old_index);
            primitive.attributes[d.name] = new_index;
            draco_accessors.insert(new_index);
            ids[d.name] = tinygltf::Value(d.unique_id);
        }
        tinygltf::Accessor index_accessor;
        const int old_type = primitive.indices >= 0 ? model.accessors[size_t(primitive.indices)].componentType : -1;
        index_accessor.componentType = old_type == kUByte || old_type == kUShort || old_type == kUInt ? old_type
                                       : V <= 65535                                                    ? kUShort
                                                                                                       : kUInt;
        index_accessor.type = TINYGLTF_TYPE_SCALAR;
        index_accessor.count = indices.size();
        model.accessors.push_back(index_accessor);
        primitive.indices = int(model.accessors.size()) - 1;
        draco_accessors.insert(primitive.indices);
        primitive.mode = TINYGLTF_MODE_TRIANGLES;

        tinygltf::Value::Object extension;
        extension["bufferView"] = tinygltf::Value(view);
        extension["attributes"] = tinygltf::Value(std::move(ids));
        primitive.extensions["KHR_draco_mesh_compression"] = tinygltf::Value(std::move(extension));
        draco_geometry_bytes += int64_t(geometry_block.size());
        draco_skin_bytes += std::max<int64_t>(0, int64_t(block.size()) - int64_t(geometry_block.size()));
    }
    return Status{};
}

// ---------------------------------------------------------------------------------------------
// EXT_meshopt_compression: every compressible buffer view, after the rebuild
// ---------------------------------------------------------------------------------------------

Status Exporter::compressMeshopt() {
    if (!meshoptAvailable())
        return Status::error(path + ": could not write: --compress meshopt needs meshoptimizer (built with "
                                    "HYPERSKIN_WITH_MESHOPT=OFF)");
    if (model.buffers.empty()) return Status{};
    // How each accessor is used: the mode follows from it (vertex data and animation: ATTRIBUTES;
    // indices: TRIANGLES for triangle lists, else INDICES).
    std::set<int> attributes, others;
    std::map<int, bool> index_triangles;  // index accessor -> every primitive using it is a triangle list
    for (const tinygltf::Mesh& mesh : model.meshes)
        for (const tinygltf::Primitive& primitive : mesh.primitives) {
            for (const auto& attribute : primitive.attributes) attributes.insert(attribute.second);
            for (const auto& target : primitive.targets)
                for (const auto& attribute : target) attributes.insert(attribute.second);
            if (primitive.indices >= 0) {
                const bool triangles = primitive.mode == TINYGLTF_MODE_TRIANGLES || primitive.mode == -1;
                auto it = index_triangles.find(primitive.indices);
                index_triangles[primitive.indices] = triangles && (it == index_triangles.end() || it->second);
            }
        }
    for (const tinygltf::Node& node : model.nodes) {
        auto it = node.extensions.find("EXT_mesh_gpu_instancing");
        if (it != node.extensions.end() && it->second.Has("attributes"))
            for (const std::string& key : it->second.Get("attributes").Keys())
                attributes.insert(it->second.Get("attributes").Get(key).GetNumberAsInt());
    }
    for (const tinygltf::Skin& skin : model.skins)
        if (skin.inverseBindMatrices >= 0) others.insert(skin.inverseBindMatrices);
    for (const tinygltf::Animation& animation : model.animations)
        for (const tinygltf::AnimationSampler& sampler : animation.samplers) {
            others.insert(sampler.input);
            others.insert(sampler.output);
        }
    std::map<int, std::vector<int>> users;  // view -> accessors reading it
    for (size_t a = 0; a < model.accessors.size(); ++a)
        if (model.accessors[a].bufferView >= 0) users[model.accessors[a].bufferView].push_back(int(a));
    // Views of sparse indices and values (rebuildBuffers puts them in views of their own, one per kind): compressed as plain
    // ATTRIBUTES streams, indices 4 bytes a row, values 12 (two SHORT VEC3, four BYTE VEC3), zero-padded to whole
    // rows; the decoded view is then that much longer, which its accessors do not read.
    std::map<int, size_t> sparse_rows;
    for (const tinygltf::Accessor& accessor : model.accessors)
        if (accessor.sparse.isSparse) {
            sparse_rows[accessor.sparse.indices.bufferView] = 4;
            sparse_rows[accessor.sparse.values.bufferView] = 12;
        }

    double smallest_diagonal = std::numeric_limits<double>::infinity();
    for (size_t m = 0; m < scene.meshes.size(); ++m)
        if (solved(m) && scene.meshes[m].rest.cols() > 0)
            smallest_diagonal = std::min(smallest_diagonal, boundingDiagonal(scene.meshes[m].rest));
    const double translation_step = kTranslationStep * smallest_diagonal;  // not finite: 24-bit mantissas

    const std::vector<unsigned char> old = std::move(model.buffers[0].data);
    std::vector<unsigned char> packed;
    size_t fallback = 0;
    auto align = [](size_t n) { return (n + 3) / 4 * 4; };
    // The encoded stream goes to buffer 0; the view becomes its decoded extent in the fallback buffer (1).
    auto storeCompressed = [&](tinygltf::BufferView& view, CompressedView& mv, const std::vector<unsigned char>& encoded) {
        packed.resize(align(packed.size()), 0);
        mv.byte_offset = packed.size();
        mv.byte_length = encoded.size();
        packed.insert(packed.end(), encoded.begin(), encoded.end());
        fallback = align(fallback);
        view.buffer = 1;
        view.byteOffset = fallback;
        view.byteLength = mv.count * mv.byte_stride;
        fallback += view.byteLength;
    };
    for (size_t v = 0; v < model.bufferViews.size(); ++v) {
        tinygltf::BufferView& view = model.bufferViews[v];
        const unsigned char* p = old.data() + view.byteOffset;
        auto it = users.find(int(v));
        bool compressed = false;
        if (it != users.end() && view.buffer == 0) {
            // One accessor, or several of one kind that tile the view back to back (the shared joint-channel
            // views): the view is then compressed as one stream of `count` elements.
            std::vector<int> tiles = it->second;
            std::sort(tiles.begin(), tiles.end(), [&](int x, int y) {
                return model.accessors[size_t(x)].byteOffset < model.accessors[size_t(y)].byteOffset;
            });
            const int a = tiles.front();
            tinygltf::Accessor& accessor = model.accessors[size_t(a)];
            const size_t element = elementSize(accessor);
            size_t count = 0;
            bool tiled = true;
            for (int t : tiles) {
                const tinygltf::Accessor& tile = model.accessors[size_t(t)];
                tiled = tiled && tile.byteOffset == count * element && tile.componentType == accessor.componentType &&
                        tile.type == accessor.type && tile.normalized == accessor.normalized &&
                        !tile.sparse.isSparse && index_triangles.count(t) == index_triangles.count(a) &&
                        channelKind(t) == channelKind(a) &&
                        (attributes.count(t) || others.count(t)) == (attributes.count(a) || others.count(a));
                count += tile.count;
            }
            CompressedView mv;
            mv.count = count;
            std::vector<unsigned char> data;
            int new_component_type = accessor.componentType;
            const bool candidate = tiled && (tiles.size() == 1 || count * element == view.byteLength) &&
                                   count > 0 && (tiles.size() == 1 || !index_triangles.count(a));
            if (candidate && index_triangles.count(a)) {
                mv.byte_stride = element;
                data.assign(p, p + count * element);
                if (element == 1) {  // byte indices widen to the codec's smallest index size
                    std::vector<uint16_t> wide(p, p + count);
                    data.assign(reinterpret_cast<const unsigned char*>(wide.data()),
                                reinterpret_cast<const unsigned char*>(wide.data()) + 2 * count);
                    mv.byte_stride = 2;
                    new_component_type = kUShort;
                }
                mv.mode = index_triangles[a] && count % 3 == 0 ? MeshoptMode::triangles : MeshoptMode::indices;
            } else if (candidate && rotation_accessors.count(a) && accessor.componentType == kFloat &&
                       accessor.type == TINYGLTF_TYPE_VEC4) {
                std::vector<float> xyzw(count * 4);
                std::memcpy(xyzw.data(), p, xyzw.size() * 4);
                if (settings.short_rotations) {
                    data = meshoptQuaternionFilter(xyzw, kQuaternionBits);
                    mv.byte_stride = 8;
                    mv.filter = MeshoptFilter::quaternion;
                    new_component_type = kShort;  // the filter decodes to normalized SHORT x y z w
                } else {
                    data = meshoptFixedPointFilter(unitQuaternionsOnGrid(xyzw, kRotationStep), kRotationStep);
                    mv.byte_stride = 16;
                    mv.filter = MeshoptFilter::exponential;
                }
            } else if (candidate && (scale_accessors.count(a) || translation_accessors.count(a)) &&
                       accessor.componentType == kFloat && accessor.type == TINYGLTF_TYPE_VEC3) {
                std::vector<float> xyz(count * 3);
                std::memcpy(xyz.data(), p, xyz.size() * 4);
                const int scale_bits = settings.precise_scales ? scaleMantissaBits(xyz) : kScaleMantissaBits;
                data = scale_accessors.count(a) ? meshoptExponentialFilter(xyz, 3, scale_bits)
                                                : meshoptFixedPointFilter(xyz, translation_step);
                mv.byte_stride = 12;
                mv.filter = MeshoptFilter::exponential;
            } else if (candidate && target_accessors.count(a) && accessor.componentType == kFloat &&
                       accessor.type == TINYGLTF_TYPE_VEC3) {
                std::vector<float> xyz(count * 3);
                std::memcpy(xyz.data(), p, xyz.size() * 4);
                data = meshoptFixedPointFilter(xyz, target_steps.count(a) ? target_steps.at(a) : 0.0);
                mv.byte_stride = 12;
                mv.filter = MeshoptFilter::exponential;
            } else if (candidate && (attributes.count(a) || others.count(a))) {
                mv.byte_stride = view.byteStride ? view.byteStride : element;
                if (view.byteLength >= count * mv.byte_stride) data.assign(p, p + count * mv.byte_stride);
            }
            std::vector<unsigned char> encoded;
            if (!data.empty() && meshoptLayoutAllowed(count, mv.byte_stride, mv.mode, mv.filter) &&
                meshoptEncode(data.data(), count, mv.byte_stride, mv.mode, encoded) &&
                encoded.size() < view.byteLength) {  // smaller than the view as it was
                storeCompressed(view, mv, encoded);
                for (int t : tiles) {
                    tinygltf::Accessor& tile = model.accessors[size_t(t)];
                    tile.byteOffset = tile.byteOffset / element * mv.byte_stride;
                    if (new_component_type != tile.componentType) {
                        tile.componentType = new_component_type;
                        tile.normalized = new_component_type == kShort;
                        if (new_component_type == kShort) tile.minValues.clear(), tile.maxValues.clear();
                    }
                }
                meshopt_views[int(v)] = mv;
                compressed = true;
            }
        }
        auto rows = sparse_rows.find(int(v));
        if (!compressed && it == users.end() && rows != sparse_rows.end() && view.buffer == 0 && view.byteLength > 0) {
            CompressedView mv;
            mv.byte_stride = rows->second;
            mv.count = (view.byteLength + mv.byte_stride - 1) / mv.byte_stride;
            std::vector<unsigned char> data(p, p + view.byteLength);
            data.resize(mv.count * mv.byte_stride, 0);
            std::vector<unsigned char> encoded;
            if (meshoptLayoutAllowed(mv.count, mv.byte_stride, mv.mode, mv.filter) &&
                meshoptEncode(data.data(), mv.count, mv.byte_stride, mv.mode, encoded) && encoded.size() < view.byteLength) {
                storeCompressed(view, mv, encoded);
                meshopt_views[int(v)] = mv;
                compressed = true;
            }
        }
        if (!compressed) {
            packed.resize(align(packed.size()), 0);
            const size_t offset = packed.size();
            packed.insert(packed.end(), p, p + view.byteLength);
            view.byteOffset = offset;
        }
    }
    packed.resize(align(packed.size()), 0);
    model.buffers[0].data = std::move(packed);
    if (!meshopt_views.empty()) {
        model.buffers.resize(1);
        model.buffers.emplace_back();  // the fallback: no data, byteLength and flag added to the JSON
        meshopt_fallback_bytes = fallback;
    }
    return Status{};
}

int64_t Exporter::storedBytes(const std::set<int>& accessors) const {
    int64_t bytes = 0;
    std::map<int, size_t> compressed_elements;  // compressed view -> elements of `accessors` in it
    for (int a : accessors) {
        if (a < 0 || size_t(a) >= model.accessors.size() || draco_accessors.count(a)) continue;
        const tinygltf::Accessor& accessor = model.accessors[size_t(a)];
        if (accessor.sparse.isSparse) {  // its indices and values; in a compressed view, their share of it
            auto share = [&](int view, size_t size) {
                auto c = meshopt_views.find(view);
                if (c == meshopt_views.end() || c->second.count == 0) return int64_t(size);
                return int64_t(std::llround(double(c->second.byte_length) * double(size) /
                                            double(c->second.count * c->second.byte_stride)));
            };
            const size_t count = size_t(accessor.sparse.count);
            bytes += share(accessor.sparse.indices.bufferView,
                           count * size_t(tinygltf::GetComponentSizeInBytes(uint32_t(accessor.sparse.indices.componentType))));
            bytes += share(accessor.sparse.values.bufferView, count * elementSize(accessor));
        }
        if (accessor.bufferView < 0) continue;
        auto it = meshopt_views.find(accessor.bufferView);
        if (it == meshopt_views.end()) {
            bytes += int64_t(accessor.count * elementSize(accessor));
            continue;
        }
        // A compressed view shared by several accessors: each takes its share of the elements.
        compressed_elements[accessor.bufferView] += accessor.count;
    }
    for (const auto& [view, elements] : compressed_elements) {
        const CompressedView& mv = meshopt_views.at(view);
        bytes += mv.count ? int64_t(std::llround(double(mv.byte_length) * double(elements) / double(mv.count))) : 0;
    }
    return bytes;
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

// Edits the JSON that tinygltf wrote: nulls replaced (above), default interpolations and a missing zfar left out,
// the texture samplers' names and extensions and the skins' extras and extensions put back (tinygltf 2.7 reads
// but does not write them), and, since
// tinygltf writes neither buffer nor buffer view extensions, the EXT_meshopt_compression objects and the
// fallback buffer added. GLB: the JSON chunk is re-padded; the BIN chunk is unchanged.
Status patchJson(std::string& file, bool binary, const tinygltf::Model& model,
                 const std::map<int, CompressedView>& meshopt_views, size_t fallback_bytes) {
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
    for (const auto& [index, mv] : meshopt_views) {
        nlohmann::json object = {{"buffer", 0},
                                 {"byteLength", mv.byte_length},
                                 {"byteStride", mv.byte_stride},
                                 {"count", mv.count},
                                 {"mode", meshoptModeName(mv.mode)}};
        if (mv.byte_offset) object["byteOffset"] = mv.byte_offset;
        if (mv.filter != MeshoptFilter::none) object["filter"] = meshoptFilterName(mv.filter);
        root["bufferViews"][size_t(index)]["extensions"]["EXT_meshopt_compression"] = object;
    }
    if (!meshopt_views.empty())
        root["buffers"][1] = {{"byteLength", fallback_bytes},
                              {"extensions", {{"EXT_meshopt_compression", {{"fallback", true}}}}}};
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

void Exporter::cleanExtensions(const std::set<std::string>& source_used) {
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
    // What the writer used is required: no uncompressed or unquantized fallback is written.
    auto require = [&](const std::string& name) {
        for (std::vector<std::string>* list : {&model.extensionsUsed, &model.extensionsRequired})
            if (std::find(list->begin(), list->end(), name) == list->end()) list->push_back(name);
    };
    if (quantization) require("KHR_mesh_quantization");
    if (draco) require("KHR_draco_mesh_compression");
    if (!meshopt_views.empty()) require("EXT_meshopt_compression");
    for (const std::string& name : source_used)
        if (!knownExtension(name))
            warn("extension " + name + " is carried over unchanged; accessor and buffer view indices "
                 "inside it were not updated");
}

// Writes `content` to .hyperskin-XXXXXX.tmp in the folder of `path` (the same file system, so the rename
// is atomic; a short name, so an output name near the 255-byte limit still gets one), then renames it
// over `path`.
Status writeAtomically(const std::string& path, const std::string& content) {
    const std::string prefix = path + ": could not write: ";
    std::random_device random;
    const fs::path folder = fs::path(path).parent_path();
    fs::path temp;
    std::error_code ec;
    for (int attempt = 0; attempt < 100; ++attempt) {
        char name[32];
        std::snprintf(name, sizeof(name), ".hyperskin-%06x.tmp", unsigned(random()) & 0xffffffu);
        temp = folder / name;
        if (!fs::exists(temp, ec)) break;
    }
    {
        std::ofstream out(temp, std::ios::binary | std::ios::trunc);
        if (!out) return Status::error(prefix + std::strerror(errno));
        out.write(content.data(), std::streamsize(content.size()));
        out.close();
        if (!out) {
            const std::string reason = std::strerror(errno);
            fs::remove(temp, ec);
            return Status::error(prefix + reason);
        }
    }
    fs::rename(temp, fs::path(path), ec);
    if (ec) {
        std::error_code ignored;
        fs::remove(temp, ignored);
        return Status::error(prefix + ec.message());
    }
    return Status{};
}

Status Exporter::run(std::string& file) {
    Status status = checkInputs();
    if (!status.ok) return status;
    std::set<std::string> source_used;
    if (scene.document) {
        model = scene.document->model;
        base_dir = scene.document->base_dir;
        source_used.insert(model.extensionsUsed.begin(), model.extensionsUsed.end());
        for (size_t m = 0; m < scene.meshes.size(); ++m) {
            const AnimatedMesh& mesh = scene.meshes[m];
            if (solved(m) && (mesh.node < 0 || size_t(mesh.node) >= model.nodes.size()))
                return Status::error(mesh.label + ": node " + std::to_string(mesh.node) + " does not exist");
            inst_node.push_back(mesh.node);
            inst_mesh.push_back(mesh.mesh);
            inst_prim.push_back(mesh.primitive);
        }
    } else {
        status = buildObjModel();
        if (!status.ok) return status;
    }
    source_meshes = model.meshes;
    model.buffers.emplace_back();
    pending_buffer = int(model.buffers.size()) - 1;
    stats.vertex_order.assign(scene.meshes.size(), {});

    std::map<int, std::vector<size_t>> by_node;  // ordered: output does not depend on pointers
    for (size_t m = 0; m < scene.meshes.size(); ++m)
        if (solved(m)) by_node[inst_node[m]].push_back(m);
    std::set<int> converted_nodes, claimed_meshes, replaced_skins;
    for (const auto& entry : by_node) {
        converted_nodes.insert(entry.first);
        if (model.nodes[size_t(entry.first)].skin >= 0) replaced_skins.insert(model.nodes[size_t(entry.first)].skin);
    }
    for (const auto& entry : by_node) {
        if (model.nodes[size_t(entry.first)].mesh != inst_mesh[entry.second.front()] && scene.document)
            return Status::error(scene.meshes[entry.second.front()].label + ": node " + std::to_string(entry.first) +
                                 " does not show mesh " + std::to_string(inst_mesh[entry.second.front()]));
        status = convertNode(entry.first, entry.second, converted_nodes, claimed_meshes);
        if (!status.ok) return status;
    }

    // KHR_animation_pointer channels are carried over as they are (node, material, camera and light indices do not
    // change), except those that animate the morph weights of a mesh that no longer has targets ("/nodes/N/weights"
    // of a converted node, "/meshes/M/weights" of its mesh): they would point at nothing.
    auto hasTargets = [&](int mesh) {
        if (mesh < 0 || size_t(mesh) >= model.meshes.size()) return false;
        for (const tinygltf::Primitive& primitive : model.meshes[size_t(mesh)].primitives)
            if (!primitive.targets.empty()) return true;
        return false;
    };
    for (size_t a = 0; a < model.animations.size(); ++a) {
        tinygltf::Animation& animation = model.animations[a];
        for (size_t c = 0; c < animation.channels.size();) {
            const tinygltf::AnimationChannel& channel = animation.channels[c];
            const std::string pointer = animationPointer(channel);
            int index = -1;
            const bool weights_of_node = pointerIndex(pointer, "/nodes/", "/weights", index);
            const bool dangling = weights_of_node
                                      ? size_t(index) < model.nodes.size() && !hasTargets(model.nodes[size_t(index)].mesh)
                                      : pointerIndex(pointer, "/meshes/", "/weights", index) &&
                                            size_t(index) < model.meshes.size() && !hasTargets(index);
            if (!dangling) {
                ++c;
                continue;
            }
            warn("animation " + std::to_string(a) + " " + quote(animation.name) + ": KHR_animation_pointer channel " +
                 quote(pointer) + " animates morph weights of a mesh that has none left (the skin replaced its "
                 "targets; hyperskin does not evaluate pointer channels, so that motion is not in the skin); it is left out");
            animation.channels.erase(animation.channels.begin() + std::ptrdiff_t(c));
        }
    }

    // Skins that only the converted nodes used (skinned input baked into frames) go, and so do the channels
    // of their joints where nothing else hangs below them: those channels only moved the baked skin, and
    // on a re-solved skinned input they are most of the file (the Fox at 8 bones: 217 KB with them against
    // 163 KB in). The joint nodes stay, still, so that no node index changes.
    {
        std::set<int> used;
        for (const tinygltf::Node& node : model.nodes)
            if (node.skin >= 0) used.insert(node.skin);
        std::set<int> old_joints, kept_joints;
        for (size_t k = 0; k < model.skins.size(); ++k)
            for (int joint : model.skins[k].joints)
                (used.count(int(k)) || !replaced_skins.count(int(k)) ? kept_joints : old_joints).insert(joint);
        // Whether node n or a node below it shows or drives anything: an unconverted mesh, a camera, an
        // extension (a light), a joint of a skin that stays, or a converted node's children.
        std::map<int, bool> matters;
        std::function<bool(int, int)> mattersBelow = [&](int n, int depth) -> bool {
            if (n < 0 || size_t(n) >= model.nodes.size() || depth > int(model.nodes.size())) return true;
            auto it = matters.find(n);
            if (it != matters.end()) return it->second;
            const tinygltf::Node& node = model.nodes[size_t(n)];
            bool result = (node.mesh >= 0 && !converted_nodes.count(n)) || node.camera >= 0 ||
                          !node.extensions.empty() || kept_joints.count(n) > 0;
            for (int child : node.children) result = mattersBelow(child, depth + 1) || result;
            matters[n] = result;
            return result;
        };
        std::set<int> stilled;
        for (int joint : old_joints)
            if (!mattersBelow(joint, 0)) stilled.insert(joint);
        for (tinygltf::Animation& animation : model.animations)
            animation.channels.erase(std::remove_if(animation.channels.begin(), animation.channels.end(),
                                                    [&](const tinygltf::AnimationChannel& channel) {
                                                        return stilled.count(channel.target_node) > 0;
                                                    }),
                                     animation.channels.end());
        std::map<int, int> skin_map;
        std::vector<tinygltf::Skin> skins;
        for (size_t k = 0; k < model.skins.size(); ++k)
            if (used.count(int(k)) || !replaced_skins.count(int(k))) {
                skin_map[int(k)] = int(skins.size());
                skins.push_back(model.skins[k]);
            }
        model.skins = std::move(skins);
        for (tinygltf::Node& node : model.nodes)
            if (node.skin >= 0) node.skin = skin_map.at(node.skin);
    }

    // Samplers no channel uses any more (the removed weight channels) go; so do empty animations, which
    // renumbers the ones after them (stats.animation_index says how; a counts them as they are now, input as in the
    // input).
    stats.animation_index.assign(model.animations.size(), -1);
    for (size_t a = 0, input = 0; a < model.animations.size(); ++input) {
        tinygltf::Animation& animation = model.animations[a];
        std::map<int, int> sampler_map;
        std::vector<tinygltf::AnimationSampler> samplers;
        for (tinygltf::AnimationChannel& channel : animation.channels) {
            if (!sampler_map.count(channel.sampler)) {
                if (channel.sampler < 0 || size_t(channel.sampler) >= animation.samplers.size())
                    return Status::error("animation " + quote(animation.name) + ": channel names sampler " +
                                         std::to_string(channel.sampler) + ", which does not exist");
                sampler_map[channel.sampler] = int(samplers.size());
                samplers.push_back(animation.samplers[size_t(channel.sampler)]);
            }
            channel.sampler = sampler_map[channel.sampler];
        }
        animation.samplers = std::move(samplers);
        if (animation.channels.empty()) {
            if (scene.document)
                warn("animation " + std::to_string(input) + " " + quote(animation.name) +
                     " animated only what the skin replaced (morph weights, joints of the input skin, transforms of "
                     "skinned nodes) and is left out");
            model.animations.erase(model.animations.begin() + std::ptrdiff_t(a));
        } else {
            stats.animation_index[input] = int(a++);
        }
    }

    status = boundPositions();
    if (!status.ok) return status;
    if (settings.compression == Compression::draco) {
        status = compressDraco();
        if (!status.ok) return status;
    }
    // Rest geometry of the solved primitives (a Draco block counts as a whole, below).
    for (const SolvedPrimitive& solved : solved_primitives) {
        const tinygltf::Primitive& primitive = model.meshes[size_t(solved.mesh)].primitives[size_t(solved.primitive)];
        if (primitive.extensions.count("KHR_draco_mesh_compression")) continue;
        for (const auto& attribute : primitive.attributes)
            if (!isJointsOrWeights(attribute.first)) geometry_accessors.insert(attribute.second);
        if (primitive.indices >= 0) geometry_accessors.insert(primitive.indices);
    }

    status = rebuildBuffers();
    if (!status.ok) return status;
    if (settings.compression == Compression::meshopt) {
        status = compressMeshopt();
        if (!status.ok) return status;
    }
    stats.skin_bytes = storedBytes(skin_accessors) + draco_skin_bytes;
    stats.animation_bytes = storedBytes(animation_accessors);
    stats.inverse_bind_bytes = storedBytes(ibm_accessors);
    stats.geometry_bytes = storedBytes(geometry_accessors) + draco_geometry_bytes;
    stats.target_bytes = storedBytes(target_accessors);
    cleanExtensions(source_used);
    model.asset.version = "2.0";
    model.asset.generator = "hyperskin " HYPERSKIN_VERSION;

    tinygltf::TinyGLTF writer;
    writer.SetImageWriter(&writeImageAsIs, nullptr);
    std::ostringstream stream;
    if (!writer.WriteGltfSceneToStream(&model, stream, !settings.binary, settings.binary))
        return Status::error(path + ": could not write: serialisation failed");
    file = stream.str();
    status = patchJson(file, settings.binary, model, meshopt_views, meshopt_fallback_bytes);
    if (!status.ok) return Status::error(path + ": could not write: " + status.message);
    stats.file_bytes = int64_t(file.size());
    return Status{};
}

}  // namespace

namespace {

// The rest positions in the primitive's own space as the POSITION accessor holds them (floats), which
// quantizeGeometry's grid spans; not finite for a singular bind.
Eigen::Matrix3Xd primitivePositions(const AnimatedMesh& mesh) {
    const Eigen::Matrix4d to_position = mesh.bind.inverse();
    Eigen::Matrix3Xd local(3, mesh.rest.cols());
    for (Eigen::Index i = 0; i < mesh.rest.cols(); ++i)
        local.col(i) = (to_position * mesh.rest.col(i).cast<double>().homogeneous()).hnormalized();
    return local.cast<float>().cast<double>();
}

}  // namespace

TargetGrid residualTargetGrid(const AnimatedMesh& mesh, const ExportSettings& settings) {
    TargetGrid grid;
    grid.to_world = mesh.bind.topLeftCorner<3, 3>();
    const int bits = std::clamp(settings.position_bits, 8, 16);
    if (settings.quantize_mesh && mesh.rest.cols() > 0) {  // quantizeGeometry's dequantization: a scale by its step
        const Eigen::Matrix3Xd local = primitivePositions(mesh);
        if (local.allFinite())
            grid.to_world *= PositionGrid(local.rowwise().minCoeff(), local.rowwise().maxCoeff(), bits).step;
    }
    const double diagonal = boundingDiagonal(mesh.rest);
    if (settings.quantize_mesh) {
        grid.step = 1.0;
        grid.small_types = true;
    } else if (settings.compression == Compression::meshopt && diagonal > 0 && std::isfinite(diagonal)) {
        // As meshoptFixedPointFilter stores it: the power of two at most the world step in the primitive's units.
        const double world_step = std::ldexp(1.0, int(std::floor(std::log2(diagonal))) - bits);
        const double largest_scale = Eigen::JacobiSVD<Eigen::Matrix3d>(grid.to_world).singularValues()(0);
        if (largest_scale > 0 && std::isfinite(largest_scale))
            grid.step = std::ldexp(1.0, int(std::floor(std::log2(world_step / largest_scale))));
    }
    return grid;
}

Eigen::Matrix3Xf storedRest(const AnimatedMesh& mesh, const ExportSettings& settings) {
    if ((!settings.quantize_mesh && settings.compression != Compression::draco) || mesh.rest.cols() == 0) return mesh.rest;
    Eigen::Matrix3Xd local = primitivePositions(mesh);
    // A singular bind (a scale of 0) has no positions to store: NaN throughout, which callers refuse.
    if (!local.allFinite())
        return Eigen::Matrix3Xf::Constant(3, mesh.rest.cols(), std::numeric_limits<float>::quiet_NaN());
    const int bits = std::clamp(settings.position_bits, 8, 16);
    if (!settings.quantize_mesh) {
        // Draco quantizes the float positions itself, in float arithmetic (draco::Quantizer and Dequantizer):
        // q = floor((v - min) * steps / range + 0.5), v' = min + q * (range / steps).
        const Eigen::Vector3f lo = local.rowwise().minCoeff().cast<float>();
        float range = (local.rowwise().maxCoeff().cast<float>() - lo).maxCoeff();
        if (!(range > 0)) range = 1;
        const float steps = float((1 << bits) - 1), inverse_delta = steps / range, delta = range / steps;
        for (Eigen::Index i = 0; i < local.cols(); ++i)
            for (int r = 0; r < 3; ++r) {
                const float q = std::floor((float(local(r, i)) - lo(r)) * inverse_delta + 0.5f);
                local(r, i) = double(q * delta + lo(r));
            }
    } else {
        const PositionGrid grid(local.rowwise().minCoeff(), local.rowwise().maxCoeff(), bits);
        for (Eigen::Index i = 0; i < local.cols(); ++i)
            for (int r = 0; r < 3; ++r) local(r, i) = grid.value(grid.index(local(r, i), r), r);
    }
    Eigen::Matrix3Xf out(3, mesh.rest.cols());
    for (Eigen::Index i = 0; i < mesh.rest.cols(); ++i)
        out.col(i) = (mesh.bind * local.col(i).homogeneous()).hnormalized().cast<float>();
    return out;
}

Status writeGltf(const Scene& scene, const std::vector<Skinning>& skinnings, const std::vector<QuantizedSkin>& quantized,
                 const std::string& path, const ExportSettings& settings, ExportStats* stats,
                 std::vector<std::string>* warnings) {
    try {
        // Never replace the input.
        std::error_code ec;
        const std::string input = scene.document ? scene.document->path : scene.path;
        if (!input.empty() && fs::exists(path, ec) && fs::exists(input, ec) && fs::equivalent(path, input, ec))
            return Status::error(path + ": could not write: it is the input file");
        Exporter exporter(scene, skinnings, quantized, path, settings, warnings);
        std::string file;
        Status status = exporter.run(file);
        if (!status.ok) return status;
        status = writeAtomically(path, file);
        if (!status.ok) return status;
        if (stats) *stats = exporter.stats;
        return Status{};
    } catch (const std::exception& e) {
        return Status::error(path + ": could not write: " + e.what());
    }
}

}  // namespace hyperskin
