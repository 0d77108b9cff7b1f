// meshmosaic-bench: engine throughput on a model file; with --replay MESH the time per mesh of a
// whole pipeline run; with --quality REF how far a model's next-token distributions are from a
// reference's. Argument parsing only; the work is run_bench (src/model/bench.cpp), run_replay
// (src/pipeline/replay.cpp) and compare_models (src/model/quality.cpp).
#include <CLI/CLI.hpp>
#include <unistd.h>

#include <cstdio>

#include "../common/parse.h"
#include "../common/progress.h"
#include "meshmosaic/core/cli.h"
#include "meshmosaic/kernels/kernels.h"
#include "meshmosaic/model/bench.h"
#include "meshmosaic/model/quality.h"
#include "meshmosaic/model/session.h"
#include "meshmosaic/pipeline/replay.h"

namespace {
constexpr const char* kTool = "meshmosaic-bench";
}

int main(int argc, char** argv) {
  CLI::App app{"meshmosaic-bench: encoder time, prefill and decoding throughput, roofline fraction, memory; "
               "with --replay MESH, the time per mesh of a whole run, stage by stage; "
               "with --quality REF, logit difference, KL and greedy agreement of --model against REF"};
  app.set_version_flag("--version", std::string(kTool) + " " + mm::version_string());
  mm::BenchOptions o;
  mm::ReplayOptions replay;
  mm::QualityOptions q;
  bool json = false, no_full = false;
  int threads = 0;
  std::string isa;
  app.add_option("--model", o.model_path, ".mmw model file (with --quality: the model under test)")->required();
  CLI::Option* replay_option =
      app.add_option("--replay", replay.input_path,
                     "run the whole pipeline on this mesh (meshmosaic's defaults), the model doing all of its work on "
                     "the oracle's tokens; prints the time of every stage");
  CLI::Option* quality = app.add_option("--quality", q.reference_path,
                                        "compare --model against this reference model (same config, usually f32) "
                                        "instead of timing it");
  app.add_option("--threads", threads, "threads (default 1; with --replay all cores, as meshmosaic)")
      ->check(CLI::Range(1, 1024));
  CLI::Option* steps = app.add_option("--steps", o.decode_steps,
                                      "decoding steps timed per context (default 90); with --quality: teacher-forced steps "
                                      "compared (default window + 100)")
                           ->check(CLI::Range(1, 100000));
  CLI::Option* prefill =
      app.add_option("--prefill-tokens", o.prefill_tokens, "prompt length of the prefill (default window - slide + 1)")
          ->check(CLI::Range(1, 1 << 24));
  CLI::Option* points = app.add_option("--points", o.n_points, "points of the encoder input (default: the config's)")
                            ->check(CLI::Range(1, 1 << 24));
  CLI::Option* full = app.add_flag("--no-full-window", no_full, "skip the full-window decoding figure (it needs a window-long prefill)");
  CLI::Option* mesh = app.add_option("--mesh", q.mesh_path,
                                     "with --quality: tokens and points from this mesh (" + mm::mesh_extensions(true) +
                                         "; default random)")
                          ->needs(quality);
  app.add_option("--seed", q.seed, "with --quality: seed of the points and random tokens (default 0)")->needs(quality);
  std::string kv_type = "f32";
  app.add_option("--kv-type", kv_type, "KV cache dtype: f32 (default) | f16 | q8_0 (with --quality: of --model)");
  CLI::Option* batch = app.add_option("--batch", o.batch_sizes,
                                      "also time decoding with this many sequences stepped together, e.g. 1,2,4,8 "
                                      "(1 to 64; aggregate and per-sequence tokens/s, bytes read per token, "
                                      "fraction of the measured FMA peak)")
                           ->delimiter(',');
  app.add_option("--isa", isa, "force a lower instruction set for the kernels: avx512_vnni_bf16 | avx512 | avx2 | portable");
  app.add_flag("--json", json, "print one JSON object instead of the table");
  app.add_option("--json-out", replay.json_path, "with --replay: also write the JSON object to this file")
      ->needs(replay_option);
  app.add_option("--candidates", replay.candidates, "with --replay: candidates per patch, each replaying the tokens")
      ->needs(replay_option);
  app.add_option("--patch-faces", replay.patch_faces, "with --replay: as meshmosaic's (default: the model's)")
      ->needs(replay_option);
  app.add_option("--max-patch-tokens", replay.max_patch_tokens,
                 "with --replay: token budget per patch, as meshmosaic's (a shorter run of the same schedule)")
      ->needs(replay_option);
  app.add_option("--parallel-patches", replay.parallel_patches,
                 "with --replay: patches generated together (default " + std::to_string(mm::kDefaultParallelPatches) + ")")
      ->needs(replay_option);
  mm::add_formats_flag(app);
  for (CLI::Option* engine_only : {steps, prefill, points, full, quality, batch}) replay_option->excludes(engine_only);
  for (CLI::Option* timing_only : {prefill, full, batch}) quality->excludes(timing_only);
  (void)mesh;
  if (const auto exit_code = mm::parse_command_line(app, argc, argv, kTool)) return *exit_code;
  if (!isa.empty()) {
    mm::kernels::Isa forced{};
    if (!mm::kernels::isa_from_name(isa.c_str(), &forced)) {
      return mm::report_error(kTool, mm::usage_error("--isa: unknown instruction set '" + isa + "'"));
    }
    mm::kernels::set_isa(forced);
  }
  const mm::Result<mm::DType> kv = mm::parse_kv_dtype(kv_type, "--kv-type");
  if (!kv.ok()) return mm::report_error(kTool, kv.status());
  o.kv_dtype = *kv;
  std::string out;
  if (replay_option->count() > 0) {
    replay.model_path = o.model_path;
    replay.threads = threads;
    replay.kv_dtype = *kv;
    if (::isatty(STDERR_FILENO)) replay.progress = mm::stderr_progress(kTool, false);
    auto r = mm::run_replay(replay);
    if (!r.ok()) return mm::report_error(kTool, r.status());
    out = json ? r->to_json() + "\n" : r->to_table();
  } else if (quality->count() > 0) {
    q.test_path = o.model_path;
    q.steps = steps->count() > 0 ? o.decode_steps : 0;
    q.n_points = o.n_points;
    q.n_threads = threads > 0 ? threads : 1;
    q.test_kv_dtype = *kv;
    auto r = mm::compare_models(q);
    if (!r.ok()) return mm::report_error(kTool, r.status());
    out = json ? r->to_json() + "\n" : r->to_table();
  } else {
    if (threads > 0) o.n_threads = threads;
    o.full_window = !no_full;
    auto r = mm::run_bench(o);
    if (!r.ok()) return mm::report_error(kTool, r.status());
    out = json ? r->to_json() + "\n" : r->to_table();
  }
  std::fwrite(out.data(), 1, out.size(), stdout);
  return 0;
}
