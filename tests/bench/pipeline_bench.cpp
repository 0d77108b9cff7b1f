// Scale benchmark of the pipeline around the network: the oracle (the tokenizer stands in for the
// model) on large inputs, with wall time and peak resident memory per stage.
//
//   bench_pipeline [--threads N] [--shapes spot,sphere] [--sizes 100000,400000,1500000,3000000]
//                  [--keep-inputs DIR]
//
// Inputs: spot (tests/data) subdivided until it reaches each size (93,696 / 374,784 / 1,499,136
// faces: midpoint subdivision quadruples the faces), and a noisy scan-like sphere of about each
// size (a cube's sides as grids pushed out to the sphere, bumps plus per-vertex jitter). Every input runs in a child process of its
// own, so its peak RSS is its own (`--run FILE` is that child). `--keep-inputs DIR` leaves the inputs
// there as SHAPE_FACES.ply, to profile one run (`bench_pipeline --run FILE --out OUT.ply`).
#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "meshmosaic/core/process.h"
#include "meshmosaic/core/random.h"
#include "meshmosaic/mesh/io.h"
#include "meshmosaic/pipeline/run.h"
#include "../mesh/shapes.h"

extern char** environ;

namespace {

std::vector<std::string> split(const std::string& text) {
  std::vector<std::string> parts;
  std::stringstream in(text);
  for (std::string part; std::getline(in, part, ',');)
    if (!part.empty()) parts.push_back(part);
  return parts;
}

// The child: one oracle run, a JSON line per stage with the peak RSS when it ended.
int run_one(const std::string& input, const std::string& output, int threads) {
  nlohmann::json stages = nlohmann::json::array();
  mm::RunOptions o;
  o.input_path = input;
  o.output_path = output;
  o.oracle = true;
  o.threads = threads;
  o.progress = [&stages](const mm::RunProgress& p) {
    if (p.patch == nullptr)
      stages.push_back({{"stage", mm::run_stage_name(p.stage)}, {"peak_rss_bytes", mm::peak_rss_bytes()}});
  };
  const auto report = mm::run_meshmosaic(o);
  if (!report.ok()) {
    std::fprintf(stderr, "%s\n", report.status().message().c_str());
    return 1;
  }
  nlohmann::json j = report->to_json();
  j.erase("patches");
  j["stage_rss"] = stages;
  j["peak_rss_bytes"] = mm::peak_rss_bytes();
  std::printf("%s\n", j.dump().c_str());
  return 0;
}

int spawn_child(const std::string& self, const std::vector<std::string>& args, const std::string& stdout_path) {
  std::vector<char*> argv;
  argv.push_back(const_cast<char*>(self.c_str()));
  for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, stdout_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  pid_t pid = 0;
  const int rc = posix_spawn(&pid, self.c_str(), &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) return -1;
  int status = 0;
  waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

}  // namespace

int main(int argc, char** argv) {
  int threads = 2;
  std::string shapes = "spot,sphere", sizes = "100000,400000,1500000,3000000", run_input, run_output, keep_inputs;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string key = argv[i], value = argv[i + 1];
    if (key == "--threads") threads = std::atoi(value.c_str());
    else if (key == "--shapes") shapes = value;
    else if (key == "--sizes") sizes = value;
    else if (key == "--run") run_input = value;
    else if (key == "--out") run_output = value;
    else if (key == "--keep-inputs") keep_inputs = value;
    else {
      std::fprintf(stderr, "bench_pipeline: unknown option %s\n", key.c_str());
      return 1;
    }
  }
  if (!run_input.empty()) return run_one(run_input, run_output, threads);

  const std::string self = std::filesystem::read_symlink("/proc/self/exe").string();
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / ("mm_pipeline_bench_" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  auto spot = mm::read_mesh(std::string(MM_TEST_DATA_DIR) + "/spot.obj");
  if (!spot.ok()) return 1;
  std::printf("oracle pipeline, %d threads, load average %.2f\n", threads, mm::load_average());
  std::printf("%-7s %9s %8s %9s %9s %7s %7s %7s %7s %7s %7s %7s %7s %8s %9s %9s\n", "shape", "faces", "patches", "out", "open",
              "load", "segment", "order", "prepare", "generate", "assemble", "finish", "write", "total", "peak MiB",
              "B/face");
  for (const std::string& shape : split(shapes)) {
    mm::Mesh mesh = *spot;
    for (const std::string& size_text : split(sizes)) {
      const size_t target = std::strtoull(size_text.c_str(), nullptr, 10);
      if (shape == "spot") {
        while (mesh.faces.size() * 4 <= target * 5 / 4 && mesh.faces.size() < target) mesh = mm::test_shapes::subdivide(mesh);
        if (mesh.faces.size() * 2 < target) continue;  // spot has no input of about this size
      } else if (shape == "sphere") {
        mesh = mm::test_shapes::noisy_sphere(target);
      } else {
        std::fprintf(stderr, "bench_pipeline: unknown shape %s\n", shape.c_str());
        return 1;
      }
      const std::string input =
                            keep_inputs.empty()
                                ? (dir / "in.ply").string()
                                : (std::filesystem::path(keep_inputs) / (shape + "_" + std::to_string(mesh.faces.size()) + ".ply")).string(), output = (dir / "out.ply").string(),
                        result = (dir / "result.json").string();
      if (!mm::write_mesh(input, mesh).ok()) return 1;
      const int rc = spawn_child(self, {"--run", input, "--out", output, "--threads", std::to_string(threads)}, result);
      std::ifstream in(result);
      std::string line;
      std::getline(in, line);
      if (rc != 0 || line.empty()) {
        std::fprintf(stderr, "bench_pipeline: the run on %s (%zu faces) failed\n", shape.c_str(), mesh.faces.size());
        return 1;
      }
      const nlohmann::json j = nlohmann::json::parse(line);
      const auto& s = j["seconds"];
      const double peak = j["peak_rss_bytes"].get<double>();
      std::printf("%-7s %9zu %8zu %9zu %9zu %7.2f %7.2f %7.2f %7.2f %7.2f %7.2f %7.2f %7.2f %8.2f %9.0f %9.0f\n",
                  shape.c_str(), mesh.faces.size(), j["patches_total"].get<size_t>(), j["output"]["faces"].get<size_t>(),
                  j["output"]["boundary_edges"].get<size_t>(), s["load"].get<double>(), s["segment"].get<double>(),
                  s["order"].get<double>(), s["prepare"].get<double>(), s["generate"].get<double>(),
                  s["assemble"].get<double>(), s["finish"].get<double>(), s["write"].get<double>(),
                  s["total"].get<double>(), peak / 1048576.0, peak / double(mesh.faces.size()));
      std::string rss = "        peak MiB after";
      for (const auto& stage : j["stage_rss"]) {
        char buf[64];
        std::snprintf(buf, sizeof(buf), " %s %.0f", stage["stage"].get<std::string>().c_str(),
                      stage["peak_rss_bytes"].get<double>() / 1048576.0);
        rss += buf;
      }
      std::printf("%s\n", rss.c_str());
      std::fflush(stdout);
    }
  }
  std::filesystem::remove_all(dir);
  return 0;
}
