// hyperskin: runs the solve stages (steps 1-3, then the sparse refit). API and license in hyperskin.h.
// Based on: Liu, Tan, Deng, Gingold 2020, Hyperspectral Inverse Skinning; the refit alternates sparse
// weights and transforms as in Le & Deng 2012 (Smooth Skinning Decomposition) and Dem Bones.
#include "internal.h"

#include <omp.h>

#include <chrono>
#include <cmath>

namespace hyperskin {

namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

// The solver works on a centred copy scaled to unit bounding-box diagonal, so that tolerances and
// ridges mean the same for a mesh in centimetres or kilometres; transforms are mapped back at the end.
struct Normalisation {
    Eigen::Vector3d centre = Eigen::Vector3d::Zero();
    double scale = 1;
};

AnimatedMesh normalised(const AnimatedMesh& mesh, Normalisation& n) {
    Eigen::Vector3d lo = mesh.rest.rowwise().minCoeff().cast<double>(), hi = mesh.rest.rowwise().maxCoeff().cast<double>();
    n.centre = 0.5 * (lo + hi);
    n.scale = (hi - lo).norm();
    if (!(n.scale > 0)) n.scale = 1;
    AnimatedMesh out;
    out.rest = ((mesh.rest.cast<double>().colwise() - n.centre) / n.scale).cast<float>();
    out.frames.resize(mesh.frames.rows(), mesh.frames.cols());
    const int F = int(mesh.frames.rows() / 3);
    for (int k = 0; k < F; ++k)
        out.frames.middleRows<3>(3 * k) =
            ((mesh.frames.middleRows<3>(3 * k).cast<double>().colwise() - n.centre) / n.scale).cast<float>();
    out.triangles = mesh.triangles;
    out.times = mesh.times;
    out.clips = mesh.clips;
    return out;
}

// Bone j maps normalised rest u = (v - c)/s to normalised frame (p - c)/s: in world units
// p = s A (v - c)/s + s t + c  =>  A' = A, t' = s t + c - A c.
Eigen::MatrixXd denormalised(const Eigen::MatrixXd& transforms, const Normalisation& n) {
    Eigen::MatrixXd T = transforms;
    for (int r = 0; r < T.rows(); r += 3)
        for (int j = 0; j < T.cols(); j += 4) {
            const Eigen::Matrix3d A = T.block<3, 3>(r, j);
            T.block<3, 1>(r, j + 3) = n.scale * T.block<3, 1>(r, j + 3) + n.centre - A * n.centre;
        }
    return T;
}

// Start of the sparse refit when K < B: the dense simplex weights spread over many far-away bones and
// truncate badly, so bones start instead as clusters of similar vertex transforms (farthest-point seeds
// among the well-fitted vertices, then nearest-seed assignment), like the rigid-bone initialisations of
// Le & Deng 2012 and Kavan et al. 2010. Returns one-hot weight columns.
std::vector<std::vector<std::pair<int, double>>> clusterStart(const Eigen::MatrixXd& vertex_transforms,
                                                              const Eigen::VectorXd& fit_error, int B) {
    const int V = int(vertex_transforms.cols());
    std::vector<int> order(V);
    for (int i = 0; i < V; ++i) order[i] = i;
    std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return fit_error(a) < fit_error(b); });
    const int n = std::max(std::min(V, B), V / 2);
    Eigen::MatrixXd X(vertex_transforms.rows(), n);
    for (int c = 0; c < n; ++c) X.col(c) = vertex_transforms.col(order[c]);
    const Eigen::VectorXd mean = X.rowwise().mean();
    std::vector<Eigen::VectorXd> seeds;
    Eigen::Index pick = 0;
    (X.colwise() - mean).colwise().squaredNorm().minCoeff(&pick);  // the most typical vertex first
    Eigen::VectorXd nearest = Eigen::VectorXd::Constant(n, std::numeric_limits<double>::infinity());
    for (int j = 0; j < B; ++j) {
        seeds.push_back(X.col(pick));
        nearest = nearest.cwiseMin((X.colwise() - seeds.back()).colwise().squaredNorm().transpose());
        nearest.maxCoeff(&pick);
    }
    std::vector<std::vector<std::pair<int, double>>> columns(V);
    parallelChunks(V, 256, [&](int, int begin, int end) {
        for (int i = begin; i < end; ++i) {
            int best = 0;
            double best_d = std::numeric_limits<double>::infinity();
            for (int j = 0; j < B; ++j) {
                const double d = (vertex_transforms.col(i) - seeds[j]).squaredNorm();
                if (d < best_d) best_d = d, best = j;
            }
            columns[i] = {{best, 1.0}};
        }
    });
    return columns;
}

}  // namespace

