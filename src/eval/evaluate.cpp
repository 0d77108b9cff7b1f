#include "meshmosaic/eval/evaluate.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numeric>

#include <nlohmann/json.hpp>

#include "meshmosaic/core/random.h"
#include "meshmosaic/mesh/io.h"
#include "meshmosaic/mesh/point_cloud.h"

namespace mm {

namespace {

// GEN's sample stream under independent_samples: a fixed, documented function of the seed.
constexpr uint64_t kGenStreamSalt = 0x67656e5f73616d70ULL;  // "gen_samp"

Status check_topology(const Mesh& mesh) {
  if (mesh.faces.empty()) return input_error("mesh has no faces");
  const int64_t n_vertices = static_cast<int64_t>(mesh.vertices.size());
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    for (int32_t v : mesh.faces[f]) {
      if (v < 0 || v >= n_vertices) {
        return input_error("face " + std::to_string(f) + " references vertex " + std::to_string(v) + " of " +
                           std::to_string(n_vertices));
      }
    }
  }
  for (size_t v = 0; v < mesh.vertices.size(); ++v) {
    if (!mesh.vertices[v].allFinite()) return input_error("vertex " + std::to_string(v) + " is not finite");
  }
  return Status::ok_status();
}

double total_area(const Mesh& mesh) {
  double area = 0.0;
  for (size_t f = 0; f < mesh.faces.size(); ++f) area += face_area(mesh, f);
  return area;
}

Status check_area(const Mesh& mesh) {
  const double area = total_area(mesh);
  if (!std::isfinite(area)) return input_error("surface area is not finite (coordinates too large)");
  if (!(area > 0.0)) {
    return input_error("zero surface area (all " + std::to_string(mesh.faces.size()) + " faces are degenerate)");
  }
  return Status::ok_status();
}

BoundingBox referenced_box(const Mesh& mesh) {
  std::vector<int32_t> all_faces(mesh.faces.size());  // (n_faces)
  std::iota(all_faces.begin(), all_faces.end(), 0);
  return bounding_box(mesh, all_faces);
}

Mesh transformed(const Mesh& mesh, const SimilarityTransform& transform) {
  Mesh out;
  out.faces = mesh.faces;
  out.vertices.reserve(mesh.vertices.size());
  for (const Vec3& v : mesh.vertices) out.vertices.push_back(transform.apply(v));
  return out;
}

Status check_options(const EvalOptions& options) {
  if (options.samples < 1 || options.samples > kMaxEvalSamples) {
    return usage_error("samples must be in [1, " + std::to_string(kMaxEvalSamples) + "], got " +
                       std::to_string(options.samples));
  }
  const MetricOptions& m = options.metrics;
  if (!(m.f1_threshold > 0.0) || !(m.edge_radius > 0.0) || !(m.edge_dot_threshold > 0.0) ||
      !(m.ef1_threshold > 0.0) || !std::isfinite(m.f1_threshold) || !std::isfinite(m.edge_radius) ||
      !std::isfinite(m.ef1_threshold)) {
    return usage_error("metric thresholds must be positive and finite");
  }
  if (m.edge_penalty_points < 1 || m.edge_penalty_points > 1'000'000) {
    return usage_error("edge penalty points must be in [1, 1000000]");
  }
  return Status::ok_status();
}

Status prefixed(const std::string& prefix, const Status& status) {
  return {status.code(), prefix + ": " + status.message()};
}

// One side in the evaluation frame: its statistics and its samples. Errors carry no prefix.
Result<SurfaceSamples> prepare_side(const Mesh& mesh, const SimilarityTransform& transform, size_t n_samples,
                                    uint64_t seed, MeshStats* stats) {
  const Mesh eval_mesh = transformed(mesh, transform);
  MM_RETURN_IF_ERROR(check_area(eval_mesh));
  *stats = mesh_stats(eval_mesh);
  return sample_surface(eval_mesh, n_samples, seed);
}

Result<EvalReport> evaluate_named(const Mesh& ref, const Mesh& gen, const EvalOptions& options,
                                  const std::string& ref_name, const std::string& gen_name) {
  MM_RETURN_IF_ERROR(check_options(options));
  // Topology first: the bounding boxes below index vertices through the faces.
  Status status = check_topology(ref);
  if (!status.ok()) return prefixed(ref_name, status);
  status = check_topology(gen);
  if (!status.ok()) return prefixed(gen_name, status);
  EvalReport report;
  report.options = options;
  report.ref_transform = evaluation_transform(referenced_box(ref), options.normalization);
  report.gen_transform = options.frame == NormalizationFrame::reference
                             ? report.ref_transform
                             : evaluation_transform(referenced_box(gen), options.normalization);
  const uint64_t gen_seed = options.independent_samples ? mix64(options.seed ^ kGenStreamSalt) : options.seed;
  Result<SurfaceSamples> ref_samples =
      prepare_side(ref, report.ref_transform, options.samples, options.seed, &report.ref);
  if (!ref_samples.ok()) return prefixed(ref_name, ref_samples.status());
  Result<SurfaceSamples> gen_samples = prepare_side(gen, report.gen_transform, options.samples, gen_seed, &report.gen);
  if (!gen_samples.ok()) return prefixed(gen_name, gen_samples.status());
  MM_ASSIGN_OR_RETURN(SampleMetrics metrics, sample_metrics(*ref_samples, *gen_samples, options.metrics));
  report.points = metrics.points;
  report.edges = metrics.edges;
  return report;
}

// A point cloud as the reference: its own points (a seeded subset when it has more than the
// samples asked for) with its normals, estimated when the file has none; no faces, no area.
Result<EvalReport> evaluate_cloud_reference(PointCloud cloud, const Mesh& gen, const EvalOptions& options,
                                            const std::string& gen_name) {
  MM_RETURN_IF_ERROR(check_options(options));
  if (Status status = check_topology(gen); !status.ok()) return prefixed(gen_name, status);
  if (cloud.normals.empty()) estimate_normals(cloud);
  BoundingBox box;
  box.min = box.max = cloud.points[0];
  for (const Vec3& p : cloud.points) {
    box.min = box.min.cwiseMin(p);
    box.max = box.max.cwiseMax(p);
  }
  EvalReport report;
  report.options = options;
  report.ref_transform = evaluation_transform(box, options.normalization);
  report.gen_transform = options.frame == NormalizationFrame::reference
                             ? report.ref_transform
                             : evaluation_transform(referenced_box(gen), options.normalization);
  std::vector<size_t> order(cloud.points.size());
  std::iota(order.begin(), order.end(), size_t{0});
  if (order.size() > options.samples) {
    Rng rng(options.seed);
    for (size_t i = 0; i < options.samples; ++i) std::swap(order[i], order[i + rng.below(order.size() - i)]);
    order.resize(options.samples);
  }
  SurfaceSamples ref;
  for (size_t i : order) {
    ref.points.push_back(report.ref_transform.apply(cloud.points[i]));
    ref.normals.push_back(cloud.normals[i]);
    ref.face_ids.push_back(-1);
  }
  report.ref.vertices = cloud.points.size();
  const uint64_t gen_seed = options.independent_samples ? mix64(options.seed ^ kGenStreamSalt) : options.seed;
  Result<SurfaceSamples> gen_samples = prepare_side(gen, report.gen_transform, options.samples, gen_seed, &report.gen);
  if (!gen_samples.ok()) return prefixed(gen_name, gen_samples.status());
  MM_ASSIGN_OR_RETURN(SampleMetrics metrics, sample_metrics(ref, *gen_samples, options.metrics));
  report.points = metrics.points;
  report.edges = metrics.edges;
  return report;
}

const char* yes_no(bool b) { return b ? "yes" : "no"; }

std::string format(const char* fmt, double value) {
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, fmt, value);
  return buffer;
}

}  // namespace

