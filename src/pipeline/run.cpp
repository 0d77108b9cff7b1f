#include "meshmosaic/pipeline/run.h"

#include <omp.h>

#include "meshmosaic/mesh/io.h"
#include "meshmosaic/mesh/preprocess.h"

namespace mm {

Result<RunSummary> run_meshmosaic(const RunOptions& options) {
  if (options.threads < 0) return usage_error("--threads must be >= 0");
  if (options.threads > 0) omp_set_num_threads(options.threads);
  MM_RETURN_IF_ERROR(check_output_path(options.output_path));
  MM_ASSIGN_OR_RETURN(Mesh mesh, read_mesh(options.input_path));

  RunSummary summary;
  summary.input_vertices = mesh.n_vertices();
  summary.input_faces = mesh.n_faces();
  const CleanReport clean = clean_mesh(mesh);
  if (mesh.faces.empty())
    return input_error(options.input_path + ": no faces left after removing degenerate faces");
  summary.dropped_faces = clean.dropped_repeated_index + clean.dropped_zero_area;
  summary.boundary_edges = clean.edges.boundary_edges;
  summary.non_manifold_edges = clean.edges.non_manifold_edges;
  MM_RETURN_IF_ERROR(write_mesh(options.output_path, mesh));
  summary.output_vertices = mesh.n_vertices();
  summary.output_faces = mesh.n_faces();
  return summary;
}

}  // namespace mm
