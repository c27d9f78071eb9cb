// hyperskin: the stages of importGltf after the model is read and validated: animations, primitive instances,
// frame plans, evaluation (import/ only). API and license in hyperskin.h.
#pragma once

#include "gltf/validate.h"

#include <hyperskin/stages.h>

#include <tiny_gltf.h>

#include <Eigen/Geometry>

#include <cstdint>
#include <limits>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace hyperskin {

// ---------------------------------------------------------------------------------------------
// Animations (animation.cpp)
// ---------------------------------------------------------------------------------------------

enum class Path { kTranslation, kRotation, kScale, kWeights };
enum class Interpolation { kLinear, kStep, kCubic };

struct SamplerData {
    std::vector<float> times;   // N key times, strictly increasing
    std::vector<float> values;  // N * width (3 N * width for CUBICSPLINE: in-tangent, value, out-tangent)
    Interpolation interpolation = Interpolation::kLinear;
    int output = -1;  // its output accessor
};

struct ChannelData {
    int sampler = -1;
    int node = -1;
    Path path = Path::kTranslation;
    int width = 0;  // floats per key value: 3, 4 or the target count
};

struct AnimationData {
    std::string name;
    std::vector<SamplerData> samplers;
    std::vector<ChannelData> channels;
    std::vector<std::vector<int>> channels_of_node;  // node -> indices into channels
};

// The rotations of a file (node rotations, rotation keys) that are not unit quaternions, for readRotations.
struct RotationLengths {
    bool as_stored = false;  // some rotation is off unit length beyond float rounding (kUnitRounding)
    int off = 0;             // rotations off unit length beyond the rounding of their storage
    double farthest = 0;     // the largest | |q| - 1 | of those
    std::string where;       // and where it is
    // Notes rotation `where` of length `length`, stored with a rounding of `storage_rounding` (of a unit value).
    void add(double length, double storage_rounding, const std::string& where);
};

// | |q| - 1 | below which engines that use a rotation as stored and engines that normalise it agree to float
// rounding: a few float32 roundings of its components (CesiumMan's keys: up to 2.8e-7).
constexpr double kUnitRounding = 1e-6;

// Decodes and checks every animation: accessor types per path, counts, finite values, strictly increasing key
// times, rotations of unit length within the Khronos validator's tolerance, one channel per node and path.
// Channels that target no node or an unknown path are skipped with a warning. Rotation keys off unit length
// beyond float rounding are noted in `rotations`.
Status loadAnimations(const Validator& val, const tinygltf::Model& m, std::vector<AnimationData>& animations,
                      RotationLengths& rotations, std::vector<std::string>* warnings);

// Whether the file's rotations are evaluated as stored (as three.js uses them): where some node rotation or
// rotation key (`rotations`, from loadAnimations) is off unit length beyond float rounding. Where one is off
// beyond the rounding of its storage (a float, or a quantum of a normalized integer), one warning says so.
bool readRotations(const tinygltf::Model& m, RotationLengths& rotations, std::vector<std::string>* warnings);

// Value of a sampler at time t (clamped to its key range), `width` floats, written to out; quaternion: made unit,
// between LINEAR keys from three.js's slerp (Quaternion.slerpFlat).
void sampleAt(const SamplerData& s, int width, bool quaternion, double t, double* out);

// The rotation of a sampler at time t as three.js evaluates it, keys as stored (Interpolant.evaluate): before
// the first key and from the last key on, that key; between keys (t0 <= t < t1) STEP: the key at t0, LINEAR:
// Quaternion.slerpFlat, CUBICSPLINE: GLTFCubicSplineInterpolant's Hermite spline made unit
// (GLTFCubicSplineQuaternionInterpolant).
void sampleRotationAsThree(const SamplerData& s, double t, double out[4]);

