// hyperskin tests: step 1, per-vertex affine transforms from one-ring least squares (solveVertexTransforms).
// API and license in include/hyperskin/hyperskin.h.
#include "support/helpers.h"
#include "gltf/codecs.h"
#include "gltf/document.h"
#include "solve/solve_internal.h"

#include <cstdio>
#include <set>
#include <vector>

namespace hyperskin::test {
namespace {

// S_i = {i} + the vertices that share a triangle with i, as the paper defines the one-ring.
std::vector<std::vector<int>> oneRings(const AnimatedMesh& mesh) {
    std::vector<std::set<int>> rings(mesh.rest.cols());
    for (int t = 0; t < mesh.triangles.cols(); ++t)
        for (int e = 0; e < 3; ++e) {
            int a = mesh.triangles(e, t), b = mesh.triangles((e + 1) % 3, t);
            rings[a].insert(b);
            rings[b].insert(a);
        }
    std::vector<std::vector<int>> out(rings.size());
    for (size_t i = 0; i < rings.size(); ++i) {
        out[i].push_back(int(i));
        out[i].insert(out[i].end(), rings[i].begin(), rings[i].end());
    }
    return out;
}

// Frame k's 3x4 transform of vertex i: 12 numbers per frame, column-major.
Eigen::Matrix<double, 3, 4> vertexTransform(const Eigen::MatrixXf& vertex_transforms, int i, int k) {
    return Eigen::Map<const Eigen::Matrix<float, 3, 4>>(vertex_transforms.col(i).data() + 12 * k).cast<double>();
}

// The bone that alone drives vertex i (weight 1), or -1.
int soleBone(const Skinning& truth, int i) {
    int bone = -1, count = 0;
    for (Eigen::SparseMatrix<double>::InnerIterator it(truth.weights, i); it; ++it)
        if (it.value() != 0) bone = int(it.row()), ++count;
    if (count != 1) return -1;
    return truth.weights.coeff(bone, i) == 1.0 ? bone : -1;
}

// An n x n grid (spacing 0.1) in the plane spanned by the orthonormal u, v through `origin`, two triangles
// per cell, animated by one affine map per frame (so every one-ring is fitted exactly in its plane).
AnimatedMesh makeGrid(int n, const Eigen::Vector3d& origin, const Eigen::Vector3d& u, const Eigen::Vector3d& v,
                      int frames, std::vector<Eigen::Matrix<double, 3, 4>>* truth) {
    AnimatedMesh mesh;
    mesh.label = "grid";
    mesh.rest.resize(3, n * n);
    for (int r = 0; r < n; ++r)
        for (int c = 0; c < n; ++c) mesh.rest.col(r * n + c) = (origin + 0.1 * c * u + 0.1 * r * v).cast<float>();
    std::vector<Eigen::Vector3i> tris;
    for (int r = 0; r + 1 < n; ++r)
        for (int c = 0; c + 1 < n; ++c) {
            int a = r * n + c, b = a + 1, d = a + n, e = d + 1;
            tris.emplace_back(a, b, e);
            tris.emplace_back(a, e, d);
        }
    mesh.triangles.resize(3, int(tris.size()));
    for (size_t t = 0; t < tris.size(); ++t) mesh.triangles.col(int(t)) = tris[t];
    mesh.frames.resize(3 * frames, n * n);
    mesh.times.resize(frames);
    if (truth) truth->clear();
    for (int k = 0; k < frames; ++k) {
        Eigen::Matrix<double, 3, 4> T = rigid({1, 2, 3}, 0.3 * (k + 1), {0.1 * k, -0.2, 0.05 * k});
        T.leftCols<3>() *= Eigen::Vector3d(1.0 + 0.1 * k, 1.0, 0.8).asDiagonal();  // affine, not only rigid
        for (int i = 0; i < n * n; ++i)
            mesh.frames.block<3, 1>(3 * k, i) = (T * mesh.rest.col(i).cast<double>().homogeneous()).cast<float>();
        mesh.times(k) = float(k / 30.0);
        if (truth) truth->push_back(T);
    }
    mesh.clips.push_back(ClipRange{0, "grid", 0, frames, false});
    return mesh;
}

// Largest distance, over frames and ring members, between vertex i's transform applied to a member's rest
// position and that member's frame position.
double ringMisfit(const AnimatedMesh& mesh, const Eigen::MatrixXf& vertex_transforms, int i,
                  const std::vector<int>& ring) {
    double worst = 0;
    const int F = int(mesh.frames.rows() / 3);
    for (int k = 0; k < F; ++k)
        for (int j : ring) {
            const Eigen::Vector3d p =
                vertexTransform(vertex_transforms, i, k) * mesh.rest.col(j).cast<double>().homogeneous();
            worst = std::max(worst, (p - mesh.frames.block<3, 1>(3 * k, j).cast<double>()).norm());
        }
    return worst;
}

TEST(SolveVertexTransforms, OutputShapes) {
    const AnimatedMesh mesh = makeTwoBoneBar(5, nullptr);
    Eigen::MatrixXf vertex_transforms;
    Eigen::VectorXd fit_error;
    solveVertexTransforms(mesh, vertex_transforms, fit_error);
    EXPECT_EQ(vertex_transforms.rows(), 12 * 5);
    EXPECT_EQ(vertex_transforms.cols(), mesh.rest.cols());
    EXPECT_EQ(fit_error.size(), mesh.rest.cols());
    EXPECT_TRUE(vertex_transforms.allFinite());
    EXPECT_TRUE(fit_error.allFinite());
    EXPECT_GE(fit_error.minCoeff(), 0.0);
}

// The solver recomputes step 1's transforms where it needs them (VertexTransformFits) instead of storing
// all 12F x V: each recomputed column and fit error must be the stored one, bit for bit (the outputs stay
// byte-identical), also for a vertex in no triangle (it borrows its nearest neighbours).
TEST(SolveVertexTransforms, RecomputedColumnsEqualTheStoredOnes) {
    const int F = 4;
    AnimatedMesh mesh = makeTwoBoneBar(F, nullptr);
    const int V = int(mesh.rest.cols());
    mesh.rest.conservativeResize(Eigen::NoChange, V + 1);  // one loose vertex near the first
    mesh.rest.col(V) = mesh.rest.col(0) + Eigen::Vector3f(0.01f, 0.02f, 0.0f);
    mesh.frames.conservativeResize(Eigen::NoChange, V + 1);
    mesh.frames.col(V) = mesh.frames.col(0);
    Eigen::MatrixXf stored;
    Eigen::VectorXd stored_error;
    solveVertexTransforms(mesh, stored, stored_error);
    const VertexTransformFits fits(mesh);
    ASSERT_EQ(fits.rows(), 12 * F);
    Eigen::MatrixXf column(12 * F, 1);
    int differing = 0;
    for (int i = 0; i <= V; ++i) {
        const double error = fits.fit(i, column.col(0));
        differing += !(column.col(0) == stored.col(i)) || error != stored_error(i);
    }
    EXPECT_EQ(differing, 0);
    EXPECT_TRUE(fits.fitErrors() == stored_error);
    EXPECT_GT(stored_error(V), 0.0);  // the loose vertex's borrowed ring does not move with it
}

// Where a vertex's whole one-ring moves with one bone, its transform is that bone's. The frames are float
// (about 6e-8 relative round-off on positions of size 1) and a one-ring on the tube is nearly flat (0.027
// deep across its 0.1 span), so the 12F numbers match to float round-off amplified by that conditioning:
// measured worst 2.2e-6 relative to max |T_ab|; bound 1e-5. Frames that float stores exactly reach 1e-9
// (ExactFramesGiveBoneTransformToRoundOff).
TEST(SolveVertexTransforms, RigidOneRingGetsItsBoneTransform) {
    Skinning truth;
    const int F = 5;
    const AnimatedMesh mesh = makeTwoBoneBar(F, &truth);
    const double D = diagonal(mesh.rest);
    Eigen::MatrixXf vertex_transforms;
    Eigen::VectorXd fit_error;
    solveVertexTransforms(mesh, vertex_transforms, fit_error);
    const auto rings = oneRings(mesh);
    int checked[2] = {0, 0};
    double worst_transform = 0, worst_fit = 0;
    for (int i = 0; i < int(mesh.rest.cols()); ++i) {
        const int bone = soleBone(truth, i);
        if (bone < 0) continue;
        bool pure = true;
        for (int j : rings[size_t(i)]) pure = pure && soleBone(truth, j) == bone;
        if (!pure) continue;
        ++checked[bone];
        for (int k = 0; k < F; ++k) {
            const Eigen::Matrix<double, 3, 4> expected = truth.transforms.block<3, 4>(3 * k, 4 * bone);
            const double error = (vertexTransform(vertex_transforms, i, k) - expected).cwiseAbs().maxCoeff();
            worst_transform = std::max(worst_transform, error / expected.cwiseAbs().maxCoeff());
        }
        worst_fit = std::max(worst_fit, fit_error(i) / D);
    }
    std::printf("[ vertex   ] rigid one-rings: %d + %d vertices, transform error %.3g relative, fit error %.3g D\n",
                checked[0], checked[1], worst_transform, worst_fit);
    RecordProperty("worst_transform_relative", std::to_string(worst_transform));
    RecordProperty("worst_fit_error_D", std::to_string(worst_fit));
    EXPECT_GT(checked[0], 50);
    EXPECT_GT(checked[1], 50);
    EXPECT_LE(worst_transform, 1e-5);
    // Measured 7.6e-9 D (float round-off of the frames); bound 1e-7 D.
    EXPECT_LE(worst_fit, 1e-7);
}

// The same rig with frames that float stores exactly (bone 0 still, bone 1 a quarter turn about the bar's
// axis, which only swaps and negates coordinates): the rigid one-rings' transforms match to 1e-9.
TEST(SolveVertexTransforms, ExactFramesGiveBoneTransformToRoundOff) {
    Skinning truth;
    const int F = 3;
    AnimatedMesh mesh = makeTwoBoneBar(F, &truth);
    Eigen::Matrix<double, 3, 4> quarter = Eigen::Matrix<double, 3, 4>::Zero();
    quarter(0, 0) = 1;
    quarter(1, 2) = -1;
    quarter(2, 1) = 1;
    for (int k = 0; k < F; ++k) {
        truth.transforms.block<3, 4>(3 * k, 0) = Eigen::Matrix<double, 3, 4>::Identity();
        truth.transforms.block<3, 4>(3 * k, 4) = k == 0 ? Eigen::Matrix<double, 3, 4>::Identity() : quarter;
    }
    mesh.frames = skinVertices(mesh, truth).cast<float>();
    const double D = diagonal(mesh.rest);
    Eigen::MatrixXf vertex_transforms;
    Eigen::VectorXd fit_error;
    solveVertexTransforms(mesh, vertex_transforms, fit_error);
    const auto rings = oneRings(mesh);
    int checked = 0;
    for (int i = 0; i < int(mesh.rest.cols()); ++i) {
        const int bone = soleBone(truth, i);
        bool pure = bone >= 0;
        for (int j : rings[size_t(i)]) pure = pure && soleBone(truth, j) == bone;
        if (!pure) continue;
        ++checked;
        for (int k = 0; k < F; ++k) {
            const Eigen::Matrix<double, 3, 4> expected = truth.transforms.block<3, 4>(3 * k, 4 * bone);
            ASSERT_LE((vertexTransform(vertex_transforms, i, k) - expected).cwiseAbs().maxCoeff(), 1e-9)
                << "vertex " << i << " frame " << k;
        }
        EXPECT_LE(fit_error(i), 1e-9 * D) << "vertex " << i;
    }
    EXPECT_GT(checked, 100);
}

// Inside the blend zone LBS is quadratic in the rest position (weights linear in x times a transform
// difference), which no affine map reproduces: the one-ring fit leaves a residual. Measured smallest over
// the one-rings inside the blend zone: 2.4e-3 D; bound: above 1e-5 D, far above the rigid vertices' 1e-7 D.
TEST(SolveVertexTransforms, BlendedVertexHasFitError) {
    Skinning truth;
    const AnimatedMesh mesh = makeTwoBoneBar(5, &truth);
    const double D = diagonal(mesh.rest);
    Eigen::MatrixXf vertex_transforms;
    Eigen::VectorXd fit_error;
    solveVertexTransforms(mesh, vertex_transforms, fit_error);
    const auto rings = oneRings(mesh);
    int blended = 0;
    double smallest = std::numeric_limits<double>::infinity();
    for (int i = 0; i < int(mesh.rest.cols()); ++i) {
        bool all_blended = true;
        for (int j : rings[size_t(i)]) all_blended = all_blended && soleBone(truth, j) < 0;
        if (!all_blended) continue;
        ++blended;
        smallest = std::min(smallest, fit_error(i) / D);
    }
    std::printf("[ vertex   ] %d blended one-rings, smallest fit error %.3g D\n", blended, smallest);
    RecordProperty("smallest_blended_fit_error_D", std::to_string(smallest));
    ASSERT_GT(blended, 0);
    EXPECT_GT(smallest, 1e-5);
}

// A flat grid: every one-ring is planar and its Gram matrix has rank 3. The thresholded pseudo-inverse
// still gives a finite transform that reproduces the ring (the out-of-plane column is the minimum-norm
// choice, which no ring member sees). Axis-aligned (exactly rank 3) and tilted (rank 3 up to float
// round-off of the rest positions). Measured misfit 4.8e-8 D axis-aligned, 5.5e-8 D tilted; bound 1e-6 D.
TEST(SolveVertexTransforms, PlanarOneRingReproducesRing) {
    const Eigen::Vector3d tilted_u = Eigen::Vector3d(1, 0.3, -0.2).normalized();
    const Eigen::Vector3d tilted_v = tilted_u.cross(Eigen::Vector3d(0.1, 0.2, 1)).normalized();
    const std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> planes = {
        {Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY()}, {tilted_u, tilted_v}};
    for (const auto& [u, v] : planes) {
        std::vector<Eigen::Matrix<double, 3, 4>> truth;
        const AnimatedMesh mesh = makeGrid(8, Eigen::Vector3d(0.3, -0.1, 0.2), u, v, 4, &truth);
        const double D = diagonal(mesh.rest);
        Eigen::MatrixXf vertex_transforms;
        Eigen::VectorXd fit_error;
        solveVertexTransforms(mesh, vertex_transforms, fit_error);
        ASSERT_TRUE(vertex_transforms.allFinite());
        ASSERT_TRUE(fit_error.allFinite());
        const auto rings = oneRings(mesh);
        double worst = 0;
        for (int i = 0; i < int(mesh.rest.cols()); ++i)
            worst = std::max(worst, ringMisfit(mesh, vertex_transforms, i, rings[size_t(i)]) / D);
        std::printf("[ vertex   ] planar grid (normal z %.2f): ring misfit %.3g D, fit error %.3g D\n",
                    u.cross(v).z(), worst, fit_error.maxCoeff() / D);
        EXPECT_LE(worst, 1e-6);
        EXPECT_LE(fit_error.maxCoeff() / D, 1e-6);
        // The in-plane action equals the true map: T u = A u and T v = A v for the plane's directions.
        for (int k = 0; k < 4; ++k) {
            const Eigen::Matrix<double, 3, 4> T = vertexTransform(vertex_transforms, 20, k);
            EXPECT_LE((T.leftCols<3>() * u - truth[size_t(k)].leftCols<3>() * u).norm(), 1e-5);
            EXPECT_LE((T.leftCols<3>() * v - truth[size_t(k)].leftCols<3>() * v).norm(), 1e-5);
        }
    }
}

// Vertices that no triangle uses borrow their nearest neighbours: the transform is finite and, for a
// motion that is one affine map, maps the vertex to its frame position. Measured 2.5e-16 D (above the
// grid: the borrowed set spans 3D) and 9.3e-9 D (in the grid's plane: rank 3); bound 1e-6 D.
TEST(SolveVertexTransforms, VertexInNoTriangleGetsFiniteTransform) {
    std::vector<Eigen::Matrix<double, 3, 4>> truth;
    AnimatedMesh mesh =
        makeGrid(6, Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY(), 3, &truth);
    // Two loose vertices: one above the grid (borrowed set spans 3D), one in its plane (rank 3).
    const std::vector<Eigen::Vector3d> loose = {{0.23, 0.27, 0.05}, {0.61, 0.12, 0.0}};
    const int V0 = int(mesh.rest.cols());
    mesh.rest.conservativeResize(3, V0 + 2);
    mesh.frames.conservativeResize(Eigen::NoChange, V0 + 2);
    for (int q = 0; q < 2; ++q) {
        mesh.rest.col(V0 + q) = loose[size_t(q)].cast<float>();
        for (int k = 0; k < 3; ++k)
            mesh.frames.block<3, 1>(3 * k, V0 + q) = (truth[size_t(k)] * loose[size_t(q)].homogeneous()).cast<float>();
    }
    const double D = diagonal(mesh.rest);
    Eigen::MatrixXf vertex_transforms;
    Eigen::VectorXd fit_error;
    solveVertexTransforms(mesh, vertex_transforms, fit_error);
    ASSERT_TRUE(vertex_transforms.allFinite());
    ASSERT_TRUE(fit_error.allFinite());
    for (int q = 0; q < 2; ++q) {
        const int i = V0 + q;
        const double misfit = ringMisfit(mesh, vertex_transforms, i, {i}) / D;
        std::printf("[ vertex   ] loose vertex %d: own misfit %.3g D, fit error %.3g D\n", q, misfit, fit_error(i) / D);
        EXPECT_LE(misfit, 1e-6) << "loose vertex " << q;
        EXPECT_LE(fit_error(i) / D, 1e-6) << "loose vertex " << q;
    }
}

// Degenerate neighbourhoods: a mesh of one vertex (no neighbour to borrow) and of collinear points with no
// triangles. Transforms stay finite and still carry each vertex to its frame position.
TEST(SolveVertexTransforms, DegenerateNeighbourhoodsStayFinite) {
    for (int V : {1, 4}) {
        AnimatedMesh mesh;
        mesh.rest.resize(3, V);
        for (int i = 0; i < V; ++i) mesh.rest.col(i) = Eigen::Vector3f(0.5f * float(i), 1.0f, -2.0f);
        mesh.frames.resize(6, V);
        for (int i = 0; i < V; ++i) {
            mesh.frames.block<3, 1>(0, i) = mesh.rest.col(i) + Eigen::Vector3f(0.1f, 0, 0);
            mesh.frames.block<3, 1>(3, i) = mesh.rest.col(i) + Eigen::Vector3f(0, 0.2f * float(i), 0.3f);
        }
        Eigen::MatrixXf vertex_transforms;
        Eigen::VectorXd fit_error;
        solveVertexTransforms(mesh, vertex_transforms, fit_error);
        ASSERT_TRUE(vertex_transforms.allFinite()) << V << " vertices";
        ASSERT_TRUE(fit_error.allFinite()) << V << " vertices";
        for (int i = 0; i < V; ++i)
            EXPECT_LE(ringMisfit(mesh, vertex_transforms, i, {i}), 1e-6) << V << " vertices, " << i;
    }
}

}  // namespace
}  // namespace hyperskin::test
