// hyperskin: residual morph targets, what the bones miss as a few animated morph targets of the rest pose.
// API and license in hyperskin.h.
//
// Engines apply a skinned primitive's morph targets before its skin (glTF 2.0, "Skins"; three.js morphtarget_vertex
// before skinning_vertex), so vertex i at frame k shows sum_j w_ij T_jk [rest_i + sum_r u_kr t_ri; 1] =
// skin_ki + M_ki sum_r u_kr t_ri, with M_ki = sum_j w_ij A_jk its blended 3x3 part. The targets t and weights u
// minimise the world-space error sum_ki |frame_ki - skin_ki - M_ki B_i u_k|^2 by alternating least squares: per
// vertex its 3 x R block B_i with u fixed, per frame its R weights with B fixed, each exact. The start is the
// world residual's principal frame directions: the rest-space residual M_ki^-1 r_ki would be the natural data, but
// where a bone collapses (M near singular) it is huge for what it moves, and its principal directions then spend
// the targets there, leaving a far larger error than this start does.
#include "solve/solve_internal.h"

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <mutex>
#include <utility>
#include <vector>

namespace hyperskin {

namespace {

constexpr int kMaxIterations = 12;
constexpr double kTolerance = 1e-3;  // stop when an iteration lowers the squared error by less than this share
// Ridge of the per-vertex target solve, relative to the mean diagonal of its normal matrix. Where the skin nearly
// collapses a vertex at some keys (M_ki small), the exact fit puts a huge rest-space displacement there, which the
// keys show right and the joints' interpolation between them, with M no longer small, turns into a large error. A
// far smaller ridge lets such displacements stray between the keys even with keys added; a larger one costs error
// at the keys. This one keeps the error midway near the bones' own and costs little at the keys; where nothing
// collapses, the ridge's size hardly matters.
constexpr double kRidge = 1e-7;

// Vertex i at frame k as the skin shows it without targets: its blended 3x3 part M and the residual r.
struct SkinnedVertex {
    Eigen::Matrix3d M;
    Eigen::Vector3d r;
};

// Vertex i's blend sum_j w_ij T_j of the bones' transforms `pose` (3 x 4B: one frame's, or the still pose's).
Eigen::Matrix<double, 3, 4> blendedTransform(const Skinning& skinning, const Eigen::Ref<const Eigen::MatrixXd>& pose, int i) {
    Eigen::Matrix<double, 3, 4> T = Eigen::Matrix<double, 3, 4>::Zero();
    for (Eigen::SparseMatrix<double>::InnerIterator it(skinning.weights, i); it; ++it)
        T += it.value() * pose.block<3, 4>(0, 4 * int(it.row()));
    return T;
}

// The rest-space displacement of vertex i by its targets at weights u (one per target).
Eigen::Vector3d targetDisplacement(const Skinning& skinning, int i,
                                   const Eigen::Ref<const Eigen::VectorXd, 0, Eigen::InnerStride<>>& u) {
    return Eigen::Map<const Eigen::MatrixXf>(skinning.targets.col(i).data(), 3, u.size()).cast<double>() * u;
}

SkinnedVertex skinnedVertex(const AnimatedMesh& mesh, const Skinning& skinning, int k, int i) {
    const Eigen::Matrix<double, 3, 4> T = blendedTransform(skinning, skinning.transforms.middleRows(3 * k, 3), i);
    const Eigen::Vector3d p = mesh.frames.block<3, 1>(3 * k, i).cast<double>();
    return {T.leftCols<3>(), p - T * homogeneous(mesh.rest, i)};
}

// The top `count` right singular vectors (F x count, orthonormal columns) of the 3V x F world residual, by a
// randomized range finder with a fixed seed and two power iterations (Halko, Martinsson, Tropp 2011): the same
// start on every machine, at the cost of a few products with the residual, where an exact SVD of a long clip
// (F in the thousands) would cost F^2 V.
Eigen::MatrixXd principalFrames(const Eigen::MatrixXd& X, int count) {
    const Eigen::Index F = X.cols();
    const Eigen::Index width = std::min<Eigen::Index>(F, count + 8);
    const Eigen::MatrixXd omega = portableRandomMatrix(F, width, 0x9E3779B97F4A7C15ull);
    Eigen::MatrixXd Q = orthonormalColumns(X * omega);  // 3V x width
    for (int power = 0; power < 2; ++power) {
        const Eigen::MatrixXd Z = orthonormalColumns(X.transpose() * Q);  // F x width
        Q = orthonormalColumns(X * Z);
    }
    // Right singular vectors of the small width x F matrix from the eigenvectors of its Gram matrix (ascending):
    // v = small^T e / sigma. Squaring the condition number does not matter for a start; an SVD class would cost
    // the sanitizer build more compile time than this whole file.
    const Eigen::MatrixXd small = Q.transpose() * X;  // width x F
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eigen(small * small.transpose());
    Eigen::MatrixXd frames = Eigen::MatrixXd::Zero(F, count);
    for (int j = 0; j < count; ++j) {
        const Eigen::Index at = width - 1 - j;
        const double sigma = std::sqrt(std::max(eigen.eigenvalues()(at), 0.0));
        if (sigma > 0) frames.col(j) = small.transpose() * eigen.eigenvectors().col(at) / sigma;
    }
    return frames;
}

// Per vertex i, with the weights U (F x R) fixed: the normal equations A b = y of sum_k fit_k |r_k - M_k [u_k1 I ..
// u_kR I] b|^2 over its 3R target coordinates (b(3 c + a): coordinate a of target c), ridge included. A is
// sum_k fit_k (u_k u_k^T) kron (M_k^T M_k): its 3 x 3 pattern (a, b) is U^T diag(fit G_ab) U.
struct VertexNormalEquations {
    Eigen::MatrixXd G, q, A;
    Eigen::VectorXd y;
    VertexNormalEquations(int F, int R) : G(F, 6), q(3, F), A(3 * R, 3 * R), y(3 * R) {}
    void build(const AnimatedMesh& mesh, const Skinning& skinning, const Eigen::MatrixXd& U, const Eigen::VectorXd& fit,
               int i) {
        const int F = int(U.rows()), R = int(U.cols());
        for (int k = 0; k < F; ++k) {
            const SkinnedVertex s = skinnedVertex(mesh, skinning, k, i);
            const Eigen::Matrix3d MtM = s.M.transpose() * s.M;
            G.row(k) << MtM(0, 0), MtM(0, 1), MtM(0, 2), MtM(1, 1), MtM(1, 2), MtM(2, 2);
            G.row(k) *= fit(k);
            q.col(k) = fit(k) * (s.M.transpose() * s.r);
        }
        const int pattern[3][3] = {{0, 1, 2}, {1, 3, 4}, {2, 4, 5}};
        for (int a = 0; a < 3; ++a)
            for (int b = a; b < 3; ++b) {
                const Eigen::MatrixXd W = U.transpose() * (G.col(pattern[a][b]).asDiagonal() * U);
                for (int c = 0; c < R; ++c)
                    for (int d = 0; d < R; ++d) A(3 * c + a, 3 * d + b) = A(3 * d + b, 3 * c + a) = W(c, d);
            }
        const Eigen::MatrixXd QU = q * U;  // 3 x R
        for (int c = 0; c < R; ++c) y.segment<3>(3 * c) = QU.col(c);
        A.diagonal().array() += kRidge * std::max(A.trace() / (3 * R), 1e-300);
    }
};

// Vertex i's targets b (3R world coordinates, as VertexNormalEquations orders them) on the file's grid: stored
// as to_world^-1 t on multiples of the step, rounded one stored coordinate at a time, each rounding's error spread
// over the coordinates not yet rounded through the vertex's normal matrix A (optimal brain surgeon as in GPTQ,
// Frantar et al. 2023: with A_s^-1 = C^T C, C upper triangular, rounding coordinate j moves the later ones by
// -(b_j - q_j) / C_jj C_j,j+1..). Targets whose weights move together (the offset target at weight 1 in every
// frame and mid-range weights) then cancel their roundings instead of adding them up, and the error at the keys
// comes much nearer that of float targets than rounding each coordinate to nearest does.
Eigen::VectorXd onGrid(const Eigen::VectorXd& b, const Eigen::MatrixXd& A, const TargetGrid& grid) {
    const int n = int(b.size());
    const Eigen::Matrix3d to_stored = grid.to_world.inverse();
    Eigen::VectorXd s(n);
    for (int c = 0; 3 * c < n; ++c) s.segment<3>(3 * c) = to_stored * b.segment<3>(3 * c);
    Eigen::MatrixXd A_stored(n, n);  // A in stored coordinates: L^T A L with L = I kron to_world
    for (int c = 0; 3 * c < n; ++c)
        for (int d = 0; 3 * d < n; ++d)
            A_stored.block<3, 3>(3 * c, 3 * d) = grid.to_world.transpose() * A.block<3, 3>(3 * c, 3 * d) * grid.to_world;
    const Eigen::LLT<Eigen::MatrixXd> inverse(A_stored.ldlt().solve(Eigen::MatrixXd::Identity(n, n)));
    const bool feedback = inverse.info() == Eigen::Success;
    const Eigen::MatrixXd C = feedback ? Eigen::MatrixXd(inverse.matrixU()) : Eigen::MatrixXd();
    for (int j = 0; j < n; ++j) {
        const double q = std::round(s(j) / grid.step) * grid.step;
        if (feedback && j + 1 < n) s.tail(n - j - 1) -= (s(j) - q) / C(j, j) * C.row(j).tail(n - j - 1).transpose();
        s(j) = q;
    }
    Eigen::VectorXd out(n);
    for (int c = 0; 3 * c < n; ++c) out.segment<3>(3 * c) = grid.to_world * s.segment<3>(3 * c);
    return out;
}

// Whether the file stores targets on `grid` (else as floats).
bool storedOnGrid(const TargetGrid& grid) {
    return grid.step > 0 && std::isfinite(grid.step) && std::abs(grid.to_world.determinant()) > 0;
}

// A displacement as the file stores it: on the grid where it has one (rounded in the metric A, onGrid), in float.
Eigen::VectorXd asStored(const Eigen::VectorXd& c, const Eigen::MatrixXd& A, const TargetGrid& grid) {
    return (storedOnGrid(grid) ? onGrid(c, A, grid) : c).cast<float>().cast<double>();
}

// M^T M with a ridge of 1e-12 of its mean diagonal: the normal matrix of a correction through M.
Eigen::Matrix3d ridgedNormal(const Eigen::Matrix3d& M) {
    Eigen::Matrix3d normal = M.transpose() * M;
    normal.diagonal().array() += 1e-12 * std::max(normal.trace() / 3, 1e-300);
    return normal;
}

// Per frame, with the targets fixed (basis: 3R x V, column i the targets of vertex i): its R weights U.row(k),
// least squares over every vertex (summed in vertex order, so the same at any thread count). unit_range: the last
// weight stays 1 and the others in [0, 1] (coordinate descent from the current ones, clamped). Returns the squared
// error left per frame.
Eigen::VectorXd fitFrameWeights(const AnimatedMesh& mesh, const Skinning& skinning, const Eigen::MatrixXd& basis,
                                Eigen::MatrixXd& U, bool unit_range = false) {
    const int V = int(mesh.rest.cols()), F = int(U.rows()), R = int(U.cols());
    Eigen::VectorXd frame_error(F);
    parallelChunks(F, 1, [&](int, int begin, int end) {
        Eigen::MatrixXd A(R, R), J(3, R);
        Eigen::VectorXd y(R);
        for (int k = begin; k < end; ++k) {
            A.setZero();
            y.setZero();
            for (int i = 0; i < V; ++i) {
                const SkinnedVertex s = skinnedVertex(mesh, skinning, k, i);
                J.noalias() = s.M * Eigen::Map<const Eigen::MatrixXd>(basis.col(i).data(), 3, R);
                A.noalias() += J.transpose() * J;
                y.noalias() += J.transpose() * s.r;
            }
            A.diagonal().array() += 1e-12 * std::max(A.trace() / R, 1e-300);
            if (!unit_range) {
                U.row(k) = A.ldlt().solve(y).transpose();
            } else {
                // min 1/2 u^T A u - y^T u with u_last = 1, 0 <= u_r <= 1: the unconstrained solution where it lies in
                // the box (most frames), else Gauss-Seidel sweeps from it clamped, each coordinate exact.
                Eigen::VectorXd u(R);
                u.head(R - 1) = A.topLeftCorner(R - 1, R - 1).ldlt().solve(y.head(R - 1) - A.col(R - 1).head(R - 1));
                u(R - 1) = 1;
                const bool inside = (u.head(R - 1).array() >= 0).all() && (u.head(R - 1).array() <= 1).all();
                if (!inside) u = u.cwiseMax(0.0).cwiseMin(1.0);
                for (int sweep = 0; !inside && sweep < 1000; ++sweep) {
                    double change = 0;
                    for (int r = 0; r + 1 < R; ++r) {
                        const double value = std::clamp((y(r) - A.row(r).dot(u) + A(r, r) * u(r)) / A(r, r), 0.0, 1.0);
                        change = std::max(change, std::abs(value - u(r)));
                        u(r) = value;
                    }
                    if (!(change > 1e-12)) break;
                }
                U.row(k) = u.transpose();
            }
            double e2 = 0;
            for (int i = 0; i < V; ++i) {
                const SkinnedVertex s = skinnedVertex(mesh, skinning, k, i);
                e2 += (s.r - s.M * Eigen::Map<const Eigen::MatrixXd>(basis.col(i).data(), 3, R) * U.row(k).transpose())
                          .squaredNorm();
            }
            frame_error(k) = e2;
        }
    });
    return frame_error;
}

}  // namespace

void fitResidualTargets(const AnimatedMesh& mesh, int count, const TargetGrid& grid, Skinning& skinning,
                        const std::vector<bool>& target_frames, bool unit_weights) {
    skinning.targets.resize(0, 0);
    skinning.target_weights.resize(0, 0);
    skinning.target_defaults.resize(0);
    const int V = int(mesh.rest.cols()), F = int(mesh.frames.rows() / 3);
    const int B = int(skinning.weights.rows());
    // fit(k): 1 where frame k shapes the targets, 0 where it only gets weights.
    Eigen::VectorXd fit = Eigen::VectorXd::Ones(F);
    if (target_frames.size() == size_t(F))
        for (int k = 0; k < F; ++k) fit(k) = target_frames[size_t(k)] ? 1.0 : 0.0;
    const int R = std::min(count, int(fit.sum()));
    if (R <= 0 || V == 0 || skinning.weights.cols() != V || skinning.transforms.rows() != 3 * F ||
        skinning.transforms.cols() != 4 * B)
        return;

    // The start: weights u = the residual's principal frame directions.
    Eigen::MatrixXd U;
    {
        Eigen::MatrixXd X(3 * V, F);
        parallelChunks(V, 256, [&](int, int begin, int end) {
            for (int i = begin; i < end; ++i)
                for (int k = 0; k < F; ++k) X.block<3, 1>(3 * i, k) = fit(k) * skinnedVertex(mesh, skinning, k, i).r;
        });
        U = principalFrames(X, R);  // F x R
    }
    Eigen::MatrixXd basis(3 * R, V);  // column i: B_i stacked by target, basis.block<3, 1>(3 r, i) = t_ri
    double previous = std::numeric_limits<double>::infinity();
    for (int iteration = 0; iteration < kMaxIterations; ++iteration) {
        // Per vertex, with u fixed: its 3R target coordinates, exact (VertexNormalEquations).
        parallelChunks(V, 64, [&](int, int begin, int end) {
            VertexNormalEquations equations(F, R);
            for (int i = begin; i < end; ++i) {
                equations.build(mesh, skinning, U, fit, i);
                basis.col(i) = equations.A.ldlt().solve(equations.y);
            }
        });
        const double error = fit.dot(fitFrameWeights(mesh, skinning, basis, U));
        if (!(error < previous * (1 - kTolerance))) break;
        previous = error;
    }

    if (!basis.allFinite() || !U.allFinite()) return;  // nothing rather than garbage (an all-NaN bone, say)

    // The same product T U^T (T: 3V x R, the targets by vertex) from orthogonal targets, largest first: the
    // alternation's targets may cancel each other (two large displacements of opposite sign), which the stored
    // precision would turn into error and the compression into bytes. T = Q_t R_t, U = Q_u R_u, P = R_t R_u^T =
    // W S Z^T: targets Q_t W S = Q_t P Z, weights Q_u Z, with Z the eigenvectors of P^T P, largest first.
    Eigen::MatrixXd T(3 * Eigen::Index(V), R);
    for (int i = 0; i < V; ++i)
        for (int r = 0; r < R; ++r) T.block<3, 1>(3 * i, r) = basis.block<3, 1>(3 * r, i);
    Eigen::HouseholderQR<Eigen::MatrixXd> qr_t(T), qr_u(U);
    const Eigen::MatrixXd Rt = qr_t.matrixQR().topRows(R).triangularView<Eigen::Upper>();
    const Eigen::MatrixXd Ru = qr_u.matrixQR().topRows(R).triangularView<Eigen::Upper>();
    const Eigen::MatrixXd P = Rt * Ru.transpose();
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eigen(P.transpose() * P);
    const Eigen::MatrixXd Z = eigen.eigenvectors().rowwise().reverse();
    T = qr_t.householderQ() * (Eigen::MatrixXd::Identity(T.rows(), R) * (P * Z));
    U = qr_u.householderQ() * (Eigen::MatrixXd::Identity(F, R) * Z);

    // Each target scaled so that its weights reach +1 at most and -1 at least (the largest |u| is 1, positive):
    // engines and validators expect morph weights near [-1, 1], and the weights then keep float's digits.
    for (int r = 0; r < R; ++r) {
        Eigen::Index at = 0;
        const double largest = U.col(r).cwiseAbs().maxCoeff(&at);
        if (!(largest > 0)) continue;
        const double scale = U(at, r) > 0 ? largest : -largest;
        U.col(r) /= scale;
        T.col(r) *= scale;
    }
    if (!T.allFinite() || !U.allFinite()) return;

    // Weights in [0, 1]: Blender's glTF importer clamps negative shape-key weights to 0 (glTF-Blender-IO issue
    // #1364; 3.4 also caps them at 1 where the first key is below). Where some weight lies outside, target r becomes
    // span_r t_r with weights (u - lo_r) / span_r, and one more target, at weight 1 in every frame, carries
    // sum_r lo_r t_r: the same positions at every key and, the weights interpolating linearly, between them.
    const Eigen::RowVectorXd lo = U.colwise().minCoeff(), hi = U.colwise().maxCoeff();
    const bool offset = unit_weights && ((lo.array() < 0).any() || (hi.array() > 1).any());
    if (offset) {
        Eigen::MatrixXd T2(T.rows(), R + 1), U2(F, R + 1);
        T2.col(R) = T * lo.transpose();
        for (int r = 0; r < R; ++r) {
            const double span = hi(r) > lo(r) ? hi(r) - lo(r) : 1.0;
            T2.col(r) = span * T.col(r);
            U2.col(r) = (U.col(r).array() - lo(r)) / span;
        }
        U2.col(R).setOnes();
        T = std::move(T2);
        U = std::move(U2);
    }
    const int stored = int(U.cols());
    // As the file stores them (floats, or on its grid) and the weights refitted to what is stored.
    const bool on_grid = storedOnGrid(grid);
    basis.resize(3 * stored, V);
    parallelChunks(V, 64, [&](int, int begin, int end) {
        VertexNormalEquations equations(F, stored);
        Eigen::VectorXd b(3 * stored);
        for (int i = begin; i < end; ++i) {
            for (int r = 0; r < stored; ++r) b.segment<3>(3 * r) = T.block<3, 1>(3 * i, r);
            if (on_grid) {
                equations.build(mesh, skinning, U, fit, i);
                b = onGrid(b, equations.A, grid);
            }
            basis.col(i) = b.cast<float>().cast<double>();
        }
    });
    const double error = fitFrameWeights(mesh, skinning, basis, U, offset).sum();
    double without = 0;  // the skin's own squared error
    for (int i = 0; i < V; ++i)
        for (int k = 0; k < F; ++k) without += skinnedVertex(mesh, skinning, k, i).r.squaredNorm();
    // Kept where they lower the squared error by more than the alternation's own tolerance (not where a rounding
    // to the step leaves zeros or noise).
    if (!(error < without * (1 - kTolerance)) || !U.allFinite()) return;
    skinning.targets = basis.cast<float>();
    skinning.target_weights = U;
}

// ---------------------------------------------------------------------------------------------
// Key corrections
// ---------------------------------------------------------------------------------------------

namespace {
// A key correction's largest excess midway to a neighbouring key, in errors at its key. Engines blend the correction's
// target from 1 at its key to 0 at the next, so midway the vertex moves by M_mid c / 2 with M_mid about
// (M_k + M_next) / 2: e / 2 where M_next = M_k, as the input's own blend of its frames, plus the excess
// (M_next - M_k) c / 4. Where M_k nearly collapses the vertex along its error (nearly singular: a collapsing part,
// or affine bones pinned by few vertices) the exact c grows as 1 / sigma; where the neighbours' M collapse it as
// well the excess stays small, but where they do not it is a spike midway, far beyond the error at the key.
// Up to 8 times: a few vertices whose bones nearly collapse them need several times their error to reach the
// bound; a lower cap leaves them beyond it at the keys, and does not lower the largest error midway.
constexpr double kLargestExcess = 8;
// And at most 64 times the bound E x D, for errors far beyond it (a skin that misses the vertex: the two keys around a
// midpoint each add theirs): without this cap the corrections of such vertices raise the error midway to about
// twice that without corrections, and many more keys are added; a cap of half this leaves vertices beyond the bound
// at the keys where many bones nearly collapse them.
constexpr double kLargestExcessOfBound = 64;
constexpr int kPowers = 40;  // the penalty's scale: 2^-40 .. 2^40 of M^T M's trace over the excesses'
// fitTargets: fallback rounds after the corrections (the targets refitted after a round can leave a few more
// vertices beyond the tolerance; their number falls fast from round to round).
constexpr int kFallbackPasses = 3;
// What one more morph target costs in a file, about: its accessor's JSON and its weights' share of the animation.
constexpr double kTargetBytes = 256;

// Bytes of a stored coordinate whose largest magnitude is `units` (TargetGrid::small_types: BYTE, SHORT, else FLOAT).
int storedWidth(double units) { return units <= 127 ? 1 : units <= 32767 ? 2 : 4; }

// Whether vertex i, at the identity bone (M = I at every key: rest plus its targets plus a correction, rounded on the
// grid), would be within `distance` of its frame at every key.
bool reachedAtIdentity(const AnimatedMesh& mesh, const Skinning& skinning, int i, double distance, const TargetGrid& grid) {
    const int F = int(mesh.frames.rows() / 3);
    const bool has_targets = hasTargets(skinning, F, int(mesh.rest.cols()));
    for (int k = 0; k < F; ++k) {
        Eigen::Vector3d error = (mesh.frames.block<3, 1>(3 * k, i) - mesh.rest.col(i)).cast<double>();
        if (has_targets) error -= targetDisplacement(skinning, i, skinning.target_weights.row(k).transpose());
        if (error.norm() <= distance) continue;
        if (!((error - asStored(error, Eigen::Matrix3d::Identity(), grid)).norm() <= distance)) return false;
    }
    return true;
}

// The keys that engines blend each key with: the previous and next of its clip, none in a STEP clip (-1).
struct KeyNeighbours {
    std::vector<int> previous, next;  // F each
};

KeyNeighbours blendedNeighbours(const AnimatedMesh& mesh, int F) {
    KeyNeighbours keys;
    std::vector<int>& previous = keys.previous;
    std::vector<int>& next = keys.next;
    previous.assign(size_t(F), -1);
    next.assign(size_t(F), -1);
    std::vector<ClipRange> clips = mesh.clips;
    if (clips.empty()) clips.push_back({0, "", 0, F, false});
    for (const ClipRange& clip : clips)
        for (int k = clip.first_frame; !clip.step && k < clip.first_frame + clip.frame_count && k < F; ++k) {
            if (k > clip.first_frame) previous[size_t(k)] = k - 1;
            if (k + 1 < clip.first_frame + clip.frame_count && k + 1 < F) next[size_t(k)] = k + 1;
        }
    return keys;
}

// What every vertex's corrections depend on.
struct CorrectionInputs {
    const AnimatedMesh& mesh;
    const Skinning& skinning;
    const TargetGrid& grid;
    double distance;             // the tolerance in mesh units
    bool has_targets;
    bool has_still;              // the mesh has a still pose (where no clip plays)
    KeyNeighbours neighbours;
    Eigen::MatrixXd still_pose;  // 3 x 4B: the bones at Skinning::still, the identity where it has none
    Eigen::VectorXd defaults;    // R: the targets' default weights
};

// Per vertex, what the corrections pass finds.
struct VertexCorrections {
    Eigen::MatrixXf correction;        // 3F x V: vertex i's correction at key k, 0 where none
    Eigen::MatrixXf still_correction;  // 3 x V (3 x 0 without a still pose)
    std::vector<int64_t> corrected;    // V: how many corrections vertex i has
    std::vector<char> carried;         // V: at the identity bone
    std::vector<char> held;            // V: beyond the tolerance at some key, within it at every key at the identity
    Eigen::VectorXd largest_error;     // F: per key, the largest error before the corrections
};

// The bones at Skinning::still, or the identity where it has none: 3 x 4B.
Eigen::MatrixXd stillPose(const Skinning& skinning, int B) {
    Eigen::MatrixXd still_pose = skinning.still;
    if (!(still_pose.rows() == 3 && still_pose.cols() == 4 * B)) {  // none: the identity
        still_pose.resize(3, 4 * B);
        for (int j = 0; j < B; ++j) still_pose.block<3, 4>(0, 4 * j) = Eigen::Matrix<double, 3, 4>::Identity();
    }
    return still_pose;
}

// The correction at key k of a vertex skinned as `at` (one per key), rounded as stored: the exact c where its
// excesses stay within the limit, else the least squares with the smallest penalty lambda |excess|^2 that keeps
// them there (lambda on a power-of-two scale, bisected).
Eigen::VectorXd keyCorrection(const std::vector<SkinnedVertex>& at, int k, const KeyNeighbours& keys,
                              double distance, const TargetGrid& grid) {
    const Eigen::Matrix3d& M = at[size_t(k)].M;
    const Eigen::Vector3d& error = at[size_t(k)].r;
    const Eigen::Matrix3d normal = ridgedNormal(M);
    Eigen::Matrix3d penalty = Eigen::Matrix3d::Zero();
    Eigen::Matrix3d excess[2];
    int neighbours = 0;
    for (int n : {keys.previous[size_t(k)], keys.next[size_t(k)]})
        if (n >= 0) {
            excess[neighbours] = (at[size_t(n)].M - M) / 4;
            penalty += excess[neighbours].transpose() * excess[neighbours];
            ++neighbours;
        }
    const double limit = std::min(kLargestExcess * error.norm(), kLargestExcessOfBound * distance);
    const double scale = normal.trace() / std::max(penalty.trace(), 1e-300);
    // c for the penalty lambda, with its normal matrix A (the rounding's metric); whether it meets the limit.
    Eigen::Matrix3d A;
    auto solve = [&](double lambda, Eigen::VectorXd& c) {
        A = normal + lambda * penalty;
        c = A.ldlt().solve(M.transpose() * error);
        double largest = 0;
        for (int n = 0; n < neighbours; ++n) largest = std::max(largest, (excess[n] * c).norm());
        return largest <= limit;
    };
    Eigen::VectorXd c;
    if (!solve(0, c)) {
        int lo = -kPowers, hi = kPowers;  // lambda = 2^power scale; hi meets the limit (taken so at the top)
        while (hi - lo > 1) {
            const int mid = lo + (hi - lo) / 2;
            (solve(std::ldexp(scale, mid), c) ? hi : lo) = mid;
        }
        solve(std::ldexp(scale, hi), c);
    }
    c = asStored(c, A, grid);
    return c;
}

// Vertex i's correction of the still pose, the bones at in.still_pose and the targets at their default weights:
// exact, as no key is blended with the still pose.
void correctStillPose(const CorrectionInputs& in, int i, VertexCorrections& out) {
    const Eigen::Matrix<double, 3, 4> T = blendedTransform(in.skinning, in.still_pose, i);
    Eigen::Vector3d p = in.mesh.rest.col(i).cast<double>();
    if (in.has_targets) p += targetDisplacement(in.skinning, i, in.defaults);
    const Eigen::Matrix3d M = T.leftCols<3>();
    const Eigen::Vector3d error = in.mesh.still.col(i).cast<double>() - M * p - T.col(3);
    if (error.norm() > in.distance) {
        const Eigen::MatrixXd A = ridgedNormal(M);
        const Eigen::VectorXd c = asStored(A.ldlt().solve(M.transpose() * error), A, in.grid);
        if (c.allFinite() && (error - M * c).norm() < error.norm()) {
            out.still_correction.col(i) = c.cast<float>();
            ++out.corrected[size_t(i)];
        }
    }
}

// Vertex i's corrections at every key where it is beyond the tolerance (and of the still pose); raises
// chunk_largest(k) to its error at key k before them. `at` is scratch space for F skinned vertices.
void correctVertex(const CorrectionInputs& in, int i, bool find_held, std::vector<SkinnedVertex>& at,
                   Eigen::VectorXd& chunk_largest, VertexCorrections& out) {
    const AnimatedMesh& mesh = in.mesh;
    const Skinning& skinning = in.skinning;
    const int F = int(at.size());
    // A vertex at the identity bone is the targets' alone: its skin's error says nothing of the bones.
    out.carried[size_t(i)] = atIdentityBone(skinning, i);
    for (int k = 0; k < F; ++k) {
        at[size_t(k)] = skinnedVertex(mesh, skinning, k, i);
        if (in.has_targets)
            at[size_t(k)].r -= at[size_t(k)].M * targetDisplacement(skinning, i, skinning.target_weights.row(k).transpose());
        if (!out.carried[size_t(i)]) chunk_largest(k) = std::max(chunk_largest(k), at[size_t(k)].r.norm());
    }
    bool beyond = false;  // left beyond the tolerance at some key
    for (int k = 0; k < F; ++k) {
        const Eigen::Matrix3d& M = at[size_t(k)].M;
        const Eigen::Vector3d& error = at[size_t(k)].r;
        if (!(error.norm() > in.distance)) continue;
        const Eigen::VectorXd c = keyCorrection(at, k, in.neighbours, in.distance, in.grid);
        // Kept where it brings the vertex nearer (not where rounding to the grid leaves it as far).
        const bool nearer = c.allFinite() && (error - M * c).norm() < error.norm();
        beyond = beyond || !((nearer ? (error - M * c).norm() : error.norm()) <= in.distance);
        if (!nearer) continue;
        out.correction.block<3, 1>(3 * k, i) = c.cast<float>();
        ++out.corrected[size_t(i)];
    }
    if (find_held && beyond && !out.carried[size_t(i)])
        out.held[size_t(i)] = reachedAtIdentity(mesh, skinning, i, in.distance, in.grid);
    if (in.has_still) correctStillPose(in, i, out);
}

// Every vertex's corrections, each vertex independently (the same at any thread count); the largest error per key
// is a maximum, the same in any order of the chunks.
VertexCorrections correctVertices(const CorrectionInputs& in, int V, int F, bool find_held) {
    VertexCorrections out;
    out.correction = Eigen::MatrixXf::Zero(3 * Eigen::Index(F), V);
    out.corrected.assign(size_t(V), 0);
    out.carried.assign(size_t(V), 0);
    out.held.assign(size_t(V), 0);
    out.largest_error = Eigen::VectorXd::Zero(F);
    out.still_correction = Eigen::MatrixXf::Zero(3, in.has_still ? V : 0);
    std::mutex largest_mutex;
    parallelChunks(V, 64, [&](int, int begin, int end) {
        std::vector<SkinnedVertex> at(static_cast<size_t>(F));
        Eigen::VectorXd chunk_largest = Eigen::VectorXd::Zero(F);
        for (int i = begin; i < end; ++i) correctVertex(in, i, find_held, at, chunk_largest, out);
        const std::lock_guard<std::mutex> lock(largest_mutex);
        out.largest_error = out.largest_error.cwiseMax(chunk_largest);
    });
    return out;
}

// One target per key with some correction: (key, which vertices: 0 all, 1 those not at the identity bone, 2 those).
// The corrections of the vertices at the identity bone are whole displacements: where the file stores small types
// and they would widen the others' (one such vertex can take every correction target from BYTE to SHORT), they get
// a target of their own at that key, when the widening would cost more than a target does.
std::vector<std::pair<int, int>> correctionKeys(const VertexCorrections& corrections, const TargetGrid& grid, int F,
                                                int V) {
    const bool on_grid = storedOnGrid(grid);
    std::vector<std::pair<int, int>> keys;
    const Eigen::Matrix3d to_stored = on_grid ? Eigen::Matrix3d(grid.to_world.inverse()) : Eigen::Matrix3d::Identity();
    for (int k = 0; k < F; ++k) {
        int count[2] = {0, 0};
        double largest[2] = {0, 0};  // in stored units
        for (int i = 0; i < V; ++i) {
            const Eigen::Vector3f c = corrections.correction.block<3, 1>(3 * Eigen::Index(k), i);
            if (c.isZero(0)) continue;
            const int group = corrections.carried[size_t(i)] ? 1 : 0;
            ++count[group];
            largest[group] = std::max(largest[group], (to_stored * c.cast<double>()).cwiseAbs().maxCoeff() /
                                                          (on_grid ? grid.step : 1.0));
        }
        const double widening = 3.0 * count[0] * (storedWidth(std::max(largest[0], largest[1])) - storedWidth(largest[0]));
        if (count[0] > 0 && count[1] > 0 && grid.small_types && on_grid && widening > kTargetBytes) {
            keys.emplace_back(k, 1);
            keys.emplace_back(k, 2);
        } else if (count[0] + count[1] > 0) {
            keys.emplace_back(k, 0);
        }
    }
    return keys;
}

// The skinning's targets become its R own (at in.defaults), one per entry of `keys` at weight 1 at its key, and
// the still pose's corrections last where still_target says (at weight 0 at every key, default 1).
void storeCorrectionTargets(const CorrectionInputs& in, const VertexCorrections& corrections,
                            const std::vector<std::pair<int, int>>& keys, bool still_target, Skinning& skinning) {
    const int V = int(in.mesh.rest.cols()), F = int(in.mesh.frames.rows() / 3);
    const int R = int(skinning.target_weights.cols());
    const int C = int(keys.size()) + (still_target ? 1 : 0);
    Eigen::MatrixXf targets = Eigen::MatrixXf::Zero(3 * Eigen::Index(R + C), V);
    Eigen::MatrixXd weights = Eigen::MatrixXd::Zero(F, R + C);
    Eigen::VectorXd target_defaults = Eigen::VectorXd::Zero(R + C);
    if (in.has_targets) {
        targets.topRows(3 * R) = skinning.targets;
        weights.leftCols(R) = skinning.target_weights;
        target_defaults.head(R) = in.defaults;
    }
    if (still_target) {  // the last, at weight 0 at every key
        targets.bottomRows(3) = corrections.still_correction;
        target_defaults(R + C - 1) = 1;
    }
    for (int c = 0; c < int(keys.size()); ++c) {
        const int k = keys[size_t(c)].first, which = keys[size_t(c)].second;
        for (int i = 0; i < V; ++i)
            if (which == 0 || (which == 2) == bool(corrections.carried[size_t(i)]))
                targets.block<3, 1>(3 * Eigen::Index(R + c), i) =
                    corrections.correction.block<3, 1>(3 * Eigen::Index(k), i);
        weights(k, R + c) = 1;
    }
    skinning.targets = std::move(targets);
    skinning.target_weights = std::move(weights);
    skinning.target_defaults = target_defaults.isZero(0) ? Eigen::VectorXd() : target_defaults;
}

}  // namespace

int64_t addKeyCorrections(const AnimatedMesh& mesh, double tolerance, const TargetGrid& grid, Skinning& skinning,
                          Eigen::VectorXd* uncorrected_key_errors, std::vector<int>* held_back) {
    if (held_back) held_back->clear();
    const int V = int(mesh.rest.cols()), F = int(mesh.frames.rows() / 3);
    const int B = int(skinning.weights.rows());
    if (!(tolerance >= 0) || V == 0 || skinning.weights.cols() != V || skinning.transforms.rows() != 3 * F ||
        skinning.transforms.cols() != 4 * B)
        return 0;
    const int R = int(skinning.target_weights.cols());
    // The still pose (where no clip plays): the bones at Skinning::still (the identity where it has none), the
    // targets at their default weights; its corrections in one more target.
    const bool has_still = mesh.still.rows() == 3 && mesh.still.cols() == V;
    Eigen::VectorXd defaults = Eigen::VectorXd::Zero(R);
    for (int r = 0; r < R; ++r) defaults(r) = targetDefault(skinning, r);
    const CorrectionInputs in{mesh,
                              skinning,
                              grid,
                              tolerance * boundingDiagonal(mesh.rest),
                              hasTargets(skinning, F, V),
                              has_still,
                              blendedNeighbours(mesh, F),
                              stillPose(skinning, B),
                              std::move(defaults)};
    const VertexCorrections corrections = correctVertices(in, V, F, held_back != nullptr);
    if (uncorrected_key_errors) *uncorrected_key_errors = corrections.largest_error;
    for (int i = 0; held_back && i < V; ++i)
        if (corrections.held[size_t(i)]) held_back->push_back(i);
    const std::vector<std::pair<int, int>> keys = correctionKeys(corrections, grid, F, V);
    const bool still_target = in.has_still && !corrections.still_correction.isZero(0);
    if (keys.empty() && !still_target) return 0;
    storeCorrectionTargets(in, corrections, keys, still_target, skinning);
    int64_t total = 0;
    for (int64_t n : corrections.corrected) total += n;
    return total;
}

int fallBackToIdentity(const std::vector<int>& vertices, Skinning& skinning, QuantizedSkin& quantized) {
    const Eigen::Index V = skinning.weights.cols(), B = skinning.weights.rows();
    if (vertices.empty() || skinning.transforms.cols() != 4 * B || skinning.transforms.rows() % 3 != 0) return 0;
    const Eigen::Index F = skinning.transforms.rows() / 3;
    std::vector<char> moves(size_t(V), 0);
    for (int i : vertices)
        if (i >= 0 && i < V) moves[size_t(i)] = 1;
    int bone = skinning.identity_bone;
    if (bone < 0 || bone >= B) {  // one more bone, at the identity
        bone = int(B);
        skinning.identity_bone = bone;
        Eigen::MatrixXd transforms(3 * F, 4 * (B + 1));
        transforms.leftCols(4 * B) = skinning.transforms;
        for (Eigen::Index k = 0; k < F; ++k)
            transforms.block<3, 4>(3 * k, 4 * B) = Eigen::Matrix<double, 3, 4>::Identity();
        skinning.transforms = std::move(transforms);
        if (skinning.still.rows() == 3 && skinning.still.cols() == 4 * B) {
            Eigen::MatrixXd still(3, 4 * (B + 1));
            still << skinning.still, Eigen::Matrix<double, 3, 4>::Identity();
            skinning.still = std::move(still);
        }
    }
    std::vector<Eigen::Triplet<double>> entries;
    entries.reserve(size_t(skinning.weights.nonZeros()) + vertices.size());
    int moved = 0;
    for (Eigen::Index i = 0; i < V; ++i) {
        if (moves[size_t(i)]) {
            entries.emplace_back(bone, i, 1.0);
            ++moved;
            continue;
        }
        for (Eigen::SparseMatrix<double>::InnerIterator it(skinning.weights, i); it; ++it)
            entries.emplace_back(it.row(), i, it.value());
    }
    Eigen::SparseMatrix<double> weights(std::max<Eigen::Index>(B, bone + 1), V);
    weights.setFromTriplets(entries.begin(), entries.end());
    skinning.weights = std::move(weights);
    if (quantized.joints.cols() == V && quantized.weights.cols() == V && quantized.joints.rows() > 0) {
        const uint16_t full = uint16_t((1u << quantized.weight_bits) - 1);
        for (Eigen::Index i = 0; i < V; ++i)
            if (moves[size_t(i)]) {
                quantized.joints.col(i).setZero();
                quantized.weights.col(i).setZero();
                quantized.joints(0, i) = uint16_t(bone);
                quantized.weights(0, i) = full;
            }
    }
    return moved;
}

TargetFit fitTargets(const AnimatedMesh& mesh, const TargetGrid& grid, const TargetSettings& settings,
                     const std::vector<bool>& target_frames, Skinning& skinning, QuantizedSkin& quantized) {
    TargetFit fit;
    std::vector<int> held_back;
    if (settings.max_vertex_error > 0) {  // judged by the skin alone (the corrections on a copy without targets)
        Skinning skin = skinning;
        skin.targets.resize(0, 0);
        skin.target_weights.resize(0, 0);
        skin.target_defaults.resize(0);
        addKeyCorrections(mesh, settings.max_vertex_error, grid, skin, nullptr, &held_back);
        fit.fallback_vertices += fallBackToIdentity(held_back, skinning, quantized);
    }
    fitResidualTargets(mesh, settings.residual_targets, grid, skinning, target_frames, settings.unit_weights);
    fit.residual_targets = int(skinning.target_weights.cols());
    if (!(settings.max_vertex_error > 0)) return fit;
    const Eigen::MatrixXf residual = skinning.targets;
    const Eigen::MatrixXd residual_weights = skinning.target_weights;
    const Eigen::VectorXd residual_defaults = skinning.target_defaults;
    for (int pass = 0;; ++pass) {
        fit.corrected = addKeyCorrections(mesh, settings.max_vertex_error, grid, skinning, &fit.uncorrected_key_errors,
                                          pass < kFallbackPasses ? &held_back : nullptr);
        const int moved = pass < kFallbackPasses ? fallBackToIdentity(held_back, skinning, quantized) : 0;
        if (moved == 0) break;
        fit.fallback_vertices += moved;
        skinning.targets = residual;  // the corrections again, for the new fallback vertices too
        skinning.target_weights = residual_weights;
        skinning.target_defaults = residual_defaults;
    }
    fit.correction_targets = int(skinning.target_weights.cols()) - fit.residual_targets;
    return fit;
}

}  // namespace hyperskin