Eigen::MatrixXd skinVertices(const AnimatedMesh& mesh, const Skinning& skinning) {
    const int V = int(mesh.rest.cols());
    Eigen::MatrixXd out = Eigen::MatrixXd::Zero(skinning.transforms.rows(), V);
    for (int i = 0; i < skinning.weights.outerSize(); ++i) {
        const Eigen::Vector4d u = homogeneous(mesh.rest, i);
        for (Eigen::SparseMatrix<double>::InnerIterator it(skinning.weights, i); it; ++it)
            out.col(i).noalias() += it.value() * (skinning.transforms.middleCols<4>(4 * int(it.row())) * u);
    }
    return out;
}

Status solveSkinning(const AnimatedMesh& input, const SolveSettings& settings, Skinning& skinning,
                     SolveTimings* timings, std::vector<std::string>* warnings) {
    const int V = int(input.rest.cols());
    const int F = int(input.frames.rows() / 3);
    if (V < 1 || F < 1 || input.frames.cols() != V || input.frames.rows() != 3 * F)
        return Status::error(input.label + ": nothing to solve (" + std::to_string(V) + " vertices, " +
                             std::to_string(F) + " frames)");
    if (!input.rest.allFinite() || !input.frames.allFinite())
        return Status::error(input.label + ": positions are not finite");
    if (settings.bones < 1) return Status::error(input.label + ": bone count must be at least 1");
    const int B = std::min(settings.bones, V);
    if (B < settings.bones && warnings)
        warnings->push_back(input.label + ": " + std::to_string(settings.bones) + " bones requested but it has only " +
                            std::to_string(V) + " vertices; using " + std::to_string(B));
    const int K = std::max(1, std::min(settings.influences, B));
    omp_set_num_threads(threadCount(settings.threads));

    const auto start = Clock::now();
    SolveTimings local_timings;
    SolveTimings& t = timings ? *timings : local_timings;
    Normalisation norm;
    const AnimatedMesh mesh = normalised(input, norm);
    const double count = double(V) * F;
    auto report = [&](const char* stage, int iteration, double squared_error) {
        if (!settings.progress) return true;
        SolveProgress p;
        p.stage = stage;
        p.iteration = iteration;
        p.rms = std::sqrt(squared_error / count) * norm.scale;
        p.seconds = since(start);
        return settings.progress(p);
    };

    // Step 1.
    auto stage_start = Clock::now();
    Eigen::MatrixXd vertex_transforms;
    Eigen::VectorXd fit_error;
    solveVertexTransforms(mesh, vertex_transforms, fit_error);
    t.vertex = since(stage_start);
    bool keep_going = report("vertex", 0, fit_error.squaredNorm() * F);

    // Two starts. The paper's steps 2 and 3 give the dense answer (K = B): the flat, then non-negative
    // weights in its minimum-volume simplex. Its bones lie far outside the data and every vertex blends
    // many of them; K < B weights cannot express that, and even dense weights then lose much to 8-bit
    // rounding (tentacle sample, 16 bones dense: E_RMS 0.04 with 16-bit weights, 4.9 with 8-bit). The
    // other start is clusters of similar vertex transforms (horse-gallop, 30 bones, K = 4: E_RMS 2.1
    // from clusters against 3.9 from the simplex). K < B uses the clusters; K = B tries both and keeps
    // the one with the lower error after weight rounding to settings.weight_bits.
    // Sparse refit: alternate <= K non-negative weights and the transform solve until the error stalls.
    // In: a start (weight columns, transforms, their error or infinity); out: the best iterate.
    auto refit = [&](std::vector<std::vector<std::pair<int, double>>> columns, Eigen::MatrixXd transforms,
                     double error, Eigen::SparseMatrix<double>& weights_out, Eigen::MatrixXd& transforms_out) {
    Eigen::SparseMatrix<double> weights = weightMatrix(columns, B);
    // Alternate weights and transforms; keep the best iterate.
    Eigen::MatrixXd best_transforms = transforms;
    Eigen::SparseMatrix<double> best_weights = weights;
    double best = error;  // infinity after the cluster start: its first sparse iterate is always taken
    // Dense weights (K = B) cost B times more per iteration and start from the converged flat, where
    // the refit only polishes (horse-gallop 30 bones: E_RMS 0.151 -> 0.139 over 100 iterations, 38 s):
    // a fifth of the iterations keeps most of that gain.
    const int refit_iterations = K == B ? std::max(1, settings.refit_iterations / 5) : settings.refit_iterations;
    const int reseed_until = refit_iterations / 2;
    int rejected = 0;
    for (int it = 0; it < refit_iterations && keep_going; ++it) {
        solveWeights(mesh, transforms, K, weights);
        columns = weightColumns(weights);
        // Bones that lost every vertex move to where the error is largest (that vertex's own transform).
        bool reseeded = false;
        if (it < reseed_until) {
            Eigen::VectorXd bone_weight = Eigen::VectorXd::Zero(B);
            for (const auto& column : columns)
                for (auto [j, w] : column) bone_weight(j) += w;
            std::vector<int> dead;
            for (int j = 0; j < B; ++j)
                if (bone_weight(j) == 0) dead.push_back(j);
            if (!dead.empty()) {
                Eigen::VectorXd vertex_error(V);
                for (int i = 0; i < V; ++i) {
                    Eigen::VectorXd p = Eigen::VectorXd::Zero(3 * F);
                    const Eigen::Vector4d u = homogeneous(mesh.rest, i);
                    for (auto [j, w] : columns[i]) p += w * (transforms.middleCols<4>(4 * j) * u);
                    vertex_error(i) = (p - mesh.frames.col(i).cast<double>()).squaredNorm();
                }
                for (int j : dead) {
                    Eigen::Index worst = 0;
                    vertex_error.maxCoeff(&worst);
                    transforms.middleCols<4>(4 * j) = pointsToTransforms(vertex_transforms.col(worst));
                    // Its neighbours are now explained: look elsewhere for the next dead bone.
                    vertex_error(worst) = 0;
                    columns[worst] = {{j, 1.0}};
                    reseeded = true;
                }
                if (warnings)
                    warnings->push_back(input.label + ": re-seeded " + std::to_string(dead.size()) +
                                        " bone(s) that lost all their vertices");
            }
        }
        Eigen::MatrixXd image = transforms;
        solveTransformsFromColumns(mesh, columns, B, image);
        const double next = squaredError(mesh, columns, image);
        keep_going = report("refit", it + 1, next);
        if (!(next < best) && !reseeded) {
            transforms = best_transforms;
            weights = best_weights;
            if (++rejected >= 3) break;
            continue;
        }
        const double previous = best;
        best = next;
        best_transforms = image;
        best_weights = weightMatrix(columns, B);
        weights = best_weights;
        const bool stalled = std::isfinite(previous) && !(best < previous * (1 - settings.tolerance));
        if ((stalled && !reseeded) || best <= 1e-30 * count) break;
        // No Anderson mixing here: the supports change between iterations, and mixed transforms were
        // rejected more often than they helped (horse-gallop 30 bones K=4: E_RMS 2.47 with, 2.07 without).
        transforms = image;
    }
    weights = best_weights;
    transforms = best_transforms;
    weights_out = weights;
    transforms_out = transforms;
    return best;
    };

    auto clusters = [&](Eigen::MatrixXd& transforms) {
        auto columns = clusterStart(vertex_transforms, fit_error, B);
        solveTransformsFromColumns(mesh, columns, B, transforms);
        // A few hard-assignment rounds (K = 1) settle the clusters before blending.
        Eigen::SparseMatrix<double> hard = weightMatrix(columns, B);
        for (int it = 0; it < 5; ++it) {
            solveWeights(mesh, transforms, 1, hard);
            solveTransformsFromColumns(mesh, weightColumns(hard), B, transforms);
        }
        return weightColumns(hard);
    };
    auto rounded_error = [&](const Eigen::SparseMatrix<double>& w, const Eigen::MatrixXd& tr) {
        if (settings.weight_bits <= 0) return squaredError(mesh, weightColumns(w), tr);
        Skinning copy{w, tr};
        quantizeSkin(mesh, settings.weight_bits, copy);
        return squaredError(mesh, weightColumns(copy.weights), copy.transforms);
    };

    Eigen::SparseMatrix<double> weights;
    Eigen::MatrixXd transforms;
    if (K == B) {
        stage_start = Clock::now();
        SolveSettings flat_settings = settings;
        flat_settings.bones = B;
        flat_settings.progress = [&](const SolveProgress& p) {
            return report("flat", p.iteration, p.rms * p.rms * count) && keep_going;
        };
        Eigen::MatrixXd dense, flat_transforms;
        solveHandleFlat(mesh, vertex_transforms, fit_error, flat_settings, flat_transforms, dense);
        t.flat = since(stage_start);

        stage_start = Clock::now();
        solveEnclosingSimplex(flat_transforms, dense);
        t.simplex = since(stage_start);
        const auto columns = weightColumns(dense);
        const double error = squaredError(mesh, columns, flat_transforms);
        keep_going = report("simplex", 0, error) && keep_going;
        stage_start = Clock::now();
        refit(columns, flat_transforms, error, weights, transforms);
    }
    if (K < B || (settings.weight_bits > 0 && keep_going)) {
        if (K < B) stage_start = Clock::now();
        Eigen::MatrixXd cluster_transforms;
        const auto columns = clusters(cluster_transforms);
        Eigen::SparseMatrix<double> cluster_weights;
        Eigen::MatrixXd refitted;
        refit(columns, cluster_transforms, std::numeric_limits<double>::infinity(), cluster_weights, refitted);
        if (K < B || rounded_error(cluster_weights, refitted) < rounded_error(weights, transforms)) {
            weights = cluster_weights;
            transforms = refitted;
        }
    }
    t.refit = since(stage_start);

    skinning.weights = weights;
    skinning.transforms = denormalised(transforms, norm);
    if (!skinning.transforms.allFinite())
        return Status::error(input.label + ": the solve produced non-finite transforms");
    return Status{};
}

}  // namespace hyperskin