Result<Normalization> parse_normalization(const std::string& text) {
  if (text == "box") return Normalization::box;
  if (text == "diagonal") return Normalization::diagonal;
  if (text == "none") return Normalization::none;
  return usage_error("unknown normalisation '" + text + "' (expected box, diagonal or none)");
}

Result<NormalizationFrame> parse_normalization_frame(const std::string& text) {
  if (text == "each") return NormalizationFrame::each;
  if (text == "reference") return NormalizationFrame::reference;
  return usage_error("unknown normalisation frame '" + text + "' (expected each or reference)");
}

const char* normalization_name(Normalization normalization) {
  switch (normalization) {
    case Normalization::box: return "box";
    case Normalization::diagonal: return "diagonal";
    case Normalization::none: return "none";
  }
  return "?";
}

const char* normalization_frame_name(NormalizationFrame frame) {
  return frame == NormalizationFrame::reference ? "reference" : "each";
}

SimilarityTransform evaluation_transform(const BoundingBox& box, Normalization normalization) {
  SimilarityTransform t;
  if (normalization == Normalization::none) return t;
  t.center = box.center();
  const double size = normalization == Normalization::box ? box.extent().maxCoeff() : box.diagonal();
  t.scale = size > 0.0 && std::isfinite(size) ? 1.0 / size : 1.0;
  return t;
}

