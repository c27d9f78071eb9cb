// hyperskin: step 2, the handle flat by bi-quadratic alternation; the transform solve reused later.
// API and license in hyperskin.h.
// Based on: Liu, Tan, Deng, Gingold 2020, Hyperspectral Inverse Skinning, section 4.2 and appendix;
// the matrix-product formulation of docs/algorithm.md section 7.
#include "solve/solve_internal.h"

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <Eigen/QR>
#include <Eigen/SVD>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numeric>
#include <random>

namespace hyperskin {

namespace {

constexpr int kChunk = 512;  // vertices per parallel chunk (fixed: results must not depend on threads)

// Rest-pose normalisation for the transform solve: u = [(v - centre) / scale; 1] keeps the 4B x 4B
// normal matrix well conditioned whatever the mesh's units and offset.
struct RestFrame {
    Eigen::Vector3d centre = Eigen::Vector3d::Zero();
    double scale = 1;
    Eigen::Vector4d point(const Eigen::Matrix3Xf& rest, int i) const {
        Eigen::Vector4d u;
        u << (rest.col(i).cast<double>() - centre) / scale, 1.0;
        return u;
    }
};

// Whether the weight columns are sparse enough that the sparse path beats the dense GEMMs over
// Z = w_i (x) u_i: K^2 4x4 blocks per vertex and products over only the bones each chunk uses, instead of
// (4B)^2 and 4B x 3F per vertex. Sparse enough: at most B/4 weights per vertex on average.
bool sparseColumns(const std::vector<std::vector<std::pair<int, double>>>& columns, int bones) {
    size_t nonzeros = 0;
    for (const auto& column : columns) nonzeros += column.size();
    return 4 * nonzeros <= size_t(bones) * columns.size();
}

RestFrame restFrame(const Eigen::Matrix3Xf& rest) {
    RestFrame f;
    if (rest.cols() == 0) return f;
    Eigen::Vector3d lo = rest.rowwise().minCoeff().cast<double>(), hi = rest.rowwise().maxCoeff().cast<double>();
    f.centre = 0.5 * (lo + hi);
    f.scale = std::max((hi - lo).norm(), 1e-30);
    return f;
}

}  // namespace

std::vector<std::vector<std::pair<int, double>>> weightColumns(const Eigen::SparseMatrix<double>& weights) {
    std::vector<std::vector<std::pair<int, double>>> columns(weights.cols());
    for (int i = 0; i < weights.outerSize(); ++i)
        for (Eigen::SparseMatrix<double>::InnerIterator it(weights, i); it; ++it)
            if (it.value() != 0) columns[i].emplace_back(int(it.row()), it.value());
    return columns;
}

std::vector<std::vector<std::pair<int, double>>> weightColumns(const Eigen::MatrixXd& weights) {
    std::vector<std::vector<std::pair<int, double>>> columns(weights.cols());
    for (int i = 0; i < weights.cols(); ++i)
        for (int j = 0; j < weights.rows(); ++j)
            if (weights(j, i) != 0) columns[i].emplace_back(j, weights(j, i));
    return columns;
}

Eigen::SparseMatrix<double> weightMatrix(const std::vector<std::vector<std::pair<int, double>>>& columns, int bones) {
    std::vector<Eigen::Triplet<double>> triplets;
    for (size_t i = 0; i < columns.size(); ++i)
        for (auto [j, w] : columns[i]) triplets.emplace_back(j, int(i), w);
    Eigen::SparseMatrix<double> W(bones, int(columns.size()));
    W.setFromTriplets(triplets.begin(), triplets.end());
    return W;
}

SurfaceNormals surfaceNormals(const AnimatedMesh& mesh) {
    const int V = int(mesh.rest.cols());
    const int F = int(mesh.frames.rows() / 3);
    SurfaceNormals n;
    auto normalsOf = [&](auto&& position, Eigen::Ref<Eigen::MatrixXf> out) {
        Eigen::Matrix3Xd sum = Eigen::Matrix3Xd::Zero(3, V);
        for (int t = 0; t < mesh.triangles.cols(); ++t) {
            const int a = mesh.triangles(0, t), b = mesh.triangles(1, t), c = mesh.triangles(2, t);
            const Eigen::Vector3d pa = position(a), ab = position(b) - pa, ac = position(c) - pa;
            const Eigen::Vector3d face = ab.cross(ac);
            sum.col(a) += face, sum.col(b) += face, sum.col(c) += face;
        }
        for (int i = 0; i < V; ++i) {
            const double length = sum.col(i).norm();
            const Eigen::Vector3d unit = length > 0 ? Eigen::Vector3d(sum.col(i) / length) : Eigen::Vector3d::Zero();
            out.col(i) = unit.cast<float>();
        }
    };
    n.rest.resize(3, V);
    normalsOf([&](int i) { return Eigen::Vector3d(mesh.rest.col(i).cast<double>()); }, n.rest);
    n.frames.resize(3 * F, V);
    parallelChunks(F, 1, [&](int, int k, int) {
        normalsOf([&](int i) { return Eigen::Vector3d(mesh.frames.block<3, 1>(3 * k, i).cast<double>()); },
                  n.frames.middleRows(3 * k, 3));
    });
    return n;
}

void solveTransformsFromColumns(const AnimatedMesh& mesh,
                                const std::vector<std::vector<std::pair<int, double>>>& columns, int bones,
                                Eigen::MatrixXd& transforms, const SurfaceNormals* normals) {
    const int V = int(mesh.rest.cols());
    const int F = int(mesh.frames.rows() / 3);
    const int nb = 4 * bones;
    const RestFrame rf = restFrame(mesh.rest);
    if (normals && (normals->rest.cols() != V || normals->frames.rows() != 3 * F)) normals = nullptr;
    // A normal n is a direction: in the rest frame's coordinates u = ((v - c) / s, 1) it is (n / s, 0).
    const double normal_root = normals ? std::sqrt(normals->weight) : 0.0;
    auto direction = [&](int i) {
        Eigen::Vector4d d;
        d << normal_root * normals->rest.col(i).cast<double>() / rf.scale, 0.0;
        return d;
    };
    const int chunks = (V + kChunk - 1) / kChunk;
    std::vector<Eigen::MatrixXd> M_parts(chunks), R_parts(chunks);
    std::vector<std::vector<int>> chunk_bones(chunks);  // sparse path: the bones of chunk c, in local order
    const bool sparse = sparseColumns(columns, bones);
    parallelChunks(V, kChunk, [&](int c, int begin, int end) {
        if (sparse) {
            // M = sum_i (w_i w_i^T) (x) (u_i u_i^T) vertex by vertex, and R^T = A Z^T as one GEMM, both over
            // only the bones the chunk uses (a 4B x 4B part per chunk would be mostly zeros to clear, a large
            // cost at many bones; R^T by rank-one updates is far slower than the GEMM).
            std::vector<int>& used = chunk_bones[c];
            std::vector<int> local(bones, -1);
            for (int i = begin; i < end; ++i)
                for (auto [j, w] : columns[i])
                    if (local[j] < 0) local[j] = int(used.size()), used.push_back(j);
            const int n = 4 * int(used.size());
            Eigen::MatrixXd& M = M_parts[c];
            M.setZero(n, n);
            Eigen::MatrixXd Zt = Eigen::MatrixXd::Zero(end - begin, n);  // row i - begin: w_i (x) u_i
            for (int i = begin; i < end; ++i) {
                const Eigen::Vector4d u = rf.point(mesh.rest, i);
                const Eigen::Matrix4d uu = u * u.transpose();
                for (auto [j, w] : columns[i]) {
                    for (auto [l, v] : columns[i]) M.block<4, 4>(4 * local[j], 4 * local[l]) += (w * v) * uu;
                    Zt.block<1, 4>(i - begin, 4 * local[j]) = (w * u).transpose();
                }
            }
            R_parts[c].noalias() = mesh.frames.middleCols(begin, end - begin).cast<double>() * Zt;
            if (normals) {
                Zt.setZero();
                for (int i = begin; i < end; ++i) {
                    const Eigen::Vector4d d = direction(i);
                    const Eigen::Matrix4d dd = d * d.transpose();
                    for (auto [j, w] : columns[i]) {
                        for (auto [l, v] : columns[i]) M.block<4, 4>(4 * local[j], 4 * local[l]) += (w * v) * dd;
                        Zt.block<1, 4>(i - begin, 4 * local[j]) = (w * d).transpose();
                    }
                }
                R_parts[c].noalias() += normal_root * normals->frames.middleCols(begin, end - begin).cast<double>() * Zt;
            }
            return;
        }
        // Z = w_i (x) u_i for the chunk's vertices, dense; M = Z Z^T and R = Z A^T are then two GEMMs.
        Eigen::MatrixXd Z = Eigen::MatrixXd::Zero(nb, end - begin);
        for (int i = begin; i < end; ++i) {
            const Eigen::Vector4d u = rf.point(mesh.rest, i);
            for (auto [j, w] : columns[i]) Z.block<4, 1>(4 * j, i - begin) = w * u;
        }
        M_parts[c].noalias() = Z * Z.transpose();
        R_parts[c].noalias() = Z * mesh.frames.middleCols(begin, end - begin).cast<double>().transpose();
        if (normals) {
            Z.setZero();
            for (int i = begin; i < end; ++i) {
                const Eigen::Vector4d d = direction(i);
                for (auto [j, w] : columns[i]) Z.block<4, 1>(4 * j, i - begin) = w * d;
            }
            M_parts[c].noalias() += Z * Z.transpose();
            R_parts[c].noalias() +=
                normal_root * (Z * normals->frames.middleCols(begin, end - begin).cast<double>().transpose());
        }
    });
    Eigen::MatrixXd M = Eigen::MatrixXd::Zero(nb, nb), R = Eigen::MatrixXd::Zero(nb, 3 * F);
    for (int c = 0; c < chunks; ++c) {
        if (!sparse) {
            M += M_parts[c];
            R += R_parts[c];
            continue;
        }
        const std::vector<int>& used = chunk_bones[c];
        for (size_t p = 0; p < used.size(); ++p) {
            for (size_t q = 0; q < used.size(); ++q)
                M.block<4, 4>(4 * used[p], 4 * used[q]) += M_parts[c].block<4, 4>(4 * p, 4 * q);
            R.middleRows<4>(4 * used[p]) += R_parts[c].middleCols<4>(4 * p).transpose();
        }
    }
    // Previous transforms in the normalised frame: T'' = T [s I, c; 0, 1].
    Eigen::Matrix4d to_normalised = Eigen::Matrix4d::Identity();
    to_normalised.topLeftCorner<3, 3>() *= rf.scale;
    to_normalised.block<3, 1>(0, 3) = rf.centre;
    Eigen::MatrixXd X_prev(nb, 3 * F);
    const bool have_prev = transforms.rows() == 3 * F && transforms.cols() == nb;
    for (int j = 0; j < bones; ++j)
        for (int k = 0; k < F; ++k) {
            Eigen::Matrix<double, 3, 4> T = have_prev ? Eigen::Matrix<double, 3, 4>(transforms.block<3, 4>(3 * k, 4 * j))
                                                      : Eigen::Matrix<double, 3, 4>::Identity();
            Eigen::Matrix<double, 3, 4> Tn = T * to_normalised;
            X_prev.block<4, 3>(4 * j, 3 * k) = Tn.transpose();
        }
    // A tiny ridge towards the previous transforms: bones without weight keep them, others are unaffected.
    const double ridge = 1e-12 * std::max(M.trace() / nb, 1e-300) + 1e-300;
    M.diagonal().array() += ridge;
    R += ridge * X_prev;
    const Eigen::MatrixXd X = M.ldlt().solve(R);
    // Back to world units: T = T'' [I/s, -c/s; 0, 1].
    Eigen::Matrix4d from_normalised = Eigen::Matrix4d::Identity();
    from_normalised.topLeftCorner<3, 3>() /= rf.scale;
    from_normalised.block<3, 1>(0, 3) = -rf.centre / rf.scale;
    transforms.resize(3 * F, nb);
    for (int j = 0; j < bones; ++j)
        for (int k = 0; k < F; ++k)
            transforms.block<3, 4>(3 * k, 4 * j) = X.block<4, 3>(4 * j, 3 * k).transpose() * from_normalised;
}

void solveTransforms(const AnimatedMesh& mesh, const Eigen::SparseMatrix<double>& weights, Eigen::MatrixXd& transforms,
                     bool rigid) {
    if (rigid)
        solveRigidTransformsFromColumns(mesh, weightColumns(weights), int(weights.rows()), transforms);
    else
        solveTransformsFromColumns(mesh, weightColumns(weights), int(weights.rows()), transforms);
}

double squaredError(const AnimatedMesh& mesh, const std::vector<std::vector<std::pair<int, double>>>& columns,
                    const Eigen::MatrixXd& transforms) {
    const int V = int(mesh.rest.cols());
    const int nb = int(transforms.cols());
    const int chunks = (V + kChunk - 1) / kChunk;
    std::vector<double> parts(chunks, 0.0);
    const bool sparse = sparseColumns(columns, nb / 4);
    parallelChunks(V, kChunk, [&](int c, int begin, int end) {
        if (sparse) {
            Eigen::VectorXd p(transforms.rows());
            for (int i = begin; i < end; ++i) {
                const Eigen::Vector4d u = homogeneous(mesh.rest, i);
                p = -mesh.frames.col(i).cast<double>();
                for (auto [j, w] : columns[i]) p.noalias() += transforms.middleCols<4>(4 * j) * (w * u);
                parts[c] += p.squaredNorm();
            }
            return;
        }
        // Reconstruction T Z of the chunk as one GEMM (Z = w_i (x) vt_i), then the residual.
        Eigen::MatrixXd Z = Eigen::MatrixXd::Zero(nb, end - begin);
        for (int i = begin; i < end; ++i) {
            const Eigen::Vector4d u = homogeneous(mesh.rest, i);
            for (auto [j, w] : columns[i]) Z.block<4, 1>(4 * j, i - begin) = w * u;
        }
        Eigen::MatrixXd P = mesh.frames.middleCols(begin, end - begin).cast<double>();
        P.noalias() -= transforms * Z;
        parts[c] = P.squaredNorm();
    });
    return std::accumulate(parts.begin(), parts.end(), 0.0);
}

VertexQuadratics vertexQuadratics(const AnimatedMesh& mesh, const Eigen::MatrixXd& transforms) {
    const int B = int(transforms.cols() / 4);
    VertexQuadratics q;
    q.F.resize(transforms.rows(), 4 * B);
    for (int a = 0; a < 4; ++a)
        for (int j = 0; j < B; ++j) q.F.col(a * B + j) = transforms.col(4 * j + a);
    q.C.resize(16, B * B);
    Eigen::MatrixXd Cab;
    for (int a = 0; a < 4; ++a)
        for (int b = a; b < 4; ++b) {
            Cab.noalias() = q.F.middleCols(a * B, B).transpose() * q.F.middleCols(b * B, B);
            for (int k = 0; k < B; ++k)
                for (int j = 0; j < B; ++j) {
                    q.C(4 * a + b, j + B * k) = Cab(j, k);
                    if (b != a) q.C(4 * b + a, k + B * j) = Cab(j, k);  // C[b][a] = C[a][b]^T
                }
        }
    q.a_norm2 = mesh.frames.cast<double>().colwise().squaredNorm().transpose();
    return q;
}

void VertexQuadratics::rhsBlock(const AnimatedMesh& mesh, int begin, int end, Eigen::MatrixXd& Y) const {
    Y.noalias() = F.transpose() * mesh.frames.middleCols(begin, end - begin).cast<double>();
}

void VertexQuadratics::rhs(const Eigen::Vector4d& vt, const Eigen::MatrixXd& Y, int col, Eigen::VectorXd& r) const {
    const int B = bones();
    r = vt(0) * Y.block(0, col, B, 1) + vt(1) * Y.block(B, col, B, 1) + vt(2) * Y.block(2 * B, col, B, 1) +
        vt(3) * Y.block(3 * B, col, B, 1);
}

namespace {

// X's columns as double blocks (the PCA and extreme-point starts work in double).
void forEachBlock(const VertexColumns& X, const std::function<void(int first, const Eigen::MatrixXd& block)>& body) {
    Eigen::MatrixXd block;
    X.forEachBlock([&](int first, int n, const Eigen::MatrixXf& floats) {
        block = floats.leftCols(n).cast<double>();
        body(first, block);
    });
}

Eigen::VectorXd columnMean(const VertexColumns& X) {
    Eigen::VectorXd mean = Eigen::VectorXd::Zero(X.rows);
    forEachBlock(X, [&](int, const Eigen::MatrixXd& block) { mean += block.rowwise().sum(); });
    return mean / double(X.count());
}

// PCA start of the flat: mean plus the first B-1 principal directions of the kept vertex transforms,
// by a randomised range finder (fixed seed, deterministic) since only B-1 of up to 12F directions are needed.
Eigen::MatrixXd pcaFlat(const VertexColumns& X, int B) {
    const int n = X.count(), D = X.rows;
    const Eigen::VectorXd mean = columnMean(X);
    Eigen::MatrixXd points(D, B);
    points.col(0) = mean;
    if (B == 1) return points;
    // Products with the centred data Xc = X - mean 1^T, block by block.
    auto times = [&](const Eigen::MatrixXd& right) {  // Xc * right (D x cols)
        Eigen::MatrixXd out = Eigen::MatrixXd::Zero(D, right.cols());
        forEachBlock(X, [&](int first, const Eigen::MatrixXd& block) {
            out.noalias() += (block.colwise() - mean) * right.middleRows(first, block.cols());
        });
        return out;
    };
    auto transposeTimes = [&](const Eigen::MatrixXd& left) {  // left^T * Xc (cols x n)
        Eigen::MatrixXd out(left.cols(), n);
        forEachBlock(X, [&](int first, const Eigen::MatrixXd& block) {
            out.middleCols(first, block.cols()).noalias() = left.transpose() * (block.colwise() - mean);
        });
        return out;
    };
    const int l = std::min({B - 1 + 10, D, n});
    std::mt19937 rng(12345);
    std::normal_distribution<double> normal;
    Eigen::MatrixXd Omega(n, l);
    for (int c = 0; c < l; ++c)
        for (int r = 0; r < n; ++r) Omega(r, c) = normal(rng);
    Eigen::MatrixXd Y = times(Omega);
    for (int power = 0; power < 3; ++power) {
        Y = Eigen::HouseholderQR<Eigen::MatrixXd>(Y).householderQ() * Eigen::MatrixXd::Identity(D, l);
        Y = times(transposeTimes(Y).transpose());
    }
    const Eigen::MatrixXd Q = Eigen::HouseholderQR<Eigen::MatrixXd>(Y).householderQ() * Eigen::MatrixXd::Identity(D, l);
    Eigen::JacobiSVD<Eigen::MatrixXd> svd(transposeTimes(Q), Eigen::ComputeThinU);
    const Eigen::MatrixXd U = Q * svd.matrixU();
    const Eigen::VectorXd sigma = svd.singularValues() / std::sqrt(double(n));
    const double floor_sigma = 1e-3 * std::max(sigma(0), 1e-300);
    for (int j = 1; j < B; ++j) {
        // Beyond the data's rank (B - 1 > 12F or > kept vertices) the flat is the whole space: any
        // direction completes it, and the weight solve's ridge picks the minimum-norm coordinates.
        const bool in_range = j - 1 < U.cols();
        const Eigen::VectorXd dir = in_range ? Eigen::VectorXd(U.col(j - 1)) : Eigen::VectorXd::Unit(D, (j - 1) % D);
        points.col(j) = mean + std::max(in_range ? sigma(j - 1) : 0.0, floor_sigma) * dir;
    }
    return points;
}

// Extreme-point start of the flat: B vertex transforms picked by successive projection (each the farthest
// from the affine hull of those already picked; Araujo et al. 2001, as in VCA/N-FINDR endmember search).
// Where every bone has vertices it drives alone (their one-ring fits are exact) these are the bones.
// Each pass recomputes the candidates and projects out the picked directions one by one (modified
// Gram-Schmidt), instead of deflating a 12F x n copy of them (12F values per candidate: more than the
// frames once over a quarter of the vertices are candidates).
Eigen::MatrixXd extremeFlat(const VertexColumns& X, int B) {
    const int D = X.rows;
    Eigen::MatrixXd points(D, B);
    const Eigen::VectorXd mean = columnMean(X);
    // The candidate farthest from `from` after projecting out `directions` (its index, and the residual).
    auto farthest = [&](const Eigen::VectorXd& from, const std::vector<Eigen::VectorXd>& directions,
                        Eigen::VectorXd& residual) {
        int pick = 0;
        double far = -1;
        forEachBlock(X, [&](int first, const Eigen::MatrixXd& block) {
            for (int c = 0; c < block.cols(); ++c) {
                Eigen::VectorXd r = block.col(c) - from;
                for (const Eigen::VectorXd& q : directions) r -= q.dot(r) * q;
                const double d = r.squaredNorm();
                if (d > far) far = d, pick = first + c, residual = r;
            }
        });
        return pick;
    };
    std::vector<Eigen::VectorXd> directions;
    Eigen::VectorXd residual;
    const Eigen::VectorXd first = X.column(farthest(mean, directions, residual));
    points.col(0) = first;
    for (int j = 1; j < B; ++j) {
        points.col(j) = X.column(farthest(first, directions, residual));
        const double far = residual.squaredNorm();
        if (!(far > 0)) continue;  // all points on the hull already: any pick spans it
        directions.push_back(residual / std::sqrt(far));
    }
    return points;
}

}  // namespace

Eigen::MatrixXd Anderson::next(const Eigen::MatrixXd& x, const Eigen::MatrixXd& g) {
    const Eigen::VectorXd gv = Eigen::Map<const Eigen::VectorXd>(g.data(), g.size());
    const Eigen::VectorXd fv = gv - Eigen::Map<const Eigen::VectorXd>(x.data(), x.size());
    if (has_last_ && last_g_.size() == gv.size()) {
        dg_.push_back(gv - last_g_);
        df_.push_back(fv - last_f_);
        if (int(dg_.size()) > history_) {
            dg_.erase(dg_.begin());
            df_.erase(df_.begin());
        }
    }
    last_g_ = gv;
    last_f_ = fv;
    has_last_ = true;
    if (dg_.empty()) return g;
    const int m = int(df_.size());
    Eigen::MatrixXd DF(fv.size(), m), DG(gv.size(), m);
    for (int c = 0; c < m; ++c) DF.col(c) = df_[c], DG.col(c) = dg_[c];
    Eigen::MatrixXd N = DF.transpose() * DF;
    N.diagonal().array() += 1e-10 * std::max(N.trace() / m, 1e-300);
    const Eigen::VectorXd gamma = N.ldlt().solve(DF.transpose() * fv);
    if (!gamma.allFinite()) {
        reset();
        return g;
    }
    const Eigen::VectorXd out = gv - DG * gamma;
    return Eigen::Map<const Eigen::MatrixXd>(out.data(), g.rows(), g.cols());
}

Eigen::MatrixXd pointsToTransforms(const Eigen::MatrixXd& points) {
    const int F = int(points.rows() / 12), B = int(points.cols());
    Eigen::MatrixXd T(3 * F, 4 * B);
    for (int j = 0; j < B; ++j)
        for (int k = 0; k < F; ++k)
            T.block<3, 4>(3 * k, 4 * j) = Eigen::Map<const Eigen::Matrix<double, 3, 4>>(points.col(j).data() + 12 * k);
    return T;
}

namespace {

// Equality-constrained weight solve of the local step: min || sum_j w_j T_j vt_i - a_i ||^2, sum w = 1,
// any sign. In the shifted form Q' = (P - a 1^T)^T (P - a 1^T) the solution is Q'^-1 1 / (1^T Q'^-1 1).
void solveFlatWeights(const AnimatedMesh& mesh, const Eigen::MatrixXd& transforms, Eigen::MatrixXd& flat_weights) {
    const int V = int(mesh.rest.cols());
    const int B = int(transforms.cols() / 4);
    const VertexQuadratics q = vertexQuadratics(mesh, transforms);
    std::vector<int> all(B);
    std::iota(all.begin(), all.end(), 0);
    flat_weights.resize(B, V);
    parallelChunks(V, kChunk, [&](int, int begin, int end) {
        const Eigen::VectorXd ones = Eigen::VectorXd::Ones(B);
        Eigen::MatrixXd Y;
        Eigen::VectorXd r;
        q.rhsBlock(mesh, begin, end, Y);
        for (int i = begin; i < end; ++i) {
            const Eigen::Vector4d vt = homogeneous(mesh.rest, i);
            q.rhs(vt, Y, i - begin, r);
            Eigen::MatrixXd Qs;
            q.assemble(vt, all, Qs);
            Qs -= r * ones.transpose() + ones * r.transpose();
            Qs.array() += q.a_norm2(i);
            Qs.diagonal().array() += 1e-12 * std::max(Qs.trace() / B, 1e-300) + 1e-300;
            const Eigen::VectorXd v = Qs.ldlt().solve(ones);
            const double s = v.sum();
            flat_weights.col(i) = std::isfinite(s) && std::abs(s) > 1e-300 ? Eigen::VectorXd(v / s) : Eigen::VectorXd(ones / B);
        }
    });
}

}  // namespace

namespace {

// The alternation from one start: local (weights) and global (transforms) steps, Anderson-accelerated
// on the transforms; returns the best squared error and leaves the best transforms in `transforms`.
double alternateFlat(const AnimatedMesh& mesh, int B, int iterations, double tolerance,
                     const std::function<bool(int, double)>& progress, Eigen::MatrixXd& transforms) {
    Anderson anderson;
    Eigen::MatrixXd best_transforms = transforms, flat_weights;
    double best = std::numeric_limits<double>::infinity(), previous_best = best;
    for (int it = 0; it < iterations; ++it) {
        solveFlatWeights(mesh, transforms, flat_weights);
        const auto columns = weightColumns(flat_weights);
        Eigen::MatrixXd image = transforms;
        solveTransformsFromColumns(mesh, columns, B, image);
        const double error = squaredError(mesh, columns, image);
        if (!(error < best)) {
            // The accelerated point was worse: restart plain alternation from the best iterate.
            anderson.reset();
            transforms = best_transforms;
            continue;
        }
        previous_best = best;
        best = error;
        best_transforms = image;
        if (progress && !progress(it, error)) break;
        if (!(best < previous_best * (1 - tolerance)) || best <= 1e-30) break;
        transforms = anderson.next(transforms, image);
    }
    transforms = best_transforms;
    return best;
}

}  // namespace

namespace {

void solveHandleFlat(const AnimatedMesh& mesh, const std::function<void(int, Eigen::MatrixXf::ColXpr)>& fill,
                     const Eigen::VectorXd& fit_error, const SolveSettings& settings, Eigen::MatrixXd& transforms,
                     Eigen::MatrixXd& flat_weights) {
    const auto start = std::chrono::steady_clock::now();
    const int V = int(mesh.rest.cols());
    const int B = std::max(1, std::min(settings.bones, V));
    // Vertices by one-ring fit error (ties broken by index: deterministic).
    std::vector<int> order(V);
    std::iota(order.begin(), order.end(), 0);
    std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return fit_error(a) < fit_error(b); });
    auto best_vertices = [&](int count) {
        count = std::min(V, std::max(B + 1, count));
        return VertexColumns{fill, int(12 * (mesh.frames.rows() / 3)), {order.begin(), order.begin() + count}};
    };
    // Vertices whose one-ring is fitted exactly (to 1e-5 of the unit diagonal) lie on the flat when the
    // animation is exact LBS; the authors' code uses such a threshold.
    int exact = 0;
    while (exact < V && fit_error(order[exact]) <= 1e-5) ++exact;
    const VertexColumns kept = best_vertices(int(std::ceil(settings.keep_fraction * V)));

