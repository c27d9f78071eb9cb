// hyperskin: vertex correspondence between two files of the same mesh whose vertex order differs (tools such
// as gltfpack reorder and weld vertices). API and license in hyperskin.h.
#include "util/util.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <unordered_map>

namespace hyperskin {

namespace {

// Uniform grid over points for nearest-neighbour queries: cells of `cell` size, searched in growing shells.
struct Grid {
    static constexpr int kShells = 8;
    Eigen::Vector3d origin;
    double cell = 1;
    std::unordered_map<int64_t, std::vector<int>> cells;

    static int64_t key(int64_t x, int64_t y, int64_t z) { return (x * 73856093) ^ (y * 19349663) ^ (z * 83492791); }
    Eigen::Vector3i index(const Eigen::Vector3d& p) const {  // clamped: a far query must not overflow int
        return ((p - origin) / cell).array().floor().max(-1e9).min(1e9).cast<int>();
    }

    // min_cell: the queries' scale (their diagonal / sqrt(count)), for points that all but coincide.
    Grid(const Eigen::Matrix3Xf& points, double min_cell) {
        const Eigen::Vector3d lo = points.rowwise().minCoeff().cast<double>();
        const Eigen::Vector3d hi = points.rowwise().maxCoeff().cast<double>();
        origin = lo;
        // About two points per cell for a surface: cells of size diagonal / sqrt(count).
        cell = std::max({(hi - lo).norm() / std::max(1.0, std::sqrt(double(points.cols()))), min_cell, 1e-30});
        for (int i = 0; i < points.cols(); ++i) {
            const Eigen::Vector3i c = index(points.col(i).cast<double>());
            cells[key(c.x(), c.y(), c.z())].push_back(i);
        }
    }

