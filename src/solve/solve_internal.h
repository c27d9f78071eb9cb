// hyperskin: the solver's internal building blocks, shared by solve/ and fit/ (not installed).
// API and license in hyperskin.h.
#pragma once

#include "util/util.h"

#include <hyperskin/stages.h>

#include <Eigen/Geometry>
#include <Eigen/SparseCore>

#include <functional>
#include <utility>
#include <vector>

namespace hyperskin {

// Step 1 one vertex at a time (solveVertexTransforms is this over all vertices): the one-ring and its
// 4x4 pseudo-inverse are kept per vertex, the 12F transform is recomputed on demand. The sparse solve
// reads a few columns (seeds) or one pass at a time (cluster start), and storing all of them would take
// four times the frames, a large part of a solve's peak memory.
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
// recomputed by VertexTransformFits or copied from stored ones. Copying them out instead would take twice
// the frames per half of the vertices, in float (8 times in double).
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
// (docs/algorithm.md section 7: ten precomputed B x B matrices and one big product.) Y is formed a block of
// vertices at a time by whoever loops over them (rhsBlock): a whole 4B x V Y, allocated afresh at every
// weight solve, spends much of the time at many bones clearing its new pages.
struct VertexQuadratics {
    // The 16 C[a][b] interleaved, 16 x B^2: column j + B k holds C[a][b](j, k) at row 4a + b, so that an
    // entry of Q_i is one dot product over contiguous memory (16 separate B x B matrices read entry by
    // entry scatter the reads).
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
    // entry sums its 16 terms in the fixed order (a, b).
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
// solves the 4B x 4B system shared by all 3F right-hand sides (docs/algorithm.md section 2, global step).
// Bones with no weight keep `transforms` (ridge towards it).
// With `normals`, each vertex also asks that its bones turn its rest normal into its frame normal, as engines
// skin normals (the blended 3x3 part times the rest normal), weighted normals->weight against positions: a
// bone whose vertices are coplanar, collinear or one leaves part of its 3x3 block free in positions alone, and
// whatever fills it there turns the normals, which engines then show far off.
void solveTransformsFromColumns(const AnimatedMesh& mesh,
                                const std::vector<std::vector<std::pair<int, double>>>& columns, int bones,
                                Eigen::MatrixXd& transforms, const SurfaceNormals* normals = nullptr);

// The same for rigid bones: up to `sweeps` rounds of per-bone weighted Procrustes (the other bones
// fixed), per frame, until a round improves that frame by less than 1e-6 relative; starts from
// `transforms` (made rigid first; identity when its shape does not fit).
void solveRigidTransformsFromColumns(const AnimatedMesh& mesh,
                                     const std::vector<std::vector<std::pair<int, double>>>& columns, int bones,
                                     Eigen::MatrixXd& transforms, int sweeps = 20);

// Every 3x3 block of transforms replaced by the rotation nearest it (projectToRotation).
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

}  // namespace hyperskin