    // The flat problem has local minima. Where many one-rings fit exactly (exact LBS data, where the
    // answer is known to be reachable) try a few starts, a short run each, then the best to convergence;
    // on captured animation no one-ring is exact and the PCA start of the paper is used alone.
    std::vector<Eigen::MatrixXd> starts;
    starts.push_back(pointsToTransforms(pcaFlat(kept, B)));
    if (exact >= std::max(2 * B, V / 50)) {
        starts.push_back(pointsToTransforms(pcaFlat(best_vertices(V), B)));
        const VertexColumns X = best_vertices(exact);
        starts.push_back(pointsToTransforms(pcaFlat(X, B)));
        starts.push_back(pointsToTransforms(extremeFlat(X, B)));
    }
    const int kTrialIterations = starts.size() > 1 ? 8 : 0;
    double best = std::numeric_limits<double>::infinity();
    transforms = starts.front();
    for (Eigen::MatrixXd& candidate : starts) {
        if (starts.size() == 1) break;
        const double error = alternateFlat(mesh, B, kTrialIterations, settings.tolerance, nullptr, candidate);
        if (error < best) best = error, transforms = candidate;
    }
    const double count = std::max<double>(1, double(mesh.frames.size()) / 3);
    alternateFlat(mesh, B, std::max(0, settings.flat_iterations - kTrialIterations), settings.tolerance,
                  [&](int it, double error) {
                      if (!settings.progress) return true;
                      SolveProgress p;
                      p.stage = "flat";
                      p.iteration = kTrialIterations + it + 1;
                      p.rms = std::sqrt(error / count);
                      p.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
                      return settings.progress(p);
                  },
                  transforms);
    // The weights that go with the final transforms.
    solveFlatWeights(mesh, transforms, flat_weights);
}

}  // namespace

void solveHandleFlat(const AnimatedMesh& mesh, const Eigen::MatrixXf& vertex_transforms, const Eigen::VectorXd& fit_error,
                     const SolveSettings& settings, Eigen::MatrixXd& transforms, Eigen::MatrixXd& flat_weights) {
    solveHandleFlat(mesh, [&](int i, Eigen::MatrixXf::ColXpr column) { column = vertex_transforms.col(i); }, fit_error,
                    settings, transforms, flat_weights);
}

void solveHandleFlat(const AnimatedMesh& mesh, const VertexTransformFits& fits, const Eigen::VectorXd& fit_error,
                     const SolveSettings& settings, Eigen::MatrixXd& transforms, Eigen::MatrixXd& flat_weights) {
    solveHandleFlat(mesh, [&](int i, Eigen::MatrixXf::ColXpr column) { fits.fit(i, column, false); }, fit_error, settings,
                    transforms, flat_weights);
}

}  // namespace hyperskin
