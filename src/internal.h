// hyperskin: helpers shared by src/*.cpp only (not installed). API and license in hyperskin.h.
#pragma once

#include "hyperskin.h"

#include <tiny_gltf.h>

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

// Number of worker threads for a `threads` setting (0 = all cores).
int threadCount(int threads);

// Runs body(begin, end) over [0, count) in fixed chunks of `chunk` items, in parallel. The chunks do not
// depend on the thread count, so a reduction summed per chunk and then over chunks in order gives
// byte-identical results with any number of threads.
void parallelChunks(int count, int chunk, const std::function<void(int chunk_index, int begin, int end)>& body);

// Homogeneous rest point [v; 1] of vertex i.
inline Eigen::Vector4d homogeneous(const Eigen::Matrix3Xf& rest, int i) {
    return Eigen::Vector4d(rest(0, i), rest(1, i), rest(2, i), 1.0);
}

// The per-vertex quadratic forms of the weight solve, for fixed transforms T (3F x 4B):
//   || sum_j w_j T_j vt_i - a_i ||^2 = w^T Q_i w - 2 r_i^T w + |a_i|^2, with
//   Q_i = sum_{a,b} vt_ia vt_ib C[a][b]  (C[a][b] = Fa^T Fb, B x B, Fa = columns 4j+a of T)
//   r_i = sum_a vt_ia Y[a].col(i)        (Y[a] = Fa^T A, B x V)
// (ALGORITHM.md section 7: ten precomputed B x B matrices and one big product.)
struct VertexQuadratics {
    Eigen::MatrixXd C[4][4];
    Eigen::MatrixXd Y[4];
    Eigen::VectorXd a_norm2;  // V; |a_i|^2
    Eigen::MatrixXd assemble(const Eigen::Vector4d& vt, const std::vector<int>& bones) const;
    Eigen::VectorXd rhs(const Eigen::Vector4d& vt, int i, const std::vector<int>& bones) const;
};
VertexQuadratics vertexQuadratics(const AnimatedMesh& mesh, const Eigen::MatrixXd& transforms);

// Normal equations of the transform solve for weights given per vertex as (bone, weight) pairs:
// solves the 4B x 4B system shared by all 3F right-hand sides (ALGORITHM.md section 2, global step).
// Bones with no weight keep `transforms` (ridge towards it).
void solveTransformsFromColumns(const AnimatedMesh& mesh,
                                const std::vector<std::vector<std::pair<int, double>>>& columns, int bones,
                                Eigen::MatrixXd& transforms);

// The same for rigid bones: `sweeps` rounds of per-bone weighted Procrustes (the other bones fixed),
// per frame, starting from `transforms` (made rigid first; identity when its shape does not fit).
void solveRigidTransformsFromColumns(const AnimatedMesh& mesh,
                                     const std::vector<std::vector<std::pair<int, double>>>& columns, int bones,
                                     Eigen::MatrixXd& transforms, int sweeps = 4);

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

}  // namespace hyperskin
