// hyperskin: glTF animations decoded and checked, sampled at a time, and the node transforms and morph weights
// they give. API and license in hyperskin.h.
#include "import/import.h"

#include "gltf/accessors.h"
#include "gltf/names.h"
#include "util/util.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

namespace hyperskin {

namespace {

using tinygltf::Model;

// What channel `ci` of `anim` animates: c.path, c.width, with the node checked (it exists, one channel per node
// and path, TRS only on a node without a matrix, weights only of morph targets). skip: a channel that targets no
// node or an unknown path, skipped with a warning.
Status readChannelTarget(const Validator& val, const Model& m, const tinygltf::AnimationChannel& ch, size_t ci,
                         const std::string& cname, std::map<std::pair<int, std::string>, size_t>& channel_of_target,
                         ChannelData& c, bool& skip, std::vector<std::string>* warnings) {
    skip = false;
    if (ch.target_path == "translation")
        c.path = Path::kTranslation;
    else if (ch.target_path == "rotation")
        c.path = Path::kRotation;
    else if (ch.target_path == "scale")
        c.path = Path::kScale;
    else if (ch.target_path == "weights")
        c.path = Path::kWeights;
    else {
        if (warnings && ch.target_node < 0 && !ch.target_extensions.empty())
            warnings->push_back(cname + ": path '" + clippedName(ch.target_path) + "' of extension " +
                                clippedName(ch.target_extensions.begin()->first) +
                                " is carried over as it is; it does not enter the solve");
        else if (warnings)
            warnings->push_back(cname + ": ignoring path '" + ch.target_path + "'");
        skip = true;
        return {};
    }
    if (ch.target_node < 0) {
        if (warnings) warnings->push_back(cname + ": ignoring it because it targets no node");
        skip = true;
        return {};
    }
    if (ch.target_node >= int(m.nodes.size()))
        return val.error(cname, "target node " + std::to_string(ch.target_node) + " does not exist");
    // glTF: one channel per node and path in an animation (a duplicate on a node that is not replaced would be
    // carried into an output the validator rejects).
    const auto first = channel_of_target.emplace(std::make_pair(ch.target_node, ch.target_path), ci);
    if (!first.second)
        return val.error(cname, "animates the " + ch.target_path + " of " + nodeName(m, ch.target_node) +
                                    ", as channel " + std::to_string(first.first->second) +
                                    " does, expected one channel per node and path");
    const auto& node = m.nodes[size_t(c.node)];
    c.width = c.path == Path::kRotation ? 4 : 3;
    if (c.path == Path::kWeights) {
        c.width = int(meshTargetCount(m, node.mesh));
        if (c.width == 0)
            return val.error(cname, "animates the weights of " + nodeName(m, c.node) + ", which has no morph targets");
    } else if (!node.matrix.empty()) {
        return val.error(cname, "animates " + ch.target_path + " of " + nodeName(m, c.node) +
                                    ", which has a matrix (glTF allows animating TRS nodes only)");
    }
    return {};
}

// Key times and values of a sampler, decoded once: finite, times 0 or later and strictly increasing (glTF
// animation times; export carries them over).
Status decodeSampler(const Validator& val, const Model& m, const tinygltf::AnimationSampler& sampler,
                     const std::string& sname, SamplerData& sd) {
    decodeAccessor(m, sampler.input, sd.times);
    for (size_t k = 0; k < sd.times.size(); ++k) {
        if (!std::isfinite(sd.times[k])) return val.error(sname, "key time " + std::to_string(k) + " is not finite");
        if (sd.times[k] < 0) {
            std::ostringstream s;
            s.precision(9);
            s << "key time " << k << " is " << sd.times[k] << ", expected 0 or later (glTF animation times)";
            return val.error(sname, s.str());
        }
        if (k > 0 && !(sd.times[k] > sd.times[k - 1])) {
            std::ostringstream s;
            s.precision(9);
            s << "key times not strictly increasing at key " << k << " (" << sd.times[k] << " after "
              << sd.times[k - 1] << ")";
            return val.error(sname, s.str());
        }
    }
    decodeAccessor(m, sampler.output, sd.values);
    size_t where = 0;
    if (!allFinite(sd.values, &where))
        return val.error(sname, "output value " + std::to_string(where) + " is not finite");
    return {};
}

// The sampler of channel c: interpolation, accessor layouts for c's path, key counts; its keys decoded where
// `decode` (the first channel that uses it).
Status readSampler(const Validator& val, const Model& m, const tinygltf::AnimationSampler& sampler,
                   const std::string& sname, const std::string& cname, const ChannelData& c, bool decode,
                   SamplerData& sd) {
    sd.output = sampler.output;
    if (sampler.interpolation == "LINEAR")
        sd.interpolation = Interpolation::kLinear;
    else if (sampler.interpolation == "STEP")
        sd.interpolation = Interpolation::kStep;
    else if (sampler.interpolation == "CUBICSPLINE")
        sd.interpolation = Interpolation::kCubic;
    else
        return val.error(sname, "interpolation '" + sampler.interpolation + "', expected LINEAR, STEP or CUBICSPLINE");
    Status st = val.expectAccessor(sampler.input, sname, "input", {TINYGLTF_TYPE_SCALAR}, {{kFloat, 0}});
    if (!st.ok) return st;
    switch (c.path) {
        case Path::kTranslation:
        case Path::kScale:
            st = val.expectAccessor(sampler.output, cname, "output", {TINYGLTF_TYPE_VEC3}, {{kFloat, 0}});
            break;
        case Path::kRotation:
            st = val.expectAccessor(sampler.output, cname, "output", {TINYGLTF_TYPE_VEC4},
                                    {{kFloat, 0}, {kByte, 1}, {kUByte, 1}, {kShort, 1}, {kUShort, 1}});
            break;
        case Path::kWeights:
            st = val.expectAccessor(sampler.output, cname, "output", {TINYGLTF_TYPE_SCALAR},
                                    {{kFloat, 0}, {kByte, 1}, {kUByte, 1}, {kShort, 1}, {kUShort, 1}});
            break;
    }
    if (!st.ok) return st;
    const size_t N = m.accessors[size_t(sampler.input)].count;
    const size_t per_key =
        (sd.interpolation == Interpolation::kCubic ? 3 : 1) * size_t(c.path == Path::kWeights ? c.width : 1);
    const size_t outputs = m.accessors[size_t(sampler.output)].count;
    if (N == 0) return val.error(sname, "input has no key times");
    if (sd.interpolation == Interpolation::kCubic && N < 2)
        return val.error(sname, "CUBICSPLINE needs at least 2 keys, got " + std::to_string(N));
    if (outputs != N * per_key)
        return val.error(cname, "output has " + std::to_string(outputs) + " elements, expected " +
                                    std::to_string(N * per_key) + " (" + std::to_string(N) + " keys" +
                                    (sd.interpolation == Interpolation::kCubic ? " x 3 for CUBICSPLINE" : "") +
                                    (c.path == Path::kWeights ? " x " + std::to_string(c.width) + " morph targets"
                                                              : "") +
                                    ")");
    return decode ? decodeSampler(val, m, sampler, sname, sd) : Status{};
}

// The rounding of a unit quaternion's length that its storage gives: float rounding for floats, and for
// normalized integers (KHR_mesh_quantization) up to half a quantum per component, at most one quantum in all.
double storageRounding(const tinygltf::Accessor& a) {
    const double quanta = a.componentType == kByte     ? 127.0
                          : a.componentType == kUByte  ? 255.0
                          : a.componentType == kShort  ? 32767.0
                          : a.componentType == kUShort ? 65535.0
                                                       : 0.0;
    return quanta > 0 ? 1 / quanta + kUnitRounding : kUnitRounding;
}

// Rotation keys are unit quaternions (the Khronos validator's tolerance; CUBICSPLINE tangents are not), as export
// carries them over where their node is kept. Those off unit length beyond float rounding go to `rotations`.
Status checkRotationKeys(const Validator& val, const Model& m, const std::string& cname, const SamplerData& sd,
                         size_t N, RotationLengths& rotations) {
    const double rounding = storageRounding(m.accessors[size_t(sd.output)]);
    for (size_t k = 0; k < N; ++k) {
        const size_t at = (sd.interpolation == Interpolation::kCubic ? 3 * k + 1 : k) * 4;
        double length = 0;
        for (size_t q = 0; q < 4; ++q) length += double(sd.values[at + q]) * double(sd.values[at + q]);
        length = std::sqrt(length);
        rotations.add(length, rounding, cname + " key " + std::to_string(k));
        if (std::abs(length - 1) > 0.00769) {
            char text[32];
            std::snprintf(text, sizeof text, "%.6g", length);
            return val.error(cname, "output key " + std::to_string(k) + " is a rotation of length " + text +
                                        ", expected a unit quaternion");
        }
    }
    return {};
}

// Quaternion.slerpFlat of three.js (src/math/Quaternion.js) in double, keys a and b as given: equal keys give a;
// otherwise b is flipped to a's side, then slerp below a dot product of 0.9995, else lerp made unit.
void slerpFlat(const double a[4], const double b[4], double t, double out[4]) {
    double x0 = a[0], y0 = a[1], z0 = a[2], w0 = a[3];
    double x1 = b[0], y1 = b[1], z1 = b[2], w1 = b[3];
    if (w0 != w1 || x0 != x1 || y0 != y1 || z0 != z1) {
        double dot = x0 * x1 + y0 * y1 + z0 * z1 + w0 * w1;
        if (dot < 0) {
            x1 = -x1, y1 = -y1, z1 = -z1, w1 = -w1;
            dot = -dot;
        }
        double s = 1 - t;
        if (dot < 0.9995) {
            const double theta = std::acos(dot);
            const double sin = std::sin(theta);
            s = std::sin(s * theta) / sin;
            t = std::sin(t * theta) / sin;
            x0 = x0 * s + x1 * t, y0 = y0 * s + y1 * t, z0 = z0 * s + z1 * t, w0 = w0 * s + w1 * t;
        } else {
            x0 = x0 * s + x1 * t, y0 = y0 * s + y1 * t, z0 = z0 * s + z1 * t, w0 = w0 * s + w1 * t;
            const double f = 1 / std::sqrt(x0 * x0 + y0 * y0 + z0 * z0 + w0 * w0);
            x0 *= f, y0 *= f, z0 *= f, w0 *= f;
        }
    }
    out[0] = x0, out[1] = y0, out[2] = z0, out[3] = w0;
}

// Matrix4.compose of three.js (src/math/Matrix4.js): translation, quaternion as it is (x y z w), scale.
Eigen::Matrix4d composeAsThree(const double t[3], const double q[4], const double s[3]) {
    const double x = q[0], y = q[1], z = q[2], w = q[3];
    const double x2 = x + x, y2 = y + y, z2 = z + z;
    const double xx = x * x2, xy = x * y2, xz = x * z2;
    const double yy = y * y2, yz = y * z2, zz = z * z2;
    const double wx = w * x2, wy = w * y2, wz = w * z2;
    Eigen::Matrix4d m;
    m << (1 - (yy + zz)) * s[0], (xy - wz) * s[1], (xz + wy) * s[2], t[0],  //
        (xy + wz) * s[0], (1 - (xx + zz)) * s[1], (yz - wx) * s[2], t[1],   //
        (xz - wy) * s[0], (yz + wx) * s[1], (1 - (xx + yy)) * s[2], t[2],   //
        0, 0, 0, 1;
    return m;
}

}  // namespace

Status loadAnimations(const Validator& val, const Model& m, std::vector<AnimationData>& animations,
                      RotationLengths& rotations, std::vector<std::string>* warnings) {
    animations.clear();
    for (size_t ai = 0; ai < m.animations.size(); ++ai) {
        const auto& anim = m.animations[ai];
        const std::string aname = animationName(m, int(ai));
        AnimationData data;
        data.name = anim.name;
        data.channels_of_node.resize(m.nodes.size());
        data.samplers.resize(anim.samplers.size());
        std::vector<int> sampler_checked(anim.samplers.size(), 0);
        std::map<std::pair<int, std::string>, size_t> channel_of_target;  // (node, path) -> first channel
        for (size_t ci = 0; ci < anim.channels.size(); ++ci) {
            const auto& ch = anim.channels[ci];
            const std::string cname = aname + " channel " + std::to_string(ci);
            if (ch.sampler < 0 || size_t(ch.sampler) >= anim.samplers.size())
                return val.error(cname, "sampler " + std::to_string(ch.sampler) + " does not exist");
            ChannelData c;
            c.sampler = ch.sampler;
            c.node = ch.target_node;
            bool skip = false;
            Status st = readChannelTarget(val, m, ch, ci, cname, channel_of_target, c, skip, warnings);
            if (!st.ok) return st;
            if (skip) continue;
            const auto& sampler = anim.samplers[size_t(ch.sampler)];
            const std::string sname = aname + " sampler " + std::to_string(ch.sampler);
            SamplerData& sd = data.samplers[size_t(ch.sampler)];
            const bool decode = !sampler_checked[size_t(ch.sampler)];
            sampler_checked[size_t(ch.sampler)] = 1;
            st = readSampler(val, m, sampler, sname, cname, c, decode, sd);
            if (!st.ok) return st;
            if (c.path == Path::kRotation) {
                st = checkRotationKeys(val, m, cname, sd, m.accessors[size_t(sampler.input)].count, rotations);
                if (!st.ok) return st;
            }
            data.channels_of_node[size_t(c.node)].push_back(int(data.channels.size()));
            data.channels.push_back(c);
        }
        animations.push_back(std::move(data));
    }
    return {};
}

void RotationLengths::add(double length, double storage_rounding, const std::string& at) {
    const double off_by = std::abs(length - 1);
    if (off_by > kUnitRounding) as_stored = true;
    if (!(off_by > storage_rounding)) return;
    ++off;
    if (off_by <= farthest) return;
    char text[32];
    std::snprintf(text, sizeof text, "%.7g", length);
    farthest = off_by;
    where = at + ", length " + text;
}

bool readRotations(const Model& m, RotationLengths& rotations, std::vector<std::string>* warnings) {
    for (size_t n = 0; n < m.nodes.size(); ++n) {
        const std::vector<double>& r = m.nodes[n].rotation;
        if (r.size() == 4)
            rotations.add(std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2] + r[3] * r[3]), kUnitRounding,
                          nodeName(m, int(n)) + " rotation");
    }
    if (warnings && rotations.off > 0)
        warnings->push_back(std::to_string(rotations.off) + (rotations.off == 1 ? " rotation is" : " rotations are") +
                            " not a unit quaternion beyond rounding (farthest: " + rotations.where +
                            "); three.js uses rotations as stored (a quaternion of length l turns by l^2 R + "
                            "(1 - l^2) I), Blender normalises them: hyperskin follows three.js");
    return rotations.as_stored;
}

