// Evaluation benchmark: 100,000 samples a side, all metrics, per stage, at 1 and 2 threads.
//   bench_eval [REF GEN] [--repeats R] [--samples N]
// Defaults: a close pair (spot.obj vs spot_quads.obj, a retriangulation of the same shape, the
// typical case) and a far pair (spot.obj vs bunny.obj, where the k-d tree queries travel far).
// Prints the best and the median of R runs; figures in docs/evaluation.md.
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "meshmosaic/eval/evaluate.h"
#include "meshmosaic/eval/point_metrics.h"
#include "meshmosaic/mesh/io.h"
#include "meshmosaic/mesh/preprocess.h"

namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

struct StageTimes {
  double sample = 0, trees = 0, nearest = 0, edges = 0, edge_metrics = 0, total_api = 0;
};

mm::Mesh normalised(const mm::Mesh& mesh) {
  mm::Mesh out = mesh;
  const mm::SimilarityTransform t = mm::evaluation_transform(mm::bounding_box(mesh), mm::Normalization::box);
  for (mm::Vec3& v : out.vertices) v = t.apply(v);
  return out;
}

StageTimes run_once(const mm::Mesh& ref, const mm::Mesh& gen, size_t n, int threads, double* checksum) {
  StageTimes t;
  omp_set_num_threads(threads);
  mm::MetricOptions metrics;
  metrics.threads = threads;
  const mm::Mesh ref_n = normalised(ref), gen_n = normalised(gen);

  auto t0 = Clock::now();
  mm::SurfaceSamples rs = std::move(mm::sample_surface(ref_n, n, 0).value());
  mm::SurfaceSamples gs = std::move(mm::sample_surface(gen_n, n, 0).value());
  t.sample = seconds_since(t0);

  t0 = Clock::now();
  const mm::PointTree rt(rs.points), gt(gs.points);
  t.trees = seconds_since(t0);

  t0 = Clock::now();
  const mm::NearestPass a = mm::nearest_pass(gt, rs.points, threads);
  const mm::NearestPass b = mm::nearest_pass(rt, gs.points, threads);
  t.nearest = seconds_since(t0);

  t0 = Clock::now();
  const std::vector<uint8_t> rm = mm::edge_point_mask(rt, rs.normals, metrics.edge_radius, metrics.edge_dot_threshold, threads);
  const std::vector<uint8_t> gm = mm::edge_point_mask(gt, gs.normals, metrics.edge_radius, metrics.edge_dot_threshold, threads);
  t.edges = seconds_since(t0);

  std::vector<mm::Vec3> re, ge;
  for (size_t i = 0; i < rm.size(); ++i) if (rm[i]) re.push_back(rs.points[i]);
  for (size_t i = 0; i < gm.size(); ++i) if (gm[i]) ge.push_back(gs.points[i]);
  t0 = Clock::now();
  const mm::EdgeSetMetrics em = mm::edge_set_metrics(re, ge, metrics);
  t.edge_metrics = seconds_since(t0);

  // The whole library call (normalise, mesh statistics, sample, all metrics), as the app runs it.
  mm::EvalOptions options;
  options.samples = n;
  options.metrics.threads = threads;
  t0 = Clock::now();
  mm::Result<mm::EvalReport> report = mm::evaluate_meshes(ref, gen, options);
  t.total_api = seconds_since(t0);
  if (!report.ok()) {
    std::fprintf(stderr, "bench_eval: %s\n", report.status().message().c_str());
    std::exit(4);
  }
  *checksum = a.distance[0] + b.distance[0] + em.ecd + report->points.cd_l2;
  return t;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

void bench_pair(const std::string& ref_path, const std::string& gen_path, size_t n, int repeats) {
  mm::Result<mm::Mesh> ref = mm::read_mesh(ref_path), gen = mm::read_mesh(gen_path);
  if (!ref.ok() || !gen.ok()) {
    std::fprintf(stderr, "bench_eval: %s\n", (!ref.ok() ? ref : gen).status().message().c_str());
    std::exit(2);
  }
  std::printf("\n%s vs %s, %zu samples a side, %d repeats (best / median seconds)\n", ref_path.c_str(),
              gen_path.c_str(), n, repeats);
  std::printf("%-8s %-17s %-17s %-17s %-17s %-17s %-17s\n", "threads", "sample(2)", "trees(2)", "nearest(2)",
              "edge-detect(2)", "edge-metrics", "evaluate_meshes");
  for (int threads : {1, 2}) {
    std::vector<StageTimes> runs;
    double checksum = 0;
    for (int r = 0; r < repeats; ++r) runs.push_back(run_once(*ref, *gen, n, threads, &checksum));
    auto column = [&](double StageTimes::*field) {
      std::vector<double> v;
      for (const StageTimes& s : runs) v.push_back(s.*field);
      char buf[64];
      std::snprintf(buf, sizeof buf, "%.3f / %.3f", *std::min_element(v.begin(), v.end()), median(v));
      return std::string(buf);
    };
    std::printf("%-8d %-17s %-17s %-17s %-17s %-17s %-17s  (checksum %.9g)\n", threads,
                column(&StageTimes::sample).c_str(), column(&StageTimes::trees).c_str(),
                column(&StageTimes::nearest).c_str(), column(&StageTimes::edges).c_str(),
                column(&StageTimes::edge_metrics).c_str(), column(&StageTimes::total_api).c_str(), checksum);
  }
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> paths;
  int repeats = 5;
  size_t n = 100000;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--repeats" && i + 1 < argc) {
      repeats = std::max(1, std::atoi(argv[++i]));
    } else if (arg == "--samples" && i + 1 < argc) {
      n = static_cast<size_t>(std::max(1L, std::atol(argv[++i])));
    } else {
      paths.push_back(arg);
    }
  }
  const std::string data = MM_TEST_DATA_DIR;
  if (paths.size() == 2) {
    bench_pair(paths[0], paths[1], n, repeats);
  } else {
    bench_pair(data + "/spot.obj", data + "/spot_quads.obj", n, repeats);
    bench_pair(data + "/spot.obj", data + "/bunny.obj", n, repeats);
  }
  return 0;
}
