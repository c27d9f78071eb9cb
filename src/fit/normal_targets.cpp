// hyperskin: normal targets, morph targets that move NORMAL alone where the skin cannot turn the stored normals as
// the input's turn. API and license in stages.h.
//
// Engines add a skinned primitive's morph normals before the skin and turn the sum by the blended 3x3 part of its
// joints (glTF 2.0 "Morph Targets"; three.js morphnormal_vertex before skinnormal_vertex), so vertex i at frame k
// shows normalize(M_ki bind3 (N_i + sum_s v_ks g_si)). Where the skin's M does not turn N as the input's normal turns
// (a part of a bone's 3x3 block that positions leave free, a reflection, input normals that do not follow the
// surface), the rest normal N alone cannot follow; targets g with weights v per frame add what it lacks. The fit is
// linear in g for fixed v and in v for fixed g once each vertex-frame's scale c = 1 / |M bind3 x| is fixed at the
// current estimate x: alternating least squares in world space, where the error is seen, not in rest space, where
// M^-1 blows up what a collapsing bone hides.
#include "solve/solve_internal.h"

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <vector>

namespace hyperskin {

namespace {

constexpr int kIterations = 8;
// Ridge of a vertex's deltas, relative to the mean diagonal of its normal matrix: where M nearly collapses, an exact
// fit needs a huge delta, which the keys show right and the joints' interpolation between them turns far off.
constexpr double kRidge = 1e-6;
constexpr double kByteStep = 1.0 / 127, kShortStep = 1.0 / 32767;  // a normalized BYTE's and SHORT's step

// One instance's normals as the skin shows them: the shown 3x3 part M_ki bind3 and the input's normal n_ki.
struct Shown {
    const AnimatedMesh& mesh;
    const Skinning& skinning;
    Eigen::Matrix3d bind3;
    int F = 0;
    Eigen::Matrix3d matrix(int k, int i) const {
        Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
        for (Eigen::SparseMatrix<double>::InnerIterator it(skinning.weights, i); it; ++it)
            M += it.value() * skinning.transforms.block<3, 3>(3 * k, 4 * int(it.row()));
        return M * bind3;
    }
    Eigen::Vector3d input(int k, int i) const { return mesh.frame_normals.block<3, 1>(3 * k, i).cast<double>(); }
    Eigen::Vector3d rest(int i) const { return skinning.normals.col(i).cast<double>(); }
    // Whether vertex i has a direction at frame k, in the input and as stored.
    bool counts(int k, int i) const { return input(k, i).squaredNorm() > 0.5 && rest(i).squaredNorm() > 0.5; }
};

// Deltas and weights of S targets over the active vertices: D is 3S x A (column a: active vertex a's deltas, target s
// at rows 3s .. 3s + 2), W is F x S.
struct TargetSet {
    Eigen::MatrixXd D, W;
    Eigen::Vector3d stored(const Shown& shown, int i, int a, int k) const {
        if (W.cols() == 0) return shown.rest(i);
        return shown.rest(i) + Eigen::Map<const Eigen::MatrixXd>(D.col(a).data(), 3, W.cols()) * W.row(k).transpose();
    }
};

// Largest frame mean and largest angle, in degrees, over every vertex with a direction.
struct Angles {
    double frame_mean = 0, worst = 0;
    Eigen::VectorXd vertex_worst;  // per vertex, over the frames
};

// The angles with `set` on the active vertices and the rest normals alone on the others. Per chunk of vertices its
// frame sums, then summed in chunk order: the same result with any number of threads.
Angles measure(const Shown& shown, const std::vector<int>& active, const TargetSet& set) {
    const int V = int(shown.mesh.rest.cols()), F = shown.F;
    constexpr int kChunk = 256;
    std::vector<int> slot(size_t(V), -1);
    for (size_t a = 0; a < active.size(); ++a) slot[size_t(active[a])] = int(a);
    const int chunks = (V + kChunk - 1) / kChunk;
    std::vector<Eigen::MatrixXd> parts(static_cast<size_t>(chunks));  // per chunk: F x 3 (sum, count, largest)
    Angles out;
    out.vertex_worst = Eigen::VectorXd::Zero(V);
    parallelChunks(V, kChunk, [&](int c, int begin, int end) {
        Eigen::MatrixXd& part = parts[size_t(c)];
        part = Eigen::MatrixXd::Zero(F, 3);
        for (int i = begin; i < end; ++i)
            for (int k = 0; k < F; ++k) {
                if (!shown.counts(k, i)) continue;
                const int a = slot[size_t(i)];
                const Eigen::Vector3d x = a >= 0 ? set.stored(shown, i, a, k) : shown.rest(i);
                const double angle = angleDegrees(shown.matrix(k, i) * x, shown.input(k, i));
                part(k, 0) += angle;
                part(k, 1) += 1;
                part(k, 2) = std::max(part(k, 2), angle);
                out.vertex_worst(i) = std::max(out.vertex_worst(i), angle);
            }
    });
    Eigen::MatrixXd total = Eigen::MatrixXd::Zero(F, 3);
    for (const Eigen::MatrixXd& part : parts) {
        total.leftCols(2) += part.leftCols(2);
        total.col(2) = total.col(2).cwiseMax(part.col(2));
    }
    for (int k = 0; k < F; ++k) {
        if (total(k, 1) > 0) out.frame_mean = std::max(out.frame_mean, total(k, 0) / total(k, 1));
        out.worst = std::max(out.worst, total(k, 2));
    }
    return out;
}

// 1 / the length of the shown normal M x, the scale that makes the fit measure its direction.
double shownScale(const Eigen::Matrix3d& M, const Eigen::Vector3d& x) {
    return 1.0 / std::max((M * x).norm(), 1e-6);
}

// The top `count` principal frame directions (F x count, orthonormal) of E (F x n), by a randomized range finder with
// a fixed seed and two power iterations (Halko, Martinsson, Tropp 2011): the same start on every machine.
Eigen::MatrixXd principalFrames(const Eigen::MatrixXd& E, int count) {
    const Eigen::Index F = E.rows(), n = E.cols();
    const Eigen::Index width = std::min<Eigen::Index>(std::min(F, n), count + 8);
    const Eigen::MatrixXd omega = portableRandomMatrix(n, width, 0x2545F4914F6CDD1Dull);
    Eigen::MatrixXd Q = orthonormalColumns(E * omega);  // F x width
    for (int power = 0; power < 2; ++power) Q = orthonormalColumns(E * (E.transpose() * Q));
    const Eigen::MatrixXd small = Q.transpose() * E;  // width x n
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eigen(small * small.transpose());
    Eigen::MatrixXd frames = Eigen::MatrixXd::Zero(F, count);
    for (int j = 0; j < count && j < width; ++j) frames.col(j) = Q * eigen.eigenvectors().col(width - 1 - j);
    return frames;
}

// The world residual n - normalize(M N) of the active vertices, F x 3A, for the start.
Eigen::MatrixXd worldResidual(const Shown& shown, const std::vector<int>& active) {
    Eigen::MatrixXd E = Eigen::MatrixXd::Zero(shown.F, 3 * Eigen::Index(active.size()));
    parallelChunks(shown.F, 1, [&](int, int k, int) {
        for (size_t a = 0; a < active.size(); ++a) {
            const int i = active[a];
            if (!shown.counts(k, i)) continue;
            const Eigen::Vector3d turned = (shown.matrix(k, i) * shown.rest(i)).normalized();
            E.block<1, 3>(k, 3 * Eigen::Index(a)) = (shown.input(k, i) - turned).transpose();
        }
    });
    return E;
}

// Per active vertex, its deltas with the weights fixed: least squares sum_k |c M (N + D w_k) - n|^2, ridge included.
void fitDeltas(const Shown& shown, const std::vector<int>& active, TargetSet& set) {
    const int S = int(set.W.cols());
    parallelChunks(int(active.size()), 64, [&](int, int begin, int end) {
        Eigen::MatrixXd A(3 * S, 3 * S);
        Eigen::VectorXd y(3 * S);
        for (int a = begin; a < end; ++a) {
            const int i = active[size_t(a)];
            A.setZero();
            y.setZero();
            for (int k = 0; k < shown.F; ++k) {
                if (!shown.counts(k, i)) continue;
                const Eigen::Matrix3d M = shown.matrix(k, i);
                const double c = shownScale(M, set.stored(shown, i, a, k));
                const Eigen::Matrix3d H = c * c * (M.transpose() * M);
                const Eigen::Vector3d r = c * (M.transpose() * (shown.input(k, i) - c * (M * shown.rest(i))));
                for (int s = 0; s < S; ++s) {
                    y.segment<3>(3 * s) += set.W(k, s) * r;
                    for (int t = 0; t < S; ++t) A.block<3, 3>(3 * s, 3 * t) += (set.W(k, s) * set.W(k, t)) * H;
                }
            }
            const double ridge = kRidge * std::max(A.trace() / (3 * S), 1e-300) + 1e-300;
            A.diagonal().array() += ridge;
            const Eigen::VectorXd d = A.ldlt().solve(y);
            if (d.allFinite()) set.D.col(a) = d;
        }
    });
}

// Per frame, its weights with the deltas fixed: least squares over the active vertices.
void fitWeights(const Shown& shown, const std::vector<int>& active, TargetSet& set) {
    const int S = int(set.W.cols());
    parallelChunks(shown.F, 1, [&](int, int k, int) {
        Eigen::MatrixXd A = Eigen::MatrixXd::Zero(S, S);
        Eigen::VectorXd y = Eigen::VectorXd::Zero(S);
        for (size_t a = 0; a < active.size(); ++a) {
            const int i = active[a];
            if (!shown.counts(k, i)) continue;
            const Eigen::Matrix3d M = shown.matrix(k, i);
            const double c = shownScale(M, set.stored(shown, i, int(a), k));
            const Eigen::Map<const Eigen::MatrixXd> deltas(set.D.col(Eigen::Index(a)).data(), 3, S);
            const Eigen::MatrixXd J = c * M * deltas;
            A += J.transpose() * J;
            y += J.transpose() * (shown.input(k, i) - c * (M * shown.rest(i)));
        }
        A.diagonal().array() += 1e-9 * std::max(A.trace() / S, 1e-300) + 1e-300;
        const Eigen::VectorXd w = A.ldlt().solve(y);
        if (w.allFinite()) set.W.row(k) = w.transpose();
    });
}

// Each target scaled to the range [-1, 1] (its weights take the scale).
void normalise(TargetSet& set) {
    for (Eigen::Index s = 0; s < set.W.cols(); ++s) {
        const double largest = set.D.middleRows(3 * s, 3).cwiseAbs().maxCoeff();
        if (!(largest > 0)) continue;
        set.D.middleRows(3 * s, 3) /= largest;
        set.W.col(s) *= largest;
    }
}

// The deltas on multiples of `step`, the weights refitted to them.
TargetSet onGrid(const Shown& shown, const std::vector<int>& active, TargetSet set, double step) {
    set.D = (set.D / step).array().round().matrix() * step;
    fitWeights(shown, active, set);
    return set;
}

// The active vertices that the targets leave beyond `worst` at some frame and worse there than the rest normal alone
// left them get no deltas (a target only where it helps), and the weights are refitted to the others.
void dropHarmful(const Shown& shown, const std::vector<int>& active, const Angles& before, double worst,
                 TargetSet& set) {
    const Angles with = measure(shown, active, set);
    bool dropped = false;
    for (size_t a = 0; a < active.size(); ++a) {
        const int i = active[a];
        if (!(with.vertex_worst(i) > std::max(before.vertex_worst(i), worst))) continue;
        set.D.col(Eigen::Index(a)).setZero();
        dropped = true;
    }
    if (dropped) fitWeights(shown, active, set);
}

// S targets for the active vertices, from the principal frame directions of the world residual, as stored: scaled
// to [-1, 1], and with small_types on the normalized BYTE grid where that keeps the bounds or nearly the SHORT grid's
// angles (one large delta, where M nearly collapses, sets the scale and leaves the others few steps), else SHORT's.
TargetSet fitTargetSet(const Shown& shown, const std::vector<int>& active, const Eigen::MatrixXd& residual, int S,
                       const NormalTargetSettings& settings, const Angles& before, Angles& angles) {
    TargetSet set;
    set.W = principalFrames(residual, S);
    set.D = Eigen::MatrixXd::Zero(3 * S, Eigen::Index(active.size()));
    for (int iteration = 0; iteration < kIterations; ++iteration) {
        fitDeltas(shown, active, set);
        fitWeights(shown, active, set);
    }
    dropHarmful(shown, active, before, settings.worst, set);
    normalise(set);
    if (!settings.small_types) {
        angles = measure(shown, active, set);
        return set;
    }
    TargetSet bytes = onGrid(shown, active, set, kByteStep);
    const Angles byte_angles = measure(shown, active, bytes);
    if (byte_angles.frame_mean <= settings.tolerance && byte_angles.worst <= settings.worst) {
        angles = byte_angles;
        return bytes;
    }
    TargetSet shorts = onGrid(shown, active, set, kShortStep);
    angles = measure(shown, active, shorts);
    if (byte_angles.frame_mean <= 1.05 * angles.frame_mean + 0.05 && byte_angles.worst <= angles.worst + 1) {
        angles = byte_angles;
        return bytes;
    }
    return shorts;
}

}  // namespace

NormalFit fitNormals(const AnimatedMesh& mesh, const NormalTargetSettings& settings, Skinning& skinning) {
    skinning.normal_targets.resize(0, 0);
    skinning.normal_target_weights.resize(0, 0);
    skinning.normals = fitRestNormals(mesh, skinning);
    NormalFit fit;
    const Eigen::Index V = mesh.rest.cols();
    if (skinning.normals.cols() != V) return fit;
    const Shown shown{mesh, skinning, mesh.bind.topLeftCorner<3, 3>(), int(mesh.frames.rows() / 3)};
    const Angles before = measure(shown, {}, TargetSet());
    fit.frame_mean_before = fit.frame_mean_after = before.frame_mean;
    fit.max_before = fit.max_after = before.worst;
    auto within = [&](const Angles& a) { return a.frame_mean <= settings.tolerance && a.worst <= settings.worst; };
    if (!(settings.tolerance > 0) || settings.max_targets < 1 || within(before)) return fit;
    // Only the vertices beyond the tolerance at some frame get deltas.
    std::vector<int> active;
    for (int i = 0; i < int(V); ++i)
        if (before.vertex_worst(i) > settings.tolerance) active.push_back(i);
    const Eigen::MatrixXd residual = worldResidual(shown, active);
    TargetSet best;
    Angles best_angles = before;
    for (int S = 1; S <= std::min(settings.max_targets, shown.F); S *= 2) {
        Angles angles;
        TargetSet set = fitTargetSet(shown, active, residual, S, settings, before, angles);
        if (angles.frame_mean < best_angles.frame_mean) {
            best = std::move(set);
            best_angles = angles;
        }
        if (within(best_angles)) break;
    }
    const int S = int(best.W.cols());
    if (S == 0) return fit;
    skinning.normal_targets = Eigen::MatrixXf::Zero(3 * S, V);
    for (size_t a = 0; a < active.size(); ++a) {
        skinning.normal_targets.col(active[a]) = best.D.col(Eigen::Index(a)).cast<float>();
        fit.vertices += best.D.col(Eigen::Index(a)).cwiseAbs().maxCoeff() > 0;
    }
    skinning.normal_target_weights = best.W;
    fit.targets = S;
    fit.frame_mean_after = best_angles.frame_mean;
    fit.max_after = best_angles.worst;
    return fit;
}

}  // namespace hyperskin
