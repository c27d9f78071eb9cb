// hyperskin: vertex-animated / morph-target glTF -> linear-blend-skinned glTF.
// Public API: data structs between stages and one entry point per stage, in pipeline order
//   import -> solve -> quantize -> export -> report.
// Based on: Liu, Tan, Deng, Gingold 2020, Hyperspectral Inverse Skinning (Computer Graphics Forum).
// License: MIT. Includes only Eigen and std.
#pragma once

#include <Eigen/Core>
#include <Eigen/SparseCore>

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace hyperskin {

#define HYPERSKIN_VERSION "0.1.0"

// Result of a fallible stage. `message` names the file/object and what was expected, e.g.
// "mesh 'Face' primitive 0: morph target 3 has 1198 positions, expected 1204".
struct Status {
    bool ok = true;
    std::string message;
    static Status error(std::string text) { return Status{false, std::move(text)}; }
};

// ---------------------------------------------------------------------------------------------
// Import
// ---------------------------------------------------------------------------------------------

// The frames of one input animation (glTF animation = clip) inside an AnimatedMesh.
struct ClipRange {
    int animation = -1;    // index into the source glTF's animations; 0 for an OBJ sequence
    std::string name;      // the animation's name (may be empty)
    int first_frame = 0;   // frames [first_frame, first_frame + frame_count) of AnimatedMesh
    int frame_count = 0;
    bool step = false;     // every channel that drives the mesh uses STEP interpolation
};

// One animated primitive instance (a node that shows a mesh primitive), in world space.
// Column i is always vertex i, in the order and count of the input primitive.
struct AnimatedMesh {
    std::string label;                 // "node 'Horse' mesh 'Horse' primitive 0", for messages
    int node = -1;                     // source glTF node index (-1 for OBJ input)
    int mesh = -1;                     // source glTF mesh index (-1 for OBJ input)
    int primitive = -1;                // index into mesh.primitives (-1 for OBJ input)
    Eigen::Matrix4d bind = Eigen::Matrix4d::Identity();  // maps the primitive's POSITION to `rest`
    Eigen::Matrix3Xf rest;             // 3 x V; rest.col(i) = bind * POSITION[i] (world space)
    Eigen::MatrixXf frames;            // 3F x V; frames.block<3, 1>(3 * k, i) = vertex i at frame k
    Eigen::Matrix3Xf still;            // 3 x V; as shown when no clip animates it (default morph weights, nodes
                                       // at rest); empty where that is `rest`
    Eigen::VectorXf times;             // F; key time of frame k in seconds, within its clip
    std::vector<ClipRange> clips;      // partition of the F frames by input animation, in order
    Eigen::Matrix3Xi triangles;        // 3 x T; indices into the columns of rest (may be empty)
    // The input's own normals, where ImportSettings::normals asked for them and the input has NORMAL that its
    // animation moves as it moves the surface (not where morph targets move POSITION without NORMAL: engines
    // then show the rest normals on the moved surface). Empty otherwise; the solve fits the surface's then.
    Eigen::Matrix3Xf rest_normals;     // 3 x V; unit NORMAL as `rest` places it (zero where it has no direction)
    Eigen::MatrixXf frame_normals;     // 3F x V; unit normal of vertex i at frame k as engines show it: morphed
                                       // NORMAL turned by its node (inverse transpose) or skin (blended 3x3)
    bool animated = true;              // false: no frame differs from rest (passed through)
    bool instanced = false;            // its node has EXT_mesh_gpu_instancing: frames hold the node's own instance
                                       // only, and engines do not instance a skinned mesh (three.js draws it
                                       // unskinned), so callers leave it unsolved, as morph targets
    bool points_or_lines = false;      // mode POINTS or LINES/LINE_LOOP/LINE_STRIP: three.js draws those unskinned
    int64_t morph_target_bytes = 0;    // bytes of the input's morph-target POSITION data
};

// Whether the mesh carries the input's normals at rest and at every frame.
inline bool hasFrameNormals(const AnimatedMesh& mesh) {
    return mesh.rest_normals.cols() == mesh.rest.cols() && mesh.frame_normals.cols() == mesh.rest.cols() &&
           mesh.frame_normals.rows() == mesh.frames.rows() && mesh.frames.rows() > 0;
}

// What a viewer shows of an instance without animation: its still pose, or its rest where that is empty.
inline const Eigen::Matrix3Xf& stillPose(const AnimatedMesh& mesh) { return mesh.still.cols() ? mesh.still : mesh.rest; }

// The parsed source document (tinygltf model and its folder), kept for pass-through on export.
// Opaque outside src/; null for OBJ input.
struct Document;

struct Scene {
    std::string path;                           // input file or folder
    int64_t input_bytes = 0;                    // size of the input file(s) on disk
    std::vector<AnimatedMesh> meshes;           // every animated primitive instance (see ImportSettings)
    std::shared_ptr<const Document> document;   // null for OBJ input
};

// Why animated instance m is left as morph targets rather than solved ("": it is solved), as `hyperskin compress`
// decides: engines would not play it skinned. An instanced node (EXT_mesh_gpu_instancing: three.js replaces a
// skinned mesh by an unskinned InstancedMesh); points and lines (three.js draws Points and LineSegments
// unskinned), unless another primitive of the same node is solved: the node is skinned then, and they follow.
std::string leftAsMorphTargets(const Scene& scene, size_t m);

// Sample times to evaluate a file at, instead of its own key times (used by `report` to evaluate a
// candidate at the reference's keys). times_per_mesh[m] and clips_per_mesh[m] give, for the m-th
// primitive instance, the frame times and their partition into animations (matched by index).
struct SampleTimes {
    std::vector<Eigen::VectorXf> times_per_mesh;
    std::vector<std::vector<ClipRange>> clips_per_mesh;
};

struct ImportSettings {
    bool include_static = false;           // also return instances that no animation moves
    const SampleTimes* sample = nullptr;   // evaluate at these times instead of the key times
    int64_t max_bytes = int64_t(4) << 30;  // refuse inputs that would need more memory than this
    bool normals = false;                  // also evaluate the input's normals (AnimatedMesh::frame_normals)
};

// Reads a .glb/.gltf file (morph-target, skinned, or node-animated meshes) and evaluates every
// primitive instance at the key times of the channels that drive it (per animation). With
// include_static, instances appear in node order then primitive order; otherwise only animated ones.
// Errors: unreadable or invalid file -> !ok with "FILE: object: expectation".
Status importGltf(const std::string& path, const ImportSettings& settings, Scene& scene,
                  std::vector<std::string>* warnings);

// Reads a folder of .obj files as frames (natural name order, 30 fps). The rest pose is `rest_obj`
// when not empty, else the first file. All files must have the same vertex count.
Status importObjSequence(const std::string& folder, const std::string& rest_obj, Scene& scene,
                         std::vector<std::string>* warnings);

// importGltf for a file, importObjSequence for a folder.
Status importAnimation(const std::string& path, const std::string& rest_obj,
                       const ImportSettings& settings, Scene& scene, std::vector<std::string>* warnings);

// ---------------------------------------------------------------------------------------------
// Solve
// ---------------------------------------------------------------------------------------------

// Bones and weights. Bone j at frame k maps rest-pose points (world space) to frame k:
//   frames.block<3,1>(3k, i) ~= sum_j weights(j, i) * transforms.block<3,4>(3k, 4j) * [rest.col(i); 1]
struct Skinning {
    Eigen::SparseMatrix<double> weights;  // B x V; column i has <= K non-zeros, all >= 0, sum 1
    Eigen::MatrixXd transforms;           // 3F x 4B; block<3, 4>(3 * k, 4 * j) = [A|t] of bone j
    bool rigid = false;                   // every A is a rotation (later transform refits keep it so)
    Eigen::MatrixXd still;                // 3 x 4B: the bones' transforms for AnimatedMesh::still, the joints'
                                          // pose when no clip plays (solveSkinning, which fits that pose as one
                                          // more frame; fitStillPose); empty: identity (the rest)
    Eigen::Matrix3Xf normals;             // 3 x V: the NORMAL to store, unit, in the primitive's own space
                                          // (fitRestNormals); empty: the input's
    // Residual morph targets (fitResidualTargets; empty: none): R displacements of the rest pose that the skin
    // moves with the vertex, weighted per frame. With them frame k shows, for vertex i,
    //   sum_j weights(j, i) * transforms.block<3,4>(3k, 4j) * [rest.col(i) + sum_r u_kr t_ri; 1]
    Eigen::MatrixXf targets;              // 3R x V; block<3, 1>(3 * r, i) = t_ri (world axes, as rest)
    Eigen::MatrixXd target_weights;       // F x R; (k, r) = u_kr, in [0, 1] by default (Blender clamps negative
                                          // ones; the last target may be an offset at weight 1), else in [-1, 1]
    Eigen::VectorXd target_defaults;      // R: each target's weight where no clip plays (the mesh's default weights;
                                          // 1 for addKeyCorrections's still-pose target); empty: 0 for every target
    int identity_bone = -1;               // a bone at the identity at every frame and in still (fallBackToIdentity):
                                          // its vertices move by morph targets alone; later refits keep it so
};

// Whether vertex i is weighted to Skinning::identity_bone (fallBackToIdentity): its morph targets alone place it.
inline bool atIdentityBone(const Skinning& skinning, Eigen::Index i) {
    return skinning.identity_bone >= 0 && skinning.identity_bone < skinning.weights.rows() && i >= 0 &&
           i < skinning.weights.cols() && skinning.weights.coeff(skinning.identity_bone, i) > 0;
}

struct SolveProgress {
    std::string stage;      // "vertex", "flat", "simplex", "cluster" / "grow" (the two refit starts), "refit"
    int iteration = 0;
    double rms = 0;         // current RMS vertex distance over all frames, mesh units
    double seconds = 0;     // since the solve started
};

struct SolveSettings {
    int bones = 16;                 // B, 1 .. V
    int influences = 4;             // K, 1 .. B (clamped to B)
    int flat_iterations = 30;       // step 2 (bi-quadratic alternation) at most
    int refit_iterations = 300;     // sparse weight / transform alternation at most (the tolerance
                                    // usually stops it first; dense K = B refits run a fifteenth)
    double tolerance = 1e-4;        // stop when the relative error drop of one iteration is below this
    double keep_fraction = 0.5;     // step 1: share of vertices (lowest one-ring fit error) for PCA
    int weight_bits = 8;            // weights will be stored with this many bits (0 = float): with K = B
                                    // the start that loses least to that rounding is kept
    bool rigid = false;             // bones are rotation + translation (no scale or shear)
    double max_error = 0;           // > 0: choose the bone count (at most `bones`): the fewest whose
                                    // result, weights rounded to weight_bits, has RMS vertex distance
                                    // <= max_error * rest-pose bounding-box diagonal
    int threads = 0;                // 0 = all cores
    std::function<bool(const SolveProgress&)> progress;  // false = stop early (result still valid)
};

// Seconds spent in each stage, for the report.
struct SolveTimings {
    double vertex = 0, flat = 0, simplex = 0, refit = 0;
};

// Step 1: per-vertex affine transforms from one-ring least squares.
// Out: vertex_transforms 12F x V (per frame the 3x4 matrix, column-major), fit_error V (RMS of the
// one-ring fit residual). Vertices in no triangle use themselves and their nearest neighbours.
// Solved in double, stored in float: 12F x V is four times the (float) frames, and double would double
// that for digits the frames lack. solveSkinning stores none of it: it recomputes the columns it reads.
void solveVertexTransforms(const AnimatedMesh& mesh, Eigen::MatrixXf& vertex_transforms,
                           Eigen::VectorXd& fit_error);

// Step 2: the handle flat {F w : sum w = 1} by bi-quadratic alternation from the PCA start.
// In: vertex_transforms and fit_error of step 1 (PCA over the keep_fraction best vertices).
// Out: transforms 3F x 4B (the B points spanning the flat, as bone transforms) and flat_weights
// B x V (sum 1, any sign) minimising the vertex position error.
void solveHandleFlat(const AnimatedMesh& mesh, const Eigen::MatrixXf& vertex_transforms,
                     const Eigen::VectorXd& fit_error, const SolveSettings& settings,
                     Eigen::MatrixXd& transforms, Eigen::MatrixXd& flat_weights);

// Step 3: minimum-volume enclosing simplex of the flat coordinates. Replaces the flat's points by
// the simplex vertices (transforms) and the weights by non-negative barycentric coordinates; the
// dense reconstruction is unchanged up to the few outliers allowed outside (clamped).
void solveEnclosingSimplex(Eigen::MatrixXd& transforms, Eigen::MatrixXd& flat_weights);

// Transform solve (global step): least-squares bone transforms for fixed weights (B x V, dense or
// sparse given as dense). Bones without influence keep `transforms` (ridge towards it). rigid: every A
// a rotation, by bone-wise weighted Procrustes sweeps from `transforms` (Le & Deng 2012).
void solveTransforms(const AnimatedMesh& mesh, const Eigen::SparseMatrix<double>& weights,
                     Eigen::MatrixXd& transforms, bool rigid = false);

// Sparse weight fit: per vertex at most K non-negative weights summing to one, least squares on the
// vertex positions for fixed transforms. `weights` gives the previous support (may be empty).
void solveWeights(const AnimatedMesh& mesh, const Eigen::MatrixXd& transforms, int influences,
                  Eigen::SparseMatrix<double>& weights);

// The whole solve: steps 1-3, then alternate solveWeights / solveTransforms until the relative
// improvement falls below tolerance. Errors: degenerate input (no frames, V < 1) -> !ok.
Status solveSkinning(const AnimatedMesh& mesh, const SolveSettings& settings, Skinning& skinning,
                     SolveTimings* timings, std::vector<std::string>* warnings);

// Reconstruction of the frames by LBS: 3F x V.
Eigen::MatrixXd skinVertices(const AnimatedMesh& mesh, const Skinning& skinning);
// Largest distance between a frame's vertex and its LBS reconstruction, over every vertex and frame.
double maxVertexError(const AnimatedMesh& mesh, const Skinning& skinning);

// ---------------------------------------------------------------------------------------------
// Quantize
// ---------------------------------------------------------------------------------------------

struct QuantizedSkin {
    Eigen::Matrix<uint16_t, Eigen::Dynamic, Eigen::Dynamic> joints;   // 4S x V, S = ceil(K / 4) sets
    Eigen::Matrix<uint16_t, Eigen::Dynamic, Eigen::Dynamic> weights;  // 4S x V; column sum = 2^bits - 1
    int weight_bits = 8;                                              // 8 or 16
    double rms_before_refit = 0;  // RMS vertex distance with the rounded weights and the solve's transforms
    double rms_after_refit = 0;   // the same after the transform refit and unit moves (what is stored)
};

// Rounds the weights to weight_bits with exact column sums (largest remainder), then alternates the
// transform solve for the rounded weights with per-vertex moves of single units between its bones that
// lower its error, so the stored weights and transforms absorb the rounding. Updates skinning (weights
// become the exact dequantised values) and returns the integer streams.
QuantizedSkin quantizeSkin(const AnimatedMesh& mesh, int weight_bits, Skinning& skinning);

// The NORMAL to store for the final skinning (Skinning::normals), where the mesh has the input's normals
// (hasFrameNormals; empty otherwise): engines show normalize(M_k bind3 N) at frame k for the stored N (M_k the
// vertex's blended 3x3 bone part, bind3 its node's), so per vertex the N whose least squares fit of that to the
// input's normals at every frame and at rest (with Skinning::still) has a smaller mean angle than the input's
// NORMAL, else the input's. Positions do not change. A bone whose 3x3 part reflects turns the input's NORMAL
// by up to 180 degrees; the fit turns it back where that bone dominates the vertex at every frame.
Eigen::Matrix3Xf fitRestNormals(const AnimatedMesh& mesh, const Skinning& skinning);

// Where a file stores residual morph targets (residualTargetGrid): target t (world units) as to_world^-1 t, the
// primitive's own units, on multiples of `step` there (0: floats).
struct TargetGrid {
    Eigen::Matrix3d to_world = Eigen::Matrix3d::Identity();
    double step = 0;
    bool small_types = false;  // a target is stored as BYTE or SHORT where all its values fit (--quantize-mesh), so
                               // one large value widens the whole target
};

// Residual morph targets: what the bones miss as `count` (clamped to F) morph targets of the rest pose with
// per-frame weights, which engines apply before the skin. Fills skinning.targets and target_weights (cleared
// for count 0), least squares on the world positions of every frame by alternating per-vertex targets and
// per-frame weights from the residual's principal frame directions (src/residual.cpp); unit_weights: stored with
// weights in [0, 1], which Blender needs (one more target, at weight 1, where that needs an offset: count + 1 then;
// horse-collapse 16 bones + 36 targets, 14-bit meshopt + quantize-mesh: 21.47 bpvf and RMS 0.00635 % of D against
// 19.17 and 0.00664 % signed), else in [-1, 1]. mesh.rest
// is the rest the file will store, as for quantizeSkin; grid: the file's storage (residualTargetGrid), on which
// the targets are rounded, each vertex's roundings offsetting each other, and their weights then refitted; none
// are kept where they would not lower the error. target_frames (empty: all): the frames the targets are fitted
// to; every frame gets its weights (keys added between the input's get weights for the targets of the input's
// keys, rather than a share of them). The bones and weights do not change.
void fitResidualTargets(const AnimatedMesh& mesh, int count, const TargetGrid& grid, Skinning& skinning,
                        const std::vector<bool>& target_frames = {}, bool unit_weights = true);

// Key corrections, a bound on the largest error: at each key of `mesh` (frame; keys added between the input's too),
// each vertex farther than tolerance x the rest's bounding-box diagonal from its frame, with the skin and its
// residual targets, gets the rest-space displacement c that its blended 3x3 part M turns into that error (least
// squares, on the file's grid, kept where it brings the vertex nearer). Each key with some correction becomes one
// more morph target, appended to skinning.targets, at weight 1 at its key and 0 at every other: engines interpolate
// it in and out over the neighbouring keys, as the input's morph weights interpolate. Most of such a target is
// zero; the file stores it as a sparse accessor. Returns the (vertex, key) pairs corrected, and where asked, per key
// the largest vertex distance before the corrections (of the vertices not at Skinning::identity_bone). A vertex stays beyond the tolerance where the grid's step,
// turned by M, is larger, and where M nearly collapses it along the error (nearly singular there) and the
// neighbouring keys' M do not: what c shows midway to them beyond half its error, (M_next - M_k) c / 4, stays within
// 8 times the error and 64 times tolerance x diagonal (the least squares with the smallest penalty on it that does
// so), since a large c there shows as a spike between the keys. Neighbours are the previous and next key of the
// frame's clip (none in a STEP clip). Where the mesh has a still pose (AnimatedMesh::still, shown where no clip plays),
// its vertices beyond the tolerance there, under Skinning::still, get one more target, at weight 0 at every key and
// a default weight of 1 (Skinning::target_defaults); each counts as one more (vertex, key) pair.
// held_back (optional) gets the vertices that limit left beyond the tolerance at some key, in increasing order.
int64_t addKeyCorrections(const AnimatedMesh& mesh, double tolerance, const TargetGrid& grid, Skinning& skinning,
                          Eigen::VectorXd* uncorrected_key_errors = nullptr, std::vector<int>* held_back = nullptr);

// The fallback for vertices that no correction through their bones can reach (addKeyCorrections's held_back): each
// is weighted to one more bone that stays at the identity at every frame (skinning.identity_bone, added where there
// is none), so that morph targets place it exactly at every key and engines interpolate it between keys as the
// input's morph weights do (a correction through M = I never spikes). Updates skinning's weights (and still) and
// the stored streams in `quantized` (the vertex's first joint the identity bone at full weight, where quantized fits
// the mesh). Residual targets and corrections are to be fitted again. Returns how many vertices moved to it. Such
// vertices keep their rest normals: their skin no longer turns them.
int fallBackToIdentity(const std::vector<int>& vertices, Skinning& skinning, QuantizedSkin& quantized);

// The morph targets that `compress` fits after the skin, at each round of keys: residual targets, then with
// max_vertex_error the key corrections, where each vertex that the corrections through its bones leave beyond that
// bound but would bring within it at the identity falls back to the identity bone (fallBackToIdentity): once judged
// by the skin alone, before the residual targets are fitted (so that these fit the other vertices), then after the
// corrections, until none is left so (at most a few times; the residual targets are not fitted again).
struct TargetSettings {
    int residual_targets = 0;          // fitResidualTargets's count
    bool unit_weights = true;          // fitResidualTargets's unit_weights
    double max_vertex_error = 0;       // > 0: addKeyCorrections's tolerance, with the fallback
};
struct TargetFit {
    int residual_targets = 0;                // residual targets fitted (with the offset target)
    int correction_targets = 0;              // key-correction targets
    int64_t corrected = 0;                   // (vertex, key) pairs the corrections move
    int fallback_vertices = 0;               // vertices moved to the identity bone now
    Eigen::VectorXd uncorrected_key_errors;  // addKeyCorrections's, of the final corrections
};
TargetFit fitTargets(const AnimatedMesh& mesh, const TargetGrid& grid, const TargetSettings& settings,
                     const std::vector<bool>& target_frames, Skinning& skinning, QuantizedSkin& quantized);

// ---------------------------------------------------------------------------------------------
// Export
// ---------------------------------------------------------------------------------------------

enum class Compression { none, meshopt, draco };

struct ExportSettings {
    bool binary = true;                          // .glb (true) or .gltf with embedded data: URIs (false)
    Compression compression = Compression::none; // meshopt: EXT_meshopt_compression; draco: KHR_draco_mesh_compression
    bool quantize_mesh = false;                  // KHR_mesh_quantization for the skinned primitives' rest geometry
    bool rigid = false;                          // every bone is rotation + translation: one node per bone
    int position_bits = 16;                      // quantize_mesh and draco: bits per rest-position coordinate
                                                 // over the largest bounding-box side, 8 .. 16; meshopt: residual
                                                 // targets in steps of 2^-position_bits of the diagonal
    bool reorder_vertices = false;               // meshopt only: the skinned primitives' vertices in the order
                                                 // their triangles use them (smaller; ExportStats::vertex_order)
    bool short_rotations = false;                // meshopt only: joint rotations as 16-bit QUATERNION-filter
                                                 // keys (smaller; their length is 1 only to ~1e-5, so engines
                                                 // that do not normalise them, three.js, differ by ~1e-6 D)
    bool precise_scales = false;                 // meshopt only: each joint scale component kept to 2^-16 of itself
                                                 // (up to 23-bit mantissas shared by x y z), not of the largest: a
                                                 // bone that nearly collapses is then stored as exactly as the key
                                                 // corrections (--max-vertex-error) need
};

// The rest pose as a file written with these settings stores it: with quantize_mesh or Draco, each POSITION
// (bind^-1 rest) on the grid of 2^position_bits - 1 steps over the largest side of the POSITION bounding box
// (writeGltf's, or without quantize_mesh Draco's own, computed as Draco does in float), mapped back through
// bind; otherwise rest unchanged; NaN throughout where bind is singular (nothing can be stored in the mesh's own
// space). quantizeSkin on a copy of the
// mesh with this rest refits the transforms to the stored positions: an affine bone that few, nearly
// coplanar vertices pin has a large 3x3 part, which turns the grid's half step into a large error
// (face-poses, 256 bones, meshopt, 12 bits: RMS 0.26 % and max 44 % of the diagonal refitted to the float
// rest, 0.033 % and 0.47 % refitted to this).
Eigen::Matrix3Xf storedRest(const AnimatedMesh& mesh, const ExportSettings& settings);

// How a file written with these settings stores the residual morph targets of `mesh` (its input rest, not
// storedRest): in its primitive's units; with --quantize-mesh those of its quantized POSITION, on whole units (the
// targets as exact as the rest; BYTE or SHORT where they fit, KHR_mesh_quantization); else with meshopt in fixed
// point on the power of two at most 2^-position_bits of the rest diagonal; floats otherwise (step 0).
TargetGrid residualTargetGrid(const AnimatedMesh& mesh, const ExportSettings& settings);

// Byte counts of what writeGltf wrote (buffer bytes of the new data, excluding padding).
struct ExportStats {
    int64_t file_bytes = 0;          // the whole output file
    int64_t geometry_bytes = 0;      // rest geometry of the skinned primitives (attributes other than
                                     // JOINTS/WEIGHTS, and indices), as stored (compressed or not)
    int64_t animation_bytes = 0;     // sampler inputs and outputs of the joint channels
    int64_t skin_bytes = 0;          // JOINTS_n and WEIGHTS_n accessors
    int64_t inverse_bind_bytes = 0;  // inverse bind matrices
    int64_t target_bytes = 0;        // residual morph targets (Skinning::targets); their weight channels count
                                     // as animation
    // Per scene mesh m: the input vertex of each written vertex (empty: the input's order). Re-imported
    // output is compared with the input after restoreVertexOrder.
    std::vector<std::vector<uint32_t>> vertex_order;
    // Per input animation: its index in the output, or -1 where it was left out (nothing in it stayed); the
    // ones after a left-out animation move down. Re-imported output is sampled with inOutput(sample, this).
    std::vector<int> animation_index;
};

// `sample` (clips numbered as in the input) with each clip's animation renumbered by animation_index
// (ExportStats); an index outside it stays.
inline SampleTimes inOutput(SampleTimes sample, const std::vector<int>& animation_index) {
    for (auto& clips : sample.clips_per_mesh)
        for (ClipRange& clip : clips)
            if (clip.animation >= 0 && size_t(clip.animation) < animation_index.size())
                clip.animation = animation_index[size_t(clip.animation)];
    return sample;
}

// Writes the skinned result: scene.document with each solved instance's morph targets and weight
// channels replaced by a skin (joints animated by TRS at the mesh's key times, one animation per
// input clip); everything else carried over. results[m] belongs to scene.meshes[m]; a mesh with an
// empty result (no columns) passes through. The file is written to a temporary name and renamed on
// success. Errors: output not writable -> !ok.
Status writeGltf(const Scene& scene, const std::vector<Skinning>& skinnings,
                 const std::vector<QuantizedSkin>& quantized, const std::string& path,
                 const ExportSettings& settings, ExportStats* stats, std::vector<std::string>* warnings);

// ---------------------------------------------------------------------------------------------
// Between keys (src/keys.cpp)
// ---------------------------------------------------------------------------------------------

// An engine interpolates the written joints between keys, the input its morph weights or nodes: both agree at
// the keys, not necessarily in between. These find where they part, so that keys can be added there.

// The midpoint of every two consecutive key times of each clip (none for a STEP clip) of every animated instance
// of scene; an instance without frames gets none. Clip c of instance m keeps its animation; its midpoint n lies
// between its keys n and n + 1. With `other` (the same file's instances in another file, e.g. the written one),
// the keys of each clip are those of scene together with other's keys of the same animation inside the clip's
// span, instance m with instance m: the midpoints of that union are where either file's interpolation can part
// from the other's (`report IN OUT` where OUT has keys between IN's, as compress adds).
SampleTimes midpointTimes(const Scene& scene, const Scene* other = nullptr);

// Largest vertex distance per frame between reference instance m and candidate instance m: per_mesh[m] has one
// entry per reference frame (empty where the reference has no frames). A static candidate instance counts as its
// still pose (stillPose). Errors: a missing candidate instance or shapes that differ -> !ok naming the mesh.
Status frameErrors(const Scene& reference, const Scene& candidate, std::vector<Eigen::VectorXd>& per_mesh);

// The key times of scene with midpoints added where the candidate strays between keys: the midpoint between keys
// k and k + 1 (key_errors and midpoint_errors from frameErrors at scene's times and at `midpoints`) is added when
// its error exceeds both tolerance * the instance's rest diagonal and twice the instance's largest error at a key.
// times gets, per instance, the merged times and clips (the input to ImportSettings::sample). Returns how many
// midpoints were added.
int addKeysBetween(const Scene& scene, const SampleTimes& midpoints, const std::vector<Eigen::VectorXd>& key_errors,
                   const std::vector<Eigen::VectorXd>& midpoint_errors, double tolerance, SampleTimes& times);

// A skinning solved for `solved_at` extended to mesh, the same instance at more key times (addKeysBetween's, every
// time of solved_at among them, clip by clip): the weights and the transforms of the frames at the old times are
// kept, the new frames' transforms fitted to them with the weights fixed (solveTransforms). mesh.rest is the rest
// the file will store, as for quantizeSkin. Errors: a skinning or clips that do not belong to solved_at -> !ok.
Status extendKeys(const AnimatedMesh& mesh, const AnimatedMesh& solved_at, Skinning& skinning);

// Which frames of mesh (an instance at more key times, addKeysBetween's) are at a key time of `keys` (the same
// instance at its own key times), clip by clip: the input's keys among the added ones.
std::vector<bool> framesAtKeys(const AnimatedMesh& mesh, const AnimatedMesh& keys);

// skinning.still: the bones' transforms that show mesh.still (the pose without animation, where the default morph
// weights are not zero) with the weights fixed, fitted like a key (solveTransforms, from the transforms of the
// nearest frame, or the identity if the rest is nearer); cleared where mesh.still is empty. mesh.rest is the rest
// the file will store, as for quantizeSkin.
void fitStillPose(const AnimatedMesh& mesh, Skinning& skinning);

// ---------------------------------------------------------------------------------------------
// Report
// ---------------------------------------------------------------------------------------------

struct Report {
    int64_t vertices = 0, frames = 0;     // summed over the compared meshes (frames: max over them)
    int64_t vertex_frames = 0;            // sum over the compared meshes of V * F (the bpvf denominator)
    int meshes = 0;                       // number of compared (animated) instances
    int bones = 0, influences = 0;        // set by the caller (0: unknown, e.g. `report` of two files)
    double e_rms = 0;                     // 1000 * ||A - A'|| / sqrt(3FV) * 2 / D
    double rms = 0;                       // RMS vertex distance, mesh units
    double rms_relative = 0;              // rms / D
    double max_error = 0;                 // max vertex distance, mesh units
    double max_error_relative = 0;        // max_error / D
    double max_error_still = 0;           // max vertex distance between the poses shown without animation (stillPose:
                                          // default morph weights, nodes and joints at rest), mesh units
    double max_error_still_relative = 0;  // max_error_still / D
    double max_error_between_keys = -1;   // compress: max vertex distance at the midpoints of every two keys of the
                                          // input, mesh units (< 0: not measured: no two keys, OBJ input, report)
    double max_error_between_keys_relative = 0;  // max_error_between_keys / D
    int keys_added = 0;                   // compress: midpoints added as keys where the skin strayed (src/keys.cpp)
    double normal_max_degrees = -1;       // largest angle between a reference and a candidate normal, over the
    double normal_mean_degrees = -1;      // instances where both have normals (hasFrameNormals), and their mean
                                          // over vertex-frames (< 0: not measured)
    double kg_error = 0;                  // 100 * ||A - A'|| / ||A - E(A)||
    double diagonal = 0;                  // D: rest-pose bounding-box diagonal
    double bpvf_model = 0;                // the paper's model: 32*12*B/V + 32*B/F (dense float weights)
    double bpvf_animation = 0;            // 8 * (animation + skin attributes + inverse binds + targets) / (V F)
    int residual_targets = 0;             // set by the caller: residual morph targets per solved instance (at most)
    int correction_targets = 0;           // set by the caller: key-correction morph targets per solved instance (at
                                          // most; addKeyCorrections)
    int64_t corrected_vertices = 0;       // set by the caller: (vertex, key) pairs the corrections move, all instances
    int64_t fallback_vertices = 0;        // set by the caller: vertices at an identity bone, carried by morph targets
                                          // alone (fallBackToIdentity), all instances
    int64_t target_bytes = 0;             // residual morph targets (ExportStats::target_bytes)
    double bpvf_targets = 0;              // 8 * target_bytes / (V F)
    double bpvf_file = 0;                 // 8 * output file bytes / (V F)
    double bpvf_input_morph = 0;          // 8 * input morph-target bytes / (V F)
    int64_t input_bytes = 0, output_bytes = 0, animation_bytes = 0;
    int64_t skin_bytes = 0, inverse_bind_bytes = 0, morph_target_bytes = 0;
    int64_t geometry_bytes = 0;           // rest geometry of the skinned primitives, as stored
    double bpvf_geometry = 0;             // 8 * geometry_bytes / (V F)
    double rounding_rms_before = 0;       // compress only (0: not known): RMS vertex distance, mesh units, of
    double rounding_rms_after = 0;        // the solve with rounded weights, before / after the quantize refit
    std::vector<std::pair<std::string, double>> seconds;  // stage name -> seconds
};

// Compares reference and candidate frames: every reference instance with frames (animated) against
// the candidate instance of the same index (same vertex count and order, same frame count). A static
// candidate instance (no frames) counts as its rest pose at every frame. D comes from the bounding
// box of the compared reference rest poses together; the errors pool all compared instances.
// Kept from `report` as the caller set them (the scenes cannot tell): bones, influences,
// animation_bytes, skin_bytes, inverse_bind_bytes, target_bytes, residual_targets, correction_targets,
// corrected_vertices, fallback_vertices, geometry_bytes, rounding_rms_*,
// seconds, and output_bytes (0: taken from the
// candidate's file size). Filled: everything else, bpvf_* from those counts (bpvf_model with
// min(bones, V) bones per instance; 0 when bones is 0). Relative errors are 0 when D is 0.
// Errors: no animated reference instance, a missing candidate instance or shapes that differ -> !ok
// naming the mesh by its label, e.g. "node 'Horse' mesh 'Horse' primitive 0: candidate has 10
// vertices, expected 12".
Status compareScenes(const Scene& reference, const Scene& candidate, Report& report);

// For a candidate whose vertex order or count differs from the reference's (gltfpack and other optimisers
// reorder and weld vertices): reorders each candidate instance m to reference instance m's vertices, taking
// for reference vertex i the candidate vertex nearest to it at the first frame (both scenes sampled at the
// same times; the rest pose when either has no frames). max_distance (optional) gets the largest such
// distance, which bounds how far the correspondence can be off.
// Errors: fewer candidate instances than reference instances, or an instance without vertices -> !ok.
Status matchVertices(const Scene& reference, Scene& candidate, double* max_distance);

// Undoes ExportSettings::reorder_vertices on a re-imported output: candidate instance m's vertex n goes
// back to input vertex vertex_order[m][n] (rest, frames and triangles). Errors: an order whose size is
// not the instance's vertex count, or that is not a permutation -> !ok.
Status restoreVertexOrder(const std::vector<std::vector<uint32_t>>& vertex_order, Scene& candidate);

// Ground-truth skinning of an exact LBS set, in the files of the Liu et al. 2020 sets (../shared/corpus):
// SET.gtw.bin, V x h float32 weights (vertex by vertex), and SET-poses-N.gtt.bin, F x h row-major 3x4
// float32 transforms (frame by frame, bone by bone). h comes from the weight file's size.
// Errors: a file that cannot be read, or sizes that do not fit V vertices and F frames -> !ok.
Status readGroundTruth(const std::string& weights_path, const std::string& transforms_path, int vertices,
                       int frames, Skinning& truth);

// Mean |w - w_true| over all h x V entries (both h x V, dense) after pairing recovered and true bones
// greedily by the correlation of their weight rows over the vertices, highest first.
double matchedWeightError(const Eigen::MatrixXd& recovered, const Eigen::MatrixXd& truth);

// Aligned "name  value  unit" lines for people, one metric per line.
std::string reportText(const Report& report);
// The report as a JSON object (numbers, not strings; "seconds" is an object stage -> seconds).
std::string reportJson(const Report& report);

}  // namespace hyperskin
