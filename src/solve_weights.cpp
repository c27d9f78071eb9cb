// hyperskin: sparse weight fitting, <= K non-negative weights per vertex summing to one. API and license in hyperskin.h.
// Based on: Le & Deng 2012, Smooth Skinning Decomposition with Rigid Bones (candidate bones, per-vertex
// constrained least squares); Lawson & Hanson 1974 active-set NNLS, here with the sum-to-one constraint.
#include "internal.h"

#include <Eigen/Cholesky>

#include <algorithm>
#include <numeric>

namespace hyperskin {

namespace {

// min w^T Q w  subject to  sum w = 1, w >= 0  (Q = shifted normal matrix, PSD), over the candidate bones
// 0..n-1, warm-started from a feasible w. Primal active set: solve on the free set, step back to the
// boundary when a weight would turn negative, free the bone with the most negative multiplier.
Eigen::VectorXd simplexLeastSquares(const Eigen::MatrixXd& Q, Eigen::VectorXd w) {
    const int n = int(Q.rows());
    std::vector<char> free(n);
    for (int j = 0; j < n; ++j) free[j] = w(j) > 0;
    for (int iteration = 0; iteration < 4 * n + 8; ++iteration) {
        std::vector<int> idx;
        for (int j = 0; j < n; ++j)
            if (free[j]) idx.push_back(j);
        const int m = int(idx.size());
        Eigen::MatrixXd Qf(m, m);
        for (int p = 0; p < m; ++p)
            for (int r = 0; r < m; ++r) Qf(p, r) = Q(idx[p], idx[r]);
        Eigen::VectorXd v = Qf.ldlt().solve(Eigen::VectorXd::Ones(m));
        const double s = v.sum();
        if (!(std::abs(s) > 1e-300) || !v.allFinite()) break;
        v /= s;  // equality-constrained optimum on the free set
        double alpha = 1;
        int blocking = -1;
        for (int p = 0; p < m; ++p)
            if (v(p) <= 0) {
                const double a = w(idx[p]) / (w(idx[p]) - v(p));
                if (a < alpha) alpha = a, blocking = idx[p];
            }
        if (blocking >= 0) {
            for (int p = 0; p < m; ++p) w(idx[p]) += alpha * (v(p) - w(idx[p]));
            w(blocking) = 0;
            for (int j = 0; j < n; ++j)
                if (free[j] && w(j) <= 1e-15) free[j] = 0, w(j) = 0;
            continue;
        }
        for (int p = 0; p < m; ++p) w(idx[p]) = v(p);
        // Multipliers of the fixed bones: gradient 2Qw minus the equality multiplier 2 w^T Q w.
        const Eigen::VectorXd g = Q * w;
        const double lambda = w.dot(g);
        int entering = -1;
        double most_negative = -1e-12 * std::max(std::abs(lambda), 1e-300);
        for (int j = 0; j < n; ++j)
            if (!free[j] && g(j) - lambda < most_negative) most_negative = g(j) - lambda, entering = j;
        if (entering < 0) break;
        free[entering] = 1;
    }
    return w;
}

}  // namespace

void solveWeights(const AnimatedMesh& mesh, const Eigen::MatrixXd& transforms, int influences,
                  Eigen::SparseMatrix<double>& weights) {
    const int V = int(mesh.rest.cols());
    const int B = int(transforms.cols() / 4);
    const int K = std::max(1, std::min(influences, B));
    const VertexQuadratics q = vertexQuadratics(mesh, transforms);
    const auto previous = weights.cols() == V && weights.rows() == B ? weightColumns(weights)
                                                                      : std::vector<std::vector<std::pair<int, double>>>(V);
    // Candidates: the bones that alone fit the vertex best plus the strongest previous ones.
    const int candidates = std::min(B, std::max(2 * K, K + 4));
    // Diagonals of the 16 C[a][b], bone by bone (column j: C[a][b](j, j) at row 4a + b).
    Eigen::Matrix<double, 16, Eigen::Dynamic> C_diagonal(16, B);
    for (int a = 0; a < 4; ++a)
        for (int b = 0; b < 4; ++b) C_diagonal.row(4 * a + b) = q.C[a][b].diagonal().transpose();
    std::vector<std::vector<std::pair<int, double>>> columns(V);
    parallelChunks(V, 256, [&](int, int begin, int end) {
        std::vector<int> all(B);
        std::iota(all.begin(), all.end(), 0);
        Eigen::VectorXd r(B), single(B);
        Eigen::MatrixXd Y;
        q.rhsBlock(mesh, begin, end, Y);
        for (int i = begin; i < end; ++i) {
            const Eigen::Vector4d vt = homogeneous(mesh.rest, i);
            Eigen::Matrix<double, 16, 1> vv;
            for (int a = 0; a < 4; ++a) vv.segment<4>(4 * a) = vt(a) * vt;
            q.rhs(vt, Y, i - begin, r);
            // Single-bone error |T_j vt - a|^2 = Q_jj - 2 r_j + |a|^2 for every bone, from the diagonal.
            single.noalias() = C_diagonal.transpose() * vv;
            single.array() += q.a_norm2(i) - 2 * r.array();
            std::vector<int> chosen;
            if (candidates == B) {
                chosen = all;
            } else {
                std::vector<int> by_error = all;
                std::partial_sort(by_error.begin(), by_error.begin() + candidates, by_error.end(),
                                  [&](int a, int b) { return single(a) < single(b) || (single(a) == single(b) && a < b); });
                std::vector<std::pair<double, int>> prev;
                for (auto [j, w] : previous[i]) prev.emplace_back(-w, j);
                std::sort(prev.begin(), prev.end());
                for (int c = 0; c < candidates; ++c) chosen.push_back(by_error[c]);
                for (int c = 0; c < int(prev.size()) && c < candidates; ++c) chosen.push_back(prev[c].second);
                std::sort(chosen.begin(), chosen.end());
                chosen.erase(std::unique(chosen.begin(), chosen.end()), chosen.end());
            }
            // Warm start: previous weights on the candidates, else the best single bone.
            auto start = [&](const std::vector<int>& bones) {
                Eigen::VectorXd w = Eigen::VectorXd::Zero(int(bones.size()));
                for (auto [j, value] : previous[i]) {
                    auto it = std::lower_bound(bones.begin(), bones.end(), j);
                    if (it != bones.end() && *it == j) w(int(it - bones.begin())) = value;
                }
                if (!(w.sum() > 0)) {
                    int best = 0;
                    for (int p = 1; p < int(bones.size()); ++p)
                        if (single(bones[p]) < single(bones[best])) best = p;
                    w.setZero();
                    w(best) = 1;
                }
                return Eigen::VectorXd(w / w.sum());
            };
            if (K == 1) {
                // One influence: the bone that alone fits best (the NNLS-then-cut below keeps the
                // largest weight, which is not always the best single bone).
                Eigen::Index best = 0;
                single.minCoeff(&best);
                columns[i] = {{int(best), 1.0}};
                if (!previous[i].empty() && previous[i].size() == 1 && single(previous[i][0].first) <= single(best))
                    columns[i] = {{previous[i][0].first, 1.0}};
                continue;
            }
            // Shifted normal matrix Q' = Q - r 1^T - 1 r^T + |a|^2 1 1^T: same minimiser on sum w = 1,
            // and no constant term. Assembled once over the candidates; `shifted` takes the rows and
            // columns of a subset of them (an entry depends only on its two bones) and adds the ridge.
            Eigen::MatrixXd Q_chosen = q.assemble(vt, chosen);
            for (int p = 0; p < int(chosen.size()); ++p)
                for (int s = 0; s < int(chosen.size()); ++s)
                    Q_chosen(p, s) += q.a_norm2(i) - r(chosen[p]) - r(chosen[s]);
            const std::vector<int> candidate_bones = chosen;
            auto shifted = [&](const std::vector<int>& bones) {
                const int n = int(bones.size());
                std::vector<int> at(n);
                for (int p = 0; p < n; ++p)
                    at[p] = int(std::lower_bound(candidate_bones.begin(), candidate_bones.end(), bones[p]) -
                                candidate_bones.begin());
                Eigen::MatrixXd Qs(n, n);
                for (int p = 0; p < n; ++p)
                    for (int s = 0; s < n; ++s) Qs(p, s) = Q_chosen(at[p], at[s]);
                Qs.diagonal().array() += 1e-13 * std::max(Qs.trace() / n, 1e-300) + 1e-300;
                return Qs;
            };
            Eigen::VectorXd w = simplexLeastSquares(shifted(chosen), start(chosen));
            // More than K non-zeros: drop the smallest weight and re-solve on the rest, until K remain.
            for (;;) {
                int nonzero = 0;
                for (int p = 0; p < w.size(); ++p) nonzero += w(p) > 0;
                if (nonzero <= K) break;
                int smallest = -1;
                for (int p = 0; p < w.size(); ++p)
                    if (w(p) > 0 && (smallest < 0 || w(p) < w(smallest))) smallest = p;
                std::vector<int> kept;
                Eigen::VectorXd w_kept(w.size() - 1);
                for (int p = 0; p < w.size(); ++p)
                    if (p != smallest) w_kept(int(kept.size())) = w(p), kept.push_back(chosen[p]);
                chosen = kept;
                w_kept /= w_kept.sum();
                w = simplexLeastSquares(shifted(chosen), w_kept);
            }
            columns[i].clear();
            const double sum = w.sum();
            for (int p = 0; p < w.size(); ++p)
                if (w(p) > 0) columns[i].emplace_back(chosen[p], w(p) / sum);
            // Never worse than the previous weights (candidate limits and the K cut are heuristics):
            // this keeps the alternation monotone.
            if (!previous[i].empty() && int(previous[i].size()) <= K) {
                auto objective = [&](const std::vector<std::pair<int, double>>& column) {
                    std::vector<int> bones;
                    Eigen::VectorXd x(int(column.size()));
                    for (auto [j, value] : column) x(int(bones.size())) = value, bones.push_back(j);
                    return x.dot(shifted(bones) * x);
                };
                if (objective(previous[i]) < objective(columns[i])) columns[i] = previous[i];
            }
        }
    });
    weights = weightMatrix(columns, B);
}

}  // namespace hyperskin
