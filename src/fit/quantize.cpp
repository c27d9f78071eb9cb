// hyperskin: weights and joints -> integer streams with exact sums, then the transform refit.
// API and license in hyperskin.h.
#include "solve/solve_internal.h"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace hyperskin {

namespace {

// One vertex's stored weights: bones (its support, joints order) and integer units summing to `full`.
struct Units {
    std::vector<int> bones;
    std::vector<int> units;
};

// Moves single units between a vertex's bones while that lowers its squared error for the fixed transforms:
// nearest rounding ignores how the bones' positions differ, and a neighbouring lattice point often fits the
// frames better (coordinate descent on the integer simplex; the error can only fall).
void improveUnits(const AnimatedMesh& mesh, const Eigen::MatrixXd& transforms, int full, int i, Units& u) {
    const int n = int(u.bones.size());
    if (n < 2) return;
    // Y = the vertex's position under each bone, over all frames (3F x n); error(w) = |Y w - a|^2.
    const Eigen::Vector4d x = homogeneous(mesh.rest, i);
    Eigen::MatrixXd Y(transforms.rows(), n);
    for (int p = 0; p < n; ++p) Y.col(p) = transforms.middleCols<4>(4 * u.bones[p]) * x;
    const Eigen::MatrixXd Q = Y.transpose() * Y;
    const Eigen::VectorXd r = Y.transpose() * mesh.frames.col(i).cast<double>();
    Eigen::VectorXd w(n);
    for (int p = 0; p < n; ++p) w(p) = double(u.units[p]) / full;
    Eigen::VectorXd g = Q * w - r;  // half the gradient
    const double step = 1.0 / full;
    for (int round = 0; round < std::min(8 * full, 2000); ++round) {
        // The best single move of one unit from bone a to bone b: change 2 step (g_b - g_a) + step^2 d^T Q d.
        double best = -1e-15 * std::max(std::abs(r.sum()), 1e-300);
        int from = -1, to = -1;
        for (int a = 0; a < n; ++a) {
            if (u.units[a] == 0) continue;
            for (int b = 0; b < n; ++b) {
                if (b == a) continue;
                const double change = 2 * step * (g(b) - g(a)) + step * step * (Q(a, a) + Q(b, b) - 2 * Q(a, b));
                if (change < best) best = change, from = a, to = b;
            }
        }
        if (from < 0) break;
        u.units[from] -= 1;
        u.units[to] += 1;
        g += step * (Q.col(to) - Q.col(from));
    }
}

}  // namespace

QuantizedSkin quantizeSkin(const AnimatedMesh& mesh, int weight_bits, Skinning& skinning) {
    const int V = int(skinning.weights.cols());
    const int B = int(skinning.weights.rows());
    const auto columns = weightColumns(skinning.weights);
    size_t K = 1;
    for (const auto& column : columns) K = std::max(K, column.size());
    const int slots = int((K + 3) / 4) * 4;  // one JOINTS_n/WEIGHTS_n set per 4 influences
    const int full = (1 << weight_bits) - 1;

    std::vector<Units> stored(V);
    for (int i = 0; i < V; ++i) {
        // Largest influence first, so the streams read naturally and ties round the same way everywhere.
        auto column = columns[i];
        std::stable_sort(column.begin(), column.end(), [](auto& a, auto& b) { return a.second > b.second; });
        double sum = 0;
        for (auto& [j, w] : column) sum += w;
        if (column.empty() || !(sum > 0)) column = {{0, 1.0}}, sum = 1;
        // Largest remainder: floor every share, then give the missing units to the largest remainders,
        // so that every vertex sums to exactly 2^bits - 1 (the glTF rule for normalised weights).
        const int n = int(column.size());
        Units& u = stored[i];
        u.units.resize(n);
        std::vector<std::pair<double, int>> remainder(n);
        int total = 0;
        for (int p = 0; p < n; ++p) {
            u.bones.push_back(column[p].first);
            const double exact = column[p].second / sum * full;
            u.units[p] = int(std::floor(exact));
            remainder[p] = {exact - u.units[p], p};
            total += u.units[p];
        }
        std::stable_sort(remainder.begin(), remainder.end(), [](auto& a, auto& b) { return a.first > b.first; });
        for (int r = 0; total < full; ++r, ++total) u.units[remainder[r % n].second] += 1;
    }
    auto dequantised = [&] {
        std::vector<std::vector<std::pair<int, double>>> rounded(V);
        for (int i = 0; i < V; ++i)
            for (size_t p = 0; p < stored[i].bones.size(); ++p)
                if (stored[i].units[p] > 0) rounded[i].emplace_back(stored[i].bones[p], double(stored[i].units[p]) / full);
        return rounded;
    };
    const int F = int(mesh.frames.rows() / 3);
    const double count = double(std::max(1, V)) * std::max(1, F);
    QuantizedSkin q;
    q.weight_bits = weight_bits;
    q.rms_before_refit = std::sqrt(squaredError(mesh, dequantised(), skinning.transforms) / count);

    // Alternate: the transform solve for the stored weights absorbs most of the rounding error; then each
    // vertex moves units to the lattice point that fits the refitted bones best. Each half can only lower
    // the error, so the last iterate is the best. Six passes: the gain is large where rounding costs much
    // (dense weights) and small where it costs little (few influences).
    const bool have_frames = F > 0 && mesh.frames.cols() == V;
    for (int pass = 0; pass < (have_frames ? 6 : 1); ++pass) {
        if (pass > 0)
            parallelChunks(V, 256, [&](int, int begin, int end) {
                for (int i = begin; i < end; ++i) improveUnits(mesh, skinning.transforms, full, i, stored[i]);
            });
        skinning.weights = weightMatrix(dequantised(), B);
        solveTransforms(mesh, skinning.weights, skinning.transforms, skinning.rigid);
    }
    q.rms_after_refit = std::sqrt(squaredError(mesh, weightColumns(skinning.weights), skinning.transforms) / count);

    q.joints.setZero(slots, V);
    q.weights.setZero(slots, V);
    for (int i = 0; i < V; ++i) {
        // Largest stored weight first (units may have moved); weights that rounded to 0 are left out.
        std::vector<int> order(stored[i].bones.size());
        std::iota(order.begin(), order.end(), 0);
        std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return stored[i].units[a] > stored[i].units[b]; });
        int slot = 0;
        for (int p : order) {
            if (stored[i].units[p] == 0) continue;
            q.joints(slot, i) = uint16_t(stored[i].bones[p]);
            q.weights(slot, i) = uint16_t(stored[i].units[p]);
            ++slot;
        }
    }
    return q;
}

}  // namespace hyperskin
