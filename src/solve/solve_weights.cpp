// hyperskin: sparse weight fitting, <= K non-negative weights per vertex summing to one. API and license in hyperskin.h.
// Based on: Le & Deng 2012, Smooth Skinning Decomposition with Rigid Bones (candidate bones, per-vertex
// constrained least squares); Lawson & Hanson 1974 active-set NNLS, here with the sum-to-one constraint.
#include "solve/solve_internal.h"

#include <Eigen/Cholesky>

#include <algorithm>
#include <limits>
#include <numeric>

namespace hyperskin {

namespace {

// Candidate sets of up to kStackBones bones (K <= 8 influences give at most 32) are solved in matrices
// on the stack, larger (dense) ones on the heap: allocating per vertex would take a large share of a
// refit.
constexpr int kStackBones = 32;
template <int Max>
using SmallMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, Max, Max>;
template <int Max>
using SmallVector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, Max, 1>;
template <int Max>
using SmallIndices = Eigen::Matrix<int, Eigen::Dynamic, 1, 0, Max, 1>;

// min w^T Q w  subject to  sum w = 1, w >= 0  (Q = shifted normal matrix, PSD), over the candidate bones
// 0..n-1, warm-started from a feasible w. Primal active set: solve on the free set, step back to the
// boundary when a weight would turn negative, free the bone with the most negative multiplier.
template <int Max>
SmallVector<Max> simplexLeastSquares(const SmallMatrix<Max>& Q, SmallVector<Max> w) {
    const int n = int(Q.rows());
    SmallIndices<Max> free(n), idx(n);
    for (int j = 0; j < n; ++j) free(j) = w(j) > 0;
    for (int iteration = 0; iteration < 4 * n + 8; ++iteration) {
        int m = 0;
        for (int j = 0; j < n; ++j)
            if (free(j)) idx(m++) = j;
        SmallMatrix<Max> Qf(m, m);
        for (int p = 0; p < m; ++p)
            for (int r = 0; r < m; ++r) Qf(p, r) = Q(idx(p), idx(r));
        SmallVector<Max> v = Qf.ldlt().solve(SmallVector<Max>::Ones(m));
        const double s = v.sum();
        if (!(std::abs(s) > 1e-300) || !v.allFinite()) break;
        v /= s;  // equality-constrained optimum on the free set
        double alpha = 1;
        int blocking = -1;
        for (int p = 0; p < m; ++p)
            if (v(p) <= 0) {
                const double a = w(idx(p)) / (w(idx(p)) - v(p));
                if (a < alpha) alpha = a, blocking = idx(p);
            }
        if (blocking >= 0) {
            for (int p = 0; p < m; ++p) w(idx(p)) += alpha * (v(p) - w(idx(p)));
            w(blocking) = 0;
            for (int j = 0; j < n; ++j)
                if (free(j) && w(j) <= 1e-15) free(j) = 0, w(j) = 0;
            continue;
        }
        for (int p = 0; p < m; ++p) w(idx(p)) = v(p);
        // Multipliers of the fixed bones: gradient 2Qw minus the equality multiplier 2 w^T Q w.
        const SmallVector<Max> g = Q * w;
        const double lambda = w.dot(g);
        int entering = -1;
        double most_negative = -1e-12 * std::max(std::abs(lambda), 1e-300);
        for (int j = 0; j < n; ++j)
            if (!free(j) && g(j) - lambda < most_negative) most_negative = g(j) - lambda, entering = j;
        if (entering < 0) break;
        free(entering) = 1;
    }
    return w;
}

using Column = std::vector<std::pair<int, double>>;

// The weights of vertex i over its candidate bones `chosen` (sorted, at most Max of them): the
// simplex-constrained least squares, then the smallest weight dropped and the rest re-solved until K
// remain, never worse than `previous`. `single`: each bone's error alone; r: the linear term.
template <int Max>
void fitVertex(const VertexQuadratics& q, const Eigen::Vector4d& vt, double a_norm2, const Eigen::VectorXd& r,
               const Eigen::VectorXd& single, const Column& previous, int K, const std::vector<int>& chosen,
               Column& column) {
    const int n = int(chosen.size());
    // Shifted normal matrix Q' = Q - r 1^T - 1 r^T + |a|^2 1 1^T: same minimiser on sum w = 1, and no
    // constant term. Assembled once over the candidates; `shifted` takes the rows and columns of some of
    // them (by position in `chosen`; an entry depends only on its two bones) and adds the ridge.
    SmallMatrix<Max> Q_chosen;
    q.assemble(vt, chosen, Q_chosen);
    for (int p = 0; p < n; ++p)
        for (int s = 0; s < n; ++s) Q_chosen(p, s) += a_norm2 - r(chosen[p]) - r(chosen[s]);
    auto shifted = [&](const SmallIndices<Max>& at) {
        const int m = int(at.size());
        SmallMatrix<Max> Qs(m, m);
        for (int p = 0; p < m; ++p)
            for (int s = 0; s < m; ++s) Qs(p, s) = Q_chosen(at(p), at(s));
        Qs.diagonal().array() += 1e-13 * std::max(Qs.trace() / m, 1e-300) + 1e-300;
        return Qs;
    };
    auto position = [&](int bone) {  // in chosen, or -1
        auto it = std::lower_bound(chosen.begin(), chosen.end(), bone);
        return it != chosen.end() && *it == bone ? int(it - chosen.begin()) : -1;
    };
    // Warm start: previous weights on the candidates, else the best single bone.
    SmallVector<Max> w = SmallVector<Max>::Zero(n);
    for (auto [j, value] : previous) {
        const int p = position(j);
        if (p >= 0) w(p) = value;
    }
    if (!(w.sum() > 0)) {
        int best = 0;
        for (int p = 1; p < n; ++p)
            if (single(chosen[p]) < single(chosen[best])) best = p;
        w.setZero();
        w(best) = 1;
    }
    w /= w.sum();
    SmallIndices<Max> at(n);  // positions of the bones still in the solve
    for (int p = 0; p < n; ++p) at(p) = p;
    w = simplexLeastSquares<Max>(shifted(at), w);
    // More than K non-zeros: drop the smallest weight and re-solve on the rest, until K remain.
    for (;;) {
        int nonzero = 0;
        for (int p = 0; p < w.size(); ++p) nonzero += w(p) > 0;
        if (nonzero <= K) break;
        int smallest = -1;
        for (int p = 0; p < w.size(); ++p)
            if (w(p) > 0 && (smallest < 0 || w(p) < w(smallest))) smallest = p;
        SmallIndices<Max> at_kept(at.size() - 1);
        SmallVector<Max> w_kept(w.size() - 1);
        for (int p = 0, k = 0; p < w.size(); ++p)
            if (p != smallest) w_kept(k) = w(p), at_kept(k++) = at(p);
        at = at_kept;
        w_kept /= w_kept.sum();
        w = simplexLeastSquares<Max>(shifted(at), w_kept);
    }
    column.clear();
    const double sum = w.sum();
    for (int p = 0; p < w.size(); ++p)
        if (w(p) > 0) column.emplace_back(chosen[at(p)], w(p) / sum);
    // Never worse than the previous weights (candidate limits and the K cut are heuristics): this keeps
    // the alternation monotone.
    if (!previous.empty() && int(previous.size()) <= K) {
        auto objective = [&](const Column& c) {
            SmallIndices<Max> bones(int(c.size()));
            SmallVector<Max> x(int(c.size()));
            for (int p = 0; p < int(c.size()); ++p) {
                bones(p) = position(c[p].first);
                if (bones(p) < 0) return std::numeric_limits<double>::infinity();
                x(p) = c[p].second;
            }
            return x.dot(shifted(bones) * x);
        };
        if (objective(previous) < objective(column)) column = previous;
    }
}

}  // namespace

void solveWeights(const AnimatedMesh& mesh, const Eigen::MatrixXd& transforms, int influences,
                  Eigen::SparseMatrix<double>& weights) {
    const int V = int(mesh.rest.cols());
    const int B = int(transforms.cols() / 4);
    const int K = std::max(1, std::min(influences, B));
    const VertexQuadratics q = vertexQuadratics(mesh, transforms);
    const auto previous = weights.cols() == V && weights.rows() == B ? weightColumns(weights) : std::vector<Column>(V);
    // Candidates: the bones that alone fit the vertex best plus the strongest previous ones.
    const int candidates = std::min(B, std::max(2 * K, K + 4));
    // C[a][b](j, j) for every bone (column j: row 4a + b).
    Eigen::Matrix<double, 16, Eigen::Dynamic> C_diagonal(16, B);
    for (int j = 0; j < B; ++j) C_diagonal.col(j) = q.C.col(j + B * j);
    std::vector<Column> columns(V);
    parallelChunks(V, 256, [&](int, int begin, int end) {
        std::vector<int> all(B), by_error, chosen;
        std::iota(all.begin(), all.end(), 0);
        std::vector<std::pair<double, int>> prev;
        Eigen::VectorXd r(B), single(B);
        Eigen::MatrixXd Y;
        q.rhsBlock(mesh, begin, end, Y);
        for (int i = begin; i < end; ++i) {
            const Eigen::Vector4d vt = homogeneous(mesh.rest, i);
            q.rhs(vt, Y, i - begin, r);
            // Single-bone error |T_j vt - a|^2 = Q_jj - 2 r_j + |a|^2 for every bone, from the diagonal.
            single.noalias() = C_diagonal.transpose() * VertexQuadratics::outer(vt);
            single.array() += q.a_norm2(i) - 2 * r.array();
            if (K == 1) {
                // One influence: the bone that alone fits best (the NNLS-then-cut keeps the largest
                // weight, which is not always the best single bone).
                Eigen::Index best = 0;
                single.minCoeff(&best);
                columns[i] = {{int(best), 1.0}};
                if (!previous[i].empty() && previous[i].size() == 1 && single(previous[i][0].first) <= single(best))
                    columns[i] = {{previous[i][0].first, 1.0}};
                continue;
            }
            if (candidates == B) {
                chosen = all;
            } else {
                by_error = all;
                std::partial_sort(by_error.begin(), by_error.begin() + candidates, by_error.end(),
                                  [&](int a, int b) { return single(a) < single(b) || (single(a) == single(b) && a < b); });
                prev.clear();
                for (auto [j, w] : previous[i]) prev.emplace_back(-w, j);
                std::sort(prev.begin(), prev.end());
                chosen.assign(by_error.begin(), by_error.begin() + candidates);
                for (int c = 0; c < int(prev.size()) && c < candidates; ++c) chosen.push_back(prev[c].second);
                std::sort(chosen.begin(), chosen.end());
                chosen.erase(std::unique(chosen.begin(), chosen.end()), chosen.end());
            }
            if (int(chosen.size()) <= kStackBones)
                fitVertex<kStackBones>(q, vt, q.a_norm2(i), r, single, previous[i], K, chosen, columns[i]);
            else
                fitVertex<Eigen::Dynamic>(q, vt, q.a_norm2(i), r, single, previous[i], K, chosen, columns[i]);
        }
    });
    weights = weightMatrix(columns, B);
}

}  // namespace hyperskin
