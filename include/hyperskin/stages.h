// hyperskin: the advanced, per-stage API (solve, quantize, fit targets, write glTF, keys between keys), for
// research use and for tools that run the stages themselves. It may change between minor versions; the stable
// face is hyperskin.h (compress() and its settings). License: MIT.
#pragma once

#include <hyperskin/hyperskin.h>

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace hyperskin {

// Why animated instance m is left as morph targets rather than solved ("": it is solved), as `hyperskin compress`
// decides: engines would not play it skinned. An instanced node (EXT_mesh_gpu_instancing: three.js replaces a
// skinned mesh by an unskinned InstancedMesh); points and lines (three.js draws Points and LineSegments
// unskinned), unless another primitive of the same node is solved: the node is skinned then, and they follow.
std::string leftAsMorphTargets(const Scene& scene, size_t m);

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
    double rms_error = 0;           // > 0: choose the bone count (at most `bones`): the fewest whose
                                    // result, weights rounded to weight_bits, has RMS vertex distance
                                    // <= rms_error * rest-pose bounding-box diagonal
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

// Normal targets (src/fit/normal_targets.cpp): where the rest normals alone leave some frame's mean angle to the
// input's normals above `tolerance`, or some angle above `worst`, up to max_targets morph targets that move NORMAL
// alone, with per-frame weights (Skinning::normal_targets), fitted by alternating least squares on
// |c M_ki bind3 (N_i + sum_s v_ks g_si) - n_ki|^2 (c = 1 / the shown normal's length, per vertex and frame): per vertex
// its deltas with the weights fixed, per frame the weights with the deltas fixed, from the principal frame
// directions of the world residual. Only vertices beyond the tolerance at some frame get deltas (the others stay
// zero, so sparse storage keeps them small). The fewest targets (1, 2, 4, ...) that meet both bounds are kept, else
// the count with the smallest largest frame mean, if it improves on none.
struct NormalTargetSettings {
    double tolerance = 2;  // degrees: bound on each frame's mean angle; 0: no normal targets
    double worst = 30;     // degrees: bound on the largest angle
    int max_targets = 8;
    bool small_types = false;  // stored as normalized BYTE (KHR_mesh_quantization): each target is scaled to
                               // the range [-1, 1] and rounded to its 1/127 steps, its weights refitted to that
};
// What fitNormals measured, on the skin as fitted (the file adds its own rounding): largest frame mean and largest
// angle with the rest normals alone and with the normal targets.
struct NormalFit {
    int targets = 0;
    int vertices = 0;  // vertices with a delta in some target
    double frame_mean_before = 0, max_before = 0;
    double frame_mean_after = 0, max_after = 0;
};
// Sets skinning.normals (fitRestNormals) and the normal targets (cleared first; none where the mesh has no
// normals, hasFrameNormals, or the bounds already hold).
NormalFit fitNormals(const AnimatedMesh& mesh, const NormalTargetSettings& settings, Skinning& skinning);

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
// per-frame weights from the residual's principal frame directions (src/fit/residual.cpp); unit_weights: stored
// with weights in [0, 1], which Blender needs (one more target, at weight 1, where that needs an offset: count + 1
// then, and a larger file than signed weights), else in [-1, 1]. mesh.rest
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
    std::string output_folder;                   // .gltf output: the folder it is written to, where an input image
                                                 // that exists there under its URI stays referenced; empty: every
                                                 // image is embedded (writeGltf sets it to the file's folder)
};

// The rest pose as a file written with these settings stores it: with quantize_mesh or Draco, each POSITION
// (bind^-1 rest) on the grid of 2^position_bits - 1 steps over the largest side of the POSITION bounding box
// (writeGltf's, or without quantize_mesh Draco's own, computed as Draco does in float), mapped back through
// bind; otherwise rest unchanged; NaN throughout where bind is singular (nothing can be stored in the mesh's own
// space). quantizeSkin on a copy of the
// mesh with this rest refits the transforms to the stored positions: an affine bone that few, nearly
// coplanar vertices pin has a large 3x3 part, which turns the grid's half step into a large error unless the
// transforms are refitted to this rest rather than to the float one.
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
    int64_t target_bytes = 0;        // residual morph targets (Skinning::targets) and normal targets
                                     // (Skinning::normal_targets); their weight channels count as animation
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

// writeGltf in memory: the same file as bytes, GLB when settings.binary, else .gltf JSON with every buffer and image
// embedded as data: URIs. Nothing touches the disk but the input's external images, which are read to embed them
// (one that cannot be read keeps its URI, with a warning). writeGltf(path) is this and an atomic write of the bytes,
// except that a .gltf file keeps an image URI that resolves next to it. stats->file_bytes = bytes.size(). Errors as
// writeGltf's, without the path: "could not write: ..." where the model cannot be serialised or a codec is not
// built in; the instance's label where its skinning does not fit it.
Status writeGltfBytes(const Scene& scene, const std::vector<Skinning>& skinnings,
                      const std::vector<QuantizedSkin>& quantized, const ExportSettings& settings,
                      std::vector<unsigned char>& bytes, ExportStats* stats, std::vector<std::string>* warnings);

