// hyperskin tests: synthetic rigs with known answers, test folders and files. API and license in
// include/hyperskin/hyperskin.h.
#pragma once

#include <hyperskin/stages.h>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

namespace hyperskin::test {

// Folder with the test data (tests/data) and samples, set by CMake.
inline std::string dataDir() { return HYPERSKIN_TEST_DATA_DIR; }
inline std::string samplesDir() { return HYPERSKIN_SAMPLES_DIR; }

// A Khronos sample model under tests/data/gltf-samples, e.g. "Fox/Fox.glb".
inline std::string samplePath(const std::string& rel) { return dataDir() + "/gltf-samples/" + rel; }

// The repository root (HYPERSKIN_TEST_DATA_DIR is <root>/tests/data), where `npm ci` puts node_modules.
inline std::filesystem::path repositoryRoot() {
    return std::filesystem::path(dataDir()).parent_path().parent_path();
}

// A file of tests/support, such as the node scripts validate.mjs and three_playback.mjs.
inline std::filesystem::path supportFile(const std::string& name) {
    return repositoryRoot() / "tests" / "support" / name;
}

// A fresh empty folder <temp>/hyperskin_test_NAME_SEED (SEED: gtest's random seed).
inline std::filesystem::path tempFolder(const std::string& name) {
    namespace fs = std::filesystem;
    fs::path p = fs::temp_directory_path() /
                 ("hyperskin_test_" + name + "_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()));
    fs::remove_all(p);
    fs::create_directories(p);
    return p;
}

// <temp>/FOLDER/NAME, the folder created if missing and kept between tests (each test file has its own).
inline std::string tempFile(const std::string& folder, const std::string& name) {
    const std::filesystem::path path = std::filesystem::temp_directory_path() / folder;
    std::filesystem::create_directories(path);
    return (path / name).string();
}

inline void writeText(const std::filesystem::path& path, const std::string& text) {
    std::ofstream out(path, std::ios::binary);
    out << text;
}

inline std::vector<char> readFileBytes(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    return std::vector<char>((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// Whether `node` runs here (the validator and three.js checks skip without it).
inline bool haveNode() {
#ifdef _WIN32
    return std::system("node --version > NUL 2>&1") == 0;
#else
    return std::system("node --version > /dev/null 2>&1") == 0;
#endif
}

// Rigid transform [R|t] as 3x4 from axis-angle and translation.
inline Eigen::Matrix<double, 3, 4> rigid(const Eigen::Vector3d& axis, double angle, const Eigen::Vector3d& t) {
    Eigen::Matrix<double, 3, 4> m;
    m.leftCols<3>() = Eigen::AngleAxisd(angle, axis.normalized()).toRotationMatrix();
    m.col(3) = t;
    return m;
}

// A tube along x (length 2, radius 0.2) of `rings` x `segments` vertices, triangulated, with known
// weights and transforms: bone 0 holds x < 0, bone 1 holds x > 0, a smooth blend in between. Bone 1
// bends about the z axis through the origin by up to 60 degrees over `frames` frames.
// The ground truth is returned in `truth`; the mesh is exact LBS of it.
inline AnimatedMesh makeTwoBoneBar(int frames, Skinning* truth, int rings = 21, int segments = 12) {
    AnimatedMesh mesh;
    mesh.label = "two-bone bar";
    const int V = rings * segments;
    mesh.rest.resize(3, V);
    for (int r = 0; r < rings; ++r)
        for (int s = 0; s < segments; ++s) {
            double a = 2 * M_PI * s / segments;
            mesh.rest.col(r * segments + s) = Eigen::Vector3f(float(-1.0 + 2.0 * r / (rings - 1)),
                                                              float(0.2 * std::cos(a)), float(0.2 * std::sin(a)));
        }
    std::vector<Eigen::Vector3i> tris;
    for (int r = 0; r + 1 < rings; ++r)
        for (int s = 0; s < segments; ++s) {
            int a = r * segments + s, b = r * segments + (s + 1) % segments;
            int c = a + segments, d = b + segments;
            tris.emplace_back(a, c, b);
            tris.emplace_back(b, c, d);
        }
    mesh.triangles.resize(3, int(tris.size()));
    for (size_t t = 0; t < tris.size(); ++t) mesh.triangles.col(int(t)) = tris[t];

    Skinning gt;
    gt.weights.resize(2, V);
    std::vector<Eigen::Triplet<double>> w;
    for (int i = 0; i < V; ++i) {
        double x = mesh.rest(0, i);
        double w1 = std::clamp(0.5 + x / 0.6, 0.0, 1.0);  // blend over |x| < 0.3
        if (w1 < 1) w.emplace_back(0, i, 1 - w1);
        if (w1 > 0) w.emplace_back(1, i, w1);
    }
    gt.weights.setFromTriplets(w.begin(), w.end());
    gt.transforms.resize(3 * frames, 8);
    mesh.frames.resize(3 * frames, V);
    mesh.times.resize(frames);
    for (int k = 0; k < frames; ++k) {
        double u = frames > 1 ? double(k) / (frames - 1) : 1.0;
        gt.transforms.block<3, 4>(3 * k, 0) = rigid({0, 1, 0}, 0.2 * u, {0.1 * u, 0, 0});
        gt.transforms.block<3, 4>(3 * k, 4) = rigid({0, 0, 1}, M_PI / 3 * u, {0.1 * u, 0.05 * u, 0});
        mesh.times(k) = float(k / 30.0);
    }
    mesh.frames = skinVertices(mesh, gt).cast<float>();
    mesh.clips.push_back(ClipRange{0, "bend", 0, frames, false});
    if (truth) *truth = gt;
    return mesh;
}

// Bounding-box diagonal of 3 x V points.
inline double diagonal(const Eigen::Matrix3Xf& points) {
    return (points.rowwise().maxCoeff() - points.rowwise().minCoeff()).cast<double>().norm();
}

// Rest-pose bounding-box diagonal D, the unit of the tolerances.
inline double diagonal(const AnimatedMesh& mesh) { return diagonal(mesh.rest); }

// Vertex positions of `mesh` at frame k (3 x V); a static instance is its rest pose at every frame.
inline Eigen::Matrix3Xf frameOf(const AnimatedMesh& mesh, Eigen::Index k) {
    return mesh.frames.rows() == 0 ? mesh.rest : Eigen::Matrix3Xf(mesh.frames.middleRows(3 * k, 3));
}

// Sum over frames and vertices of the squared distance between the mesh and the LBS of `skinning`.
inline double squaredError(const AnimatedMesh& mesh, const Skinning& skinning) {
    return (skinVertices(mesh, skinning) - mesh.frames.cast<double>()).squaredNorm();
}

// Largest vertex distance over all frames between the mesh and the LBS reconstruction of `skinning`.
// Fails with the worst index when |a - b| > tolerance anywhere.
template <typename A, typename B>
void expectMatrixNear(const A& a, const B& b, double tolerance, const std::string& what = "") {
    ASSERT_EQ(a.rows(), b.rows()) << what;
    ASSERT_EQ(a.cols(), b.cols()) << what;
    Eigen::Index r = 0, c = 0;
    double worst = (a.template cast<double>() - b.template cast<double>()).cwiseAbs().maxCoeff(&r, &c);
    EXPECT_LE(worst, tolerance) << what << ": worst at (" << r << ", " << c << "): " << a(r, c) << " vs " << b(r, c);
}

}  // namespace hyperskin::test
