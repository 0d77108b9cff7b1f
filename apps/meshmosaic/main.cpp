// `meshmosaic IN OUT [options]`: argument parsing only; the work is mm::run_meshmosaic.
#include <CLI/CLI.hpp>
#include <unistd.h>

#include <atomic>
#include <csignal>
#include <cstdio>

#include "../common/parse.h"
#include "../common/progress.h"
#include "meshmosaic/core/cli.h"
#include "meshmosaic/mesh/io.h"
#include "meshmosaic/model/session.h"
#include "meshmosaic/pipeline/default_model.h"
#include "meshmosaic/pipeline/model_generator.h"
#include "meshmosaic/pipeline/run.h"

namespace {

std::atomic<bool> g_interrupted{false};

void on_sigint(int) { g_interrupted.store(true); }

}  // namespace

int main(int argc, char** argv) {
  constexpr const char* tool = "meshmosaic";
  mm::RunOptions o;
  std::string up = "y";
  CLI::App app{"meshmosaic: turn a reference shape into an artist mesh (MeshMosaic, local-to-global)"};
  app.add_option("input", o.input_path, "input mesh or point cloud (" + mm::mesh_extensions() + ")")->required();
  app.add_option("output", o.output_path, "output mesh (" + mm::mesh_extensions(true) + ")")->required();
  app.add_option("--model", o.model_path, "model file (.mmw); default: $MESHMOSAIC_MODEL, else the built-in demo model");
  app.add_flag("--oracle", o.oracle, "self-test: each patch's tokens come from the tokenizer, not the network");
  app.add_option("--segment", o.segment,
                 "auto | random | components | none | labels:FILE (one label per face of the input file)")
      ->capture_default_str();
  app.add_option("--patch-faces", o.patch_faces, "maximum input faces per patch (auto), mean size (random); 0 = scaled to the model's window "
                 "(2000 for DeepMesh)")
      ->capture_default_str();
  app.add_option("--up", up, "up axis, x, y or z: the patch order and auto's splits start at the bottom")->capture_default_str();
  app.add_option("--boundary-margin", o.boundary_margin,
                 "boundary faces lie within this fraction of the bounding-box diagonal")
      ->capture_default_str();
  app.add_option("--max-patch-tokens", o.max_patch_tokens, "token budget per patch")->capture_default_str();
  app.add_option("--max-faces", o.max_faces, "stop after this many output faces (0 = no limit)")->capture_default_str();
  app.add_option("--seed", o.seed, "random seed")->capture_default_str();
  const CLI::Option* temperature =
      app.add_option("--temperature", o.temperature, "sampling temperature (0 = greedy; the built-in demo model: 0)")
          ->capture_default_str();
  app.add_flag("--grammar", o.grammar, "mask tokens the detokenizer cannot use (off = DeepMesh's sampling)");
  app.add_option("--retries", o.retries, "resample a patch that decodes to no face this many times")
      ->capture_default_str();
  app.add_option("--candidates", o.candidates,
                 "sample this many candidates per patch together and keep the best fit (1-" +
                     std::to_string(mm::kMaxCandidates) + ")")
      ->capture_default_str();
  app.add_option("--candidate-temperature", o.candidate_temperature,
                 "sampling temperature of the candidates after the first (default: --temperature, or 0.5 when that is 0)");
  app.add_option("--parallel-patches", o.parallel_patches,
                 "generate up to this many independent patches together (1-" + std::to_string(mm::kMaxParallelPatches) +
                     "; 0: " + std::to_string(mm::kDefaultParallelPatches) +
                     ", fewer with many candidates or little memory; the output does not depend on it)")
      ->capture_default_str();
  app.add_option("--min-fit", o.min_fit,
                 "resample (within --retries) every candidate whose fit to its input patch is below this, in [0, 1]; "
                 "a patch or mesh below it is poor (default " + std::to_string(mm::kDefaultMinFit).substr(0, 3) + ", no resampling)");
  std::string fallback = "none";
  app.add_option("--fallback", fallback,
                 "none | decimate: replace each patch that stays poor by its input faces decimated (its border kept), "
                 "and on a closed input close every seam")
      ->capture_default_str();
  bool require_fit = false;
  app.add_flag("--require-fit", require_fit,
               "exit with code " + std::to_string(mm::kExitPoorFit) + " when the output is poor (it is still written)");
  app.add_option("--threads", o.threads, "worker threads (0 = all cores)")->capture_default_str();
  std::string kv_type = "f32";
  app.add_option("--kv-type", kv_type,
                 "KV cache dtype: f32 | f16 (half the cache bytes read per token) | q8_0 (about a quarter)")
      ->capture_default_str();
  app.add_option("--report", o.report_path, "write a JSON report here");
  app.add_option("--dump-patches", o.dump_dir, "write each input and generated patch and the labels here");
  app.add_option("--preview", o.preview_path,
                 "after the run, a PNG of the input | the output side by side, each coloured by patch");
  app.add_flag("--color-patches", o.color_patches, "colour faces by patch (PLY, and glTF as COLOR_0)");
  app.add_flag("--keep-colors", o.keep_colors,
               "carry the input's vertex colours to the output's vertices (PLY, OBJ, glTF)");
  bool quiet = false;
  app.add_flag("--quiet,-q", quiet, "print nothing but errors");
  app.set_version_flag("--version", std::string(tool) + " " + mm::version_string());
  mm::add_formats_flag(app);
  if (const auto exit_code = mm::parse_command_line(app, argc, argv, tool)) return *exit_code;
  const mm::Result<int> up_axis = mm::parse_up_axis(up);
  if (!up_axis.ok()) return mm::report_error(tool, up_axis.status());
  o.up_axis = *up_axis;
  const mm::Result<mm::DType> kv = mm::parse_kv_dtype(kv_type, "--kv-type");
  if (!kv.ok()) return mm::report_error(tool, kv.status());
  o.kv_dtype = *kv;
  const mm::Result<mm::Fallback> fallback_mode = mm::parse_fallback(fallback);
  if (!fallback_mode.ok()) return mm::report_error(tool, fallback_mode.status());
  o.fallback = *fallback_mode;
  if (o.model_path.empty() && !o.oracle) {
    if (const auto found = mm::find_default_model()) {
      o.model_path = found->path;
      if (found->temperature && temperature->count() == 0) o.temperature = *found->temperature;
      if (!quiet && !found->notice.empty()) std::fprintf(stderr, "%s: %s\n", tool, found->notice.c_str());
    }
  }
  if (!quiet) o.progress = mm::stderr_progress(tool, ::isatty(STDERR_FILENO));
  o.interrupt = &g_interrupted;
  std::signal(SIGINT, on_sigint);

  const auto report = mm::run_meshmosaic(o, mm::model_generator_factory());
  if (!report.ok()) return mm::report_error(tool, report.status());
  if (!quiet) {
    mm::print_max_faces_stop(tool, *report, o.max_faces);
    mm::print_poor_fit_warning(tool, *report);
    const bool cloud = report->input_points > 0;
    std::fprintf(stderr, "meshmosaic: %s: %zu %s -> %s: %zu faces in %zu patches, %.1fs (%zu boundary edges, %zu non-manifold edges), %s\n",
                 o.input_path.c_str(), cloud ? report->input_points : report->input_faces, cloud ? "points" : "faces",
                 o.output_path.c_str(), report->output_faces,
                 report->patches_generated, report->total_seconds, report->boundary_edges, report->non_manifold_edges,
                 mm::fit_summary(*report).c_str());
  }
  return require_fit && report->poor() ? mm::kExitPoorFit : 0;
}
