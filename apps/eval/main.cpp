// meshmosaic-eval REF GEN: the paper's Table 1 metrics of GEN against REF (docs/evaluation.md).
#include <omp.h>

#include <cstdint>
#include <cstdio>
#include <string>

#include <CLI/CLI.hpp>

#include "../common/parse.h"
#include "meshmosaic/core/cli.h"
#include "meshmosaic/mesh/io.h"
#include "meshmosaic/eval/evaluate.h"

namespace {

constexpr const char* kTool = "meshmosaic-eval";

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Compares a generated mesh with its reference: HD, CD-L1, CD-L2, NC, F1, ECD, EF1.", kTool};
  std::string ref_path, gen_path, normalize = "box", frame = "each";
  size_t samples = 100000;
  uint64_t seed = 0;
  int threads = 0;
  bool independent = false, as_json = false, as_csv = false;
  app.add_option("REF", ref_path, "reference mesh or point cloud (" + mm::mesh_extensions() + ")")->required();
  app.add_option("GEN", gen_path, "generated mesh")->required();
  app.add_option("--samples", samples, "surface samples per mesh (default 100000)");
  app.add_option("--seed", seed, "sampling seed (default 0)");
  app.add_option("--normalize", normalize, "box (longest side 1, default), diagonal (bbox diagonal 1) or none");
  app.add_option("--frame", frame,
                 "each (normalise each mesh by its own box, default) or reference (both by REF's box)");
  app.add_flag("--independent-samples", independent, "sample GEN from a stream independent of REF's");
  app.add_option("--threads", threads, "OpenMP threads (default: all)");
  auto* json_flag = app.add_flag("--json", as_json, "print JSON instead of a table");
  app.add_flag("--csv", as_csv, "print a CSV header line and a value line")->excludes(json_flag);
  app.set_version_flag("--version", std::string(kTool) + " " + mm::version_string());
  mm::add_formats_flag(app);
  if (const auto exit_code = mm::parse_command_line(app, argc, argv, kTool)) return *exit_code;

  mm::EvalOptions options;
  options.samples = samples;
  options.seed = seed;
  options.independent_samples = independent;
  mm::Result<mm::Normalization> normalization = mm::parse_normalization(normalize);
  if (!normalization.ok()) return mm::report_error(kTool, normalization.status());
  options.normalization = *normalization;
  mm::Result<mm::NormalizationFrame> normalization_frame = mm::parse_normalization_frame(frame);
  if (!normalization_frame.ok()) return mm::report_error(kTool, normalization_frame.status());
  options.frame = *normalization_frame;
  if (threads < 0) return mm::report_error(kTool, mm::usage_error("--threads must be >= 0"));
  if (threads > 0) omp_set_num_threads(threads);
  options.metrics.threads = threads;

  mm::Result<mm::EvalReport> report = mm::evaluate_files(ref_path, gen_path, options);
  if (!report.ok()) return mm::report_error(kTool, report.status());

  std::string out;
  if (as_json) {
    out = mm::format_report_json(*report, ref_path, gen_path);
  } else if (as_csv) {
    out = mm::report_csv_header() + "\n" + mm::format_report_csv(*report) + "\n";
  } else {
    out = mm::format_report_table(*report, ref_path, gen_path);
  }
  if (std::fputs(out.c_str(), stdout) < 0 || std::fflush(stdout) != 0) {
    return mm::report_error(kTool, mm::internal_error("cannot write to standard output"));
  }
  return 0;
}
