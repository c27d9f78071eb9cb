// hyperskin: runs the solve stages (steps 1-3, then the sparse refit). API and license in hyperskin.h.
// Based on: Liu, Tan, Deng, Gingold 2020, Hyperspectral Inverse Skinning; the refit alternates sparse
// weights and transforms as in Le & Deng 2012 (Smooth Skinning Decomposition) and Dem Bones.
#include "solve/solve_internal.h"

#include <omp.h>

#include <chrono>
#include <cmath>
#include <cstdio>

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
std::vector<std::vector<std::pair<int, double>>> clusterStart(const VertexTransformFits& fits,
                                                              const Eigen::VectorXd& fit_error, int B) {
    const int V = int(fit_error.size());
    std::vector<int> order(V);
    for (int i = 0; i < V; ++i) order[i] = i;
    std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return fit_error(a) < fit_error(b); });
    // The candidates are the better-fitted half. Their transforms are recomputed at each pass, a block at
    // a time in parallel, then read in candidate order (the same sums, so the same seeds, on any thread
    // count): storing them would take 12F x V/2 floats, twice the frames. Costs B + 2 fits per candidate,
    // a small part of the solve.
    const int n = std::max(std::min(V, B), V / 2);
    const VertexColumns candidates{[&](int i, Eigen::MatrixXf::ColXpr column) { fits.fit(i, column, false); },
                                   fits.rows(),
                                   {order.begin(), order.begin() + n}};
    // body(c, x): candidate c, x its column, in float as VertexTransformFits::fit writes it (the distances
    // are then summed in one fixed order, and the seeds do not depend on the blocking).
    auto forEachCandidate = [&](const std::function<void(int c, Eigen::MatrixXf::ConstColXpr x)>& body) {
        candidates.forEachBlock([&](int first, int count, const Eigen::MatrixXf& block) {
            for (int c = 0; c < count; ++c) body(first + c, block.col(c));
        });
    };
    Eigen::VectorXd mean = Eigen::VectorXd::Zero(fits.rows());
    forEachCandidate([&](int, Eigen::MatrixXf::ConstColXpr x) { mean += x.cast<double>(); });
    mean /= double(n);
    int pick = 0;  // the most typical vertex first
    double closest = std::numeric_limits<double>::infinity();
    forEachCandidate([&](int c, Eigen::MatrixXf::ConstColXpr x) {
        const double d = (x.cast<double>() - mean).squaredNorm();
        if (d < closest) closest = d, pick = c;
    });
    std::vector<Eigen::VectorXd> seeds;
    Eigen::VectorXd nearest = Eigen::VectorXd::Constant(n, std::numeric_limits<double>::infinity());
    for (int j = 0; j < B; ++j) {
        seeds.push_back(candidates.column(pick));
        if (j + 1 == B) break;  // the last pick needs no new distances
        double farthest = -1;
        forEachCandidate([&](int c, Eigen::MatrixXf::ConstColXpr x) {
            nearest(c) = std::min(nearest(c), (x.cast<double>() - seeds.back()).squaredNorm());
            if (nearest(c) > farthest) farthest = nearest(c), pick = c;
        });
    }
    std::vector<std::vector<std::pair<int, double>>> columns(V);
    parallelChunks(V, 256, [&](int, int begin, int end) {
        Eigen::MatrixXf x(fits.rows(), 1);
        for (int i = begin; i < end; ++i) {
            fits.fit(i, x.col(0), false);
            int best = 0;
            double best_d = std::numeric_limits<double>::infinity();
            for (int j = 0; j < B; ++j) {
                const double d = (x.col(0).cast<double>() - seeds[j]).squaredNorm();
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
    const Eigen::Index F = skinning.transforms.rows() / 3, R = skinning.target_weights.cols();
    const bool targets = hasTargets(skinning, F, V);
    for (int i = 0; i < skinning.weights.outerSize(); ++i) {
        const Eigen::Vector4d u = homogeneous(mesh.rest, i);
        for (Eigen::SparseMatrix<double>::InnerIterator it(skinning.weights, i); it; ++it)
            out.col(i).noalias() += it.value() * (skinning.transforms.middleCols<4>(4 * int(it.row())) * u);
        if (!targets) continue;
        // The targets' displacement at frame k, turned by the vertex's blended 3x3 part.
        const Eigen::MatrixXd t = Eigen::Map<const Eigen::MatrixXf>(skinning.targets.col(i).data(), 3, R).cast<double>();
        for (Eigen::Index k = 0; k < F; ++k) {
            Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
            for (Eigen::SparseMatrix<double>::InnerIterator it(skinning.weights, i); it; ++it)
                M += it.value() * skinning.transforms.block<3, 3>(3 * k, 4 * int(it.row()));
            out.block<3, 1>(3 * k, i) += M * (t * skinning.target_weights.row(k).transpose());
        }
    }
    return out;
}

double maxVertexError(const AnimatedMesh& mesh, const Skinning& skinning) {
    const Eigen::MatrixXd P = skinVertices(mesh, skinning) - mesh.frames.cast<double>();
    double worst = 0;
    for (int k = 0; k < P.rows() / 3; ++k) worst = std::max(worst, P.middleRows<3>(3 * k).colwise().norm().maxCoeff());
    return worst;
}

namespace {

// A weights + transforms pair of the normalised mesh with its squared error (infinity: not measured).
struct Fit {
    Eigen::SparseMatrix<double> weights;
    Eigen::MatrixXd transforms;
    double error = std::numeric_limits<double>::infinity();
    int bones() const { return int(transforms.cols() / 4); }
};

using Columns = std::vector<std::vector<std::pair<int, double>>>;

// What every solve stage of one mesh shares: the normalised mesh, step 1's vertex transforms, the
// settings, progress and warnings.
struct Solver {
    const AnimatedMesh& mesh;  // normalised (unit bounding-box diagonal)
    const SolveSettings& settings;
    const std::string& label;
    std::vector<std::string>* warnings;
    std::function<bool(const char*, int, double)> report;  // false: stop
    const VertexTransformFits& fits;  // step 1, a vertex at a time
    Eigen::VectorXd fit_error;
    mutable bool keep_going = true;  // false once the progress callback asked to stop
    int refit_iterations = settings.refit_iterations;  // the cap of wholeRefit (lower while searching)

    int V() const { return int(mesh.rest.cols()); }
    int F() const { return int(mesh.frames.rows() / 3); }

    void solveTransforms(const Columns& columns, int B, Eigen::MatrixXd& transforms) const {
        // Rigid bones: two Procrustes sweeps per refit iteration, not sweeps to convergence; the
        // alternation converges anyway, each step still lowers the error, and an iteration costs a
        // fraction of the time for nearly the same final error.
        constexpr int kRigidSweeps = 2;
        if (settings.rigid)
            solveRigidTransformsFromColumns(mesh, columns, B, transforms, kRigidSweeps);
        else
            solveTransformsFromColumns(mesh, columns, B, transforms);
    }

    // Squared error of vertex i alone.
    Eigen::VectorXd vertexErrors(const Columns& columns, const Eigen::MatrixXd& transforms) const {
        Eigen::VectorXd e(V());
        parallelChunks(V(), 256, [&](int, int begin, int end) {
            for (int i = begin; i < end; ++i) {
                Eigen::VectorXd p = -mesh.frames.col(i).cast<double>();
                const Eigen::Vector4d u = homogeneous(mesh.rest, i);
                for (auto [j, w] : columns[i]) p.noalias() += w * (transforms.middleCols<4>(4 * j) * u);
                e(i) = p.squaredNorm();
            }
        });
        return e;
    }

    // Puts `bones` where the error is largest: each takes the step-1 transform of the worst vertex
    // still unexplained, and the vertices that new bone alone would fit better count as explained,
    // so the next bone goes elsewhere. The worst vertex is assigned to its bone (a support for the
    // transform solve); the next weight solve hands the bone its neighbours.
    void seedBones(const std::vector<int>& bones, Columns& columns, Eigen::MatrixXd& transforms) const {
        Eigen::VectorXd e = vertexErrors(columns, transforms);
        for (int j : bones) {
            Eigen::Index worst = 0;
            e.maxCoeff(&worst);
            Eigen::MatrixXd seed = pointsToTransforms(fits.transform(int(worst)));
            if (settings.rigid) {
                makeRigid(seed);
                const Eigen::Vector3d x = mesh.rest.col(worst).cast<double>();
                for (int k = 0; k < F(); ++k)
                    seed.block<3, 1>(3 * k, 3) =
                        mesh.frames.block<3, 1>(3 * k, worst).cast<double>() - seed.block<3, 3>(3 * k, 0) * x;
            }
            transforms.middleCols<4>(4 * j) = seed;
            columns[worst] = {{j, 1.0}};
            parallelChunks(V(), 256, [&](int, int begin, int end) {
                for (int i = begin; i < end; ++i) {
                    const Eigen::VectorXd r = seed * homogeneous(mesh.rest, i) - mesh.frames.col(i).cast<double>();
                    e(i) = std::min(e(i), r.squaredNorm());
                }
            });
            e(worst) = 0;
        }
    }

    // How long a refine runs and how it reports: iterations first + 1 .. first + count, re-seeding
    // dead bones before iteration reseed_until, progress under `stage`.
    struct Span {
        int first, count, reseed_until;
        const char* stage;
    };
    Span wholeRefit() const { return {0, refit_iterations, refit_iterations / 2, "refit"}; }

    // Sparse refit: alternate <= K non-negative weights and the transform solve over the span, until the
    // relative improvement falls below the tolerance; returns the best iterate. Bones that lose every
    // vertex are re-seeded where the error is largest.
    Fit refine(Columns columns, Eigen::MatrixXd transforms, double error, int K, const Span& span) const;

    // Hard-assignment rounds (K = 1, k-means in the LBS error): each vertex to the bone that alone fits
    // it best, then the transforms for that assignment, until no vertex changes bone or `rounds` ran.
    void settleClusters(Columns& assignment, int B, Eigen::MatrixXd& transforms, int rounds) const {
        Eigen::SparseMatrix<double> hard = weightMatrix(assignment, B);
        for (int it = 0; it < rounds && keep_going; ++it) {
            solveWeights(mesh, transforms, 1, hard);
            Columns next = weightColumns(hard);
            const bool settled = next == assignment;
            assignment = std::move(next);
            solveTransforms(assignment, B, transforms);
            if (settled) break;
        }
    }

    // The second start of clusterFit: one bone for the whole mesh, then one bone at a time where the
    // error is largest (seedBones), each addition followed by one hard-assignment round, like the
    // cluster splitting of Le & Deng 2012. Returns one-hot weight columns and their transforms.
    Columns grownClusters(int B, Eigen::MatrixXd& transforms) const {
        Columns assignment(V(), {{0, 1.0}});
        solveTransforms(assignment, 1, transforms);
        for (int b = 1; b < B && keep_going; ++b) {
            transforms.conservativeResize(Eigen::NoChange, 4 * (b + 1));
            seedBones({b}, assignment, transforms);
            solveTransforms(assignment, b + 1, transforms);
            settleClusters(assignment, b + 1, transforms, 1);
        }
        return assignment;
    }

    // Two cluster starts, each settled by hard-assignment rounds and refined a few iterations; the one
    // with the lower error is refined to the end. Neither start wins everywhere (see clusterFit).
    Fit clusterFit(int B, int K) const;

    // Adds bones to a fit (seeded by seedBones) and refines: the warm start of the bone-count search.
    // Also solves B from scratch (clusterFit) and keeps the fit with the lower rounded error (returned
    // in Fit::error): growing alone leaves the old bones where fewer bones needed them, and the search
    // can then need more bones for the same budget than a solve from scratch.
    Fit grow(const Fit& from, int B, int K) const {
        Fit grown = growOnly(from, B, K);
        Fit scratch = clusterFit(B, std::min(K, B));
        grown.error = roundedError(grown);
        scratch.error = roundedError(scratch);
        return scratch.error < grown.error ? scratch : grown;
    }
    Fit growOnly(const Fit& from, int B, int K) const {
        Columns columns = weightColumns(from.weights);
        Eigen::MatrixXd transforms = from.transforms;
        transforms.conservativeResize(Eigen::NoChange, 4 * B);
        std::vector<int> added;
        for (int j = from.bones(); j < B; ++j) added.push_back(j);
        seedBones(added, columns, transforms);
        return refine(columns, transforms, std::numeric_limits<double>::infinity(), std::min(K, B), wholeRefit());
    }

    // Squared error once the weights are rounded to settings.weight_bits and the transforms refitted
    // (what the written file will show).
    double roundedError(const Fit& fit) const {
        if (settings.weight_bits <= 0) return squaredError(mesh, weightColumns(fit.weights), fit.transforms);
        Skinning copy;
        copy.weights = fit.weights;
        copy.transforms = fit.transforms;
        copy.rigid = settings.rigid;
        quantizeSkin(mesh, settings.weight_bits, copy);
        return squaredError(mesh, weightColumns(copy.weights), copy.transforms);
    }
};

Fit Solver::refine(Columns columns, Eigen::MatrixXd transforms, double error, int K, const Span& span) const {
    const int B = int(transforms.cols() / 4);
    Fit best{weightMatrix(columns, B), transforms, error};  // infinite error: the first iterate is taken
    Eigen::SparseMatrix<double> weights = best.weights;
    int rejected = 0;
    // Dense weights (K = B) keep their supports once settled, and there Anderson mixing of the transforms
    // speeds up the slow linear convergence of the alternation (see the comment at the end of the loop).
    const bool accelerate = K >= B;
    Anderson anderson;
    bool mixed = false;  // the current transforms are a mixed (extrapolated) point
    for (int it = span.first; it < span.first + span.count && keep_going; ++it) {
        solveWeights(mesh, transforms, K, weights);
        columns = weightColumns(weights);
        std::vector<int> dead;
        if (it < span.reseed_until) {
            std::vector<char> used(B, 0);
            for (const auto& column : columns)
                for (auto [j, w] : column) used[j] |= w > 0;
            for (int j = 0; j < B; ++j)
                if (!used[j]) dead.push_back(j);
            // A bone that lost all its vertices is put where the error is largest: the refit's own business, not
            // something the user can act on, so no warning.
            if (!dead.empty()) seedBones(dead, columns, transforms);
        }
        const bool reseeded = !dead.empty();
        Eigen::MatrixXd image = transforms;
        solveTransforms(columns, B, image);
        const double next = squaredError(mesh, columns, image);
        keep_going = report(span.stage, it + 1, next);
        if (!(next < best.error) && !reseeded) {
            transforms = best.transforms;
            weights = best.weights;
            if (mixed) {  // the extrapolation overshot: a plain step from the best iterate next
                anderson.reset();
                mixed = false;
                continue;
            }
            if (++rejected >= 3) break;
            continue;
        }
        const double previous = best.error;
        best = Fit{weightMatrix(columns, B), image, next};
        weights = best.weights;
        const bool stalled = std::isfinite(previous) && !(next < previous * (1 - settings.tolerance));
        if ((stalled && !reseeded) || next <= 1e-30 * double(V()) * F()) break;
        // No Anderson mixing here: the supports change between iterations, and mixed transforms are
        // rejected more often than they help, so mixing ends at a higher error.
        transforms = accelerate && !reseeded ? anderson.next(transforms, image) : image;
        mixed = accelerate && !reseeded;
        if (reseeded) anderson.reset();
    }
    return best;
}

Fit Solver::clusterFit(int B, int K) const {
    // Start 1, farthest-point seeds (clusterStart), spreads bones evenly over the kinds of motion; start 2,
    // grown one bone at a time (grownClusters), puts them where the error is. Neither gives the lower
    // E_RMS after the whole solve on every mesh, but after a few refit iterations the order of the two is
    // as a rule already that of the end, so both race kRaceIterations and only the leader is refined further.
    constexpr int kRaceIterations = 10;
    const Span whole = wholeRefit();
    const int race = std::min(kRaceIterations, whole.count);
    Fit leader;
    for (int start = 0; start < 2 && keep_going; ++start) {
        Eigen::MatrixXd transforms;
        Columns assignment;
        if (start == 0) {
            assignment = clusterStart(fits, fit_error, B);
            solveTransforms(assignment, B, transforms);
        } else {
            assignment = grownClusters(B, transforms);
        }
        // Converged clusters are a better start than a few rounds: the refit then starts nearer a good
        // minimum and ends at a lower error.
        settleClusters(assignment, B, transforms, 30);
        Fit fit = refine(assignment, transforms, std::numeric_limits<double>::infinity(), K,
                         {0, race, whole.reseed_until, start == 0 ? "cluster" : "grow"});
        if (fit.error < leader.error) leader = std::move(fit);
    }
    if (!keep_going || race >= whole.count) return leader;
    const double error = leader.error;
    return refine(weightColumns(leader.weights), std::move(leader.transforms), error, K,
                  {race, whole.count - race, whole.reseed_until, whole.stage});
}

// solveSkinning, step 1: what it cannot solve at all; V and F are the input's vertex and frame counts.
Status checkSolveInput(const AnimatedMesh& input, const SolveSettings& settings, int V, int F) {
    if (V < 1 || F < 1 || input.frames.cols() != V || input.frames.rows() != 3 * F)
        return Status::error(input.label + ": nothing to solve (" + std::to_string(V) + " vertices, " +
                             std::to_string(F) + " frames)");
    if (!input.rest.allFinite() || !input.frames.allFinite())
        return Status::error(input.label + ": positions are not finite");
    if (settings.bones < 1) return Status::error(input.label + ": bone count must be at least 1");
    if (!(settings.rms_error >= 0)) return Status::error(input.label + ": the error budget must be >= 0");
    return Status{};
}

// The stages multiply coordinates in float (squares, and products of squares in the normal matrices): a vertex
// some 1e8 rest diagonals away overflows them, and a diagonal near float's smallest normal number leaves nothing
// to resolve. Neither is a mesh animation at its own scale.
Status checkNormalisedScale(const std::string& label, const AnimatedMesh& mesh, const Normalisation& norm) {
    const double farthest = mesh.frames.cwiseAbs().maxCoeff();
    char number[32];
    if (!(farthest <= 1e8)) {
        std::snprintf(number, sizeof number, "%.3g", farthest);
        return Status::error(label + ": a frame puts a vertex " + number +
                             " rest-pose diagonals from the rest pose's centre; expected at most 1e8");
    }
    if (norm.scale < 1e-30) {
        std::snprintf(number, sizeof number, "%.3g", norm.scale);
        return Status::error(label + ": the rest pose's bounding-box diagonal is " + number +
                             "; expected at least 1e-30 (or 0: one point)");
    }
    return Status{};
}

// Bone count from the error budget (RMS <= max_error in the normalised mesh, whose diagonal is 1), on the error
// after weight rounding. Counts double from 1, each warm-started from the last fit by adding bones where the error
// is largest; then bisection between the last count that missed and the first that met the budget, again
// warm-started from the one that missed. About 2 log2(B) refits instead of B solves; assumes the error falls with
// the bone count. `count` is V F.
Fit fitToErrorBudget(Solver& solver, int B, double count) {
    const SolveSettings& settings = solver.settings;
    const double budget = settings.rms_error * settings.rms_error * count;
    // The counts visited are refitted a third of the iterations (less converged: the search may pick a count too
    // many, never too few); the chosen one is refitted to the end below.
    solver.refit_iterations = std::max(1, settings.refit_iterations / 3);
    int hi = 1;
    Fit fit = solver.clusterFit(1, 1);
    Fit miss;
    int lo = 0;
    double hi_error = fit.error = solver.roundedError(fit);  // every fit.error here is after rounding
    while (hi_error > budget && hi < B && solver.keep_going) {
        lo = hi;
        miss = fit;
        hi = std::min(B, 2 * hi);
        fit = solver.grow(miss, hi, std::min(settings.influences, hi));
        hi_error = fit.error;
    }
    if (hi_error > budget) {
        if (solver.warnings) {
            char text[200];
            std::snprintf(text, sizeof text, ": %d bones give RMS %.3g of the diagonal, above the budget %.3g", hi,
                          std::sqrt(hi_error / count), settings.rms_error);
            solver.warnings->push_back(solver.label + text);
        }
    } else {
        while (hi - lo > 1 && lo > 0 && solver.keep_going) {
            const int mid = (lo + hi) / 2;
            Fit candidate = solver.grow(miss, mid, std::min(settings.influences, mid));
            if (candidate.error <= budget) {
                hi = mid;
                fit = std::move(candidate);
            } else {
                lo = mid;
                miss = std::move(candidate);
            }
        }
    }
    solver.refit_iterations = settings.refit_iterations;
    if (solver.keep_going && solver.refit_iterations > 1) {
        const int k = std::min(settings.influences, fit.bones());
        Fit polished = solver.refine(weightColumns(fit.weights), fit.transforms,
                                     std::numeric_limits<double>::infinity(), k, solver.wholeRefit());
        polished.error = solver.roundedError(polished);
        if (!(fit.error < polished.error)) fit = std::move(polished);
    }
    return fit;
}

// Dense weights (K = B), two starts. The paper's steps 2 and 3 give the dense answer: the flat, then non-negative
// weights in its minimum-volume simplex. Its bones lie far outside the data and every vertex blends many of them;
// K < B weights cannot express that, and even dense weights then lose much to 8-bit rounding (a weight step moves a
// vertex by a share of its bones' spread, here large). The other start is clusters of similar vertex transforms,
// whose bones lie near the data. K < B uses the clusters; K = B tries both and keeps the one with the lower error
// after weight rounding to settings.weight_bits. `count` is V F; fills t.flat, t.simplex and t.refit.
Fit fitDenseWeights(Solver& solver, int B, int K, double count, SolveTimings& t) {
    const SolveSettings& settings = solver.settings;
    auto stage_start = Clock::now();
    SolveSettings flat_settings = settings;
    flat_settings.bones = B;
    flat_settings.progress = [&](const SolveProgress& p) {
        solver.keep_going = solver.keep_going && solver.report("flat", p.iteration, p.rms * p.rms * count);
        return solver.keep_going;
    };
    Eigen::MatrixXd dense, flat_transforms;
    solveHandleFlat(solver.mesh, solver.fits, solver.fit_error, flat_settings, flat_transforms, dense);
    t.flat = since(stage_start);

    stage_start = Clock::now();
    solveEnclosingSimplex(flat_transforms, dense);
    t.simplex = since(stage_start);
    const Columns columns = weightColumns(dense);
    const double error = squaredError(solver.mesh, columns, flat_transforms);
    solver.keep_going = solver.report("simplex", 0, error) && solver.keep_going;
    stage_start = Clock::now();
    // Dense weights (K = B) cost B times more per iteration and start from the converged flat, where the refit
    // only polishes, gaining a little over many slow iterations: a fifteenth of the iterations (20 of the default
    // 300) keeps most of that gain.
    const int polish = std::max(1, settings.refit_iterations / 15);
    Fit fit = solver.refine(columns, flat_transforms, error, K, {0, polish, polish / 2, "refit"});
    if (solver.keep_going) {
        Fit clustered = solver.clusterFit(B, K);
        // Written so that a NaN simplex start loses: where the animation is fitted to round-off by coincident
        // bones (a rigid motion with 2 bones), the shifted normal matrices of the flat weights are rounding noise
        // and the simplex of such weights may not be finite.
        if (!(solver.roundedError(fit) <= solver.roundedError(clustered))) fit = std::move(clustered);
    }
    t.refit = since(stage_start);
    return fit;
}

// Affine bones: the transforms for the final weights once more, now also turning each rest normal into its
// frame's (SurfaceNormals, computed only here): what positions leave free in a bone's 3x3 part is set as the
// surface turns, not by whatever the iterations left there. Only here: in the refit the normal rows would trade
// position error for normals at every iteration and stop it early. Kept where the position error grows by at most
// 0.1 % and a floor below (RMS), else tried with a hundredth of the weight (the cost falls with its square).
// Positions then barely move while the normals of a turning flat surface come out nearly exact; a fit that is
// almost exact in positions can exceed the allowance at the first weight and takes the second. `mesh` is the
// normalised `input`; `count` is V F.
void fitTransformsToNormals(const AnimatedMesh& input, const AnimatedMesh& mesh, const SolveSettings& settings,
                            double count, Fit& fit) {
    // The input's own normals where its animation moves them (a NORMAL target's normals need not be the
    // surface's: the Khronos AnimatedMorphCube's are not), else the surface's.
    SurfaceNormals normals;
    if (hasFrameNormals(input))
        normals.rest = input.rest_normals, normals.frames = input.frame_normals;
    else
        normals = surfaceNormals(mesh);
    const Columns columns = weightColumns(fit.weights);
    // Allowed on top: float round-off, or with rounded weights a tenth of what their rounding adds anyway (an
    // 8-bit weight step of 1/255 moves a vertex by about 1/255 of its bones' spread; 2^-(bits + 9) of the unit
    // diagonal is 7.6e-6 for 8 bits), enough for a fit that is exact in positions before the normals.
    const double floor_rms = settings.weight_bits > 0 ? std::ldexp(1.0, -(settings.weight_bits + 9)) : 1e-7;
    const double allowed = squaredError(mesh, columns, fit.transforms) * (1 + 1e-3) + floor_rms * floor_rms * count;
    for (const double weight : {1e-8, 1e-10}) {
        normals.weight = weight;
        Eigen::MatrixXd turned = fit.transforms;
        solveTransformsFromColumns(mesh, columns, fit.bones(), turned, &normals);
        if (squaredError(mesh, columns, turned) <= allowed) {
            fit.transforms = std::move(turned);
            break;
        }
    }
}

}  // namespace

Status solveSkinning(const AnimatedMesh& input, const SolveSettings& settings, Skinning& skinning,
                     SolveTimings* timings, std::vector<std::string>* warnings) {
    const int V = int(input.rest.cols());
    const int F = int(input.frames.rows() / 3);
    const Status checked = checkSolveInput(input, settings, V, F);
    if (!checked.ok) return checked;
    // The still pose (what engines show without animation) is solved as one more frame, whose transforms
    // become skinning.still (fitStillPose refits them to the stored weights): a pose that no key shows may lie
    // outside what the weights blend (node weights that use a target no clip animates), and engines would
    // then show it far off, many times the largest error at a key.
    if (input.still.cols() == V && input.still.allFinite()) {
        AnimatedMesh with_still = input;
        with_still.still.resize(3, 0);
        with_still.frames.conservativeResize(3 * (F + 1), Eigen::NoChange);
        with_still.frames.bottomRows<3>() = input.still;
        with_still.times.conservativeResize(F + 1);
        with_still.times(F) = 0;
        Status st = solveSkinning(with_still, settings, skinning, timings, warnings);
        if (st.ok) {
            skinning.still = skinning.transforms.bottomRows<3>();
            skinning.transforms.conservativeResize(3 * F, Eigen::NoChange);
        }
        return st;
    }
    const int B = std::min(settings.bones, V);
    if (B < settings.bones && warnings && settings.rms_error <= 0)
        warnings->push_back(input.label + ": " + std::to_string(settings.bones) + " bones requested but it has only " +
                            std::to_string(V) + " vertices; using " + std::to_string(B));
    const int K = std::max(1, std::min(settings.influences, B));
    omp_set_num_threads(threadCount(settings.threads));

    const auto start = Clock::now();
    SolveTimings local_timings;
    SolveTimings& t = timings ? *timings : local_timings;
    Normalisation norm;
    const AnimatedMesh mesh = normalised(input, norm);
    const Status scaled = checkNormalisedScale(input.label, mesh, norm);
    if (!scaled.ok) return scaled;
    const double count = double(V) * F;
    auto stage_start = Clock::now();
    const VertexTransformFits fits(mesh);
    Solver solver{mesh, settings, input.label, warnings, nullptr, fits, {}};
    solver.report = [&](const char* stage, int iteration, double squared_error) {
        if (!settings.progress) return true;
        SolveProgress p;
        p.stage = stage;
        p.iteration = iteration;
        p.rms = std::sqrt(squared_error / count) * norm.scale;
        p.seconds = since(start);
        return settings.progress(p);
    };

    // Step 1 (its transforms are recomputed where needed, see VertexTransformFits).
    solver.fit_error = fits.fitErrors();
    t.vertex = since(stage_start);
    solver.keep_going = solver.report("vertex", 0, solver.fit_error.squaredNorm() * F);

    Fit fit;
    if (settings.rms_error > 0) {
        stage_start = Clock::now();
        fit = fitToErrorBudget(solver, B, count);
        t.refit = since(stage_start);
    } else if (K == B && !settings.rigid && B > 1) {
        fit = fitDenseWeights(solver, B, K, count, t);
    } else {
        stage_start = Clock::now();
        fit = solver.clusterFit(B, K);
        t.refit = since(stage_start);
    }
    if (!settings.rigid && mesh.triangles.cols() > 0 && solver.keep_going)
        fitTransformsToNormals(input, mesh, settings, count, fit);
    skinning.weights = fit.weights;
    skinning.transforms = denormalised(fit.transforms, norm);
    skinning.still.resize(0, 0);
    skinning.rigid = settings.rigid;
    if (!skinning.transforms.allFinite())
        return Status::error(input.label + ": the solve produced non-finite transforms");
    return Status{};
}

}  // namespace hyperskin
