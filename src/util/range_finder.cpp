// hyperskin: the random start and orthonormalisation of the randomized range finders (fit/residual.cpp,
// fit/normal_targets.cpp). API and license in hyperskin.h.
#include "util/util.h"

#include <Eigen/QR>

namespace hyperskin {

Eigen::MatrixXd portableRandomMatrix(Eigen::Index rows, Eigen::Index cols, uint64_t seed) {
    Eigen::MatrixXd omega(rows, cols);
    uint64_t state = seed;
    for (Eigen::Index c = 0; c < cols; ++c)
        for (Eigen::Index r = 0; r < rows; ++r) {
            state += 0x9E3779B97F4A7C15ull;
            uint64_t z = state;
            z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
            z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
            z ^= z >> 31;
            omega(r, c) = double(z >> 11) / double(1ull << 53) - 0.5;
        }
    return omega;
}

Eigen::MatrixXd orthonormalColumns(const Eigen::MatrixXd& A) {
    Eigen::HouseholderQR<Eigen::MatrixXd> qr(A);
    return Eigen::MatrixXd(qr.householderQ() * Eigen::MatrixXd::Identity(A.rows(), A.cols()));
}

}  // namespace hyperskin
