// hyperskin: helpers shared by src/*.cpp only (not installed). API and license in hyperskin.h.
#pragma once

#include "hyperskin.h"

#include <Eigen/Geometry>

#include <tiny_gltf.h>

#include <cmath>
#include <functional>
#include <string>
#include <utility>
#include <vector>

namespace hyperskin {

// The parsed source glTF, kept so that export can carry over everything it does not replace.
// Images are kept encoded (Image::as_is, bytes in Image::image) so they pass through unchanged.
struct Document {
    tinygltf::Model model;
    std::string path;       // the input file
    std::string base_dir;   // its folder, for external URIs
};

// Extensions whose JSON holds no accessor, buffer view or buffer index, or that writeGltf updates: export
// carries them over unchanged, and import accepts a file that requires them (import.cpp).
bool knownExtension(const std::string& name);

// A name from the input as messages show it: whole up to `limit` bytes, else its start (cut at a UTF-8 character
// boundary) and "...", so that a megabyte-long name cannot flood the terminal.
inline std::string clippedName(const std::string& name, size_t limit = 80) {
    if (name.size() <= limit) return name;
    size_t end = limit - 3;
    while (end > 0 && (static_cast<unsigned char>(name[end]) & 0xC0) == 0x80) --end;
    return name.substr(0, end) + "...";
}

// Number of worker threads for a `threads` setting (0 = all cores).
int threadCount(int threads);

// Runs body(begin, end) over [0, count) in fixed chunks of `chunk` items, in parallel. The chunks do not
// depend on the thread count, so a reduction summed per chunk and then over chunks in order gives
// byte-identical results with any number of threads.
void parallelChunks(int count, int chunk, const std::function<void(int chunk_index, int begin, int end)>& body);

// Diagonal of the points' bounding box (0 for none), in double.
inline double boundingDiagonal(const Eigen::Matrix3Xf& points) {
    if (points.cols() == 0) return 0.0;
    return (points.rowwise().maxCoeff().cast<double>() - points.rowwise().minCoeff().cast<double>()).norm();
}

// Angle in degrees between directions a and b (atan2 of |a x b| and a . b: exact for small angles, where acos of a
// rounded cosine is not).
inline double angleDegrees(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
    return std::atan2(a.cross(b).norm(), a.dot(b)) * 180 / M_PI;
}

// Whether the skinning has morph targets (residual targets, key corrections) that fit `frames` frames of `vertices`
// vertices: one 3 x V block per target, one weight per frame and target.
inline bool hasTargets(const Skinning& skinning, Eigen::Index frames, Eigen::Index vertices) {
    const Eigen::Index R = skinning.target_weights.cols();
    return R > 0 && skinning.target_weights.rows() == frames && skinning.targets.rows() == 3 * R &&
           skinning.targets.cols() == vertices;
}

// Target r's weight where no clip plays (Skinning::target_defaults; 0 where it has none).
inline double targetDefault(const Skinning& skinning, Eigen::Index r) {
    return r >= 0 && r < skinning.target_defaults.size() ? skinning.target_defaults(r) : 0.0;
}

// Homogeneous rest point [v; 1] of vertex i.
inline Eigen::Vector4d homogeneous(const Eigen::Matrix3Xf& rest, int i) {
    return Eigen::Vector4d(rest(0, i), rest(1, i), rest(2, i), 1.0);
}

// Step 1 one vertex at a time (solveVertexTransforms is this over all vertices): the one-ring and its
// 4x4 pseudo-inverse are kept per vertex, the 12F transform is recomputed on demand. The sparse solve
// reads a few columns (seeds) or one pass at a time (cluster start), and storing all of them was
// four times the frames, half the peak memory of a solve (pdance: 68 of 135 MB).
class VertexTransformFits {
public:
    explicit VertexTransformFits(const AnimatedMesh& mesh);  // keeps a reference to mesh
    // Vertex i's transforms (12F, per frame a column-major 3x4) into column, exactly as
    // solveVertexTransforms stores them; returns the fit error (RMS of the one-ring residual), or 0
    // without with_error (a third less work, for the passes that only read the transforms).
    double fit(int i, Eigen::Ref<Eigen::VectorXf> column, bool with_error = true) const;
    Eigen::VectorXd transform(int i) const;  // vertex i's transforms, in double
    Eigen::VectorXd fitErrors() const;  // fit() of every vertex, columns discarded
    int rows() const { return int(12 * (mesh_.frames.rows() / 3)); }

private:
    const AnimatedMesh& mesh_;
    std::vector<std::vector<int>> rings_;
    Eigen::Matrix3Xd centres_;                      // one-ring centroid per vertex
    Eigen::Matrix<double, 16, Eigen::Dynamic> pseudo_inverses_;  // its centred 4x4 Gram pseudo-inverse
};

// Step 1's transforms of chosen vertices, a block of columns at a time, for the starts that read them in
// passes (cluster start, the flat's PCA and extreme-point starts): fill(vertex, column) writes one,
// recomputed by VertexTransformFits or copied from stored ones. Copying them out instead was twice the
// frames per half of the vertices, in float (8 times in double).
struct VertexColumns {
    std::function<void(int vertex, Eigen::MatrixXf::ColXpr column)> fill;
    int rows = 0;               // 12F
    std::vector<int> vertices;  // the chosen ones, in the order the passes read them
    int count() const { return int(vertices.size()); }
    // body(first, n, block): columns 0 .. n-1 of block hold vertices[first .. first + n - 1] (filled in
    // parallel; body runs in order, on one thread).
    void forEachBlock(const std::function<void(int first, int n, const Eigen::MatrixXf& block)>& body) const;
    Eigen::VectorXd column(int c) const;  // vertices[c]'s, in double
};

// Step 2 (solveHandleFlat of hyperskin.h) with step 1's transforms recomputed as its PCA start reads them.
void solveHandleFlat(const AnimatedMesh& mesh, const VertexTransformFits& fits, const Eigen::VectorXd& fit_error,
                     const SolveSettings& settings, Eigen::MatrixXd& transforms, Eigen::MatrixXd& flat_weights);

// The per-vertex quadratic forms of the weight solve, for fixed transforms T (3F x 4B):
//   || sum_j w_j T_j vt_i - a_i ||^2 = w^T Q_i w - 2 r_i^T w + |a_i|^2, with
//   Q_i = sum_{a,b} vt_ia vt_ib C[a][b]  (C[a][b] = Fa^T Fb, B x B, Fa = columns 4j+a of T)
//   r_i = sum_a vt_ia Y_a,i              (Y = F^T A, 4B x V, F = [F0 F1 F2 F3]; row a B + j of Y is Fa_j^T A)
// (ALGORITHM.md section 7: ten precomputed B x B matrices and one big product.) Y is formed a block of
// vertices at a time by whoever loops over them (rhsBlock): a whole 4B x V Y was allocated afresh at every
// weight solve, and clearing its new pages took a third of the time at 128 bones.
struct VertexQuadratics {
    // The 16 C[a][b] interleaved, 16 x B^2: column j + B k holds C[a][b](j, k) at row 4a + b, so that an
    // entry of Q_i is one dot product over contiguous memory (16 B x B matrices read entry by entry were
    // 7% of a refit).
    Eigen::Matrix<double, 16, Eigen::Dynamic> C;
    Eigen::MatrixXd F;        // 3F x 4B: column a B + j = column a of bone j's transforms
    Eigen::VectorXd a_norm2;  // V; |a_i|^2
    int bones() const { return int(F.cols() / 4); }
    // vv = vt (x) vt, row 4a + b = vt_a vt_b: Q_i(j, k) = vv . C.col(j + B k).
    static Eigen::Matrix<double, 16, 1> outer(const Eigen::Vector4d& vt) {
        Eigen::Matrix<double, 16, 1> vv;
        for (int a = 0; a < 4; ++a) vv.segment<4>(4 * a) = vt(a) * vt;
        return vv;
    }
    // Q_i over `bones` (n x n) into Q: any Eigen matrix type, so callers can keep it on the stack. Each
    // entry sums its 16 terms in order (a, b), as the 16 separate matrices did.
    template <class Matrix>
    void assemble(const Eigen::Vector4d& vt, const std::vector<int>& bones, Matrix& Q) const {
        const int n = int(bones.size()), B = this->bones();
        const Eigen::Matrix<double, 16, 1> vv = outer(vt);
        Q.resize(n, n);
        for (int s = 0; s < n; ++s)
            for (int p = 0; p < n; ++p) {
                const double* c = C.col(bones[p] + B * bones[s]).data();
                double sum = 0;
                for (int k = 0; k < 16; ++k) sum += vv(k) * c[k];
                Q(p, s) = sum;
            }
    }
    // Y for vertices begin .. end-1 (column i - begin).
    void rhsBlock(const AnimatedMesh& mesh, int begin, int end, Eigen::MatrixXd& Y) const;
    // r_i over all bones, from column `col` of a rhsBlock.
    void rhs(const Eigen::Vector4d& vt, const Eigen::MatrixXd& Y, int col, Eigen::VectorXd& r) const;
};
VertexQuadratics vertexQuadratics(const AnimatedMesh& mesh, const Eigen::MatrixXd& transforms);

// Unit vertex normals of the surface (area-weighted triangle normals; zero where a vertex is on no triangle or
// the triangles around it have no area), at rest (3 x V) and at every frame (3F x V).
struct SurfaceNormals {
    Eigen::Matrix3Xf rest;
    Eigen::MatrixXf frames;
    double weight = 1e-8;  // of a normal's squared error against a position's (the normalised mesh, unit diagonal)
};
SurfaceNormals surfaceNormals(const AnimatedMesh& mesh);

// Normal equations of the transform solve for weights given per vertex as (bone, weight) pairs:
// solves the 4B x 4B system shared by all 3F right-hand sides (ALGORITHM.md section 2, global step).
// Bones with no weight keep `transforms` (ridge towards it).
// With `normals`, each vertex also asks that its bones turn its rest normal into its frame normal, as engines
// skin normals (the blended 3x3 part times the rest normal), weighted normals->weight against positions: a
// bone whose vertices are coplanar, collinear or one leaves part of its 3x3 block free in positions alone, and
// whatever fills it there turns the normals (the Khronos AnimatedMorphCube: skinned normals up to 144 degrees
// off in three.js).
void solveTransformsFromColumns(const AnimatedMesh& mesh,
                                const std::vector<std::vector<std::pair<int, double>>>& columns, int bones,
                                Eigen::MatrixXd& transforms, const SurfaceNormals* normals = nullptr);

// The same for rigid bones: up to `sweeps` rounds of per-bone weighted Procrustes (the other bones
// fixed), per frame, until a round improves that frame by less than 1e-6 relative; starts from
// `transforms` (made rigid first; identity when its shape does not fit).
void solveRigidTransformsFromColumns(const AnimatedMesh& mesh,
                                     const std::vector<std::vector<std::pair<int, double>>>& columns, int bones,
                                     Eigen::MatrixXd& transforms, int sweeps = 20);

// The rotation nearest M (polar factor with det +1), and every 3x3 block of transforms replaced by it.
Eigen::Matrix3d projectToRotation(const Eigen::Matrix3d& M);
void makeRigid(Eigen::MatrixXd& transforms);

// Sum of squared distances between the frames and LBS of `columns` with `transforms`.
double squaredError(const AnimatedMesh& mesh, const std::vector<std::vector<std::pair<int, double>>>& columns,
                    const Eigen::MatrixXd& transforms);

// Anderson acceleration of a fixed-point iteration x <- g(x) (Walker & Ni 2011, type II, history m).
// The alternations converge linearly and slowly along the flat's gauge directions; mixing the last few
// steps makes them converge in tens instead of hundreds of iterations. Callers keep the best iterate
// and reset() when an accelerated step made the error worse.
class Anderson {
public:
    explicit Anderson(int history = 5) : history_(history) {}
    // Given the current point x and its image g = g(x), returns the next point to evaluate.
    Eigen::MatrixXd next(const Eigen::MatrixXd& x, const Eigen::MatrixXd& g);
    void reset() { dg_.clear(); df_.clear(); has_last_ = false; }

private:
    int history_;
    bool has_last_ = false;
    Eigen::VectorXd last_g_, last_f_;
    std::vector<Eigen::VectorXd> dg_, df_;
};

// Flat points (12F x B, per frame a column-major 3x4 as in solveVertexTransforms) -> transforms 3F x 4B.
Eigen::MatrixXd pointsToTransforms(const Eigen::MatrixXd& points);

// Sparse weight columns <-> per-vertex (bone, weight) lists.
std::vector<std::vector<std::pair<int, double>>> weightColumns(const Eigen::SparseMatrix<double>& weights);
std::vector<std::vector<std::pair<int, double>>> weightColumns(const Eigen::MatrixXd& weights);
Eigen::SparseMatrix<double> weightMatrix(const std::vector<std::vector<std::pair<int, double>>>& columns, int bones);

// ---------------------------------------------------------------------------------------------
// Compression streams (compress_meshopt.cpp, compress_draco.cpp): plain bytes in and out; export.cpp
// places them in the file. Without HYPERSKIN_WITH_MESHOPT / HYPERSKIN_WITH_DRACO the *Available()
// functions return false and encoding/decoding fails.
// ---------------------------------------------------------------------------------------------

// EXT_meshopt_compression modes and filters (bufferView extension "mode" / "filter").
enum class MeshoptMode { attributes, triangles, indices };
enum class MeshoptFilter { none, octahedral, quaternion, exponential };
const char* meshoptModeName(MeshoptMode mode);        // "ATTRIBUTES", ...
const char* meshoptFilterName(MeshoptFilter filter);  // "NONE", ...
bool meshoptAvailable();
// The extension's layout rules: ATTRIBUTES stride a multiple of 4 up to 256 (OCTAHEDRAL 4 or 8,
// QUATERNION 8); TRIANGLES/INDICES stride 2 or 4, no filter, TRIANGLES count a multiple of 3.
bool meshoptLayoutAllowed(size_t count, size_t stride, MeshoptMode mode, MeshoptFilter filter);
// Encodes `count` elements of `stride` bytes (indices of 2 or 4 bytes for TRIANGLES/INDICES). False when
// the layout is not allowed or meshoptimizer is not built in.
bool meshoptEncode(const unsigned char* data, size_t count, size_t stride, MeshoptMode mode,
                   std::vector<unsigned char>& out);
// Filter encoders: the bytes to pass to meshoptEncode (ATTRIBUTES). QUATERNION: unit quaternions (x y z w)
// -> 8 bytes each, decoding to normalized SHORT x y z w; `bits` 4..16. EXPONENTIAL: vectors of
// `components` floats -> 4 bytes per float (one exponent per vector), `bits` mantissa bits 1..23 (24 is the
// extension's most, but meshoptimizer 0.18 flips the sign of a value that rounds up to a power of two there).
std::vector<unsigned char> meshoptQuaternionFilter(const std::vector<float>& xyzw, int bits);
std::vector<unsigned char> meshoptExponentialFilter(const std::vector<float>& values, size_t components, int bits);
// Unit quaternions (x y z w) moved onto the grid of `step` (a power of two, at most 2^-2), each to a grid
// point near it whose length is nearly 1: among those within 3 steps of it in the three smaller components,
// the largest one completing the length from below or above, the least rotation error plus 100 times the
// engines' disagreement (a key of length l: |1 - l^2| |R - I| per unit distance from the pivot). At 2^-22
// over 4000 rotations (test MeshoptRotationsOnAUnitGrid): disagreement mean 3.6e-9, max 1.4e-7; rotation
// error max 3.1e-6. Signs are kept. The values then pass meshoptFixedPointFilter(values, step) exactly.
std::vector<float> unitQuaternionsOnGrid(const std::vector<float>& xyzw, double step);
// EXPONENTIAL layout with one exponent for all `values`: fixed point with the step 2^e, the largest power
// of two up to `step` that still gives every value a 24-bit mantissa (else as coarse as that needs). Keys
// then differ by small integers, which the codec stores in fewer bytes than floats.
std::vector<unsigned char> meshoptFixedPointFilter(const std::vector<float>& values, double step);
// Decodes a compressed view into count * stride bytes and applies the filter. False on corrupt data.
bool meshoptDecode(const unsigned char* data, size_t size, size_t count, size_t stride, MeshoptMode mode,
                   MeshoptFilter filter, std::vector<unsigned char>& out);
// Reorders a triangle list for vertex-cache locality (vertex indices unchanged), which the TRIANGLES
// codec compresses best. strip: meshopt's strip-like order, a slightly lower cache hit rate but, with the
// vertices then put in fetch order (meshoptVertexFetchOrder), smaller streams (face-poses 16 bones:
// 10.00 -> 9.06 bits per vertex per frame; with the input's vertex order it is not better). No-op without
// meshoptimizer.
void meshoptOptimizeTriangles(std::vector<uint32_t>& indices, size_t vertex_count, bool strip);
// Vertex order for fetch locality (first use by the triangles, as meshopt_optimizeVertexFetch), which
// the TRIANGLES codec and the attribute deltas compress best: order[n] = the old index of new vertex n.
// Vertices no triangle uses follow in their old order. Identity without meshoptimizer.
std::vector<uint32_t> meshoptVertexFetchOrder(const std::vector<uint32_t>& indices, size_t vertex_count);

// One attribute of a KHR_draco_mesh_compression block, vertex i at data[i * element size].
struct DracoAttribute {
    std::string name;               // glTF attribute name: POSITION, NORMAL, TEXCOORD_0, JOINTS_0, ...
    int component_type = TINYGLTF_COMPONENT_TYPE_FLOAT;  // glTF component type (no UNSIGNED_INT for floats)
    int components = 3;             // 1 .. 4
    bool normalized = false;
    std::vector<unsigned char> data;  // vertex_count x components values of component_type
    int quantization_bits = 0;      // FLOAT only: Draco quantization bits (0 = stored losslessly)
    int unique_id = -1;             // dracoEncode sets it; dracoDecode reads it
};
bool dracoAvailable();
// Encodes a triangle list and its attributes (vertex order and face order kept: sequential encoding).
// compress_connectivity: delta + entropy coded indices instead of raw ones. Draco 1.5.5 writes blocks it
// cannot decode for some meshes with it and quantized attributes: callers decode the result to check.
Status dracoEncode(std::vector<DracoAttribute>& attributes, const std::vector<uint32_t>& indices, size_t vertex_count,
                   bool compress_connectivity, std::vector<unsigned char>& out);
// Decodes a block: the indices, the vertex count, and for each attribute (by unique_id, converted to its
// component_type and components) the data.
Status dracoDecode(const unsigned char* data, size_t size, std::vector<DracoAttribute>& attributes,
                   std::vector<uint32_t>& indices, size_t& vertex_count);

}  // namespace hyperskin
