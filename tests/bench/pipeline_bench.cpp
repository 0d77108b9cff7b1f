// Benchmark of the pipeline's non-network stages on a ~100K-face input: spot subdivided twice
// (93,696 faces), run in oracle mode (the tokenizer stands in for the network).
//   bench_pipeline [threads]
#include <omp.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>

#include "meshmosaic/mesh/io.h"
#include "meshmosaic/pipeline/run.h"

namespace {

// Midpoint subdivision: every triangle into four.
mm::Mesh subdivide(const mm::Mesh& in) {
  mm::Mesh out;
  out.vertices = in.vertices;
  std::map<std::pair<int32_t, int32_t>, int32_t> midpoint;
  const auto mid = [&](int32_t a, int32_t b) {
    const auto key = std::make_pair(std::min(a, b), std::max(a, b));
    auto it = midpoint.find(key);
    if (it != midpoint.end()) return it->second;
    out.vertices.push_back(0.5 * (in.vertices[a] + in.vertices[b]));
    return midpoint[key] = static_cast<int32_t>(out.vertices.size() - 1);
  };
  for (const mm::Face& f : in.faces) {
    const int32_t ab = mid(f[0], f[1]), bc = mid(f[1], f[2]), ca = mid(f[2], f[0]);
    out.faces.push_back({f[0], ab, ca});
    out.faces.push_back({ab, f[1], bc});
    out.faces.push_back({ca, bc, f[2]});
    out.faces.push_back({ab, bc, ca});
  }
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  const int threads = argc > 1 ? std::atoi(argv[1]) : 2;
  auto spot = mm::read_mesh(std::string(MM_TEST_DATA_DIR) + "/spot.obj");
  if (!spot.ok()) return 1;
  const mm::Mesh big = subdivide(subdivide(*spot));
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