MeshStats mesh_stats(const Mesh& mesh) {
  MeshStats s;
  s.vertices = mesh.n_vertices();
  s.faces = mesh.n_faces();
  const EdgeStats edges = edge_stats(mesh);
  s.boundary_edges = edges.boundary_edges;
  s.non_manifold_edges = edges.non_manifold_edges;
  s.edge_manifold = edges.non_manifold_edges == 0;
  s.watertight = s.faces > 0 && edges.boundary_edges == 0 && edges.non_manifold_edges == 0;
  s.area = total_area(mesh);
  return s;
}

Status check_evaluable(const Mesh& mesh) {
  MM_RETURN_IF_ERROR(check_topology(mesh));
  return check_area(mesh);
}

Result<EvalReport> evaluate_meshes(const Mesh& ref, const Mesh& gen, const EvalOptions& options) {
  return evaluate_named(ref, gen, options, "reference mesh", "generated mesh");
}

Result<EvalReport> evaluate_files(const std::string& ref_path, const std::string& gen_path,
                                  const EvalOptions& options) {
  MM_RETURN_IF_ERROR(check_options(options));
  MM_ASSIGN_OR_RETURN(const bool ref_is_cloud, is_point_cloud_file(ref_path));
  if (ref_is_cloud) {
    MM_ASSIGN_OR_RETURN(PointCloud ref, read_point_cloud(ref_path));
    MM_ASSIGN_OR_RETURN(const Mesh gen, read_mesh(gen_path));
    return evaluate_cloud_reference(std::move(ref), gen, options, gen_path);
  }
  MM_ASSIGN_OR_RETURN(const Mesh ref, read_mesh(ref_path));
  MM_ASSIGN_OR_RETURN(const Mesh gen, read_mesh(gen_path));
  return evaluate_named(ref, gen, options, ref_path, gen_path);
}

std::string format_report_table(const EvalReport& r, const std::string& ref_path, const std::string& gen_path) {
  const EvalOptions& o = r.options;
  std::string out;
  char line[512];
  std::snprintf(line, sizeof line, "reference  %s\ngenerated  %s\n\n", ref_path.c_str(), gen_path.c_str());
  out += line;
  std::snprintf(line, sizeof line, "%-10s %10s %10s %11s %14s\n", "mesh", "faces", "vertices", "watertight",
                "edge-manifold");
  out += line;
  for (int side = 0; side < 2; ++side) {
    const MeshStats& s = side == 0 ? r.ref : r.gen;
    std::snprintf(line, sizeof line, "%-10s %10zu %10zu %11s %14s\n", side == 0 ? "reference" : "generated",
                  s.faces, s.vertices, yes_no(s.watertight), yes_no(s.edge_manifold));
    out += line;
  }
  std::snprintf(line, sizeof line,
                "\nprotocol: %zu samples per mesh, seed %llu (%s streams), normalisation %s (%s frame)\n"
                "thresholds: F1 < %g, edge radius %g, edge |dot| < %g, EF1 < %g\n\n",
                o.samples, static_cast<unsigned long long>(o.seed), o.independent_samples ? "independent" : "shared",
                normalization_name(o.normalization), normalization_frame_name(o.frame), o.metrics.f1_threshold,
                o.metrics.edge_radius, o.metrics.edge_dot_threshold, o.metrics.ef1_threshold);
  out += line;
  const PointSetMetrics& p = r.points;
  const EdgeSetMetrics& e = r.edges;
  out += "metric            value\n";
  out += "HD                " + format("%.6f", p.hd) + "\n";
  out += "CD-L1             " + format("%.6f", p.cd_l1) + "\n";
  out += "CD-L2 (x1e3)      " + format("%.6f", p.cd_l2 * 1e3) + "\n";
  out += "NC                " + format("%.6f", p.nc) + "\n";
  out += "F1                " + format("%.6f", p.f1) + "\n";
  out += "ECD               " + format("%.6f", e.ecd) + "\n";
  out += "EF1               " + format("%.6f", e.ef1) + "\n";
  std::snprintf(line, sizeof line, "\nprecision %.6f, recall %.6f; edge points: reference %zu, generated %zu%s\n",
                p.precision, p.recall, e.ref_edge_points, e.gen_edge_points,
                e.ref_without_edges ? " (reference has none: ECD 0, EF1 1 by rule)"
                : e.gen_penalty     ? " (generated has none: penalty points at the origin)"
                                    : "");
  out += line;
  return out;
}

