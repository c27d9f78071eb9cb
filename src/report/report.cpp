// hyperskin: reconstruction error and bitrate -> text lines and JSON. API and license in hyperskin.h.
// Metrics: docs/algorithm.md section 5 (E_RMS after Kavan et al. 2010, KG error after Karni & Gotsman 2004).
#include <hyperskin/stages.h>
#include "util/util.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>

namespace hyperskin {

namespace {

std::string meshName(const AnimatedMesh& mesh, size_t m) {
    return mesh.label.empty() ? "mesh instance " + std::to_string(m) : mesh.label;
}

bool hasFrames(const AnimatedMesh& mesh) { return mesh.animated && mesh.frames.rows() > 0 && mesh.rest.cols() > 0; }

// Bits per vertex per frame of `bytes`; 0 when there is nothing to divide by.
double bpvf(double bits, int64_t vertex_frames) { return vertex_frames > 0 ? bits / double(vertex_frames) : 0.0; }

}  // namespace

Status compareScenes(const Scene& reference, const Scene& candidate, Report& report) {
    // Sums in double over float input: 3FV can reach 1e9 terms, float would lose the small errors.
    double squared_error = 0;    // ||A - A'||_F^2
    double squared_spread = 0;   // ||A - E(A)||_F^2
    double max_squared = 0;
    double still_squared = 0;    // largest, between the poses shown without animation
    int64_t vertices = 0, frames = 0, vertex_frames = 0, morph_bytes = 0;
    double normal_max = -1, normal_sum = 0, normal_frame_mean = -1;  // degrees
    int64_t normal_count = 0;
    double model_bits = 0;
    int meshes = 0;
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
    Eigen::Vector3d hi = -lo;

    for (size_t m = 0; m < reference.meshes.size(); ++m) {
        const AnimatedMesh& ref = reference.meshes[m];
        if (!hasFrames(ref)) continue;
        const std::string name = meshName(ref, m);
        const int64_t V = ref.rest.cols();
        if (ref.frames.cols() != V || ref.frames.rows() % 3 != 0)
            return Status::error(name + ": reference frames are " + std::to_string(ref.frames.rows()) + " x " +
                                 std::to_string(ref.frames.cols()) + ", expected 3F x " + std::to_string(V));
        const int64_t F = ref.frames.rows() / 3;
        if (m >= candidate.meshes.size())
            return Status::error(name + ": candidate has " + std::to_string(candidate.meshes.size()) +
                                 " mesh instances, expected at least " + std::to_string(m + 1));
        const AnimatedMesh& cand = candidate.meshes[m];
        const bool cand_static = cand.frames.rows() == 0;
        const int64_t cand_vertices = cand_static ? cand.rest.cols() : cand.frames.cols();
        if (cand_vertices != V)
            return Status::error(name + ": candidate has " + std::to_string(cand_vertices) + " vertices, expected " +
                                 std::to_string(V));
        if (!cand_static && cand.frames.rows() != ref.frames.rows())
            return Status::error(name + ": candidate has " + std::to_string(cand.frames.rows() / 3) +
                                 " frames, expected " + std::to_string(F));

        for (int64_t i = 0; i < V; ++i) {
            const Eigen::Vector3d p = ref.rest.col(i).cast<double>();
            lo = lo.cwiseMin(p);
            hi = hi.cwiseMax(p);
        }
        for (int64_t k = 0; k < F; ++k) {
            const Eigen::MatrixXd a = ref.frames.middleRows(3 * k, 3).cast<double>();  // 3 x V
            const Eigen::MatrixXd b = cand_static ? Eigen::MatrixXd(stillPose(cand).cast<double>())
                                                  : Eigen::MatrixXd(cand.frames.middleRows(3 * k, 3).cast<double>());
            const Eigen::VectorXd distance2 = (a - b).colwise().squaredNorm().transpose();  // V
            squared_error += distance2.sum();
            max_squared = std::max(max_squared, distance2.maxCoeff());
            const Eigen::Vector3d centroid = a.rowwise().mean();
            squared_spread += (a.colwise() - centroid).squaredNorm();
            if (cand_static || !hasFrameNormals(ref) || !hasFrameNormals(cand)) continue;
            double frame_sum = 0;
            int64_t frame_count = 0;
            for (int64_t i = 0; i < V; ++i) {
                const Eigen::Vector3d n = ref.frame_normals.block<3, 1>(3 * k, i).cast<double>();
                const Eigen::Vector3d c = cand.frame_normals.block<3, 1>(3 * k, i).cast<double>();
                if (n.squaredNorm() == 0 || c.squaredNorm() == 0) continue;  // no direction
                const double angle = angleDegrees(n, c);
                normal_max = std::max(normal_max, angle);
                frame_sum += angle;
                ++frame_count;
            }
            normal_sum += frame_sum;
            normal_count += frame_count;
            if (frame_count > 0) normal_frame_mean = std::max(normal_frame_mean, frame_sum / double(frame_count));
        }
        if (stillPose(cand).cols() == V)
            still_squared = std::max(
                still_squared,
                (stillPose(ref).cast<double>() - stillPose(cand).cast<double>()).colwise().squaredNorm().maxCoeff());
        // The paper's model per instance: 12 floats per bone per frame, one float per bone per vertex.
        const double B = double(std::min<int64_t>(report.bones, V));
        model_bits += 32.0 * 12.0 * B * double(F) + 32.0 * B * double(V);
        vertices += V;
        frames = std::max(frames, F);
        vertex_frames += V * F;
        morph_bytes += ref.morph_target_bytes;
        ++meshes;
    }
    if (meshes == 0)
        return Status::error(reference.path + ": no animated mesh to compare (every instance is static)");

    const double D = (hi - lo).norm();
    const double coordinates = 3.0 * double(vertex_frames);
    const double error_norm = std::sqrt(squared_error);
    report.meshes = meshes;
    report.vertices = vertices;
    report.frames = frames;
    report.vertex_frames = vertex_frames;
    report.diagonal = D;
    report.e_rms = D > 0 ? 1000.0 * error_norm / std::sqrt(coordinates) * 2.0 / D : 0.0;
    report.rms = std::sqrt(squared_error / double(vertex_frames));
    report.rms_relative = D > 0 ? report.rms / D : 0.0;
    report.max_error = std::sqrt(max_squared);
    report.max_error_relative = D > 0 ? report.max_error / D : 0.0;
    report.max_error_still = std::sqrt(still_squared);
    report.max_error_still_relative = D > 0 ? report.max_error_still / D : 0.0;
    report.normal_max_degrees = normal_count > 0 ? normal_max : -1;
    report.normal_mean_degrees = normal_count > 0 ? normal_sum / double(normal_count) : -1;
    report.normal_frame_mean_degrees = normal_count > 0 ? normal_frame_mean : -1;
    // A reference with no spread (every frame one point) has no meaningful KG error: 0 when the
    // candidate matches, infinity (JSON null) when it does not.
    report.kg_error = squared_spread > 0 ? 100.0 * error_norm / std::sqrt(squared_spread)
                      : squared_error > 0 ? std::numeric_limits<double>::infinity()
                                          : 0.0;

    report.input_bytes = reference.input_bytes;
    if (report.output_bytes == 0) report.output_bytes = candidate.input_bytes;
    report.morph_target_bytes = morph_bytes;
    report.bpvf_model = bpvf(model_bits, vertex_frames);
    report.bpvf_animation =
        bpvf(8.0 * double(report.animation_bytes + report.skin_bytes + report.inverse_bind_bytes + report.target_bytes),
             vertex_frames);
    report.bpvf_targets = bpvf(8.0 * double(report.target_bytes), vertex_frames);
    report.bpvf_geometry = bpvf(8.0 * double(report.geometry_bytes), vertex_frames);
    report.bpvf_file = bpvf(8.0 * double(report.output_bytes), vertex_frames);
    report.bpvf_input_morph = bpvf(8.0 * double(morph_bytes), vertex_frames);
    return {};
}

namespace {

std::string number(double value) {
    if (!std::isfinite(value)) return value > 0 ? "inf" : "nan";
    char text[64];
    std::snprintf(text, sizeof text, "%.4g", value);
    return text;
}

std::string percent(double fraction) {
    char text[64];
    std::snprintf(text, sizeof text, "%.3g%%", 100.0 * fraction);
    return text;
}

// Whether the writer measured the skin's parts of the file (a report of two files compared has none).
bool partsMeasured(const Report& r) { return r.animation_bytes + r.skin_bytes + r.inverse_bind_bytes > 0; }

// The file bytes outside the measured parts: the JSON, what the input carries over (images, other meshes
// and animations) and padding; 0 where the parts or the file size are not known.
int64_t otherBytes(const Report& r) {
    if (!partsMeasured(r) || r.output_bytes <= 0) return 0;
    return r.output_bytes - r.animation_bytes - r.skin_bytes - r.inverse_bind_bytes - r.target_bytes - r.geometry_bytes;
}

struct Lines {
    std::string text;
    void add(const std::string& name, const std::string& value, const std::string& unit = "") {
        // Padded by hand: a label from the input may hold any byte, a NUL too, which printf would stop at.
        std::string s = name + std::string(name.size() < 20 ? 20 - name.size() : 0, ' ') + " " + value +
                        std::string(value.size() < 12 ? 12 - value.size() : 0, ' ') + " " + unit;
        s.erase(s.find_last_not_of(' ') + 1);
        text += s + "\n";
    }
};

}  // namespace

std::string reportText(const Report& r) {
    Lines out;
    out.add("meshes", std::to_string(r.meshes), "animated instances compared");
    out.add("vertices", std::to_string(r.vertices));
    out.add("frames", std::to_string(r.frames));
    out.add("bones", r.bones > 0 ? std::to_string(r.bones) : "-", r.bones > 0 ? "" : "(not known)");
    out.add("influences", r.influences > 0 ? std::to_string(r.influences) : "-",
            r.influences > 0 ? "per vertex" : "(not known)");
    out.add("e_rms", number(r.e_rms), "(paper's error: 1000 * RMS coordinate error * 2 / diagonal)");
    out.add("rms", number(r.rms), "mesh units (" + percent(r.rms_relative) + " of diagonal)");
    out.add("max error", number(r.max_error), "mesh units (" + percent(r.max_error_relative) + " of diagonal)");
    out.add("max no clip", number(r.max_error_still),
            "mesh units (" + percent(r.max_error_still_relative) + " of diagonal, as shown without animation)");
    if (r.max_error_between_keys >= 0)
        out.add("max between keys", number(r.max_error_between_keys),
                "mesh units (" + percent(r.max_error_between_keys_relative) + " of diagonal, at 240 Hz and 7 points between keys)");
    if (r.keys_added > 0)
        out.add("keys added", std::to_string(r.keys_added), "between the input's, where the skin strayed");
    if (r.normal_max_degrees >= 0)
        out.add("normals", number(r.normal_mean_degrees) + " / " + number(r.normal_frame_mean_degrees) + " / " +
                               number(r.normal_max_degrees),
                "degrees mean / worst frame's mean / largest (the input's against the output's, as engines show them)");
    out.add("kg error", number(r.kg_error), "% (Karni-Gotsman)");
    out.add("diagonal", number(r.diagonal), "mesh units (rest-pose bounding box)");
    if (r.rounding_rms_before > 0 || r.rounding_rms_after > 0)
        out.add("weight rounding", number(r.rounding_rms_before) + " -> " + number(r.rounding_rms_after),
                "mesh units RMS (rounded weights: before -> after the quantize refit)");
    const bool skinned = r.bones > 0;
    const bool measured = partsMeasured(r);
    out.add("bpvf model", skinned ? number(r.bpvf_model) : "-",
            "bits/vertex/frame (paper's model, float bones and weights)");
    out.add("bpvf animation", measured ? number(r.bpvf_animation) : "-",
            "bits/vertex/frame (joint animation + skin + inverse binds + morph targets)");
    if (r.residual_targets > 0 || r.correction_targets > 0 || r.normal_targets > 0)
        out.add("bpvf targets", number(r.bpvf_targets),
                "bits/vertex/frame (" + std::to_string(r.residual_targets) + " residual, " +
                    std::to_string(r.correction_targets) + " key-correction and " + std::to_string(r.normal_targets) +
                    " normal morph targets, in the above)");
    if (r.correction_targets > 0)
        out.add("corrected", std::to_string(r.corrected_vertices),
                "vertex-keys (moved by the key corrections, --max-error)");
    if (r.fallback_vertices > 0)
        out.add("fallback", std::to_string(r.fallback_vertices),
                "vertices (at an identity bone, placed by the corrections alone: their bones could not carry them)");
    out.add("bpvf geometry", r.geometry_bytes > 0 ? number(r.bpvf_geometry) : "-",
            "bits/vertex/frame (rest geometry of the skinned meshes, as stored)");
    out.add("bpvf file", number(r.bpvf_file), "bits/vertex/frame (whole output file)");
    out.add("bpvf input morph", number(r.bpvf_input_morph), "bits/vertex/frame (input morph targets)");
    out.add("input size", std::to_string(r.input_bytes), "bytes");
    std::string ratio;
    if (r.output_bytes > 0 && r.input_bytes > 0) {
        const double x = double(r.input_bytes) / double(r.output_bytes);
        ratio = x >= 1 ? " (" + number(x) + "x smaller than the input)" : " (" + number(1 / x) + "x larger than the input)";
    }
    out.add("output size", std::to_string(r.output_bytes), "bytes" + ratio);
    if (measured) {
        out.add("animation data", std::to_string(r.animation_bytes), "bytes");
        out.add("skin attributes", std::to_string(r.skin_bytes), "bytes");
        out.add("inverse binds", std::to_string(r.inverse_bind_bytes), "bytes");
        if (r.residual_targets > 0 || r.correction_targets > 0 || r.normal_targets > 0)
            out.add("target data", std::to_string(r.target_bytes), "bytes (residual, correction and normal targets)");
    }
    if (r.geometry_bytes > 0) out.add("geometry data", std::to_string(r.geometry_bytes), "bytes");
    if (measured && r.output_bytes > 0)
        out.add("other data", std::to_string(otherBytes(r)), "bytes (JSON, what the input carries over, padding)");
    if (r.max_error_target > 0 || r.rms_error_target > 0)
        out.add("targets", r.targets_met ? "met" : "MISSED",
                (r.max_error_target > 0 ? "max error " + percent(r.max_error_target) + " of diagonal at any moment" : "") +
                    std::string(r.max_error_target > 0 && r.rms_error_target > 0 ? ", " : "") +
                    (r.rms_error_target > 0 ? "rms " + percent(r.rms_error_target) + " of diagonal" : ""));
    for (const MeshChoice& c : r.mesh_choices)
        out.add("mesh " + std::to_string(c.instance),
                c.written == "skin" ? "skin, " + std::to_string(c.bones) + " bones" : c.written,
                c.label + (c.why.empty() ? "" : ": " + c.why));
    for (const auto& [stage, seconds] : r.seconds) out.add("time " + stage, number(seconds), "s");
    return out.text;
}

std::string reportJson(const Report& r) {
    nlohmann::ordered_json j;
    j["version"] = HYPERSKIN_VERSION;
    j["meshes"] = r.meshes;
    j["vertices"] = r.vertices;
    j["frames"] = r.frames;
    j["vertex_frames"] = r.vertex_frames;
    j["bones"] = r.bones;
    j["influences"] = r.influences;
    j["e_rms"] = r.e_rms;
    j["rms"] = r.rms;
    j["rms_relative"] = r.rms_relative;
    j["max_error"] = r.max_error;
    j["max_error_relative"] = r.max_error_relative;
    j["max_error_still"] = r.max_error_still;
    j["max_error_still_relative"] = r.max_error_still_relative;
    if (r.max_error_between_keys >= 0)
        j["max_error_between_keys"] = r.max_error_between_keys;
    else
        j["max_error_between_keys"] = nullptr;  // not measured
    if (r.max_error_between_keys >= 0)
        j["max_error_between_keys_relative"] = r.max_error_between_keys_relative;
    else
        j["max_error_between_keys_relative"] = nullptr;
    j["keys_added"] = r.keys_added;
    j["rounding_rms_before"] = r.rounding_rms_before;
    j["rounding_rms_after"] = r.rounding_rms_after;
    if (r.normal_max_degrees >= 0) {
        j["normal_max_degrees"] = r.normal_max_degrees;
        j["normal_mean_degrees"] = r.normal_mean_degrees;
        j["normal_frame_mean_degrees"] = r.normal_frame_mean_degrees;
    } else {
        j["normal_max_degrees"] = nullptr;  // not measured: no instance with normals on both sides
        j["normal_mean_degrees"] = nullptr;
        j["normal_frame_mean_degrees"] = nullptr;
    }
    j["kg_error"] = r.kg_error;  // non-finite values are written as null
    j["diagonal"] = r.diagonal;
    j["bpvf_model"] = r.bpvf_model;
    j["bpvf_animation"] = r.bpvf_animation;
    j["bpvf_geometry"] = r.bpvf_geometry;
    j["bpvf_targets"] = r.bpvf_targets;
    j["residual_targets"] = r.residual_targets;
    j["correction_targets"] = r.correction_targets;
    j["normal_targets"] = r.normal_targets;
    j["corrected_vertices"] = r.corrected_vertices;
    j["fallback_vertices"] = r.fallback_vertices;
    j["bpvf_file"] = r.bpvf_file;
    j["bpvf_input_morph"] = r.bpvf_input_morph;
    j["input_bytes"] = r.input_bytes;
    j["output_bytes"] = r.output_bytes;
    j["animation_bytes"] = r.animation_bytes;
    j["skin_bytes"] = r.skin_bytes;
    j["inverse_bind_bytes"] = r.inverse_bind_bytes;
    j["geometry_bytes"] = r.geometry_bytes;
    j["target_bytes"] = r.target_bytes;
    j["other_bytes"] = otherBytes(r);
    j["morph_target_bytes"] = r.morph_target_bytes;
    nlohmann::ordered_json choices = nlohmann::ordered_json::array();
    for (const MeshChoice& c : r.mesh_choices) {
        nlohmann::ordered_json one;
        one["instance"] = c.instance;
        one["label"] = c.label;
        one["written"] = c.written;
        one["why"] = c.why;
        one["bones"] = c.bones;
        if (c.skin_file_bytes >= 0) one["skin_file_bytes"] = c.skin_file_bytes;
        if (c.kept_file_bytes >= 0) one["kept_file_bytes"] = c.kept_file_bytes;
        choices.push_back(one);
    }
    j["mesh_choices"] = choices;
    j["max_error_target"] = r.max_error_target;
    j["rms_error_target"] = r.rms_error_target;
    j["targets_met"] = r.targets_met;
    nlohmann::ordered_json seconds = nlohmann::ordered_json::object();
    for (const auto& [stage, value] : r.seconds) seconds[stage] = value;
    j["seconds"] = seconds;
    return j.dump(2) + "\n";
}

}  // namespace hyperskin
