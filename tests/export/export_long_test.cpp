// hyperskin tests: export of the solved tentacle sample (whole-sample solves: label `long`).
// API and license in include/hyperskin/hyperskin.h.
#include "support/export_cases.h"

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include <array>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>

namespace hyperskin::test {
namespace {

namespace fs = std::filesystem;
using Eigen::Matrix3d;
using Eigen::Matrix4d;
using Eigen::Quaterniond;
using Eigen::Vector3d;

// The weight rounding's transform refit on the rest positions the file stores (storedRest), as compress does,
// against the refit on the float rest: the written file's error is no larger, and with 8-bit positions
// clearly smaller (tentacle sample, 16 bones: measured RMS 2.0e-3 -> 5.3e-4 of the diagonal, max 3.6e-3 -> 2.0e-3).
// The tentacle sample and its skin solved with `bones` bones.
void solveTentacle(int bones, Scene& scene, Skinning& skinning) {
    ASSERT_TRUE(importGltf(samplesDir() + "/tentacle.glb", ImportSettings{}, scene, nullptr).ok);
    ASSERT_EQ(scene.meshes.size(), 1u);
    SolveSettings solve;
    solve.bones = bones;
    ASSERT_TRUE(solveSkinning(scene.meshes[0], solve, skinning, nullptr, nullptr).ok);
}

TEST(ExportOptions, RefitToTheStoredRestPositions) {
    Scene scene;
    Skinning solved;
    ASSERT_NO_FATAL_FAILURE(solveTentacle(16, scene, solved));
    const AnimatedMesh& mesh = scene.meshes[0];
    ExportSettings settings;
    settings.quantize_mesh = true;
    settings.position_bits = 8;
    std::map<std::string, Report> reports;
    for (const bool to_stored : {false, true}) {
        Skinning skinning = solved;
        AnimatedMesh as_stored = mesh;
        if (to_stored) as_stored.rest = storedRest(mesh, settings);
        const QuantizedSkin q = quantizeSkin(as_stored, 8, skinning);
        const std::string path = tempPath(to_stored ? "refit_stored.glb" : "refit_float.glb");
        ASSERT_TRUE(writeGltf(scene, {skinning}, {q}, path, settings, nullptr, nullptr).ok);
        Scene written;
        ImportSettings at_input;
        SampleTimes times{{mesh.times}, {mesh.clips}};
        at_input.sample = &times;
        ASSERT_TRUE(importGltf(path, at_input, written, nullptr).ok);
        ASSERT_TRUE(compareScenes(scene, written, reports[to_stored ? "stored" : "float"]).ok);
    }
    std::printf("[ export   ] 8-bit positions, refit to the float rest / to the stored rest: RMS %.3g / %.3g D, "
                "max %.3g / %.3g D\n",
                reports["float"].rms_relative, reports["stored"].rms_relative, reports["float"].max_error_relative,
                reports["stored"].max_error_relative);
    EXPECT_LT(reports["stored"].rms_relative, 0.9 * reports["float"].rms_relative);
    EXPECT_LE(reports["stored"].max_error_relative, reports["float"].max_error_relative);
    // Without quantized positions the file stores the float rest.
    EXPECT_EQ(storedRest(mesh, ExportSettings{}), mesh.rest);
}

// With --quantize-mesh residual targets are whole units of the quantized POSITION (residualTargetGrid), written as
// non-normalized BYTE or SHORT (KHR_mesh_quantization) where they fit: the values read back are the fitted targets
// taken to those units (grid.to_world^-1).
TEST(ExportOptions, QuantizedResidualTargetsAreWholePositionUnits) {
    Scene scene;
    Skinning skinning;
    ASSERT_NO_FATAL_FAILURE(solveTentacle(4, scene, skinning));
    const AnimatedMesh& mesh = scene.meshes[0];
    for (const int bits : {8, 14}) {
        SCOPED_TRACE(bits);
        ExportSettings settings;
        settings.quantize_mesh = true;
        settings.position_bits = bits;
        AnimatedMesh as_stored = mesh;
        as_stored.rest = storedRest(mesh, settings);
        Skinning fitted = skinning;
        const QuantizedSkin q = quantizeSkin(as_stored, 8, fitted);
        const TargetGrid grid = residualTargetGrid(mesh, settings);
        ASSERT_EQ(grid.step, 1.0);
        fitResidualTargets(as_stored, 3, grid, fitted);
        const Eigen::Index R = fitted.target_weights.cols();
        ASSERT_GE(R, 3);
        const std::string path = tempPath("quantized_targets_" + std::to_string(bits) + ".glb");
        ASSERT_TRUE(writeGltf(scene, {fitted}, {q}, path, settings, nullptr, nullptr).ok);
        const tinygltf::Model model = loadModel(path, true);
        ASSERT_EQ(model.meshes.size(), 1u);
        const tinygltf::Primitive& primitive = model.meshes[0].primitives[0];
        ASSERT_EQ(primitive.targets.size(), size_t(R));
        const Eigen::Matrix3d to_stored = grid.to_world.inverse();
        for (Eigen::Index r = 0; r < R; ++r) {
            const tinygltf::Accessor& accessor = model.accessors[size_t(primitive.targets[size_t(r)].at("POSITION"))];
            EXPECT_TRUE(accessor.componentType == TINYGLTF_COMPONENT_TYPE_BYTE ||
                        accessor.componentType == TINYGLTF_COMPONENT_TYPE_SHORT)
                << "target " << r << ": component type " << accessor.componentType;
            EXPECT_FALSE(accessor.normalized);
            const std::vector<double> values = readAccessor(model, primitive.targets[size_t(r)].at("POSITION"), true);
            ASSERT_EQ(values.size(), size_t(3 * mesh.rest.cols()));
            for (Eigen::Index i = 0; i < mesh.rest.cols(); ++i) {
                const Eigen::Vector3d expected = to_stored * fitted.targets.block<3, 1>(3 * r, i).cast<double>();
                for (int a = 0; a < 3; ++a)
                    ASSERT_NEAR(values[size_t(3 * i + a)], expected(a), 1e-3) << "target " << r << " vertex " << i;
            }
        }
    }
}


}  // namespace
}  // namespace hyperskin::test
