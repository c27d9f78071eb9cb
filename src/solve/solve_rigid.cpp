// hyperskin: the transform solve for rigid bones (rotation + translation). API and license in hyperskin.h.
// Based on: Le & Deng 2012, Smooth Skinning Decomposition with Rigid Bones, section 4.2: with the other
// bones fixed, one bone's best rigid transform is a weighted Procrustes (Kabsch) problem.
#include "solve/solve_internal.h"

#include <Eigen/LU>
#include <Eigen/SVD>

#include <algorithm>

namespace hyperskin {

void makeRigid(Eigen::MatrixXd& transforms) {
    for (int r = 0; r + 3 <= transforms.rows(); r += 3)
        for (int c = 0; c + 4 <= transforms.cols(); c += 4)
            transforms.block<3, 3>(r, c) = projectToRotation(transforms.block<3, 3>(r, c));
}

void solveRigidTransformsFromColumns(const AnimatedMesh& mesh,
                                     const std::vector<std::vector<std::pair<int, double>>>& columns, int bones,
                                     Eigen::MatrixXd& transforms, int sweeps) {
    const int V = int(mesh.rest.cols());
    const int F = int(mesh.frames.rows() / 3);
    if (transforms.rows() != 3 * F || transforms.cols() != 4 * bones) {
        transforms.resize(3 * F, 4 * bones);
        for (int k = 0; k < F; ++k)
            for (int j = 0; j < bones; ++j) transforms.block<3, 4>(3 * k, 4 * j).setIdentity();
    }
    makeRigid(transforms);

    // Each bone's vertices with their weights (support lists, in vertex order).
    std::vector<std::vector<std::pair<int, double>>> support(bones);
    for (int i = 0; i < V; ++i)
        for (auto [j, w] : columns[i])
            if (w > 0) support[j].emplace_back(i, w);
    const Eigen::Matrix3Xd rest = mesh.rest.cast<double>();

    // Frames are independent: each runs its own sweeps over the bones.
    parallelChunks(F, 1, [&](int, int begin, int end) {
        Eigen::Matrix3Xd residual(3, V);
        for (int k = begin; k < end; ++k) {
            // residual = frame - LBS of all bones.
            residual = mesh.frames.middleRows<3>(3 * k).cast<double>();
            for (int i = 0; i < V; ++i)
                for (auto [j, w] : columns[i])
                    residual.col(i) -= w * (transforms.block<3, 3>(3 * k, 4 * j) * rest.col(i) +
                                            transforms.block<3, 1>(3 * k, 4 * j + 3));
            double before = residual.squaredNorm();
            for (int sweep = 0; sweep < sweeps; ++sweep) {
                for (int j = 0; j < bones; ++j) {
                    if (support[j].empty()) continue;
                    const Eigen::Matrix3d R0 = transforms.block<3, 3>(3 * k, 4 * j);
                    const Eigen::Vector3d t0 = transforms.block<3, 1>(3 * k, 4 * j + 3);
                    // Targets q_i = (residual_i + w T_j x_i) / w with weights w^2:
                    //   sum w^2 q = sum w (residual + w T_j x), H = sum w^2 (q - qbar)(x - xbar)^T.
                    double s = 0;
                    Eigen::Vector3d xbar = Eigen::Vector3d::Zero(), qbar = Eigen::Vector3d::Zero();
                    for (auto [i, w] : support[j]) {
                        const Eigen::Vector3d target = residual.col(i) + w * (R0 * rest.col(i) + t0);
                        s += w * w;
                        xbar += w * w * rest.col(i);
                        qbar += w * target;
                    }
                    if (!(s > 0)) continue;
                    xbar /= s;
                    qbar /= s;
                    Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
                    for (auto [i, w] : support[j]) {
                        const Eigen::Vector3d target = residual.col(i) + w * (R0 * rest.col(i) + t0);
                        H += (target - w * qbar) * (w * (rest.col(i) - xbar)).transpose();
                    }
                    // Degenerate H (one vertex, or a line of them): keep the previous rotation's part.
                    const Eigen::Matrix3d R = projectToRotation(H + 1e-12 * std::max(H.norm(), 1e-300) * R0);
                    const Eigen::Vector3d t = qbar - R * xbar;
                    for (auto [i, w] : support[j])
                        residual.col(i) -= w * ((R - R0) * rest.col(i) + (t - t0));
                    transforms.block<3, 3>(3 * k, 4 * j) = R;
                    transforms.block<3, 1>(3 * k, 4 * j + 3) = t;
                }
                // Block coordinate descent converges linearly: stop once a sweep gains little.
                const double after = residual.squaredNorm();
                if (!(after < before * (1 - 1e-6))) break;
                before = after;
            }
        }
    });
}

}  // namespace hyperskin