void sampleAt(const SamplerData& s, int width, bool quaternion, double t, double* out) {
    const size_t n = s.times.size();
    const bool cubic = s.interpolation == Interpolation::kCubic;
    const size_t key_stride = size_t(width) * (cubic ? 3 : 1);
    const size_t value_offset = cubic ? size_t(width) : 0;
    auto value = [&](size_t k, int c) { return double(s.values[k * key_stride + value_offset + size_t(c)]); };
    auto copyKey = [&](size_t k) {
        for (int c = 0; c < width; ++c) out[c] = value(k, c);
    };
    if (n == 1 || t <= double(s.times[0])) {
        copyKey(0);
    } else if (t >= double(s.times[n - 1])) {
        copyKey(n - 1);
    } else {
        const size_t k1 = size_t(
            std::upper_bound(s.times.begin(), s.times.end(), t, [](double a, float b) { return a < double(b); }) -
            s.times.begin());
        const size_t k = k1 - 1;
        const double t0 = s.times[k], t1 = s.times[k1];
        const double u = (t - t0) / (t1 - t0);
        if (s.interpolation == Interpolation::kStep || u <= 0) {
            copyKey(k);
        } else if (s.interpolation == Interpolation::kLinear) {
            if (quaternion) {
                double a[4], b[4];
                for (int c = 0; c < 4; ++c) a[c] = value(k, c), b[c] = value(k1, c);
                slerpFlat(a, b, u, out);
            } else {
                for (int c = 0; c < width; ++c) out[c] = (1 - u) * value(k, c) + u * value(k1, c);
            }
        } else {
            const double td = t1 - t0, u2 = u * u, u3 = u2 * u;
            const double h00 = 2 * u3 - 3 * u2 + 1, h10 = u3 - 2 * u2 + u, h01 = -2 * u3 + 3 * u2, h11 = u3 - u2;
            for (int c = 0; c < width; ++c) {
                const double p0 = value(k, c), p1 = value(k1, c);
                const double m0 =
                    td * double(s.values[k * key_stride + 2 * size_t(width) + size_t(c)]);  // out-tangent of k
                const double m1 = td * double(s.values[k1 * key_stride + size_t(c)]);       // in-tangent of k+1
                out[c] = h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1;
            }
        }
    }
    if (quaternion) {
        const double norm = std::sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2] + out[3] * out[3]);
        if (norm > 0)
            for (int c = 0; c < 4; ++c) out[c] /= norm;
    }
}