// ---------------------------------------------------------------------------------------------
// Between keys (src/fit/keys.cpp)
// ---------------------------------------------------------------------------------------------

// An engine interpolates the written joints between keys, the input its morph weights or nodes: both agree at
// the keys, not necessarily in between. These find where they part, so that keys can be added there.

// The instants between keys at which the files are compared: between every two consecutive key times a < b of each
// clip (none for a STEP clip) of every animated instance of scene, 7 evenly spaced ones ((a + b) / 2 among them) and
// every multiple of 1/240 s inside (a, b), the grid at which a viewer resamples an animation densely (three.js's
// mixer at 240 Hz from time 0); an instance without frames gets none. Clip c of instance m keeps its animation and
// lists its samples in increasing time. With `other` (the same file's instances in another file, e.g. the written
// one), the keys of each clip are those of scene together with other's keys of the same animation inside the clip's
// span, instance m with instance m: between the keys of that union either file's interpolation can part from the
// other's (`report IN OUT` where OUT has keys between IN's, as compress adds); other's keys that are not scene's are
// instants between scene's keys too, and are among the samples.
SampleTimes betweenKeyTimes(const Scene& scene, const Scene* other = nullptr);

// `times` in consecutive parts, each with about max_vertex_samples vertex-instants (vertices[m] per instant of
// instance m) or fewer, every instance's times split at the same fractions; each part keeps every clip (its share
// of the clip's range, possibly empty). Concatenating the parts' times per instance gives `times` again.
std::vector<SampleTimes> splitSampleTimes(const SampleTimes& times, const std::vector<Eigen::Index>& vertices,
                                          int64_t max_vertex_samples);

// Evaluates one file at the given times (an import with ImportSettings::sample).
using EvaluateAt = std::function<Status(const SampleTimes&, Scene&)>;

// frameErrors between `reference` and `candidate` evaluated at `times` (betweenKeyTimes of scene, whose instances'
// vertex counts size the parts: splitSampleTimes, a few tens of MB of positions at a time): errors[m] has one entry
// per instant of times.times_per_mesh[m]. Errors: those of the evaluations and of frameErrors.
Status errorsAtTimes(const Scene& scene, const SampleTimes& times, const EvaluateAt& reference,
                     const EvaluateAt& candidate, std::vector<Eigen::VectorXd>& errors);

// Largest vertex distance per frame between reference instance m and candidate instance m: per_mesh[m] has one
// entry per reference frame (empty where the reference has no frames). A static candidate instance counts as its
// still pose (stillPose). Errors: a missing candidate instance or shapes that differ -> !ok naming the mesh.
Status frameErrors(const Scene& reference, const Scene& candidate, std::vector<Eigen::VectorXd>& per_mesh);

// Whether `times` has some time to sample (a clip with two keys, for betweenKeyTimes).
bool anyTimes(const SampleTimes& times);

// The report's largest vertex distance between keys from errorsAtTimes at betweenKeyTimes (per instance; empty where
// an instance has none): max_error_between_keys, -1 where nothing was measured, and its share of report.diagonal.
void setErrorBetweenKeys(const std::vector<Eigen::VectorXd>& between_errors, Report& report);

// The key times of scene with keys added where the candidate strays between keys: between keys k and k + 1 the
// instant of `between` (betweenKeyTimes of scene) with the largest error (between_errors, key_errors from
// frameErrors at scene's key times) is added when that error exceeds both tolerance * the instance's rest diagonal
// and the instance's largest error at a key (below which a key would not lower the file's largest error). times
// gets, per instance, the merged times and clips (the input to ImportSettings::sample). Returns how many keys were
// added.
int addKeysBetween(const Scene& scene, const SampleTimes& between, const std::vector<Eigen::VectorXd>& key_errors,
                   const std::vector<Eigen::VectorXd>& between_errors, double tolerance, SampleTimes& times);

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

// Undoes ExportSettings::reorder_vertices on a re-imported output: candidate instance m's vertex n goes
// back to input vertex vertex_order[m][n] (rest, frames and triangles). Errors: an order whose size is
// not the instance's vertex count, or that is not a permutation -> !ok.
Status restoreVertexOrder(const std::vector<std::vector<uint32_t>>& vertex_order, Scene& candidate);

// Ground-truth skinning of an exact LBS set, in the files of the Liu et al. 2020 sets:
// SET.gtw.bin, V x h float32 weights (vertex by vertex), and SET-poses-N.gtt.bin, F x h row-major 3x4
// float32 transforms (frame by frame, bone by bone). h comes from the weight file's size.
// Errors: a file that cannot be read, or sizes that do not fit V vertices and F frames -> !ok.
Status readGroundTruth(const std::string& weights_path, const std::string& transforms_path, int vertices,
                       int frames, Skinning& truth);

// Mean |w - w_true| over all h x V entries (both h x V, dense) after pairing recovered and true bones
// greedily by the correlation of their weight rows over the vertices, highest first.
double matchedWeightError(const Eigen::MatrixXd& recovered, const Eigen::MatrixXd& truth);

}  // namespace hyperskin