// Node transforms and morph weights at a time of one animation (or at rest).
class Evaluator {
public:
    // parent: per node, -1 for a root (validateNodes). rotations_as_stored (readRotations): node rotations and
    // rotation keys are used as stored and composed as three.js composes them (Matrix4.compose: a quaternion of
    // length l turns into l^2 R + (1 - l^2) I, R its rotation), else made unit.
    Evaluator(const tinygltf::Model& model, const std::vector<AnimationData>& animations,
              const std::vector<int>& parent, bool rotations_as_stored)
        : m_(model),
          animations_(animations),
          parent_(parent),
          as_stored_(rotations_as_stored),
          world_(model.nodes.size(), Eigen::Matrix4d::Identity()) {}

    // Poses `nodes` (every parent listed before its children, ancestors included) at time t of
    // `animation` (-1: rest, no animation).
    void pose(int animation, double t, const std::vector<int>& nodes);

    // World matrix of `node` at the last pose.
    const Eigen::Matrix4d& world(int node) const { return world_[size_t(node)]; }

    // Morph weights of `node` at time t of `animation` (-1: rest): the weights channel, else
    // node.weights, else mesh.weights, else zeros.
    void morphWeights(int animation, double t, int node, std::vector<double>& w) const;

private:
    // Local matrix of `node` at time t of `animation` (-1: rest).
    Eigen::Matrix4d local(int animation, double t, int node) const;

    const tinygltf::Model& m_;
    const std::vector<AnimationData>& animations_;
    const std::vector<int>& parent_;
    bool as_stored_ = false;
    std::vector<Eigen::Matrix4d> world_;
};

// ---------------------------------------------------------------------------------------------
// Primitives and their instances (primitives.cpp, instances.cpp)
// ---------------------------------------------------------------------------------------------

struct PrimitiveData {
    Eigen::Matrix3Xf base;                         // 3 x V, decoded POSITION
    std::vector<Eigen::Matrix3Xf> targets;         // per target 3 x V displacement (empty: no POSITION)
    Eigen::Matrix3Xf normals;                      // 3 x V decoded NORMAL; empty: none, or not asked for, or
                                                   // a target moves POSITION without NORMAL (normalsMove)
    std::vector<Eigen::Matrix3Xf> normal_targets;  // per target 3 x V NORMAL displacement (empty: none)
    Eigen::Matrix3Xi triangles;                    // 3 x T
    int64_t morph_target_bytes = 0;
    int sets = 0;                  // JOINTS_n / WEIGHTS_n sets (1 once readSkinWeightsAsThree has read them)
    std::vector<uint32_t> joints;  // V * 4 * sets
    std::vector<float> weights;    // V * 4 * sets
    bool weights_read = false;     // readSkinWeightsAsThree has read them
};

struct Instance {
    int node = -1, mesh = -1, primitive = -1;
    std::string label;
    std::shared_ptr<const PrimitiveData> data;
    bool skinned = false;
    std::vector<int> joint_nodes;               // skin joints
    std::vector<Eigen::Matrix4d> inverse_bind;  // per joint
    std::vector<int> pose_nodes;                // nodes to pose, parents first
    std::vector<char> drives_trs;               // per node: its TRS channels move this instance
};

// The decoded primitives, by (mesh, primitive): instances of one mesh share them.
using DecodedPrimitives = std::map<std::pair<int, int>, std::shared_ptr<PrimitiveData>>;

// Decodes primitive `primitive` of `mesh` (validated): POSITION and morph targets, NORMAL and its targets with
// `normals` where they move with the surface, triangles, JOINTS_n / WEIGHTS_n. `decoded_bytes` counts what the
// primitives decoded so far hold (POSITION, NORMAL with `normals`, and their targets, as float), so that a file of
// accessors without buffer views (zeros, no bytes in the file) is refused before it fills the memory.
// storage_ratio: DecodedViews::storage_ratio, for PrimitiveData::morph_target_bytes.
Status decodePrimitive(const Validator& val, const tinygltf::Model& m, int mesh, int primitive, int64_t max_bytes,
                       const std::vector<double>& storage_ratio, bool normals, double& decoded_bytes,
                       PrimitiveData& out);