void sampleRotationAsThree(const SamplerData& s, double t, double out[4]) {
    const size_t n = s.times.size();
    const bool cubic = s.interpolation == Interpolation::kCubic;
    const size_t stride = cubic ? 12 : 4, value = cubic ? 4 : 0;  // CUBICSPLINE: in-tangent, value, out-tangent
    auto key = [&](size_t k, size_t c) { return double(s.values[k * stride + value + c]); };
    auto copyKey = [&](size_t k) {
        for (size_t c = 0; c < 4; ++c) out[c] = key(k, c);
    };
    if (t < double(s.times[0])) return copyKey(0);
    if (t >= double(s.times[n - 1])) return copyKey(n - 1);
    const size_t k1 = size_t(
        std::upper_bound(s.times.begin(), s.times.end(), t, [](double a, float b) { return a < double(b); }) -
        s.times.begin());
    const size_t k = k1 - 1;
    const double t0 = s.times[k], t1 = s.times[k1];
    if (s.interpolation == Interpolation::kStep) return copyKey(k);
    if (s.interpolation == Interpolation::kLinear) {
        double a[4], b[4];
        for (size_t c = 0; c < 4; ++c) a[c] = key(k, c), b[c] = key(k1, c);
        return slerpFlat(a, b, (t - t0) / (t1 - t0), out);
    }
    // GLTFCubicSplineInterpolant.interpolate_, then Quaternion.normalize (a zero quaternion becomes the identity).
    const double td = t1 - t0, p = (t - t0) / td, pp = p * p, ppp = pp * p;
    const double s2 = -2 * ppp + 3 * pp, s3 = ppp - pp, s0 = 1 - s2, s1 = s3 - pp + p;
    for (size_t c = 0; c < 4; ++c) {
        const double m0 = double(s.values[k * 12 + 8 + c]) * td;  // out-tangent of k
        const double m1 = double(s.values[k1 * 12 + c]) * td;     // in-tangent of k + 1
        out[c] = s0 * key(k, c) + s1 * m0 + s2 * key(k1, c) + s3 * m1;
    }
    const double l = std::sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2] + out[3] * out[3]);
    if (l == 0) {
        out[0] = out[1] = out[2] = 0, out[3] = 1;
        return;
    }
    for (size_t c = 0; c < 4; ++c) out[c] = out[c] * (1 / l);
}

