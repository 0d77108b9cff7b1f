// Mesh-to-mesh evaluation: normalise both meshes, sample them, and compute the paper's Table 1
// metrics (HD, CD-L1, CD-L2, NC, F1, ECD, EF1) plus mesh statistics of both sides.
// The protocol is written out in docs/evaluation.md.
//
//   EvalOptions options;                       // 100,000 samples, seed 0, box normalisation
//   MM_ASSIGN_OR_RETURN(EvalReport r, evaluate_files("in.obj", "out.obj", options));
//   std::printf("%s", format_report_table(r).c_str());
#pragma once

#include <cstdint>
#include <string>

#include "meshmosaic/core/status.h"
#include "meshmosaic/eval/point_metrics.h"
#include "meshmosaic/mesh/mesh.h"
#include "meshmosaic/mesh/preprocess.h"

namespace mm {

enum class Normalization {
  box,       // bounding-box centre to the origin, longest side 1 (the default)
  diagonal,  // bounding-box centre to the origin, diagonal 1
  none,      // coordinates as they are
};

enum class NormalizationFrame {
  each,       // each mesh from its own bounding box (the default; removes translation and scale)
  reference,  // both meshes with the reference's transform (keeps GEN's placement errors)
};

// Parses "box" / "diagonal" / "none" and "each" / "reference"; usage error otherwise.
Result<Normalization> parse_normalization(const std::string& text);
Result<NormalizationFrame> parse_normalization_frame(const std::string& text);
const char* normalization_name(Normalization normalization);
const char* normalization_frame_name(NormalizationFrame frame);

struct EvalOptions {
  size_t samples = 100000;  // per mesh
  uint64_t seed = 0;
  // false (default): both meshes are sampled with the same seed, so a mesh scores perfectly
  // against itself. true: GEN draws from an independent stream (seed mixed with a constant).
  bool independent_samples = false;
  Normalization normalization = Normalization::box;
  NormalizationFrame frame = NormalizationFrame::each;
  MetricOptions metrics;  // thresholds and threads
};

// Upper bound on EvalOptions::samples (memory stays below ~1 GB).
constexpr size_t kMaxEvalSamples = 20'000'000;

struct MeshStats {
  size_t vertices = 0;            // as read (after exact-duplicate welding)
  size_t faces = 0;               // triangles (polygons are fan-triangulated when read)
  size_t boundary_edges = 0;      // edges with one incident face
  size_t non_manifold_edges = 0;  // edges with three or more incident faces
  bool edge_manifold = false;     // no edge has more than two faces
  bool watertight = false;        // every edge has exactly two faces
  double area = 0.0;              // surface area in the evaluation frame
};
MeshStats mesh_stats(const Mesh& mesh);

struct EvalReport {
  MeshStats ref;
  MeshStats gen;
  SimilarityTransform ref_transform;  // original -> evaluation frame
  SimilarityTransform gen_transform;
  PointSetMetrics points;
  EdgeSetMetrics edges;
  EvalOptions options;
};

// The transform that Normalization maps a bounding box with (zero extent: scale 1).
SimilarityTransform evaluation_transform(const BoundingBox& box, Normalization normalization);

// Checks that a mesh can be sampled: at least one face, finite vertices, valid indices and a
// positive total area. The message has no prefix ("zero surface area (all 12 faces degenerate)").
Status check_evaluable(const Mesh& mesh);

// Errors (bad_input): "reference mesh: <problem>" / "generated mesh: <problem>"; usage error for
// samples outside [1, kMaxEvalSamples] or non-positive thresholds.
Result<EvalReport> evaluate_meshes(const Mesh& ref, const Mesh& gen, const EvalOptions& options = {});

// Reads both files and evaluates them. Errors name the file: "<path>: <problem>". The reference
// may be a point cloud (mesh/point_cloud.h): its points and normals stand for its samples.
Result<EvalReport> evaluate_files(const std::string& ref_path, const std::string& gen_path,
                                  const EvalOptions& options = {});

// Output formats of meshmosaic-eval. Paths are printed as given.
std::string format_report_table(const EvalReport& report, const std::string& ref_path, const std::string& gen_path);
std::string format_report_json(const EvalReport& report, const std::string& ref_path, const std::string& gen_path);
// Header and value line (no newline) of the CSV columns the dataset runs use:
// ref_faces,gen_faces,hd,cd_l1,cd_l2_x1e3,nc,f1,ecd,ef1,watertight
std::string report_csv_header();
std::string format_report_csv(const EvalReport& report);

}  // namespace mm
