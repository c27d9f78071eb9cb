// hyperskin tests: import of OBJ sequences. API and license in include/hyperskin/hyperskin.h.
#include "support/gltf_files.h"
#include "support/helpers.h"
#include "gltf/codecs.h"
#include "gltf/document.h"
#include "solve/solve_internal.h"

#include <Eigen/SVD>
#include <nlohmann/json.hpp>
#include <tiny_gltf.h>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <random>

namespace hyperskin::test {
namespace {

namespace fs = std::filesystem;

// ---------------------------------------------------------------------------------------------
// OBJ sequences
// ---------------------------------------------------------------------------------------------

TEST(Import, ObjSequenceInNaturalOrder) {
    const fs::path folder = tempFolder("objseq");
    // A quad (fan-triangulated) and a triangle with negative (relative) indices and v/vt/vn forms.
    auto obj = [](float x) {
        std::ostringstream s;
        s << "# frame\nv " << x
          << " 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 3/1 4/1\nv 0 0 1\nf -5//1 -4//1 -1//1\n";
        return s.str();
    };
    writeText(folder / "f1.obj", obj(0.0f));
    writeText(folder / "f10.obj", obj(2.0f));
    writeText(folder / "f2.obj", obj(1.0f));
    writeText(folder / "notes.txt", "not a frame");
    Scene scene;
    Status st = importAnimation(folder.string(), "", ImportSettings{}, scene, nullptr);
    ASSERT_TRUE(st.ok) << st.message;
    ASSERT_EQ(scene.meshes.size(), 1u);
    EXPECT_EQ(scene.document, nullptr);
    const AnimatedMesh& mesh = scene.meshes[0];
    EXPECT_EQ(mesh.node, -1);
    EXPECT_EQ(mesh.mesh, -1);
    EXPECT_EQ(mesh.primitive, -1);
    ASSERT_EQ(mesh.rest.cols(), 5);
    ASSERT_EQ(mesh.frames.rows(), 9);
    EXPECT_EQ(mesh.frames(0, 0), 0.0f);  // f1
    EXPECT_EQ(mesh.frames(3, 0), 1.0f);  // f2
    EXPECT_EQ(mesh.frames(6, 0), 2.0f);  // f10
    EXPECT_EQ(mesh.rest(0, 0), 0.0f);    // rest = first file
    EXPECT_TRUE(mesh.animated);
    EXPECT_NEAR(mesh.times(2), 2 / 30.0, 1e-7);
    ASSERT_EQ(mesh.clips.size(), 1u);
    EXPECT_EQ(mesh.clips[0].animation, 0);
    EXPECT_EQ(mesh.clips[0].name, folder.filename().string());
    EXPECT_EQ(mesh.clips[0].frame_count, 3);
    Eigen::Matrix3Xi tris(3, 3);
    tris << 0, 0, 0, 1, 2, 1, 2, 3, 4;
    EXPECT_EQ(mesh.triangles, tris);

    // A separate rest pose.
    const fs::path rest = folder.parent_path() / (folder.filename().string() + "_rest.obj");
    writeText(rest, obj(-1.0f));
    st = importObjSequence(folder.string(), rest.string(), scene, nullptr);
    ASSERT_TRUE(st.ok) << st.message;
    EXPECT_EQ(scene.meshes[0].rest(0, 0), -1.0f);
    EXPECT_EQ(scene.meshes[0].frames.rows(), 9);
    fs::remove(rest);

    // A frame with a different vertex count.
    writeText(folder / "f3.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
    st = importObjSequence(folder.string(), "", scene, nullptr);
    ASSERT_FALSE(st.ok);
    EXPECT_NE(st.message.find("f3.obj: 3 vertices, expected 5 as in f1.obj"), std::string::npos) << st.message;
    writeText(folder / "f3.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n");
    st = importObjSequence(folder.string(), "", scene, nullptr);
    ASSERT_FALSE(st.ok);
    EXPECT_NE(st.message.find("f3.obj line 4"), std::string::npos) << st.message;
    fs::remove_all(folder);
}

TEST(Import, ObjSequenceRejectsEmptyFolder) {
    const fs::path folder = tempFolder("objempty");
    Scene scene;
    Status st = importObjSequence(folder.string(), "", scene, nullptr);
    ASSERT_FALSE(st.ok);
    EXPECT_NE(st.message.find("no .obj files"), std::string::npos) << st.message;
    fs::remove_all(folder);
}

}  // namespace
}  // namespace hyperskin::test
