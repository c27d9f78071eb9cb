// hyperskin tests: an input kind whose solve takes long (rigid bones on armature.glb, label `long`): the still
// pose of a skinned input far from every key. API and license in include/hyperskin/hyperskin.h.
#include "support/conversion.h"
#include "support/helpers.h"

#include <string>

namespace hyperskin::test {
namespace {

// The still pose of a skinned input far from every key: armature.glb's joints at rest below node 'armature'
// (turned 0.7 rad, scale 1.3; the clips turn the joints or the armature). Rigid bones fit it from the nearest
// key, and the still pose must come out within the error at the keys, although the clips never show it (clip
// 'turn' at 0 s is that pose turned).
TEST(InputKinds, RigidStillPoseOfASkinFarFromItsKeys) {
    const std::string output = outputPath("armature_rigid.glb");
    SolveSettings settings = bones(16, 4);
    settings.rigid = true;
    Conversion c;
    convert(inputPath("armature.glb"), output, settings, c);
    ASSERT_FALSE(HasFatalFailure());
    ASSERT_EQ(c.input.meshes.size(), 1u);
    const AnimatedMesh& in = c.input.meshes[0];
    ASSERT_EQ(in.still.cols(), in.rest.cols());
    EXPECT_LT(c.report.max_error_relative, 0.003);
    const double still_error = c.report.max_error_still_relative;  // the written still pose (compareScenes)
    EXPECT_LT(still_error, 0.0015);
    EXPECT_LT(still_error, c.report.max_error_relative);
    expectValid({output});
}

}  // namespace
}  // namespace hyperskin::test
