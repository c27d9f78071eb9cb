// hyperskin: a folder of OBJ files as the frames of one animated mesh. API and license in hyperskin.h.
#include "gltf/names.h"
#include "util/util.h"

#include <hyperskin/stages.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace hyperskin {

namespace {

namespace fs = std::filesystem;

// Digit runs compare as numbers: frame2 < frame10.
bool naturalLess(const std::string& a, const std::string& b) {
    size_t i = 0, j = 0;
    while (i < a.size() && j < b.size()) {
        const bool da = std::isdigit(static_cast<unsigned char>(a[i])),
                   db = std::isdigit(static_cast<unsigned char>(b[j]));
        if (da && db) {
            size_t ie = i, je = j;
            while (ie < a.size() && std::isdigit(static_cast<unsigned char>(a[ie]))) ++ie;
            while (je < b.size() && std::isdigit(static_cast<unsigned char>(b[je]))) ++je;
            size_t is = i, js = j;
            while (is + 1 < ie && a[is] == '0') ++is;
            while (js + 1 < je && b[js] == '0') ++js;
            if (ie - is != je - js) return ie - is < je - js;
            const int c = a.compare(is, ie - is, b, js, je - js);
            if (c != 0) return c < 0;
            i = ie;
            j = je;
        } else {
            if (a[i] != b[j]) return a[i] < b[j];
            ++i;
            ++j;
        }
    }
    if (i < a.size() || j < b.size()) return a.size() - i < b.size() - j;
    return a < b;
}

struct ObjData {
    std::vector<float> positions;  // 3 V
    std::vector<Eigen::Vector3i> triangles;
};

Status parseObj(const fs::path& path, ObjData& out, int64_t& bytes) {
    const std::string name = path.filename().string();
    std::ifstream in(path, std::ios::binary);
    if (!in) return Status::error(name + ": cannot open");
    std::string line;
    int line_number = 0;
    std::vector<std::pair<long, int>> faces;  // raw index, line; resolved after reading all vertices
    std::vector<int> face_sizes;
    while (std::getline(in, line)) {
        ++line_number;
        bytes += int64_t(line.size()) + 1;
        size_t p = line.find_first_not_of(" \t");
        if (p == std::string::npos || p + 1 >= line.size()) continue;
        const char* s = line.c_str() + p;
        if (s[0] == 'v' && (s[1] == ' ' || s[1] == '\t')) {
            const char* c = s + 2;
            for (int k = 0; k < 3; ++k) {
                char* end = nullptr;
                const double x = std::strtod(c, &end);
                if (end == c || !std::isfinite(x) || !std::isfinite(float(x)))
                    return Status::error(name + " line " + std::to_string(line_number) +
                                         ": vertex needs 3 finite coordinates");
                out.positions.push_back(float(x));
                c = end;
            }
        } else if (s[0] == 'f' && (s[1] == ' ' || s[1] == '\t')) {
            const long vertex_count = long(out.positions.size() / 3);
            std::istringstream tokens(std::string(s + 2));
            std::string token;
            int size = 0;
            while (tokens >> token) {
                char* end = nullptr;
                const long k = std::strtol(token.c_str(), &end, 10);
                if (end == token.c_str() || k == 0 || (*end != '\0' && *end != '/'))
                    return Status::error(name + " line " + std::to_string(line_number) + ": face index '" + token +
                                         "' is not a valid vertex reference");
                faces.emplace_back(k < 0 ? vertex_count + k : k - 1, line_number);
                ++size;
            }
            face_sizes.push_back(size);
        }
    }
    const long V = long(out.positions.size() / 3);
    size_t at = 0;
    for (int size : face_sizes) {
        for (int k = 0; k < size; ++k)
            if (faces[at + size_t(k)].first < 0 || faces[at + size_t(k)].first >= V)
                return Status::error(name + " line " + std::to_string(faces[at + size_t(k)].second) +
                                     ": face refers to a vertex outside 1.." + std::to_string(V));
        for (int k = 1; k + 1 < size; ++k)
            out.triangles.emplace_back(int(faces[at].first), int(faces[at + size_t(k)].first),
                                       int(faces[at + size_t(k) + 1].first));
        at += size_t(size);
    }
    return {};
}

Status importObjImpl(const std::string& folder, const std::string& rest_obj, Scene& result,
                     std::vector<std::string>* warnings) {
    (void)warnings;
    const std::string folder_name = baseName(folder);
    std::error_code ec;
    if (!fs::is_directory(folder, ec)) return Status::error(folder_name + ": not a folder");
    std::vector<std::string> names;
    for (const auto& entry : fs::directory_iterator(folder, ec)) {
        if (!entry.is_regular_file(ec)) continue;
        std::string ext = entry.path().extension().string();
        std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
        if (ext == ".obj") names.push_back(entry.path().filename().string());
    }
    if (ec) return Status::error(folder_name + ": cannot list: " + ec.message());
    if (names.empty()) return Status::error(folder_name + ": no .obj files");
    std::sort(names.begin(), names.end(), naturalLess);

    int64_t bytes = 0;
    std::vector<ObjData> frames(names.size());
    for (size_t k = 0; k < names.size(); ++k) {
        Status st = parseObj(fs::path(folder) / names[k], frames[k], bytes);
        if (!st.ok) return Status::error(folder_name + "/" + st.message);
        if (frames[k].positions.size() != frames[0].positions.size())
            return Status::error(folder_name + "/" + names[k] + ": " + std::to_string(frames[k].positions.size() / 3) +
                                 " vertices, expected " + std::to_string(frames[0].positions.size() / 3) + " as in " +
                                 names[0]);
    }
    const Eigen::Index V = Eigen::Index(frames[0].positions.size() / 3);
    if (V == 0) return Status::error(folder_name + "/" + names[0] + ": no vertices");
    ObjData rest;
    if (!rest_obj.empty()) {
        Status st = parseObj(rest_obj, rest, bytes);
        if (!st.ok) return st;
        if (Eigen::Index(rest.positions.size() / 3) != V)
            return Status::error(baseName(rest_obj) + ": " + std::to_string(rest.positions.size() / 3) +
                                 " vertices, expected " + std::to_string(V) + " as in " + folder_name + "/" + names[0]);
        if (rest.triangles.empty()) rest.triangles = frames[0].triangles;
    } else {
        rest = frames[0];
    }

    AnimatedMesh am;
    am.label = folder_name;
    am.rest = Eigen::Map<const Eigen::Matrix3Xf>(rest.positions.data(), 3, V);
    const int F = int(frames.size());
    am.frames.resize(3 * Eigen::Index(F), V);
    am.times.resize(F);
    for (int k = 0; k < F; ++k) {
        am.frames.middleRows(3 * Eigen::Index(k), 3) =
            Eigen::Map<const Eigen::Matrix3Xf>(frames[size_t(k)].positions.data(), 3, V);
        am.times(k) = float(k / 30.0);
    }
    am.clips.push_back(ClipRange{0, folder_name, 0, F, false});
    am.triangles.resize(3, Eigen::Index(rest.triangles.size()));
    for (size_t t = 0; t < rest.triangles.size(); ++t) am.triangles.col(Eigen::Index(t)) = rest.triangles[t];
    const double diagonal = boundingDiagonal(am.rest);
    am.animated = false;
    for (int k = 0; k < F && !am.animated; ++k)
        if ((am.frames.middleRows(3 * Eigen::Index(k), 3) - am.rest).cwiseAbs().maxCoeff() > 1e-7 * diagonal)
            am.animated = true;

    result = Scene();
    result.path = folder;
    result.input_bytes = bytes;
    result.meshes.push_back(std::move(am));
    return {};
}

}  // namespace

Status importObjSequence(const std::string& folder, const std::string& rest_obj, Scene& scene,
                         std::vector<std::string>* warnings) {
    try {
        return importObjImpl(folder, rest_obj, scene, warnings);
    } catch (const std::bad_alloc&) {
        return Status::error(baseName(folder) + ": out of memory while importing");
    } catch (const std::exception& e) {
        return Status::error(baseName(folder) + ": " + e.what());
    } catch (...) {
        return Status::error(baseName(folder) + ": unexpected error while importing");
    }
}

}  // namespace hyperskin
