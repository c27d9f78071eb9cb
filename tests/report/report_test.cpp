// hyperskin tests: compareScenes, reportText, reportJson, vertex matching. API and license in
// include/hyperskin/hyperskin.h. Expected values are worked out by hand in the comments.
#include <hyperskin/stages.h>

#include <Eigen/Geometry>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <string>

namespace hyperskin {
namespace {

// The unit cube's 8 corners as the rest pose (D = sqrt 3); frame 0 = rest, frame 1 = rest + (1, 0, 0).
// Per frame the squared distances to the centroid sum to 8 * 3/4 = 6, so ||A - E(A)||^2 = 12.
AnimatedMesh makeCube(const std::string& label) {
    AnimatedMesh mesh;
    mesh.label = label;
    mesh.rest.resize(3, 8);
    for (int i = 0; i < 8; ++i) mesh.rest.col(i) = Eigen::Vector3f(float(i & 1), float((i >> 1) & 1), float((i >> 2) & 1));
    mesh.frames.resize(6, 8);
    mesh.frames.topRows(3) = mesh.rest;
    mesh.frames.bottomRows(3) = mesh.rest.colwise() + Eigen::Vector3f(1, 0, 0);
    mesh.times.resize(2);
    mesh.times << 0.0f, 1.0f / 30;
    mesh.clips.push_back(ClipRange{0, "move", 0, 2, false});
    mesh.morph_target_bytes = 96;  // 8 vertices x 12 bytes, as one target would store
    return mesh;
}

Scene sceneOf(std::vector<AnimatedMesh> meshes, int64_t bytes = 1000) {
    Scene scene;
    scene.path = "cube.glb";
    scene.input_bytes = bytes;
    scene.meshes = std::move(meshes);
    return scene;
}

TEST(CompareScenes, SceneAgainstItselfIsAllZero) {
    Scene scene = sceneOf({makeCube("cube")});
    Report report;
    ASSERT_TRUE(compareScenes(scene, scene, report).ok);
    EXPECT_EQ(report.meshes, 1);
    EXPECT_EQ(report.vertices, 8);
    EXPECT_EQ(report.frames, 2);
    EXPECT_EQ(report.vertex_frames, 16);
    EXPECT_NEAR(report.diagonal, std::sqrt(3.0), 1e-12);
    EXPECT_EQ(report.e_rms, 0);
    EXPECT_EQ(report.rms, 0);
    EXPECT_EQ(report.rms_relative, 0);
    EXPECT_EQ(report.max_error, 0);
    EXPECT_EQ(report.max_error_relative, 0);
    EXPECT_EQ(report.kg_error, 0);
}

TEST(CompareScenes, ConstantOffsetGivesHandComputedErrors) {
    // Every vertex of every frame moved by c = (0.3, 0, 0.4), |c| = 0.5:
    //   ||A - A'|| = 0.5 * sqrt(16) = 2; 3FV = 48
    //   E_RMS = 1000 * 2 / sqrt(48) * 2 / sqrt(3) = 4000 / 12;  rms = max = 0.5
    //   KG = 100 * 2 / sqrt(12)
    Scene reference = sceneOf({makeCube("cube")});
    Scene candidate = reference;
    candidate.meshes[0].frames.topRows(3).colwise() += Eigen::Vector3f(0.3f, 0, 0.4f);
    candidate.meshes[0].frames.bottomRows(3).colwise() += Eigen::Vector3f(0.3f, 0, 0.4f);
    Report report;
    ASSERT_TRUE(compareScenes(reference, candidate, report).ok);
    const double tol = 1e-5;  // float input
    EXPECT_NEAR(report.e_rms, 4000.0 / 12.0, 4000.0 / 12.0 * tol);
    EXPECT_NEAR(report.rms, 0.5, tol);
    EXPECT_NEAR(report.rms_relative, 0.5 / std::sqrt(3.0), tol);
    EXPECT_NEAR(report.max_error, 0.5, tol);
    EXPECT_NEAR(report.max_error_relative, 0.5 / std::sqrt(3.0), tol);
    EXPECT_NEAR(report.kg_error, 200.0 / std::sqrt(12.0), 1e-3);
}

TEST(CompareScenes, OneVertexMovedInOneFrame) {
    // Vertex 3 of frame 1 moved by d = (0, 0.03, 0.04), |d| = 0.05:
    //   ||A - A'|| = 0.05; rms = sqrt(0.05^2 / 16) = 0.0125; max = 0.05
    //   E_RMS = 1000 * 0.05 / sqrt(48) * 2 / sqrt(3) = 100 / 12;  KG = 100 * 0.05 / sqrt(12)
    Scene reference = sceneOf({makeCube("cube")});
    Scene candidate = reference;
    candidate.meshes[0].frames.block<3, 1>(3, 3) += Eigen::Vector3f(0, 0.03f, 0.04f);
    Report report;
    ASSERT_TRUE(compareScenes(reference, candidate, report).ok);
    EXPECT_NEAR(report.e_rms, 100.0 / 12.0, 1e-4);
    EXPECT_NEAR(report.rms, 0.0125, 1e-7);
    EXPECT_NEAR(report.max_error, 0.05, 1e-7);
    EXPECT_NEAR(report.max_error_relative, 0.05 / std::sqrt(3.0), 1e-7);
    EXPECT_NEAR(report.kg_error, 5.0 / std::sqrt(12.0), 1e-5);
}

TEST(CompareScenes, ShapeMismatchNamesTheMesh) {
    Scene reference = sceneOf({makeCube("node 'Box' mesh 'Box' primitive 0")});
    Report report;

    Scene fewer_vertices = reference;
    fewer_vertices.meshes[0].rest.conservativeResize(3, 7);
    fewer_vertices.meshes[0].frames.conservativeResize(6, 7);
    Status status = compareScenes(reference, fewer_vertices, report);
    EXPECT_FALSE(status.ok);
    EXPECT_NE(status.message.find("node 'Box' mesh 'Box' primitive 0"), std::string::npos) << status.message;
    EXPECT_NE(status.message.find("7 vertices, expected 8"), std::string::npos) << status.message;

    Scene fewer_frames = reference;
    fewer_frames.meshes[0].frames.conservativeResize(3, 8);
    status = compareScenes(reference, fewer_frames, report);
    EXPECT_FALSE(status.ok);
    EXPECT_NE(status.message.find("1 frames, expected 2"), std::string::npos) << status.message;

    Scene missing = reference;
    missing.meshes.clear();
    status = compareScenes(reference, missing, report);
    EXPECT_FALSE(status.ok);
    EXPECT_NE(status.message.find("node 'Box'"), std::string::npos) << status.message;
}

TEST(CompareScenes, NoAnimatedReferenceIsAnError) {
    AnimatedMesh still = makeCube("still");
    still.animated = false;
    Scene reference = sceneOf({still});
    Report report;
    Status status = compareScenes(reference, reference, report);
    EXPECT_FALSE(status.ok);
    EXPECT_NE(status.message.find("cube.glb"), std::string::npos) << status.message;
}

TEST(CompareScenes, SkipsStaticInstancesAndPoolsTheRest) {
    // Instance 0 is static and far away: it must not count, nor widen D. Instances 1 and 2 are the
    // cube (the second one shifted by (0, 0, 1)), so D = |(1, 1, 2)| = sqrt 6. The candidate moves
    // instance 2's vertex 0 in frame 0 by 0.1: ||A - A'|| = 0.1 over 3FV = 96 coordinates.
    AnimatedMesh far = makeCube("far");
    far.animated = false;
    far.rest.colwise() += Eigen::Vector3f(100, 0, 0);
    far.frames.resize(0, 8);
    AnimatedMesh second = makeCube("second");
    second.rest.colwise() += Eigen::Vector3f(0, 0, 1);
    second.frames.topRows(3).colwise() += Eigen::Vector3f(0, 0, 1);
    second.frames.bottomRows(3).colwise() += Eigen::Vector3f(0, 0, 1);
    Scene reference = sceneOf({far, makeCube("first"), second});
    Scene candidate = reference;
    candidate.meshes[2].frames(0, 0) += 0.1f;
    Report report;
    ASSERT_TRUE(compareScenes(reference, candidate, report).ok);
    EXPECT_EQ(report.meshes, 2);
    EXPECT_EQ(report.vertices, 16);
    EXPECT_EQ(report.frames, 2);
    EXPECT_EQ(report.vertex_frames, 32);
    EXPECT_NEAR(report.diagonal, std::sqrt(6.0), 1e-12);
    EXPECT_NEAR(report.max_error, 0.1, 1e-6);
    EXPECT_NEAR(report.rms, std::sqrt(0.01 / 32), 1e-6);
    EXPECT_NEAR(report.e_rms, 1000.0 * 0.1 / std::sqrt(96.0) * 2.0 / std::sqrt(6.0), 1e-3);
    EXPECT_NEAR(report.kg_error, 100.0 * 0.1 / std::sqrt(24.0), 1e-4);
}

TEST(CompareScenes, StaticCandidateCountsAsItsRestPose) {
    // The candidate does not move: frame 0 matches, frame 1 is off by (1, 0, 0) at all 8 vertices.
    Scene reference = sceneOf({makeCube("cube")});
    Scene candidate = reference;
    candidate.meshes[0].animated = false;
    candidate.meshes[0].frames.resize(0, 8);
    Report report;
    ASSERT_TRUE(compareScenes(reference, candidate, report).ok);
    EXPECT_NEAR(report.max_error, 1.0, 1e-7);
    EXPECT_NEAR(report.rms, std::sqrt(8.0 / 16.0), 1e-7);
}

TEST(CompareScenes, StillPosesAreCompared) {
    // The reference shows vertex 2 moved by (0, 0.03, 0.04) without animation (its still pose); a candidate
    // that shows its rest there is 0.05 off, one that shows the same still pose 0.
    Scene reference = sceneOf({makeCube("cube")});
    reference.meshes[0].still = reference.meshes[0].rest;
    reference.meshes[0].still.col(2) += Eigen::Vector3f(0, 0.03f, 0.04f);
    Scene candidate = reference;
    candidate.meshes[0].still.resize(3, 0);
    Report report;
    ASSERT_TRUE(compareScenes(reference, candidate, report).ok);
    EXPECT_NEAR(report.max_error_still, 0.05, 1e-7);
    EXPECT_NEAR(report.max_error_still_relative, 0.05 / std::sqrt(3.0), 1e-7);
    EXPECT_EQ(report.max_error, 0);  // the frames agree
    ASSERT_TRUE(compareScenes(reference, reference, report).ok);
    EXPECT_EQ(report.max_error_still, 0);
    const nlohmann::json j = nlohmann::json::parse(reportJson(report));
    ASSERT_TRUE(j.contains("max_error_still") && j["max_error_still"].is_number());
    EXPECT_NE(reportText(report).find("\nmax no clip "), std::string::npos);
}

TEST(RestoreVertexOrder, MovesTheStillPoseWithTheVertices) {
    Scene reference = sceneOf({makeCube("cube")});
    reference.meshes[0].still = reference.meshes[0].rest.array() + 0.5f;
    Scene candidate = reference;
    AnimatedMesh& c = candidate.meshes[0];  // written in reverse order: vertex n is input vertex 7 - n
    c.rest = Eigen::Matrix3Xf(c.rest.rowwise().reverse());
    c.frames = Eigen::MatrixXf(c.frames.rowwise().reverse());
    c.still = Eigen::Matrix3Xf(c.still.rowwise().reverse());
    ASSERT_TRUE(restoreVertexOrder({{7, 6, 5, 4, 3, 2, 1, 0}}, candidate).ok);
    EXPECT_EQ(candidate.meshes[0].still, reference.meshes[0].still);
    EXPECT_EQ(candidate.meshes[0].frames, reference.meshes[0].frames);
}

// The cube with normals: vertex i's normal points from the centre, at both frames (it only slides).
AnimatedMesh withNormals(AnimatedMesh mesh) {
    mesh.rest_normals = (mesh.rest.colwise() - Eigen::Vector3f::Constant(0.5f)).colwise().normalized();
    mesh.frame_normals.resize(6, 8);
    mesh.frame_normals << mesh.rest_normals, mesh.rest_normals;
    return mesh;
}

// Normal angles: where both scenes have normals, the largest, the mean over vertex-frames and the largest mean over
// one frame's vertices; not measured (JSON null, no text line) otherwise.
TEST(CompareScenes, NormalAnglesWhereBothHaveNormals) {
    Scene reference = sceneOf({withNormals(makeCube("cube"))});
    Scene candidate = reference;
    const Eigen::Vector3f n = candidate.meshes[0].frame_normals.block<3, 1>(3, 5);
    const Eigen::Vector3f axis = n.unitOrthogonal();
    candidate.meshes[0].frame_normals.block<3, 1>(3, 5) = Eigen::AngleAxisf(float(M_PI / 6), axis) * n;  // 30 deg
    Report report;
    ASSERT_TRUE(compareScenes(reference, candidate, report).ok);
    EXPECT_NEAR(report.normal_max_degrees, 30.0, 1e-4);
    EXPECT_NEAR(report.normal_mean_degrees, 30.0 / 16, 1e-5);
    EXPECT_NEAR(report.normal_frame_mean_degrees, 30.0 / 8, 1e-5);  // frame 1: one of its 8 vertices 30 degrees off
    const nlohmann::json json = nlohmann::json::parse(reportJson(report));
    EXPECT_NEAR(json["normal_max_degrees"].get<double>(), 30.0, 1e-4);
    EXPECT_NEAR(json["normal_frame_mean_degrees"].get<double>(), 30.0 / 8, 1e-5);
    EXPECT_NE(reportText(report).find("\nnormals              1.875 / 3.75 / 30 degrees mean / worst frame's mean / "
                                      "largest"),
              std::string::npos)
        << reportText(report);

    Report plain;  // the candidate without normals: not measured
    candidate.meshes[0].frame_normals.resize(0, 0);
    ASSERT_TRUE(compareScenes(reference, candidate, plain).ok);
    EXPECT_LT(plain.normal_max_degrees, 0);
    EXPECT_TRUE(nlohmann::json::parse(reportJson(plain))["normal_max_degrees"].is_null());
    EXPECT_TRUE(nlohmann::json::parse(reportJson(plain))["normal_frame_mean_degrees"].is_null());
    EXPECT_EQ(reportText(plain).find("\nnormals "), std::string::npos) << reportText(plain);
}

// Written vertex orders and position matching move the normals with the vertices.
TEST(RestoreVertexOrder, MovesTheNormalsWithTheVertices) {
    Scene reference = sceneOf({withNormals(makeCube("cube"))});
    Scene candidate = reference;
    AnimatedMesh& c = candidate.meshes[0];  // written in reverse order: vertex n is input vertex 7 - n
    c.rest = Eigen::Matrix3Xf(c.rest.rowwise().reverse());
    c.frames = Eigen::MatrixXf(c.frames.rowwise().reverse());
    c.rest_normals = Eigen::Matrix3Xf(c.rest_normals.rowwise().reverse());
    c.frame_normals = Eigen::MatrixXf(c.frame_normals.rowwise().reverse());
    Scene matched = candidate;
    ASSERT_TRUE(restoreVertexOrder({{7, 6, 5, 4, 3, 2, 1, 0}}, candidate).ok);
    EXPECT_EQ(candidate.meshes[0].rest_normals, reference.meshes[0].rest_normals);
    EXPECT_EQ(candidate.meshes[0].frame_normals, reference.meshes[0].frame_normals);
    ASSERT_TRUE(matchVertices(reference, matched, nullptr).ok);
    EXPECT_EQ(matched.meshes[0].rest_normals, reference.meshes[0].rest_normals);
    EXPECT_EQ(matched.meshes[0].frame_normals, reference.meshes[0].frame_normals);
}

TEST(CompareScenes, BitratesFromCallerCountsAndFileSizes) {
    // V = 8, F = 2, B = 4: model = 32 * 12 * 4 / 8 + 32 * 4 / 2 = 192 + 64 = 256.
    // animation + skin + inverse binds = 100 + 20 + 8 bytes -> 8 * 128 / 16 = 64.
    // The candidate file of 200 bytes -> 100; the input's 96 morph bytes -> 48.
    Scene reference = sceneOf({makeCube("cube")}, 1000);
    Scene candidate = sceneOf({makeCube("cube")}, 200);
    Report report;
    report.bones = 4;
    report.influences = 2;
    report.animation_bytes = 100;
    report.skin_bytes = 20;
    report.inverse_bind_bytes = 8;
    ASSERT_TRUE(compareScenes(reference, candidate, report).ok);
    EXPECT_EQ(report.bones, 4);
    EXPECT_EQ(report.influences, 2);
    EXPECT_DOUBLE_EQ(report.bpvf_model, 256.0);
    EXPECT_DOUBLE_EQ(report.bpvf_animation, 64.0);
    EXPECT_DOUBLE_EQ(report.bpvf_file, 100.0);
    EXPECT_DOUBLE_EQ(report.bpvf_input_morph, 48.0);
    EXPECT_EQ(report.input_bytes, 1000);
    EXPECT_EQ(report.output_bytes, 200);
    // What the measured parts leave of the file (JSON, carried-over data, padding): 200 - 128 - 30.
    report.geometry_bytes = 30;
    EXPECT_EQ(nlohmann::json::parse(reportJson(report))["other_bytes"].get<int64_t>(), 42);
    EXPECT_NE(reportText(report).find("\nother data           42 "), std::string::npos) << reportText(report);

    // More bones than vertices count as V bones; an output size set by the caller is kept.
    Report clamped;
    clamped.bones = 100;
    clamped.output_bytes = 400;
    ASSERT_TRUE(compareScenes(reference, candidate, clamped).ok);
    EXPECT_DOUBLE_EQ(clamped.bpvf_model, 32.0 * 12.0 * 8 / 8 + 32.0 * 8 / 2);
    EXPECT_DOUBLE_EQ(clamped.bpvf_file, 200.0);

    Report unknown;
    ASSERT_TRUE(compareScenes(reference, candidate, unknown).ok);
    EXPECT_EQ(unknown.bpvf_model, 0);
    EXPECT_EQ(unknown.bpvf_animation, 0);
}

TEST(ReportJson, HoldsEveryFieldAsNumbers) {
    Scene reference = sceneOf({makeCube("cube")});
    Scene candidate = reference;
    candidate.meshes[0].frames.block<3, 1>(3, 3) += Eigen::Vector3f(0, 0.03f, 0.04f);
    Report report;
    report.bones = 4;
    report.influences = 4;
    report.seconds = {{"import", 0.25}, {"solve_vertex", 1.5}};
    ASSERT_TRUE(compareScenes(reference, candidate, report).ok);
    const nlohmann::json j = nlohmann::json::parse(reportJson(report));
    for (const char* key : {"vertices", "frames", "bones", "influences", "e_rms", "rms", "max_error",
                            "max_error_relative", "kg_error", "bpvf_model", "bpvf_animation", "bpvf_file",
                            "bpvf_input_morph", "input_bytes", "output_bytes"}) {
        ASSERT_TRUE(j.contains(key)) << key;
        EXPECT_TRUE(j[key].is_number()) << key;
    }
    EXPECT_EQ(j["vertices"].get<int>(), 8);
    EXPECT_EQ(j["bones"].get<int>(), 4);
    EXPECT_NEAR(j["e_rms"].get<double>(), 100.0 / 12.0, 1e-4);
    ASSERT_TRUE(j["seconds"].is_object());
    EXPECT_DOUBLE_EQ(j["seconds"]["import"].get<double>(), 0.25);
    EXPECT_DOUBLE_EQ(j["seconds"]["solve_vertex"].get<double>(), 1.5);
}

TEST(ReportText, OneAlignedLinePerMetric) {
    Scene reference = sceneOf({makeCube("cube")});
    Scene candidate = reference;
    candidate.meshes[0].frames.block<3, 1>(3, 3) += Eigen::Vector3f(0, 0.03f, 0.04f);
    Report report;
    report.seconds = {{"import", 0.25}};
    ASSERT_TRUE(compareScenes(reference, candidate, report).ok);
    const std::string text = reportText(report);
    for (const char* name : {"e_rms ", "rms ", "max error ", "kg error ", "bpvf model ", "bpvf animation ",
                             "bpvf file ", "bpvf input morph ", "time import "})
        EXPECT_NE(text.find(std::string("\n") + name), std::string::npos) << name << "\n" << text;
    EXPECT_NE(text.find("8.333"), std::string::npos) << text;           // e_rms
    EXPECT_NE(text.find("(2.89% of diagonal)"), std::string::npos) << text;  // 0.05 / sqrt 3
    // Values start in one column.
    const size_t e_rms = text.find("\ne_rms");
    const size_t kg = text.find("\nkg error");
    EXPECT_EQ(text.find_first_not_of(' ', e_rms + 6) - e_rms, text.find_first_not_of(' ', kg + 9) - kg) << text;
}


TEST(MatchVertices, PairsEachReferenceVertexWithItsNearestCandidate) {
    Scene reference = sceneOf({makeCube("cube")});
    Scene candidate = reference;
    // The candidate's vertices reversed and moved by 1e-4: each reference vertex pairs with its own.
    AnimatedMesh& c = candidate.meshes[0];
    const Eigen::Matrix3Xf rest = c.rest.rowwise().reverse();
    const Eigen::MatrixXf frames = c.frames.rowwise().reverse();
    c.rest = rest.array() + 1e-4f;
    c.frames = frames.array() + 1e-4f;
    c.still = c.rest.array() + 0.5f;  // its pose without animation moves with it
    double distance = 0;
    ASSERT_TRUE(matchVertices(reference, candidate, &distance).ok);
    EXPECT_NEAR(distance, 1e-4 * std::sqrt(3.0), 1e-6);
    EXPECT_LT((candidate.meshes[0].frames - reference.meshes[0].frames).cwiseAbs().maxCoeff(), 2e-4);
    ASSERT_EQ(candidate.meshes[0].still.cols(), 8);
    EXPECT_LT((candidate.meshes[0].still.array() - 0.5f - reference.meshes[0].rest.array()).abs().maxCoeff(), 2e-4);
}

TEST(MatchVertices, CoincidentOrFarCandidatesFinishWithTheNearest) {
    // Every candidate vertex at one point far from the reference: a grid of zero extent must not search
    // thousands of empty shells per vertex. Each reference vertex gets the nearest (lowest index).
    Scene reference = sceneOf({makeCube("cube")});
    Scene candidate = reference;
    AnimatedMesh& c = candidate.meshes[0];
    c.rest.colwise() = Eigen::Vector3f(1e6f, 0, 0);
    c.frames.setConstant(1e6f);
    double distance = 0;
    ASSERT_TRUE(matchVertices(reference, candidate, &distance).ok);
    EXPECT_GT(distance, 1e5);
    EXPECT_TRUE((candidate.meshes[0].frames.array() == 1e6f).all());
}

}  // namespace
}  // namespace hyperskin
