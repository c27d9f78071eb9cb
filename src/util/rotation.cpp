// hyperskin: the rotation nearest a 3x3 matrix. API and license in hyperskin.h.
#include "util/util.h"

#include <Eigen/SVD>

namespace hyperskin {

Eigen::Matrix3d projectToRotation(const Eigen::Matrix3d& M) {
    const Eigen::JacobiSVD<Eigen::Matrix3d> svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
    D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1 : 1;
    return svd.matrixU() * D * svd.matrixV().transpose();
}

}  // namespace hyperskin
