// Benchmark of the pipeline's non-network stages on a ~100K-face input: spot subdivided twice
// (93,696 faces), run in oracle mode (the tokenizer stands in for the network).
//   bench_pipeline [threads]
#include <omp.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>

#include "../mesh/shapes.h"
#include "meshmosaic/mesh/io.h"
#include "meshmosaic/pipeline/run.h"

int main(int argc, char** argv) {
  const int threads = argc > 1 ? std::atoi(argv[1]) : 2;
  auto spot = mm::read_mesh(std::string(MM_TEST_DATA_DIR) + "/spot.obj");
  if (!spot.ok()) return 1;
  const mm::Mesh big = mm::test_shapes::subdivide(mm::test_shapes::subdivide(*spot));
  const std::string dir = (std::filesystem::temp_directory_path() / "mm_pipeline_bench").string();
  std::filesystem::create_directories(dir);
  if (!mm::write_mesh(dir + "/in.ply", big).ok()) return 1;
  mm::RunOptions o;
  o.input_path = dir + "/in.ply";
  o.output_path = dir + "/out.ply";
  o.oracle = true;
  o.quiet = true;
  o.threads = threads;
  auto report = mm::run_meshmosaic(o);
  if (!report.ok()) {
    std::fprintf(stderr, "%s\n", report.status().message().c_str());
    return 1;
  }
  const auto& r = *report;
  std::printf("input faces %zu, patches %zu, output faces %zu, boundary edges %zu, threads %d\n", r.input_faces,
              r.patches_total, r.output_faces, r.boundary_edges, threads);
  std::printf("load %.3f s  segment %.3f s  sample %.3f s  oracle-generate %.3f s  assemble %.3f s  write %.3f s  total %.3f s\n",
              r.load_seconds, r.segment_seconds, r.sample_seconds, r.generate_seconds, r.assemble_seconds,
              r.write_seconds, r.total_seconds);
  std::filesystem::remove_all(dir);
  return 0;
}