// The skin weights of a mesh's skinned primitives as readSkinWeightsAsThree found them, for one warning per mesh.
struct SkinWeightNotes {
    int64_t vertices = 0;
    int64_t off = 0;         // vertices whose WEIGHTS_0 do not sum to 1 to float rounding (the validator's check)
    int64_t unweighted = 0;  // vertices without WEIGHTS_0 weight
    int64_t second_set = 0;  // vertices with weight in JOINTS_1/WEIGHTS_1 or a later set
    int64_t above_one = 0;   // vertices with a weight above 1
    double smallest = std::numeric_limits<double>::infinity();  // sums of WEIGHTS_0 magnitudes
    double largest = -std::numeric_limits<double>::infinity();
    double second_share = 0;  // the largest share of a vertex's weight past WEIGHTS_0
};

// The decoded skin weights of a skinned primitive as three.js skins with them (GLTFLoader reads JOINTS_0 and
// WEIGHTS_0 only and calls SkinnedMesh.normalizeSkinWeights): d.sets becomes 1, and where some vertex's
// weights do not sum to 1 to float rounding or a later set carries weight, every vertex's weights are divided by
// the sum of their magnitudes (a vertex without weight: wholly its JOINTS_0.x joint) and stored back as the
// accessor stores them. Blender normalises too, over every set, after clamping each weight to 1 (a vertex group
// weight), and leaves a vertex without weight unskinned. A file whose weights sum to 1 keeps them as they are.
// Adds what it found to `notes`.
void readSkinWeightsAsThree(const tinygltf::Model& m, const tinygltf::Primitive& prim, PrimitiveData& d,
                            SkinWeightNotes& notes);

// The warning on a mesh's skin weights ("" where they sum to 1 and only JOINTS_0/WEIGHTS_0 carry weight).
std::string skinWeightWarning(const std::string& mesh, const SkinWeightNotes& notes);

// Every primitive instance with POSITION, in node order, then primitive order (one without POSITION is skipped
// with a warning): its decoded data, skin (joints, inverse bind matrices; the weights as three.js reads them,
// readSkinWeightsAsThree, with one warning per mesh where that changes them) and the nodes that move it.
// parent, order: from validateNodes.
Status buildInstances(const Validator& val, const tinygltf::Model& m, const ImportSettings& settings,
                      const std::vector<double>& storage_ratio, const std::vector<int>& parent,
                      const std::vector<int>& order, std::vector<Instance>& instances, DecodedPrimitives& decoded,
                      std::vector<std::string>* warnings);

// The frames an instance is evaluated at, per animation.
struct ClipPlan {
    ClipRange clip;
    std::vector<float> times;
};

// Per instance, its clips and their frame times: the key times of the channels that move it (planClip), or
// settings.sample's times. Refuses a plan whose evaluation needs more memory than settings.max_bytes.
Status planFrames(const std::string& file, const std::vector<Instance>& instances,
                  const std::vector<AnimationData>& animations, const DecodedPrimitives& decoded,
                  const ImportSettings& settings, std::vector<std::vector<ClipPlan>>& plans);

// ---------------------------------------------------------------------------------------------
// Evaluation (evaluate.cpp)
// ---------------------------------------------------------------------------------------------

// The AnimatedMesh of one instance: rest (bind) pose, still pose, frames and normals at its plans' times, and
// whether anything moves it. Errors: positions that are not finite in single precision.
Status evaluateInstance(const std::string& file, const tinygltf::Model& m, const Instance& inst,
                        const std::vector<ClipPlan>& plans, Evaluator& ev, AnimatedMesh& am);

// importGltf of bytes that are to be the file at `path` (not read from it): external URIs resolve in path's folder,
// messages name path's file. For a file about to be written, read back before it is.
Status importGltfBytesAt(const std::vector<unsigned char>& bytes, const std::string& path,
                         const ImportSettings& settings, Scene& scene, std::vector<std::string>* warnings);

}  // namespace hyperskin
