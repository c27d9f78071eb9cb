// hyperskin: step 1, per-vertex affine transforms from one-ring least squares. API and license in hyperskin.h.
// Based on: Liu, Tan, Deng, Gingold 2020, Hyperspectral Inverse Skinning, section 4.1.
#include "solve/solve_internal.h"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <set>

namespace hyperskin {

namespace {

// One-ring neighbourhoods S_i = {i} + N(i) from the triangles. Vertices in no triangle borrow their
// nearest rest-pose neighbours, so that every vertex still gets an (affine, rank-limited) fit.
std::vector<std::vector<int>> oneRings(const AnimatedMesh& mesh) {
    const int V = int(mesh.rest.cols());
    std::vector<std::set<int>> rings(V);
    for (int t = 0; t < mesh.triangles.cols(); ++t)
        for (int e = 0; e < 3; ++e) {
            int a = mesh.triangles(e, t), b = mesh.triangles((e + 1) % 3, t);
            if (a == b) continue;
            rings[a].insert(b);
            rings[b].insert(a);
        }
    constexpr int kBorrowedNeighbours = 6;
    std::vector<std::vector<int>> result(V);
    for (int i = 0; i < V; ++i) {
        result[i].push_back(i);
        result[i].insert(result[i].end(), rings[i].begin(), rings[i].end());
        if (!rings[i].empty() || V == 1) continue;
        std::vector<std::pair<float, int>> nearest;
        for (int j = 0; j < V; ++j)
            if (j != i) nearest.emplace_back((mesh.rest.col(j) - mesh.rest.col(i)).squaredNorm(), j);
        int n = std::min<int>(kBorrowedNeighbours, int(nearest.size()));
        std::partial_sort(nearest.begin(), nearest.begin() + n, nearest.end());
        for (int q = 0; q < n; ++q) result[i].push_back(nearest[q].second);
    }
    return result;
}

}  // namespace

VertexTransformFits::VertexTransformFits(const AnimatedMesh& mesh) : mesh_(mesh), rings_(oneRings(mesh)) {
    const int V = int(mesh.rest.cols());
    centres_.resize(3, V);
    pseudo_inverses_.resize(16, V);
    parallelChunks(V, 256, [&](int, int begin, int end) {
        for (int i = begin; i < end; ++i) {
            const std::vector<int>& ring = rings_[i];
            // Centre the one-ring so the 4x4 Gram matrix is well conditioned at any mesh offset.
            Eigen::Vector3d centre = Eigen::Vector3d::Zero();
            for (int j : ring) centre += mesh.rest.col(j).cast<double>();
            centre /= double(ring.size());
            Eigen::Matrix4d G = Eigen::Matrix4d::Zero();
            for (int j : ring) {
                Eigen::Vector4d u;
                u << mesh.rest.col(j).cast<double>() - centre, 1.0;
                G += u * u.transpose();
            }
            // Thresholded pseudo-inverse: planar one-rings are rank 3 and keep the minimum-norm fit.
            Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> eig(G);
            const double largest = eig.eigenvalues().cwiseAbs().maxCoeff();
            Eigen::Vector4d inv_values = Eigen::Vector4d::Zero();
            for (int q = 0; q < 4; ++q)
                if (eig.eigenvalues()(q) > 1e-10 * largest) inv_values(q) = 1.0 / eig.eigenvalues()(q);
            const Eigen::Matrix4d G_pinv = eig.eigenvectors() * inv_values.asDiagonal() * eig.eigenvectors().transpose();
            centres_.col(i) = centre;
            pseudo_inverses_.col(i) = Eigen::Map<const Eigen::Matrix<double, 16, 1>>(G_pinv.data());
        }
    });
}

double VertexTransformFits::fit(int i, Eigen::Ref<Eigen::VectorXf> column, bool with_error) const {
    const AnimatedMesh& mesh = mesh_;
    const int F = int(mesh.frames.rows() / 3);
    const std::vector<int>& ring = rings_[size_t(i)];
    const Eigen::Vector3d centre = centres_.col(i);
    const Eigen::Matrix4d G_pinv = Eigen::Map<const Eigen::Matrix4d>(pseudo_inverses_.col(i).data());
    // Undo the centring: T [v; 1] = Tc [v - centre; 1].
    Eigen::Matrix4d uncentre = Eigen::Matrix4d::Identity();
    uncentre.block<3, 1>(0, 3) = -centre;
    double residual = 0;
    for (int k = 0; k < F; ++k) {
        Eigen::Matrix<double, 3, 4> P = Eigen::Matrix<double, 3, 4>::Zero();
        for (int j : ring) {
            Eigen::Vector4d u;
            u << mesh.rest.col(j).cast<double>() - centre, 1.0;
            P += mesh.frames.block<3, 1>(3 * k, j).cast<double>() * u.transpose();
        }
        const Eigen::Matrix<double, 3, 4> Tc = P * G_pinv;
        for (size_t q = 0; with_error && q < ring.size(); ++q) {
            const int j = ring[q];
            Eigen::Vector4d u;
            u << mesh.rest.col(j).cast<double>() - centre, 1.0;
            residual += (Tc * u - mesh.frames.block<3, 1>(3 * k, j).cast<double>()).squaredNorm();
        }
        const Eigen::Matrix<double, 3, 4> T = Tc * uncentre;
        column.segment<12>(12 * k) = Eigen::Map<const Eigen::Matrix<double, 12, 1>>(T.data()).cast<float>();
    }
    return with_error ? std::sqrt(residual / double(F * ring.size())) : 0.0;
}

Eigen::VectorXd VertexTransformFits::transform(int i) const {
    Eigen::MatrixXf column(rows(), 1);
    fit(i, column.col(0), false);
    return column.col(0).cast<double>();
}

Eigen::VectorXd VertexTransformFits::fitErrors() const {
    const int V = int(mesh_.rest.cols());
    Eigen::VectorXd errors(V);
    parallelChunks(V, 256, [&](int, int begin, int end) {
        Eigen::VectorXf column(12 * (mesh_.frames.rows() / 3));
        for (int i = begin; i < end; ++i) errors(i) = fit(i, column);
    });
    return errors;
}

void VertexColumns::forEachBlock(const std::function<void(int first, int n, const Eigen::MatrixXf& block)>& body) const {
    constexpr int kBlock = 256;
    Eigen::MatrixXf block(rows, kBlock);
    for (int first = 0; first < count(); first += kBlock) {
        const int n = std::min(kBlock, count() - first);
        parallelChunks(n, 16, [&](int, int begin, int end) {
            for (int c = begin; c < end; ++c) fill(vertices[size_t(first + c)], block.col(c));
        });
        body(first, n, block);
    }
}

Eigen::VectorXd VertexColumns::column(int c) const {
    Eigen::MatrixXf one(rows, 1);
    fill(vertices[size_t(c)], one.col(0));
    return one.col(0).cast<double>();
}

void solveVertexTransforms(const AnimatedMesh& mesh, Eigen::MatrixXf& vertex_transforms, Eigen::VectorXd& fit_error) {
    const int V = int(mesh.rest.cols());
    const int F = int(mesh.frames.rows() / 3);
    const VertexTransformFits fits(mesh);
    vertex_transforms.setZero(12 * F, V);
    fit_error.setZero(V);
    parallelChunks(V, 256, [&](int, int begin, int end) {
        for (int i = begin; i < end; ++i) fit_error(i) = fits.fit(i, vertex_transforms.col(i));
    });
}

}  // namespace hyperskin
