// hyperskin: vertex-animated / morph-target glTF -> linear-blend-skinned glTF.
// The public face of the library: compress() does the whole job (what `hyperskin compress` does); the data
// structs, import and compare serve programs that measure animations themselves. The per-stage API for research
// use is in hyperskin/stages.h.
//
// Follow these steps:
//   1. hyperskin::CompressSettings settings;            // defaults: 16 bones, 4 influences, quantized geometry
//   2. settings.compression = hyperskin::Compression::meshopt;  // optional: change what you need
//   3. hyperskin::CompressResult result;
//      hyperskin::Status status = hyperskin::compress("in.glb", "out.glb", settings, &result);
//   4. if (!status.ok) report status.message (status.kind says whose fault); else result.report has the numbers.
//
// Based on: Liu, Tan, Deng, Gingold 2020, Hyperspectral Inverse Skinning (Computer Graphics Forum).
// License: MIT. Includes only Eigen and std.
#pragma once

#include <hyperskin/version.h>

#include <Eigen/Core>
#include <Eigen/SparseCore>

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace hyperskin {


// What failed, for a caller that maps failures to exit codes (the CLI: settings 1, input 2, solve 3, output 4).
enum class ErrorKind {
    none,       // ok
    settings,   // CompressSettings break a rule (validate()), or ask for a codec this build lacks
    input,      // the input cannot be read, is invalid, or is not supported
    solve,      // the solve failed (degenerate input the reader accepted)
    output,     // the output cannot be written, or does not read back as the input's animation
    cancelled,  // a progress callback returned false
};

// Result of a fallible call. `message` names the file/object and what was expected, e.g.
// "mesh 'Face' primitive 0: morph target 3 has 1198 positions, expected 1204".
struct Status {
    bool ok = true;
    std::string message;
    ErrorKind kind = ErrorKind::none;  // set by compress() and validate(); a stage's error leaves it to its caller
    static Status error(std::string text, ErrorKind kind = ErrorKind::input) {
        return Status{false, std::move(text), kind};
    }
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
    bool skinned = false;              // the input draws it with a skin (its joints move it)
    bool morph_animated = true;        // its morph weights change over some clip (false: only a skin or its node's
                                       // animation moves it); true for OBJ frames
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

// importGltf for a file already in memory: `bytes` hold a GLB or glTF JSON, `name` stands for the file in
// messages ("face.glb: accessor 3: ...") and becomes Scene::path; Scene::input_bytes = bytes.size(). There
// is no folder to read external files from: a buffer or image whose uri is not a data: URI is refused
// ("NAME: buffer 0: uri 'face.bin' names an external file, ..."); everything else (checks, messages,
// results) is as importGltf's for the same bytes in a file.
Status importGltfBytes(const std::vector<unsigned char>& bytes, const std::string& name,
                       const ImportSettings& settings, Scene& scene, std::vector<std::string>* warnings);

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
    // Normal targets (fitNormals; empty: none): S more morph targets, written after `targets`, that move NORMAL
    // alone (POSITION delta zero), weighted per frame, where the skin does not turn the stored normals as the
    // input's turn. With them frame k shows, for vertex i, normalize(M_ki bind3 (normals.col(i) + sum_s v_ks g_si)),
    // M_ki its blended 3x3 part; no clip playing, their weights are 0.
    Eigen::MatrixXf normal_targets;         // 3S x V; block<3, 1>(3 * s, i) = g_si (the primitive's own space)
    Eigen::MatrixXd normal_target_weights;  // F x S; (k, s) = v_ks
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

// How the output's buffers are compressed.
enum class Compression {
    none,     // plain buffers: every glTF loader reads them
    meshopt,  // EXT_meshopt_compression: three.js (with MeshoptDecoder), Babylon.js; not Blender
    draco,    // KHR_draco_mesh_compression of the rest geometry: three.js (with DRACOLoader), Babylon.js
};

// Whether this build of the library can write (and read) `compression` (built with Draco / meshoptimizer).
bool compressionAvailable(Compression compression);

// ---------------------------------------------------------------------------------------------
// Report
// ---------------------------------------------------------------------------------------------

// compress only: what was written for one animated instance, and why.
struct MeshChoice {
    int instance = -1;         // index into the input's instances (ImportSettings::include_static order)
    std::string label;         // the instance's label
    std::string written;       // "skin": solved into bones; "kept": as the input has it (morph targets, skin or node)
    std::string why;           // one line: the measured bytes, or what keeps it
    int bones = 0;             // with "skin": its bones
    int64_t skin_file_bytes = -1, kept_file_bytes = -1;  // the whole file's bytes at the first round of keys with the
                                                         // instance skinned / kept (-1: not measured)
};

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
    double max_error_between_keys = -1;   // max vertex distance between keys (betweenKeyTimes: 240 Hz and 7 points
                                          // between every two keys of either file), mesh units (< 0: not measured: no
                                          // two keys, OBJ frames)
    double max_error_between_keys_relative = 0;  // max_error_between_keys / D
    int keys_added = 0;                   // compress: keys added between the input's where the skin strayed
                                          // (addKeysBetween)
    double normal_max_degrees = -1;       // largest angle between a reference and a candidate normal, over the
    double normal_mean_degrees = -1;      // instances where both have normals (hasFrameNormals), and their mean
                                          // over vertex-frames (< 0: not measured)
    double normal_frame_mean_degrees = -1;  // the largest mean over the vertices of one instance at one frame
                                            // (< 0: not measured)
    double kg_error = 0;                  // 100 * ||A - A'|| / ||A - E(A)||
    double diagonal = 0;                  // D: rest-pose bounding-box diagonal
    double bpvf_model = 0;                // the paper's model: 32*12*B/V + 32*B/F (dense float weights)
    double bpvf_animation = 0;            // 8 * (animation + skin attributes + inverse binds + targets) / (V F)
    int residual_targets = 0;             // set by the caller: residual morph targets per solved instance (at most)
    int correction_targets = 0;           // set by the caller: key-correction morph targets per solved instance (at
                                          // most; addKeyCorrections)
    int normal_targets = 0;               // set by the caller: normal morph targets per solved instance (at most;
                                          // fitNormals)
    int64_t corrected_vertices = 0;       // set by the caller: (vertex, key) pairs the corrections move, all instances
    int64_t fallback_vertices = 0;        // set by the caller: vertices at an identity bone, carried by morph targets
                                          // alone (fallBackToIdentity), all instances
    int64_t target_bytes = 0;             // residual, correction and normal morph targets (ExportStats::target_bytes)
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
    std::vector<MeshChoice> mesh_choices;  // compress only: per animated instance, in instance order
    double max_error_target = 0;          // compress only: CompressSettings::max_error and rms_error (0: none), and
    double rms_error_target = 0;          // whether the file meets every target set (at and between keys for
    bool targets_met = true;              // max_error, at the keys for rms_error)
};

// Compares reference and candidate frames: every reference instance with frames (animated) against
// the candidate instance of the same index (same vertex count and order, same frame count). A static
// candidate instance (no frames) counts as its rest pose at every frame. D comes from the bounding
// box of the compared reference rest poses together; the errors pool all compared instances.
// Kept from `report` as the caller set them (the scenes cannot tell): bones, influences,
// animation_bytes, skin_bytes, inverse_bind_bytes, target_bytes, residual_targets, correction_targets,
// normal_targets, corrected_vertices, fallback_vertices, geometry_bytes, rounding_rms_*,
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

// `hyperskin report` as a call: reference and candidate (.glb/.gltf files or OBJ folders with the same vertices)
// evaluated at the reference's key times, and where both are glTF files also midway between both files' keys.
struct CompareSettings {
    bool match_vertices = false;  // pair vertices by nearest position at the first frame instead of by index (for
                                  // candidates whose vertices were reordered or welded, e.g. by gltfpack)
};
struct CompareResult {
    Report report;
    double match_distance = -1;    // with match_vertices: the farthest pair, mesh units
    bool looks_reordered = false;  // without match_vertices: some vertex is a tenth of the diagonal from its pair at
                                   // the first frame, the sign of a reordered candidate
    std::vector<std::string> warnings;  // import warnings of both files, each naming its file
};
// Errors: !ok with kind ErrorKind::input naming the file: unreadable, no animated mesh in the reference, or
// instances whose shapes differ.
Status compareFiles(const std::string& reference_path, const std::string& candidate_path,
                    const CompareSettings& settings, CompareResult& result);

// Aligned "name  value  unit" lines for people, one metric per line.
std::string reportText(const Report& report);
// The report as a JSON object (numbers, not strings; "seconds" is an object stage -> seconds).
std::string reportJson(const Report& report);


// ---------------------------------------------------------------------------------------------
// Compress: the whole job
// ---------------------------------------------------------------------------------------------

// One progress event of compress(): a stage starting or moving on, for a progress display.
struct CompressProgress {
    std::string stage;     // "import", "solve", "quantize", "targets", "export", "evaluate", "keys"
    std::string text;      // one human-readable line without newline, e.g. "solve: refit iter 12 rms 0.0042"
    int mesh = -1;         // the instance being worked on (index into the input's instances), -1: the whole file
    int solve_iteration = -1;  // stage "solve": the solver's iteration in its sub-stage (SolveProgress), else -1
    double rms = -1;       // the current RMS vertex distance in mesh units where the stage has one, else -1
    double seconds = 0;    // since compress() started
};

// Every option of `hyperskin compress`. The defaults give a file that every tested loader plays (three.js,
// Blender, Babylon.js): quantized rest geometry, no buffer compression.
struct CompressSettings {
    // Solve
    int bones = 16;               // B per mesh, 1 .. 65535; a mesh with fewer vertices gets one per vertex (warning)
    int influences = 4;           // K, bones per vertex, 1 .. 65535, clamped to bones; above 4 adds JOINTS_1 and
                                  // WEIGHTS_1, which three.js ignores
    int iterations = 300;         // weight / transform refit iterations at most, 1 .. 100000 (it usually stops
                                  // earlier, once an iteration improves the error by less than 0.01 %)
    double rms_error = 0;         // > 0: the fewest bones (at most `bones`) whose RMS vertex error is at most
                                  // rms_error x the rest pose's bounding-box diagonal (0.001 = 0.1 %), 1e-9 .. 1
    bool choose_bones = false;    // with max_error or rms_error: the whole job once per bone count of 4, 8, 16, ... up
                                  // to `bones`, keeping the file of fewest bytes that meets them (the CLI sets it when
                                  // --bones is not given); the counts stop at the first file that meets them and is
                                  // no smaller than one that did
    bool rigid = false;           // bones are rotation + translation (one node each), else affine (two nodes each)
    int weight_bits = 8;          // stored weights: 8 (UNSIGNED_BYTE) or 16 (UNSIGNED_SHORT)
    int threads = 0;              // worker threads, 0 .. 1024, 0 = all cores; the output does not depend on it
    // Storage
    Compression compression = Compression::none;
    bool quantize_mesh = true;    // KHR_mesh_quantization for the skinned rest geometry (POSITION on a grid)
    int position_bits = 16;       // bits per rest-position coordinate with quantize_mesh or draco, 8 .. 16; also the
                                  // grid of residual targets and corrections (with meshopt: 2^-bits of the diagonal)
    bool keep_vertex_order = false;  // meshopt only: keep the input's vertex order (else reordered for size)
    bool short_rotations = false;    // meshopt only: 16-bit joint rotations (their length is 1 to ~1e-5 only)
    // Fidelity
    double key_tolerance = 0.01;  // add a key between two keys where the skin strays there (betweenKeyTimes: 240 Hz and
                                  // 7 points between every two keys) by more than this x the diagonal (and its largest
                                  // error at a key), 0 .. 1; 0: never. With max_error, the smaller of the two
    int key_rounds = 8;           // at most this many rounds of added keys, 0 .. 32
    int residual_targets = 0;     // up to R morph targets per mesh for what the bones miss, 0 .. 64; not with draco
    bool signed_target_weights = false;  // residual target weights in [-1, 1] (fewer bits; Blender clamps them)
    double max_error = 0;         // > 0: the largest distance of any vertex from the input at any moment, as engines
                                  // play the file, at most this x the rest pose's bounding-box diagonal, 0 .. 1: at
                                  // every key by sparse correction morph targets, between keys by the keys added
                                  // there (key_tolerance is then at most this); not with draco
    double normal_tolerance = 2;  // degrees, 0 .. 90: where the skin turns the input's normals by more than this on
                                  // a key's average or by more than 30 at some vertex, up to 8 morph targets that
                                  // move normals alone (fitNormals); 0: none (the rest normals alone); none with draco
    // Representation
    bool reskin = false;          // also solve instances that only the input's skin or their node's animation moves
                                  // (default: kept as the input has them); then, as for morph targets, only where
                                  // the skin writes fewer bytes
    bool always_skin = false;     // skin every solved instance, even where keeping it as the input has it writes
                                  // fewer bytes (the file may then be larger than the input: a warning says so)
    // Input
    std::string rest_obj;         // a folder of OBJ frames: the rest pose (default: its first file)
    // Callbacks (optional). progress returning false cancels: compress() returns ErrorKind::cancelled and leaves
    // no output. warning gets each warning once, naming the file and object. compress() never throws: an exception
    // from a callback is caught like any other and returned as a failure of the stage that was running (a
    // std::bad_alloc as "out of memory"), the output left as it was.
    std::function<bool(const CompressProgress&)> progress;
    std::function<void(const std::string&)> warning;
};

// The rules between settings (ranges, and pairs that exclude each other, e.g. residual targets with Draco).
// Errors: !ok with kind ErrorKind::settings, naming the settings by their CompressSettings field names.
Status validate(const CompressSettings& settings);

// What compress() measured. report holds sizes and errors of the written file against the input, evaluated at the
// input's key times as `hyperskin report INPUT OUTPUT` does (re-imported, so storage losses are in it).
struct CompressResult {
    Report report;
    int meshes_solved = 0;         // instances written as skins (others pass through)
    int meshes_unsolved = 0;       // animated instances left as they are: kept by default (moved by a skin or node
                                   // alone), where keeping writes fewer bytes, or where engines cannot skin them
                                   // (instanced, points, lines; see warnings); Report::mesh_choices says which
    std::vector<std::string> warnings;  // every warning, also given to CompressSettings::warning
    std::vector<std::string> input_files;  // the external files the input read (buffers, images, where their links
                                           // lead): a caller writing other files beside the output must spare them
};

// The whole job: reads `input_path` (.glb/.gltf, or a folder of .obj frames), solves bones and weights for every
// animated instance, rounds and stores them, adds keys where the skin strays between keys, fits residual targets and
// key corrections where asked, writes `output_path` (.glb binary, .gltf with embedded buffers) and measures it.
// The output is written to a temporary file in its folder and renamed over output_path only when it is the
// result; on any error output_path is left as it was. result (optional) gets the report.
// Errors: !ok, with kind settings / input / solve / output / cancelled and a message naming the file and object.
Status compress(const std::string& input_path, const std::string& output_path, const CompressSettings& settings,
                CompressResult* result);

// In memory: the same job on the bytes of a .glb (or a .gltf whose buffers are data: URIs), `name` naming it in
// messages; output gets the .glb bytes. Nothing touches the disk.
Status compress(const std::vector<unsigned char>& input, const std::string& name, const CompressSettings& settings,
                std::vector<unsigned char>& output, CompressResult* result);

// The file job without its last step: reads `input_path` and does what compress(input_path, output_path, ...)
// does, but output gets the bytes of the file, read back and measured, instead of output_path: the caller writes
// them (through a temporary file and a rename, for example, in the order its other files need). output_path picks
// .glb or .gltf and the folder a .gltf's images are referred from, and is checked first as compress() checks it
// (extension, not the input, not a folder, its folder exists and takes new files); nothing is written there.
// Errors: as compress(); output is then empty.
Status compress(const std::string& input_path, const std::string& output_path, const CompressSettings& settings,
                std::vector<unsigned char>& output, CompressResult* result);

}  // namespace hyperskin