// hyperskin: ground-truth skinning files and the weight error against them. API and license in hyperskin.h.
#include <hyperskin/stages.h>

#include <algorithm>
#include <fstream>
#include <iterator>
#include <limits>
#include <vector>

namespace hyperskin {

namespace {

bool readFloats(const std::string& path, std::vector<float>& values) {
    std::ifstream in(path, std::ios::binary);
    if (!in) return false;
    const std::vector<char> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (bytes.size() % 4 != 0) return false;
    values.resize(bytes.size() / 4);
    std::copy(bytes.begin(), bytes.end(), reinterpret_cast<char*>(values.data()));
    return true;
}

}  // namespace

Status readGroundTruth(const std::string& weights_path, const std::string& transforms_path, int vertices,
                       int frames, Skinning& truth) {
    std::vector<float> w, t;
    if (!readFloats(weights_path, w)) return Status::error(weights_path + ": cannot read float32 weights");
    if (!readFloats(transforms_path, t)) return Status::error(transforms_path + ": cannot read float32 transforms");
    const size_t V = size_t(std::max(vertices, 0)), F = size_t(std::max(frames, 0));
    if (V == 0 || w.empty() || w.size() % V != 0)
        return Status::error(weights_path + ": " + std::to_string(w.size()) + " floats, expected a multiple of " +
                             std::to_string(V) + " vertices");
    const size_t h = w.size() / V;
    if (t.size() != F * h * 12)
        return Status::error(transforms_path + ": " + std::to_string(t.size()) + " floats, expected " +
                             std::to_string(F * h * 12) + " (" + std::to_string(F) + " frames x " +
                             std::to_string(h) + " bones x 12)");
    Eigen::MatrixXd weights(h, V);
    for (size_t i = 0; i < V; ++i)
        for (size_t j = 0; j < h; ++j) weights(Eigen::Index(j), Eigen::Index(i)) = w[i * h + j];
    truth.weights = weights.sparseView(0.0, 0.0);
    truth.transforms.resize(Eigen::Index(3 * F), Eigen::Index(4 * h));
    for (size_t k = 0; k < F; ++k)
        for (size_t j = 0; j < h; ++j)
            for (size_t r = 0; r < 3; ++r)
                for (size_t c = 0; c < 4; ++c)
                    truth.transforms(Eigen::Index(3 * k + r), Eigen::Index(4 * j + c)) = t[((k * h + j) * 3 + r) * 4 + c];
    truth.rigid = false;
    return Status{};
}

double matchedWeightError(const Eigen::MatrixXd& recovered, const Eigen::MatrixXd& truth) {
    const int h = int(truth.rows());
    if (h == 0 || recovered.rows() != truth.rows() || recovered.cols() != truth.cols()) return 0;
    auto centred = [](const Eigen::MatrixXd& W) {
        Eigen::MatrixXd C = W.colwise() - W.rowwise().mean();
        for (int j = 0; j < C.rows(); ++j) {
            const double n = C.row(j).norm();
            if (n > 0) C.row(j) /= n;
        }
        return C;
    };
    const Eigen::MatrixXd correlation = centred(recovered) * centred(truth).transpose();  // h x h
    std::vector<int> match(size_t(h), -1);
    std::vector<char> used(size_t(h), 0);
    for (int round = 0; round < h; ++round) {
        double best = -std::numeric_limits<double>::infinity();
        int ba = 0, bb = 0;
        for (int a = 0; a < h; ++a)
            for (int b = 0; b < h; ++b)
                if (match[size_t(a)] < 0 && !used[size_t(b)] && correlation(a, b) > best)
                    best = correlation(a, b), ba = a, bb = b;
        match[size_t(ba)] = bb;
        used[size_t(bb)] = 1;
    }
    double sum = 0;
    for (int a = 0; a < h; ++a) sum += (recovered.row(a) - truth.row(match[size_t(a)])).cwiseAbs().sum();
    return sum / double(truth.size());
}

}  // namespace hyperskin