std::string format_report_json(const EvalReport& r, const std::string& ref_path, const std::string& gen_path) {
  using json = nlohmann::ordered_json;
  auto mesh_json = [](const MeshStats& s, const SimilarityTransform& t, const std::string& path,
                      size_t edge_points) {
    return json{{"path", path},
                {"faces", s.faces},
                {"vertices", s.vertices},
                {"watertight", s.watertight},
                {"edge_manifold", s.edge_manifold},
                {"boundary_edges", s.boundary_edges},
                {"non_manifold_edges", s.non_manifold_edges},
                {"area", s.area},
                {"edge_points", edge_points},
                {"transform", {{"center", {t.center.x(), t.center.y(), t.center.z()}}, {"scale", t.scale}}}};
  };
  const EvalOptions& o = r.options;
  const PointSetMetrics& p = r.points;
  const EdgeSetMetrics& e = r.edges;
  json j;
  j["reference"] = mesh_json(r.ref, r.ref_transform, ref_path, e.ref_edge_points);
  j["generated"] = mesh_json(r.gen, r.gen_transform, gen_path, e.gen_edge_points);
  j["protocol"] = {{"samples", o.samples},
                   {"seed", o.seed},
                   {"independent_samples", o.independent_samples},
                   {"normalize", normalization_name(o.normalization)},
                   {"frame", normalization_frame_name(o.frame)},
                   {"f1_threshold", o.metrics.f1_threshold},
                   {"edge_radius", o.metrics.edge_radius},
                   {"edge_dot_threshold", o.metrics.edge_dot_threshold},
                   {"ef1_threshold", o.metrics.ef1_threshold},
                   {"edge_penalty_points", o.metrics.edge_penalty_points}};
  j["metrics"] = {{"hd", p.hd},
                  {"cd_l1", p.cd_l1},
                  {"cd_l2", p.cd_l2},
                  {"cd_l2_x1e3", p.cd_l2 * 1e3},
                  {"nc", p.nc},
                  {"f1", p.f1},
                  {"ecd", e.ecd},
                  {"ef1", e.ef1}};
  j["details"] = {{"precision", p.precision},
                  {"recall", p.recall},
                  {"ref_to_gen_max", p.ref_to_gen_max},
                  {"gen_to_ref_max", p.gen_to_ref_max},
                  {"ref_to_gen_mean", p.ref_to_gen_mean},
                  {"gen_to_ref_mean", p.gen_to_ref_mean},
                  {"ref_to_gen_mean_sq", p.ref_to_gen_mean_sq},
                  {"gen_to_ref_mean_sq", p.gen_to_ref_mean_sq},
                  {"ref_to_gen_nc", p.ref_to_gen_nc},
                  {"gen_to_ref_nc", p.gen_to_ref_nc},
                  {"edge_precision", e.precision},
                  {"edge_recall", e.recall},
                  {"ref_without_edges", e.ref_without_edges},
                  {"gen_edge_penalty", e.gen_penalty}};
  return j.dump(2) + "\n";
}

std::string report_csv_header() { return "ref_faces,gen_faces,hd,cd_l1,cd_l2_x1e3,nc,f1,ecd,ef1,watertight"; }

std::string format_report_csv(const EvalReport& r) {
  char line[512];
  std::snprintf(line, sizeof line, "%zu,%zu,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%d", r.ref.faces, r.gen.faces,
                r.points.hd, r.points.cd_l1, r.points.cd_l2 * 1e3, r.points.nc, r.points.f1, r.edges.ecd,
                r.edges.ef1, r.gen.watertight ? 1 : 0);
  return line;
}

}  // namespace mm
