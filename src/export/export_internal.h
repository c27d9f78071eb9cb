// hyperskin: the structs the export passes hand each other, and the passes. API and license in hyperskin.h.
//
// writeGltfBytes (export_gltf.cpp) puts the passes in order: the output model starts as a copy of the input's (or
// one built for an OBJ sequence); convertNode (nodes.cpp) turns each node with solved instances into a skinned one
// (geometry.cpp, bones.cpp, skin.cpp, animation.cpp, targets.cpp), appending new data to one extra buffer; the
// animations are tidied (animation.cpp, skin.cpp); quantizeKeptMeshes (kept_geometry.cpp) stores the kept
// morph-target meshes in KHR_mesh_quantization integers, dequantized by a child node of theirs, where the file is
// then smaller (it is written both ways); compressDraco (compression.cpp) replaces the solved primitives' geometry
// by Draco blocks; rebuildBuffers (buffers.cpp, images.cpp) packs everything still referenced into buffer 0;
// compressMeshopt compresses its views; serializeGltf (gltf/write.h) writes the bytes.
#pragma once

#include "gltf/write.h"

#include <hyperskin/stages.h>

#include <tiny_gltf.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <utility>
#include <vector>

namespace hyperskin {

// Whether the POSITION of `mesh` is written in KHR_mesh_quantization integers: with quantize_mesh, except for points
// and lines, which three.js draws unskinned, so that the dequantization in the inverse bind matrices never reaches them.
inline bool quantizesPositions(const AnimatedMesh& mesh, const ExportSettings& settings) {
    return settings.quantize_mesh && !mesh.points_or_lines;
}

// The grid of KHR_mesh_quantization positions: 2^bits - 1 steps over the largest side of the box lo .. hi, one step
// for x, y and z (so that the dequantization, a uniform scale, leaves normals as they are); stored as unsigned shorts
// (bytes for 8 bits).
struct PositionGrid {
    Eigen::Vector3d lo;
    double steps, step;
    PositionGrid(const Eigen::Vector3d& lo_, const Eigen::Vector3d& hi, int bits)
        : lo(lo_),
          steps(double((1 << bits) - 1)),
          step((hi - lo_).maxCoeff() > 0 ? (hi - lo_).maxCoeff() / steps : 1.0) {}
    uint16_t index(double value, int axis) const {
        const double index = std::round((value - lo(axis)) / step);
        return index > 0 ? uint16_t(std::min(index, steps))
                         : 0;  // NaN -> 0: a float-to-integer cast of NaN is undefined
    }
    double value(uint16_t index, int axis) const { return lo(axis) + step * double(index); }
};

constexpr int kArrayBuffer = TINYGLTF_TARGET_ARRAY_BUFFER;
constexpr int kElementArrayBuffer = TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER;
constexpr int kFloat = TINYGLTF_COMPONENT_TYPE_FLOAT;
constexpr int kUByte = TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE;
constexpr int kUShort = TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT;
constexpr int kUInt = TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT;
constexpr int kByte = TINYGLTF_COMPONENT_TYPE_BYTE;
constexpr int kShort = TINYGLTF_COMPONENT_TYPE_SHORT;

// ---------------------------------------------------------------------------------------------
// What flows between the passes
// ---------------------------------------------------------------------------------------------

// The writer's inputs, as writeGltfBytes takes them: every pass reads them, none changes them.
struct ExportInput {
    const Scene& scene;
    const std::vector<Skinning>& skinnings;       // [m] belongs to scene.meshes[m] (checkInputs: one per mesh)
    const std::vector<QuantizedSkin>& quantized;  // [m], where it has columns: the stored JOINTS/WEIGHTS
    const ExportSettings& settings;
    // Whether instance m is skinned (a skinning with columns); the others pass through.
    bool solved(size_t m) const {
        return m < skinnings.size() && skinnings[m].transforms.cols() > 0 && skinnings[m].weights.cols() > 0;
    }
};

// Where instance m (scene.meshes[m]) lies in the output model.
struct InstanceSlot {
    int node = -1, mesh = -1, primitive = -1;
};

// The accessors that the passes add, by role: ExportStats counts their bytes, and compressMeshopt chooses each
// view's filter by them. rebuildBuffers renumbers them with the accessors.
struct AccessorRoles {
    std::set<int> skin;                         // JOINTS_n and WEIGHTS_n
    std::set<int> animation;                    // sampler inputs and outputs of the channels the writer adds
    std::set<int> inverse_binds;
    std::set<int> geometry;                     // rest geometry of the solved primitives (not JOINTS/WEIGHTS)
    std::set<int> targets;                      // residual morph targets (Skinning::targets)
    std::map<int, double> target_steps;         // their EXT_meshopt_compression fixed-point step, in their units
    std::set<int> rotations, scales, translations;  // joint channel outputs (disjoint)
    std::set<int> draco;                        // data inside a Draco block (no buffer view)
    // The kept meshes' quantized geometry and targets (quantizeKeptMeshes), also in `geometry` and `targets`, which
    // choose their compression as for the skinned meshes'; ExportStats, which counts what the skins add, leaves
    // them out.
    std::set<int> kept;

