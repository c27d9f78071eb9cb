// hyperskin: step 3, the minimum-volume enclosing simplex of the flat coordinates. API and license in hyperskin.h.
// Based on: Liu, Tan, Deng, Gingold 2020, Hyperspectral Inverse Skinning, section 4.3; the MVES problem of
// Chan, Chi, Huang, Ma 2009 (A Convex Analysis-Based Minimum-Volume Enclosing Simplex Algorithm), solved here
// by a log-barrier Newton method (ours) instead of their SQP: seconds instead of minutes at 30-40 handles.
//
// Problem: points w_i (B numbers summing to 1, the flat coordinates of step 2). Find X (B x B) with
// 1^T X = 1^T and X w_i >= 0 maximising log|det X|; new bones are F X^-1, new weights X w_i >= 0.
// Barrier: maximise f(X) = log|det X| + mu * sum_{r,i} log((X w_i)_r) for decreasing mu.
#include "solve/solve_internal.h"

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <Eigen/QR>

#include <algorithm>
#include <cmath>
#include <vector>

namespace hyperskin {

namespace {

struct Barrier {
    const Eigen::MatrixXd& W;  // B x V points
    double mu = 1;

    // f(X), or -inf outside the domain (some (X w_i)_r <= 0 or X singular).
    double value(const Eigen::MatrixXd& X) const {
        const Eigen::MatrixXd S = X * W;
        if (!(S.minCoeff() > 0)) return -std::numeric_limits<double>::infinity();
        const double det = X.determinant();
        if (!(std::abs(det) > 0) || !std::isfinite(det)) return -std::numeric_limits<double>::infinity();
        return std::log(std::abs(det)) + mu * S.array().log().sum();
    }
};

}  // namespace

namespace {

// Barrier path for the points W (B x n) from a strictly feasible X (all X w_i > 0); returns the final X.
Eigen::MatrixXd barrierSimplex(const Eigen::MatrixXd& W, Eigen::MatrixXd X, const Eigen::MatrixXd& P, double mu_start) {
    const int B = int(W.rows());
    const int n = B * (B - 1);
    const double points = double(W.cols());
    Barrier barrier{W};
    // mu from "the barrier matters as much as the volume" down to "points touch the faces".
    // Path following: each mu a few damped Newton steps (the decrement falls quadratically near the path).
    for (double mu = mu_start / points; mu > 1e-7 / points; mu *= 0.1) {
        barrier.mu = mu;
        for (int newton = 0; newton < 20; ++newton) {
            const Eigen::MatrixXd S = X * W;  // B x n, all > 0
            const Eigen::MatrixXd Xinv = X.inverse();
            // Gradient in column-major vec(X) (index c * B + r for X(r, c)).
            Eigen::MatrixXd G = Xinv.transpose();               // d log|det X| / dX
            const Eigen::MatrixXd Sinv = S.cwiseInverse();
            G.noalias() += mu * Sinv * W.transpose();           // row r: sum_i w_i^T / s_ri
            // Hessian of the negated objective, H = -(d2 f), in the same vec order.
            Eigen::MatrixXd H(B * B, B * B);
            for (int c = 0; c < B; ++c)
                for (int r = 0; r < B; ++r)
                    for (int q = 0; q < B; ++q)
                        for (int p = 0; p < B; ++p) H(c * B + r, q * B + p) = Xinv(c, p) * Xinv(q, r);
            const Eigen::MatrixXd Sinv2 = Sinv.cwiseAbs2();
            for (int r = 0; r < B; ++r) {
                const Eigen::MatrixXd Hr = W * Sinv2.row(r).asDiagonal() * W.transpose();  // B x B over columns
                for (int c = 0; c < B; ++c)
                    for (int q = 0; q < B; ++q) H(c * B + r, q * B + r) += mu * Hr(c, q);
            }
            // Reduce to the constraint space: d_c = P y_c for each column c.
            Eigen::MatrixXd Hred(n, n);
            for (int c = 0; c < B; ++c)
                for (int q = 0; q < B; ++q)
                    Hred.block(c * (B - 1), q * (B - 1), B - 1, B - 1) =
                        P.transpose() * H.block(c * B, q * B, B, B) * P;
            Eigen::VectorXd gred(n);
            for (int c = 0; c < B; ++c) gred.segment(c * (B - 1), B - 1) = P.transpose() * G.col(c);
            // log|det| is not concave everywhere: damp until the reduced Hessian is positive definite.
            Eigen::VectorXd y;
            double damping = 0;
            const double scale = Hred.diagonal().cwiseAbs().maxCoeff();
            for (int attempt = 0; attempt < 40; ++attempt) {
                Eigen::MatrixXd Hd = Hred;
                Hd.diagonal().array() += damping;
                Eigen::LLT<Eigen::MatrixXd> llt(Hd);
                if (llt.info() == Eigen::Success) {
                    y = llt.solve(gred);
                    break;
                }
                damping = damping == 0 ? 1e-6 * scale : damping * 10;
            }
            if (y.size() == 0) y = gred / std::max(scale, 1e-300);
            const double decrement = gred.dot(y);
            if (!(decrement > 1e-9)) break;
            Eigen::MatrixXd D(B, B);
            for (int c = 0; c < B; ++c) D.col(c) = P * y.segment(c * (B - 1), B - 1);
            // Backtracking line search inside the domain (Armijo).
            const double f0 = barrier.value(X);
            double step = 1;
            bool moved = false;
            for (int ls = 0; ls < 60; ++ls, step *= 0.5) {
                const Eigen::MatrixXd Xn = X + step * D;
                const double f1 = barrier.value(Xn);
                if (f1 >= f0 + 1e-4 * step * decrement) {
                    X = Xn;
                    moved = true;
                    break;
                }
            }
            if (!moved || decrement < 1e-8) break;
        }
    }
    return X;
}

// X0 = (1 - s) X + s/B 1 1^T: moves every point towards the barycentre so that all coordinates are at
// least `target`; keeps 1^T X = 1^T.
Eigen::MatrixXd shrinkToFeasible(const Eigen::MatrixXd& X, const Eigen::MatrixXd& W, double target) {
    const int B = int(X.rows());
    const double m = (X * W).minCoeff();
    const double s = m >= target ? 0.0 : (target - m) / (1.0 / B - m);
    return (1 - s) * X + Eigen::MatrixXd::Constant(B, B, s / B);
}

}  // namespace

void solveEnclosingSimplex(Eigen::MatrixXd& transforms, Eigen::MatrixXd& flat_weights) {
    const int B = int(flat_weights.rows());
    const int V = int(flat_weights.cols());
    if (B <= 1 || V == 0) {
        flat_weights.setOnes();
        return;
    }
    const Eigen::MatrixXd& W = flat_weights;
    // Orthonormal basis P (B x B-1) of {d : 1^T d = 0}: each column of a step stays in it.
    Eigen::MatrixXd basis = Eigen::MatrixXd::Identity(B, B) - Eigen::MatrixXd::Constant(B, B, 1.0 / B);
    Eigen::HouseholderQR<Eigen::MatrixXd> qr(basis);
    const Eigen::MatrixXd P = (qr.householderQ() * Eigen::MatrixXd::Identity(B, B)).leftCols(B - 1);

    // Only points near the simplex's faces shape it. Solve on the points closest to each face of the
    // current simplex, then add every point left outside and solve again (a few rounds at most).
    Eigen::MatrixXd X = shrinkToFeasible(Eigen::MatrixXd::Identity(B, B), W, 0.1 / B);
    const int per_face = std::max(8, 4000 / B);
    std::vector<char> active(V, 0);
    for (int round = 0; round < 8; ++round) {
        const Eigen::MatrixXd S = X * W;
        int added = 0;
        for (int r = 0; r < B; ++r) {
            std::vector<std::pair<double, int>> nearest(V);
            for (int i = 0; i < V; ++i) nearest[i] = {S(r, i), i};
            const int m = std::min(V, per_face);
            std::partial_sort(nearest.begin(), nearest.begin() + m, nearest.end());
            for (int q = 0; q < m; ++q)
                if (!active[nearest[q].second]) active[nearest[q].second] = 1, ++added;
        }
        for (int i = 0; i < V; ++i)
            if (!active[i] && S.col(i).minCoeff() < 0) active[i] = 1, ++added;
        if (added == 0 && round > 0) break;
        std::vector<int> subset;
        for (int i = 0; i < V; ++i)
            if (active[i]) subset.push_back(i);
        Eigen::MatrixXd Ws(B, int(subset.size()));
        for (size_t c = 0; c < subset.size(); ++c) Ws.col(int(c)) = W.col(subset[c]);
        // Later rounds start near the answer: begin the path at a small mu.
        X = barrierSimplex(Ws, shrinkToFeasible(X, Ws, 1e-3 / B), P, round == 0 ? 1.0 : 1e-3);
        if (!((X * W).minCoeff() < -1e-9)) break;  // every point inside (up to round-off)
    }

    // New weights X w_i (non-negative, tiny round-off clamped) and bones F X^-1 (transforms (X^-1 (x) I4)).
    Eigen::MatrixXd Wn = (X * W).cwiseMax(0.0);
    for (int i = 0; i < V; ++i) {
        const double sum = Wn.col(i).sum();
        if (sum > 0) Wn.col(i) /= sum;
    }
    const Eigen::MatrixXd Xinv = X.inverse();
    Eigen::MatrixXd T = Eigen::MatrixXd::Zero(transforms.rows(), transforms.cols());
    for (int j = 0; j < B; ++j)
        for (int l = 0; l < B; ++l)
            if (Xinv(l, j) != 0) T.middleCols<4>(4 * j) += Xinv(l, j) * transforms.middleCols<4>(4 * l);
    transforms = T;
    flat_weights = Wn;
}

}  // namespace hyperskin
