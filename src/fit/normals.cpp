// hyperskin: the rest normals to store so that the skin shows the input's normals. API and license in hyperskin.h.
// Engines turn a skinned normal by the blended 3x3 part of its joints (three.js: skinMatrix, then normalised), so
// the normal shown at frame k is normalize(M_k bind3 N) for the stored NORMAL N, M_k = sum_j w_j A_j^k. Where a
// bone's 3x3 part reflects (an affine fit of a folding surface, negative determinant), the input's NORMAL
// comes out turned by up to 180 degrees, while the positions are right. The stored N is free: fitting it to the
// input's normals over every frame changes no position.
#include "solve/solve_internal.h"

#include <Eigen/Dense>

#include <cmath>
#include <vector>

namespace hyperskin {

namespace {

// Mean angle in degrees between normalize(M_k n) and the input's normal at every frame (and at rest, shown with
// the still transforms), for vertex i.
struct VertexFrames {
    std::vector<Eigen::Matrix3d> M;   // per frame (and the rest last): the blended 3x3 part
    std::vector<Eigen::Vector3d> n;   // the input's unit normal there
    double meanAngle(const Eigen::Vector3d& normal) const {
        double sum = 0;
        for (size_t k = 0; k < M.size(); ++k) sum += angleDegrees(M[k] * normal, n[k]);
        return M.empty() ? 0.0 : sum / double(M.size());
    }
};

}  // namespace

Eigen::Matrix3Xf fitRestNormals(const AnimatedMesh& mesh, const Skinning& skinning) {
    const Eigen::Index V = mesh.rest.cols(), F = mesh.frames.rows() / 3;
    const Eigen::Index B = skinning.weights.rows();
    if (!hasFrameNormals(mesh) || skinning.weights.cols() != V || skinning.transforms.rows() != 3 * F ||
        skinning.transforms.cols() != 4 * B)
        return {};
    const Eigen::Matrix3d bind3 = mesh.bind.topLeftCorner<3, 3>();
    const double det = bind3.determinant();
    if (!std::isfinite(det) || std::abs(det) < 1e-12 * std::pow(bind3.norm(), 3)) return {};
    const Eigen::Matrix3d to_local = bind3.inverse();
    const bool has_still = skinning.still.rows() == 3 && skinning.still.cols() == skinning.transforms.cols();

    Eigen::Matrix3Xf stored(3, V);
    auto fitVertex = [&](int i) {
        VertexFrames frames;
        frames.M.reserve(size_t(F + 1));
        frames.n.reserve(size_t(F + 1));
        for (Eigen::Index k = 0; k <= F; ++k) {
            const Eigen::Vector3d target = k < F ? Eigen::Vector3d(mesh.frame_normals.block<3, 1>(3 * k, i).cast<double>())
                                                 : Eigen::Vector3d(mesh.rest_normals.col(i).cast<double>());
            if (!(target.squaredNorm() > 0.5)) continue;  // no direction there (zero normal)
            Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
            for (Eigen::SparseMatrix<double>::InnerIterator it(skinning.weights, i); it; ++it) {
                if (k < F)
                    M += it.value() * skinning.transforms.block<3, 3>(3 * k, 4 * it.row());
                else
                    M += it.value() * (has_still ? Eigen::Matrix3d(skinning.still.block<3, 3>(0, 4 * it.row()))
                                                 : Eigen::Matrix3d::Identity());
            }
            frames.M.push_back(M);
            frames.n.push_back(target);
        }
        // What the file stores now: the input's NORMAL, N = bind3^T r for the world rest normal r (r is
        // normalize(bind3^-T N)), which the skin turns as M bind3 N.
        const Eigen::Vector3d rest = mesh.rest_normals.col(i).cast<double>();
        const Eigen::Vector3d as_input = bind3 * (bind3.transpose() * rest);
        // Least squares sum_k |c_k M_k x - n_k|^2 for the world-space direction x = bind3 N, with c_k = 1 and with
        // c_k = 1 / |M_k| (where a bone scales, the frames it scales up would outweigh the others); the one of
        // the two and the input's NORMAL with the smallest mean angle.
        Eigen::Vector3d chosen = as_input;
        double best = frames.meanAngle(as_input);
        for (const bool scaled : {false, true}) {
            Eigen::Matrix3d normal_matrix = Eigen::Matrix3d::Zero();
            Eigen::Vector3d rhs = Eigen::Vector3d::Zero();
            for (size_t k = 0; k < frames.M.size(); ++k) {
                const double norm = frames.M[k].norm();
                const Eigen::Matrix3d M = scaled && norm > 0 ? Eigen::Matrix3d(frames.M[k] / norm) : frames.M[k];
                normal_matrix += M.transpose() * M;
                rhs += M.transpose() * frames.n[k];
            }
            const Eigen::Vector3d fitted = normal_matrix.ldlt().solve(rhs);
            if (!fitted.allFinite() || !(fitted.norm() > 0)) continue;
            const double angle = frames.meanAngle(fitted);
            if (angle < best) {
                best = angle;
                chosen = fitted;
            }
        }
        Eigen::Vector3d local = to_local * chosen;
        if (!(local.norm() > 0) || !local.allFinite()) local = bind3.transpose() * rest;
        stored.col(i) = local.norm() > 0 ? Eigen::Vector3f(local.normalized().cast<float>()) : Eigen::Vector3f::Zero();
    };
    parallelChunks(int(V), 256, [&](int, int begin, int end) {
        for (int i = begin; i < end; ++i) fitVertex(i);
    });
    return stored;
}

}  // namespace hyperskin
