// hyperskin: small helpers shared by every stage of the library (not installed). API and license in hyperskin.h.
#pragma once

#include <hyperskin/hyperskin.h>

#include <Eigen/Geometry>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <utility>
#include <vector>

namespace hyperskin {


// A name from the input as messages show it: whole up to `limit` bytes, else its start (cut at a UTF-8 character
// boundary) and "...", so that a megabyte-long name cannot flood the terminal.
inline std::string clippedName(const std::string& name, size_t limit = 80) {
    if (name.size() <= limit) return name;
    size_t end = limit - 3;
    while (end > 0 && (static_cast<unsigned char>(name[end]) & 0xC0) == 0x80) --end;
    return name.substr(0, end) + "...";
}

// A message about the file at `path`, naming it once in front: a message that starts with the path keeps it, one
// that starts with the file's base name (as the importer names it) gets the path as given instead.
inline std::string aboutFile(const std::string& path, const std::string& message) {
    if (path.empty() || message.rfind(path, 0) == 0) return message;
    const std::string base = std::filesystem::path(path).filename().string() + ": ";
    if (message.rfind(base, 0) == 0) return path + ": " + message.substr(base.size());
    return path + ": " + message;
}

// Number of worker threads for a `threads` setting (0 = all cores).
int threadCount(int threads);

// Runs body(begin, end) over [0, count) in fixed chunks of `chunk` items, in parallel. The chunks do not
// depend on the thread count, so a reduction summed per chunk and then over chunks in order gives
// byte-identical results with any number of threads.
void parallelChunks(int count, int chunk, const std::function<void(int chunk_index, int begin, int end)>& body);

// Diagonal of the points' bounding box (0 for none), in double.
inline double boundingDiagonal(const Eigen::Matrix3Xf& points) {
    if (points.cols() == 0) return 0.0;
    return (points.rowwise().maxCoeff().cast<double>() - points.rowwise().minCoeff().cast<double>()).norm();
}

// Angle in degrees between directions a and b (atan2 of |a x b| and a . b: exact for small angles, where acos of a
// rounded cosine is not).
inline double angleDegrees(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
    return std::atan2(a.cross(b).norm(), a.dot(b)) * 180 / M_PI;
}

// Whether the skinning has morph targets (residual targets, key corrections) that fit `frames` frames of `vertices`
// vertices: one 3 x V block per target, one weight per frame and target.
inline bool hasTargets(const Skinning& skinning, Eigen::Index frames, Eigen::Index vertices) {
    const Eigen::Index R = skinning.target_weights.cols();
    return R > 0 && skinning.target_weights.rows() == frames && skinning.targets.rows() == 3 * R &&
           skinning.targets.cols() == vertices;
}

// Target r's weight where no clip plays (Skinning::target_defaults; 0 where it has none).
inline double targetDefault(const Skinning& skinning, Eigen::Index r) {
    return r >= 0 && r < skinning.target_defaults.size() ? skinning.target_defaults(r) : 0.0;
}

// The rotation nearest M (polar factor with det +1).
Eigen::Matrix3d projectToRotation(const Eigen::Matrix3d& M);

// For the randomized range finders' starts (util/range_finder.cpp): a rows x cols matrix of uniform values in
// [-0.5, 0.5), column by column from splitmix64 with state `seed`, the same on every machine (unlike
// std::normal_distribution); and an orthonormal basis of A's columns (Householder QR's Q, A.rows() x A.cols()).
Eigen::MatrixXd portableRandomMatrix(Eigen::Index rows, Eigen::Index cols, uint64_t seed);
Eigen::MatrixXd orthonormalColumns(const Eigen::MatrixXd& A);

// Homogeneous rest point [v; 1] of vertex i.
inline Eigen::Vector4d homogeneous(const Eigen::Matrix3Xf& rest, int i) {
    return Eigen::Vector4d(rest(0, i), rest(1, i), rest(2, i), 1.0);
}

}  // namespace hyperskin