Eigen::Matrix4d Evaluator::local(int animation, double t, int n) const {
    const auto& node = m_.nodes[size_t(n)];
    Eigen::Matrix4d local = Eigen::Matrix4d::Identity();
    const std::vector<int>* channels =
        animation >= 0 ? &animations_[size_t(animation)].channels_of_node[size_t(n)] : nullptr;
    bool animated_trs = false;
    if (channels)
        for (int c : *channels)
            if (animations_[size_t(animation)].channels[size_t(c)].path != Path::kWeights) animated_trs = true;
    if (node.matrix.size() == 16 && !animated_trs) {
        for (int i = 0; i < 16; ++i) local(i % 4, i / 4) = node.matrix[size_t(i)];
        return local;
    }
    double t3[3] = {0, 0, 0}, r4[4] = {0, 0, 0, 1}, s3[3] = {1, 1, 1};
    if (node.translation.size() == 3) std::copy(node.translation.begin(), node.translation.end(), t3);
    if (node.rotation.size() == 4) std::copy(node.rotation.begin(), node.rotation.end(), r4);
    if (node.scale.size() == 3) std::copy(node.scale.begin(), node.scale.end(), s3);
    if (animated_trs)
        for (int c : *channels) {
            const AnimationData& a = animations_[size_t(animation)];
            const ChannelData& ch = a.channels[size_t(c)];
            const SamplerData& s = a.samplers[size_t(ch.sampler)];
            if (ch.path == Path::kTranslation) sampleAt(s, 3, false, t, t3);
            if (ch.path == Path::kRotation && as_stored_) sampleRotationAsThree(s, t, r4);
            if (ch.path == Path::kRotation && !as_stored_) sampleAt(s, 4, true, t, r4);
            if (ch.path == Path::kScale) sampleAt(s, 3, false, t, s3);
        }
    if (as_stored_) return composeAsThree(t3, r4, s3);
    Eigen::Quaterniond q(r4[3], r4[0], r4[1], r4[2]);
    if (q.norm() > 0) q.normalize();
    local.topLeftCorner<3, 3>() = q.toRotationMatrix() * Eigen::Vector3d(s3[0], s3[1], s3[2]).asDiagonal();
    local.topRightCorner<3, 1>() = Eigen::Vector3d(t3[0], t3[1], t3[2]);
    return local;
}

void Evaluator::pose(int animation, double t, const std::vector<int>& nodes) {
    for (int n : nodes) {
        const int p = parent_[size_t(n)];
        const Eigen::Matrix4d l = local(animation, t, n);
        world_[size_t(n)] = p >= 0 ? Eigen::Matrix4d(world_[size_t(p)] * l) : l;
    }
}


void Evaluator::morphWeights(int animation, double t, int node, std::vector<double>& w) const {
    const auto& n = m_.nodes[size_t(node)];
    const size_t T = meshTargetCount(m_, n.mesh);
    w.assign(T, 0.0);
    if (n.weights.size() == T)
        w = n.weights;
    else if (n.mesh >= 0 && m_.meshes[size_t(n.mesh)].weights.size() == T)
        w = m_.meshes[size_t(n.mesh)].weights;
    if (animation < 0 || T == 0) return;
    const AnimationData& a = animations_[size_t(animation)];
    for (int c : a.channels_of_node[size_t(node)]) {
        const ChannelData& ch = a.channels[size_t(c)];
        if (ch.path == Path::kWeights) sampleAt(a.samplers[size_t(ch.sampler)], int(T), false, t, w.data());
    }
}

}  // namespace hyperskin