    // Which joint channel output accessor a is: 1 rotation, 2 scale, 3 translation, 0 none.
    int channelKind(int a) const {
        return rotations.count(a) ? 1 : scales.count(a) ? 2 : translations.count(a) ? 3 : 0;
    }
    // Every set and step keyed by old index renumbered by accessor_map (old -> new); unmapped ones go.
    void renumber(const std::map<int, int>& accessor_map);
};

// A primitive that convertNode skinned: Draco compresses these, and their rest geometry counts as geometry.
struct SolvedPrimitive {
    int mesh = -1, primitive = -1;
    std::string label;  // the instance's label, for messages
};

// A warning, where the caller collects them.
inline void warn(std::vector<std::string>* warnings, const std::string& text) {
    if (warnings) warnings->push_back(text);
}

inline bool isJointsOrWeights(const std::string& name) {
    return name.rfind("JOINTS_", 0) == 0 || name.rfind("WEIGHTS_", 0) == 0;
}

// ---------------------------------------------------------------------------------------------
// buffers.cpp: new data, the rebuild that packs buffer 0, POSITION bounds, stored bytes
// ---------------------------------------------------------------------------------------------

// Appends bytes as a new buffer view of buffer `buffer` (4-byte aligned start); returns its index.
int appendView(tinygltf::Model& model, int buffer, const unsigned char* bytes, size_t size, int target,
               size_t stride = 0);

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

// Appends an accessor with its own tightly packed view of buffer `buffer`; values holds count * components
// values. Returns its index.
template <typename T>
int appendAccessor(tinygltf::Model& model, int buffer, const std::vector<T>& values, int component_type, int type,
                   bool normalized, int target, bool min_max) {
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

// Points p at `size` bytes from offset into a buffer view of the model. Errors, naming `what`: a view or buffer that
// does not exist, bytes outside the view or the view outside its buffer.
Status viewRange(const tinygltf::Model& model, int view_index, size_t offset, size_t size, const unsigned char*& p,
                 const std::string& what);

// Where the images' bytes come from and may stay (images.cpp).
struct ImageSources {
    std::string base_dir;                                // the input's folder, for external URIs
    std::optional<std::filesystem::path> output_folder;  // .gltf written there: an image that resolves next to it
                                                         // stays external; none (in memory): every image embedded
    bool binary = true;                                  // GLB: every image in the BIN chunk
};

// Packs every accessor, Draco block and image that the model still references into one new buffer 0 (4-byte
// aligned views; vertex attributes with 4-byte aligned strides; the joint channels' keys and the sparse
// accessors' parts sharing one view per kind), renumbering accessors and views; roles follow. Errors: a
// referenced accessor, view or buffer that does not exist, data outside its view.
Status rebuildBuffers(tinygltf::Model& model, const ImageSources& images, AccessorRoles& roles,
                      std::vector<std::string>* warnings);

// POSITION accessors (of primitives and morph targets) without min and max get the bounds of their data, which the
// validator requires (an input may lack them: tinygltf and three.js read it anyway).
Status boundPositions(tinygltf::Model& model);

// Bytes that `accessors` take in the file: their share of a compressed view (meshopt) as stored; Draco accessors
// (counted by their blocks) excluded.
int64_t storedBytes(const tinygltf::Model& model, const std::set<int>& accessors, const std::set<int>& draco,
                    const MeshoptViews& meshopt);

// ---------------------------------------------------------------------------------------------
// images.cpp
// ---------------------------------------------------------------------------------------------

// The rebuild's images: bytes of buffer-view images copied to out (views shared through view_map, old -> new),
// external and data: images embedded where the output must be self-contained (GLB) or where their URI would not
// resolve next to the output; mimeTypes settled by their bytes. `model` is read as it was before the rebuild.
Status placeImages(tinygltf::Model& model, const ImageSources& sources, tinygltf::Model& out,
                   std::map<int, int>& view_map, std::vector<std::string>* warnings);

// ---------------------------------------------------------------------------------------------
// geometry.cpp: a solved primitive's rest geometry
// ---------------------------------------------------------------------------------------------

// NORMAL replaced by skinning.normals (fitRestNormals; 3 x V, the primitive's own space) where both fit V vertices.
void replaceNormals(tinygltf::Model& model, int buffer, const Skinning& skinning, int V,
                    tinygltf::Primitive& primitive);

// KHR_mesh_quantization of the primitive: POSITION on the grid of 2^position_bits - 1 steps over its largest
// bounding-box side (unsigned bytes for 8 bits, else shorts), NORMAL/TANGENT as normalized bytes, TEXCOORD_n in
// [0, 1] as normalized shorts. dequantize maps the stored POSITION to the old one.
Status quantizeGeometry(tinygltf::Model& model, int buffer, tinygltf::Primitive& primitive, const std::string& what,
                        int position_bits, Eigen::Matrix4d& dequantize);

// A triangle list's indices in the order the meshopt TRIANGLES codec compresses best (meshoptOptimizeTriangles;
// strip: for ExportSettings::reorder_vertices). Other primitives and out-of-range indices stay.
Status optimizeTriangles(tinygltf::Model& model, int buffer, tinygltf::Primitive& primitive, const std::string& what,
                         bool strip);

// ExportSettings::reorder_vertices: the vertices in the order the triangles first use them, every attribute and
// the indices permuted alike; order[n] = the old vertex of new vertex n (empty: unchanged). The skin accessors
// replaced are replaced in skin_accessors too.
Status reorderVertices(tinygltf::Model& model, int buffer, tinygltf::Primitive& primitive, const std::string& what,
                       std::set<int>& skin_accessors, std::vector<uint32_t>& order);

// An unsolved primitive of a skinned node: its morph targets at the default weights (non-zero ones) added to its
// POSITION, NORMAL and TANGENT, since the skinned mesh keeps no targets.
Status bakeStaticMorphs(tinygltf::Model& model, int buffer, tinygltf::Primitive& primitive,
                        const std::vector<double>& default_weights, const std::string& what);

// ---------------------------------------------------------------------------------------------
// bones.cpp: a solved instance's bones as joint nodes and their keys
// ---------------------------------------------------------------------------------------------

// Keys of one bone over all frames of an instance (double, world space).
struct BoneKeys {
    Eigen::Vector3d pivot = Eigen::Vector3d::Zero();  // c_j: rest translation of the bone node
    std::vector<Eigen::Vector3d> translation;         // F; A c_j + t
    std::vector<Eigen::Quaterniond> rotation;         // F; R1 of A = R1 diag(s) R2
    std::vector<Eigen::Vector3d> scale;               // F; s
    std::vector<Eigen::Quaterniond> joint_rotation;   // F; R2
    // The nodes' own TRS, which engines show where no channel animates them: at the pivot, or the still pose.
    Eigen::Vector3d rest_translation = Eigen::Vector3d::Zero(), rest_scale = Eigen::Vector3d::Ones();
    Eigen::Quaterniond rest_rotation = Eigen::Quaterniond::Identity();
    Eigen::Quaterniond rest_joint_rotation = Eigen::Quaterniond::Identity();
    bool still = false;   // the rest TRS is a still pose, not the bind pose (at the pivot, no rotation or scale)
    double reach = 0;     // largest distance from the pivot of a rest vertex the bone drives (world units)
};

// The keys of the B bones of an instance (pivot: the weighted centroid of the rest vertices a bone drives), each
// continuous over the frames. rigid: R1 the nearest rotation of A (a warning where A is not nearly one). Errors: a
// key or still pose that is not finite.
Status boneKeys(const AnimatedMesh& mesh, const Skinning& skinning, bool rigid, std::vector<BoneKeys>& bones,
                std::vector<std::string>* warnings);

// Node indices of the bones: bone[j] carries T R1 S (the channels' target), twist[j] R2 below it, joint[j] the skin's
// joint that the vertices name: twist[j] itself, or below it an unanimated hs_bind_N where the bone rests at a still
// pose (bindJoint); a rigid bone over a rigid bind (addBoneNodes) is one node, all three.
struct BoneNodes {
    std::vector<int> bone, twist, joint;
};

// Adds the bones' nodes below `skeleton`, at their rest TRS, named hs_bone_N / hs_joint_N (/ hs_bind_N) with N
// counting on from bone_counter over every skin of the file. rigid_bind: the inverse bind matrices' 3x3 part is a
// rotation, so that a rigid bone can be its own joint (else it gets an unanimated hs_joint_N, for Blender).
BoneNodes addBoneNodes(tinygltf::Model& model, const std::vector<BoneKeys>& bones, bool rigid, bool rigid_bind,
                       int skeleton, int& bone_counter);

// Blender's importer takes a joint's bind pose from its nodes' rest TRS (rotation and translation, not scale) unless
// the node and its parent both are joints, and binds the mesh by it; where a bone rests at a still pose that is not
// the bind pose, bone[j] is made a joint too (no vertex names it) with this inverse bind matrix, R2 at rest times a
// move of the pivot to the origin, so that Blender's bind of joint[j] is at the pivot, as the glTF's.
Eigen::Matrix4d bindJoint(const BoneKeys& bone);

// A LINEAR clip's rotation channels: the number of equal pieces each interval between keys `first` ..
// first + count - 1 is cut into, by keys on three.js's interpolation, so that Blender, which interpolates rotations
// otherwise (nlerp where three.js slerps), shows every vertex within `tolerance` (world units) of three.js.
// count - 1 entries, each 1 where none is needed.
std::vector<int> keyPieces(const AnimatedMesh& mesh, const Skinning& skinning, const std::vector<BoneKeys>& bones,
                           size_t first, size_t count, double tolerance);

// Bone keys as three.js and hyperskin interpolate them at u in [0, 1] from key k to key k + 1: translation and scale
// linearly, rotations by slerp (the keys' signs are continuous: the shorter way). u = 0 gives key k as it is.
struct BoneSample {
    Eigen::Vector3d translation, scale;
    Eigen::Quaterniond rotation, joint_rotation;
};
BoneSample sampleBone(const BoneKeys& bone, size_t k, double u);

// ---------------------------------------------------------------------------------------------
// skin.cpp: JOINTS/WEIGHTS, inverse bind matrices, skins
// ---------------------------------------------------------------------------------------------

// One skin while convertNode builds it: its joints and their inverse bind matrices, in joint order.
struct SkinBuild {
    tinygltf::Skin skin;
    std::vector<float> inverse_binds;  // 16 per joint, column-major
    void addJoint(int node, const Eigen::Matrix4d& inverse_bind);
    // Joints that no vertex names (bindJoint), which go after every other joint (finish) so that the vertices'
    // joint numbers stay as jointLayout counts them.
    std::vector<std::pair<int, Eigen::Matrix4d>> bind_only;
    void finish();
};

// JOINTS_n/WEIGHTS_n of a solved primitive in place of any it had: the quantized streams where `quantized` has
// columns (checked: shape, bits, joints < B, exact sums), else the solved weights in float; joints numbered from
// joint_offset, stored as joint_type (UNSIGNED_BYTE or UNSIGNED_SHORT). A warning where vertices have more than 4
// influences (engines that read 4 drop the rest). The accessors join skin_accessors.
Status addSkinAttributes(tinygltf::Model& model, int buffer, const AnimatedMesh& mesh, const Skinning& skinning,
                         const QuantizedSkin* quantized, int joint_offset, int joint_type,
                         tinygltf::Primitive& primitive, std::set<int>& skin_accessors,
                         std::vector<std::string>* warnings);

// JOINTS_0/WEIGHTS_0 binding each of `count` vertices wholly to `joint`.
void bindToJoint(tinygltf::Model& model, int buffer, size_t count, int joint, int joint_type,
                 tinygltf::Primitive& primitive, std::set<int>& skin_accessors);

// Skins that only the converted nodes used (replaced: those nodes' old skins) go, and so do the channels of their
// joints where nothing else hangs below them; the joint nodes stay, so that no node index changes.
void dropReplacedSkins(tinygltf::Model& model, const std::set<int>& replaced_skins,
                       const std::set<int>& converted_nodes);

// ---------------------------------------------------------------------------------------------
// animation.cpp: channels, samplers, clips
// ---------------------------------------------------------------------------------------------

// One animation per clip of the instance (its input animation), each with a sampler and channel per joint TRS path
// (scale and joint rotation only where they leave the nodes' rest values, and not for rigid bones), at the clip's
// key times; the rotations, of a LINEAR clip, also at the keys between them that Blender needs (keyPieces). Without a
// document the animations are made (named after the clips). Errors: a clip that names an animation the file lacks.
Status addJointChannels(tinygltf::Model& model, int buffer, const AnimatedMesh& mesh, const Skinning& skinning,
                        bool from_document, const std::vector<BoneKeys>& bones, const BoneNodes& nodes, bool rigid,
                        AccessorRoles& roles);

// A sampler and channel that animate `node`'s morph weights over one clip (times, then per key the weights).
void addWeightChannel(tinygltf::Model& model, int buffer, tinygltf::Animation& animation, int node, bool step,
                      const std::vector<float>& times, const std::vector<float>& weights, AccessorRoles& roles);

// Removes the channels that animate node `node` along one of `paths`.
void removeChannels(tinygltf::Model& model, int node, const std::set<std::string>& paths);

// KHR_animation_pointer channels that animate the morph weights of a mesh without targets left go, with a warning.
void dropDanglingPointerChannels(tinygltf::Model& model, std::vector<std::string>* warnings);

// Samplers no channel uses go, and so do animations without channels (a warning for each, from a document), which
// renumbers the ones after them: animation_index[input animation] = its index in the output, or -1. Errors: a
// channel that names a sampler that does not exist.
Status compactAnimations(tinygltf::Model& model, bool from_document, std::vector<int>& animation_index,
                         std::vector<std::string>* warnings);

// ---------------------------------------------------------------------------------------------
// targets.cpp: residual and key-correction morph targets
// ---------------------------------------------------------------------------------------------

// The solved instances of one node, as targets and animation see them.
struct NodeInstances {
    int node = -1;
    std::string label;                       // "node 'Head'", for messages
    std::vector<size_t> ordered;             // its instances m, in primitive order
    std::vector<Eigen::Matrix4d> dequantize; // [o]: maps instance ordered[o]'s stored POSITION to its old one
};

// The residual morph targets of a node's instances as morph targets of every primitive of `mesh` (glTF gives them
// all the same targets; zeros where a primitive is another's), in each primitive's stored units (sparse where
// mostly zero), with one weight channel per clip on the node. Errors: Draco (its vertex order), instances with
// different key times, a primitive without POSITION, targets that are not finite.
Status addResidualTargets(const ExportInput& input, tinygltf::Model& model, int buffer,
                          const std::vector<InstanceSlot>& slots,
                          const std::vector<std::vector<uint32_t>>& vertex_order, const NodeInstances& node,
                          tinygltf::Mesh& mesh, AccessorRoles& roles);

// A morph target's VEC3 accessor of `values` (count x 3) in the units of `component`: BYTE or SHORT (whole
// numbers, rounded), or FLOAT; sparse where mostly zero (with meshopt, where a quarter of the dense bytes).
int appendTargetAccessor(tinygltf::Model& model, int buffer, const std::vector<float>& values, int component,
                         bool meshopt);

// A morph target's POSITION accessor (values: count x 3 in stored units): with quantize_mesh, where every value is a
// whole number, BYTE where every one fits, else SHORT where every one fits (KHR_mesh_quantization); FLOAT otherwise.
int appendTarget(tinygltf::Model& model, int buffer, const std::vector<float>& values, bool quantize_mesh,
                 bool meshopt);

// A NORMAL or TANGENT delta accessor (values: count x 3): with quantize_mesh, where every value is within [-1, 1],
// normalized BYTE where every value is a whole number of 1/127, else normalized SHORT (KHR_mesh_quantization);
// FLOAT otherwise; sparse as appendTargetAccessor; no min and max.
int appendNormalTarget(tinygltf::Model& model, int buffer, const std::vector<float>& values, bool quantize_mesh,
                       bool meshopt);

// ---------------------------------------------------------------------------------------------
// kept_geometry.cpp: the kept morph-target meshes in KHR_mesh_quantization integers
// ---------------------------------------------------------------------------------------------

// With quantize_mesh: every mesh shown by kept instances (not solved, not skinned in the input, not on an instanced
// node) whose primitives have morph targets is stored as gltfpack stores it: POSITION on one grid of
// 2^position_bits - 1 steps over the largest side of the box of its primitives' rest and morph extremes, target
// POSITION in whole steps (BYTE, SHORT, else FLOAT), NORMAL and TANGENT and their deltas as normalized BYTE (SHORT
// where BYTE turns a normal by more than about a degree; FLOAT where a delta leaves [-1, 1]), TEXCOORD_n in [0, 1]
// as normalized UNSIGNED_SHORT; vertices in the input's order (with meshopt, the triangles in whichever of the
// input's order and meshopt's that the codec stores smallest). The dequantization (translation to the box's corner,
// scale by the step) is the TRS of a new child node that shows the mesh in place of its node, which keeps its own
// transform, channels and children; its morph weights (node weights, weights channels, KHR_animation_pointer
// "/nodes/N/weights") move to the child. A mesh that several kept nodes show is quantized once, each node getting a
// child; one that a node which does not move also shows stays as it is (a copy would only add bytes). A node is
// left as it is where its child, which comes after every node of the input, would change the order of the
// instances (node order, then primitive order), by which an import of the output pairs with the input's.
Status quantizeKeptMeshes(const ExportInput& input, tinygltf::Model& model, int buffer,
                          const std::vector<InstanceSlot>& slots, AccessorRoles& roles);

// Whether quantizeKeptMeshes would move some node of the model.
bool quantizesKeptMeshes(const ExportInput& input, const tinygltf::Model& model,
                         const std::vector<InstanceSlot>& slots);

// ---------------------------------------------------------------------------------------------
// nodes.cpp: one node with solved instances becomes a skinned node
// ---------------------------------------------------------------------------------------------

// What converting one node shares with the conversions of the others.
struct NodeConversion {
    const std::vector<tinygltf::Mesh>& source_meshes;  // the meshes as read, for copies
    const std::vector<InstanceSlot>& slots;
    const std::set<int>& converted_nodes;              // every node being converted
    std::set<int> claimed_meshes;                      // meshes a converted node owns
    int bone_counter = 0;                              // bones named so far
    std::vector<SolvedPrimitive> solved;               // every primitive skinned so far
    std::vector<std::vector<uint32_t>> vertex_order;   // ExportStats::vertex_order
};

// Replaces node `node`'s morph targets by a skin: instances (scene meshes it shows) become skinned primitives under
// one skeleton (with a static joint for its other primitives), residual targets added; a shared mesh is copied.
Status convertNode(const ExportInput& input, int node, const std::vector<size_t>& instances, tinygltf::Model& model,
                   int buffer, NodeConversion& conversion, AccessorRoles& roles, std::vector<std::string>* warnings);

// ---------------------------------------------------------------------------------------------
// compression.cpp: Draco blocks and meshopt views
// ---------------------------------------------------------------------------------------------

// The bytes of the Draco blocks: the geometry's share and what JOINTS/WEIGHTS add.
struct DracoBytes {
    int64_t geometry = 0, skin = 0;
};

// KHR_draco_mesh_compression of the solved triangle lists (others written uncompressed, with a warning), each
// block decoded to check it; the accessors then describe the decoded data and join roles.draco. Errors: Draco not
// built in (the message starts with `prefix`, which names the output: "PATH: " or ""), a block that does not decode
// as written (naming the primitive).
Status compressDraco(tinygltf::Model& model, int buffer, const std::vector<SolvedPrimitive>& solved, int position_bits,
                     const std::string& prefix, AccessorRoles& roles, DracoBytes& bytes,
                     std::vector<std::string>* warnings);

// EXT_meshopt_compression of buffer 0's views (after rebuildBuffers): each view where the codec makes it smaller,
// with the filter of its role (joint rotations, scales and translations, residual targets); smallest_diagonal, the
// smallest solved rest diagonal, scales the translations' step. Errors: meshoptimizer not built in (the message
// starts with `prefix`).
Status compressMeshopt(tinygltf::Model& model, const AccessorRoles& roles, const ExportSettings& settings,
                       double smallest_diagonal, const std::string& prefix, MeshoptViews& meshopt);

}  // namespace hyperskin
