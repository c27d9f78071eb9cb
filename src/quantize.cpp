// hyperskin: weights and joints -> integer streams with exact sums, then the transform refit.
// API and license in hyperskin.h.
#include "internal.h"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace hyperskin {

QuantizedSkin quantizeSkin(const AnimatedMesh& mesh, int weight_bits, Skinning& skinning) {
    const int V = int(skinning.weights.cols());
    const int B = int(skinning.weights.rows());
    const auto columns = weightColumns(skinning.weights);
    size_t K = 1;
    for (const auto& column : columns) K = std::max(K, column.size());
    const int slots = int((K + 3) / 4) * 4;  // one JOINTS_n/WEIGHTS_n set per 4 influences
    const int full = (1 << weight_bits) - 1;

    QuantizedSkin q;
    q.weight_bits = weight_bits;
    q.joints.setZero(slots, V);
    q.weights.setZero(slots, V);
    std::vector<std::vector<std::pair<int, double>>> rounded(V);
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
        std::vector<int> units(n);
        std::vector<std::pair<double, int>> remainder(n);
        int total = 0;
        for (int p = 0; p < n; ++p) {
            const double exact = column[p].second / sum * full;
            units[p] = int(std::floor(exact));
            remainder[p] = {exact - units[p], p};
            total += units[p];
        }
        std::stable_sort(remainder.begin(), remainder.end(), [](auto& a, auto& b) { return a.first > b.first; });
        for (int r = 0; total < full; ++r, ++total) units[remainder[r % n].second] += 1;
        int slot = 0;
        for (int p = 0; p < n; ++p) {
            if (units[p] == 0) continue;  // weights below half a unit vanish in storage
            q.joints(slot, i) = uint16_t(column[p].first);
            q.weights(slot, i) = uint16_t(units[p]);
            rounded[i].emplace_back(column[p].first, double(units[p]) / full);
            ++slot;
        }
    }
    // The transform solve for the stored weights absorbs most of the rounding error.
    skinning.weights = weightMatrix(rounded, B);
    solveTransforms(mesh, skinning.weights, skinning.transforms, skinning.rigid);
    return q;
}

}  // namespace hyperskin
