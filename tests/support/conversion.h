// hyperskin tests: what `hyperskin compress` does, through the library API (import, solve, quantize, export,
// import again, compare), for the input-kind tests. API and license in include/hyperskin/hyperskin.h.
#pragma once

#include "gltf_files.h"
#include "helpers.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

namespace hyperskin::test {

inline std::string inputPath(const std::string& name) { return dataDir() + "/inputs/" + name; }

inline std::string outputPath(const std::string& name) { return tempFile("hyperskin_input_kinds_test", name); }

// Everything one conversion produced.
struct Conversion {
    Scene input;                          // include_static: instance m of the input is instance m of the output
    std::vector<Skinning> skinnings;      // empty for instances that are not animated
    std::vector<QuantizedSkin> quantized;
    Scene written;                        // the output at the input's key times
    Report report;                        // input against output
    std::vector<std::string> warnings;    // import, solve and export warnings
};

// What `hyperskin compress INPUT -o OUTPUT` does, through the library API.
inline void convert(const std::string& input, const std::string& output, const SolveSettings& solve, Conversion& c,
                    bool binary = true) {
    ImportSettings import_settings;
    import_settings.include_static = true;
    Status st = importGltf(input, import_settings, c.input, &c.warnings);
    ASSERT_TRUE(st.ok) << st.message;
    c.skinnings.assign(c.input.meshes.size(), Skinning());
    c.quantized.assign(c.input.meshes.size(), QuantizedSkin());
    for (size_t m = 0; m < c.input.meshes.size(); ++m) {
        const AnimatedMesh& mesh = c.input.meshes[m];
        if (!mesh.animated || mesh.frames.rows() == 0 || !leftAsMorphTargets(c.input, m).empty()) continue;  // as `hyperskin compress`
        st = solveSkinning(mesh, solve, c.skinnings[m], nullptr, &c.warnings);
        ASSERT_TRUE(st.ok) << mesh.label << ": " << st.message;
        c.quantized[m] = quantizeSkin(mesh, solve.weight_bits, c.skinnings[m]);
        fitStillPose(mesh, c.skinnings[m]);
    }
    ExportSettings export_settings;
    export_settings.binary = binary;
    st = writeGltf(c.input, c.skinnings, c.quantized, output, export_settings, nullptr, &c.warnings);
    ASSERT_TRUE(st.ok) << st.message;

    SampleTimes sample;
    for (const AnimatedMesh& mesh : c.input.meshes) {
        sample.times_per_mesh.push_back(mesh.times);
        sample.clips_per_mesh.push_back(mesh.clips);
    }
    ImportSettings reimport;
    reimport.include_static = true;
    reimport.sample = &sample;
    st = importGltf(output, reimport, c.written, nullptr);
    ASSERT_TRUE(st.ok) << output << ": " << st.message;
    st = compareScenes(c.input, c.written, c.report);
    ASSERT_TRUE(st.ok) << st.message;
}

inline SolveSettings bones(int count, int influences) {
    SolveSettings s;
    s.bones = count;
    s.influences = influences;
    return s;
}

// The Khronos validator (tests/support/validate.mjs) finds no error in the files. Without node or `npm ci` it
// cannot run; that is printed, and the other checks of the test still count.
inline void expectValid(const std::vector<std::string>& files) {
    if (!validatorInstalled()) {
        std::cout << "[ NOTE     ] glTF validator not installed (`npm ci` in " << repositoryRoot().string()
                  << "): not run\n";
        return;
    }
    expectValidatorPasses(files, outputPath("validate.log"));
}

}  // namespace hyperskin::test