    // Nearest point to p (ties: lowest index), searching shells of cells until no closer point can exist.
    int nearest(const Eigen::Matrix3Xf& points, const Eigen::Vector3d& p, double& distance) const {
        const Eigen::Vector3i c = index(p);
        int best = -1;
        double best_d2 = std::numeric_limits<double>::infinity();
        auto consider = [&](int i) {
            const double d2 = (points.col(i).cast<double>() - p).squaredNorm();
            if (d2 < best_d2 || (d2 == best_d2 && i < best)) best_d2 = d2, best = i;
        };
        // A few shells find it where the points are spread like the queries; past them (a query far from every
        // point) every point is compared, so no query costs more than one pass over the points.
        for (int shell = 0; shell <= kShells; ++shell) {
            for (int x = -shell; x <= shell; ++x)
                for (int y = -shell; y <= shell; ++y)
                    for (int z = -shell; z <= shell; ++z) {
                        if (std::max({std::abs(x), std::abs(y), std::abs(z)}) != shell) continue;
                        auto it = cells.find(key(c.x() + x, c.y() + y, c.z() + z));
                        if (it == cells.end()) continue;
                        for (int i : it->second) consider(i);
                    }
            // Every point outside the searched shells is at least shell * cell away.
            if (best >= 0 && std::sqrt(best_d2) <= shell * cell) {
                distance = std::sqrt(best_d2);
                return best;
            }
        }
        for (int i = 0; i < points.cols(); ++i) consider(i);
        distance = std::sqrt(best_d2);
        return best;
    }
};

}  // namespace

Status matchVertices(const Scene& reference, Scene& candidate, double* max_distance) {
    double worst = 0;
    if (candidate.meshes.size() < reference.meshes.size())
        return Status::error("candidate has " + std::to_string(candidate.meshes.size()) +
                             " mesh instance(s), expected at least " + std::to_string(reference.meshes.size()));
    for (size_t m = 0; m < reference.meshes.size(); ++m) {
        const AnimatedMesh& ref = reference.meshes[m];
        AnimatedMesh& cand = candidate.meshes[m];
        if (ref.rest.cols() == 0) continue;
        if (cand.rest.cols() == 0) return Status::error(cand.label + ": candidate has no vertices");
        // Positions at the first frame when both have one (both scenes are sampled at the same times):
        // a skinned candidate's rest may be in other units (gltfpack puts its dequantisation into the
        // inverse binds), its posed positions are not.
        const bool posed = ref.frames.rows() >= 3 && cand.frames.rows() >= 3;
        const Eigen::Matrix3Xf ref_points = posed ? Eigen::Matrix3Xf(ref.frames.topRows<3>()) : ref.rest;
        const Eigen::Matrix3Xf cand_points = posed ? Eigen::Matrix3Xf(cand.frames.topRows<3>()) : cand.rest;
        const Grid grid(cand_points, boundingDiagonal(ref_points) / std::sqrt(double(ref_points.cols())));
        std::vector<int> source(ref.rest.cols());
        for (int i = 0; i < ref.rest.cols(); ++i) {
            double d = 0;
            source[i] = grid.nearest(cand_points, ref_points.col(i).cast<double>(), d);
            if (source[i] < 0) return Status::error(cand.label + ": no candidate vertex near reference vertex " +
                                                    std::to_string(i));
            worst = std::max(worst, d);
        }
        AnimatedMesh matched = cand;
        matched.rest.resize(3, ref.rest.cols());
        if (cand.rest.cols() != cand_points.cols()) return Status::error(cand.label + ": inconsistent vertex counts");
        matched.frames.resize(cand.frames.rows(), ref.rest.cols());
        const bool still = cand.still.cols() == cand.rest.cols() && cand.still.cols() > 0;
        if (still) matched.still.resize(3, ref.rest.cols());
        const bool normals = hasFrameNormals(cand);
        matched.rest_normals.resize(3, normals ? ref.rest.cols() : 0);
        matched.frame_normals.resize(normals ? cand.frame_normals.rows() : 0, normals ? ref.rest.cols() : 0);
        for (int i = 0; i < ref.rest.cols(); ++i) {
            matched.rest.col(i) = cand.rest.col(source[i]);
            if (cand.frames.rows() > 0) matched.frames.col(i) = cand.frames.col(source[i]);
            if (still) matched.still.col(i) = cand.still.col(source[i]);
            if (normals) {
                matched.rest_normals.col(i) = cand.rest_normals.col(source[i]);
                matched.frame_normals.col(i) = cand.frame_normals.col(source[i]);
            }
        }
        matched.triangles = ref.triangles;
        cand = std::move(matched);
    }
    if (max_distance) *max_distance = worst;
    return Status{};
}

Status restoreVertexOrder(const std::vector<std::vector<uint32_t>>& vertex_order, Scene& candidate) {
    for (size_t m = 0; m < vertex_order.size() && m < candidate.meshes.size(); ++m) {
        const std::vector<uint32_t>& order = vertex_order[m];
        if (order.empty()) continue;
        AnimatedMesh& cand = candidate.meshes[m];
        const int V = int(cand.rest.cols());
        if (order.size() != size_t(V))
            return Status::error(cand.label + ": vertex order has " + std::to_string(order.size()) + " entries, expected " +
                                 std::to_string(V));
        std::vector<int> new_index(V, -1);
        for (int n = 0; n < V; ++n) {
            if (order[n] >= uint32_t(V) || new_index[order[n]] >= 0)
                return Status::error(cand.label + ": vertex order is not a permutation");
            new_index[order[n]] = n;
        }
        Eigen::Matrix3Xf rest(3, V), still(3, cand.still.cols() == V ? V : 0);
        Eigen::MatrixXf frames(cand.frames.rows(), cand.frames.cols() == V ? V : cand.frames.cols());
        const bool normals = hasFrameNormals(cand);
        Eigen::Matrix3Xf rest_normals(3, normals ? V : 0);
        Eigen::MatrixXf frame_normals(normals ? cand.frame_normals.rows() : 0, normals ? V : 0);
        for (int n = 0; n < V; ++n) {
            rest.col(order[n]) = cand.rest.col(n);
            if (cand.frames.cols() == V) frames.col(order[n]) = cand.frames.col(n);
            if (still.cols() == V) still.col(order[n]) = cand.still.col(n);
            if (normals) {
                rest_normals.col(order[n]) = cand.rest_normals.col(n);
                frame_normals.col(order[n]) = cand.frame_normals.col(n);
            }
        }
        cand.rest_normals = std::move(rest_normals);
        cand.frame_normals = std::move(frame_normals);
        if (cand.frames.cols() != V) frames = cand.frames;
        for (int e = 0; e < cand.triangles.size(); ++e) {
            int& index = cand.triangles.data()[e];
            if (index >= 0 && index < V) index = int(order[index]);
        }
        cand.rest = std::move(rest);
        cand.frames = std::move(frames);
        if (still.cols() == V) cand.still = std::move(still);
    }
    return Status{};
}

}  // namespace hyperskin
