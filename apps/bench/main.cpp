// meshmosaic-bench: engine throughput on a model file, or (--quality REF) how far a model's
// next-token distributions are from a reference's. Argument parsing only; the work is run_bench
// (src/model/bench.cpp) and compare_models (src/model/quality.cpp).
#include <CLI/CLI.hpp>
#include <cstdio>

#include "../common/parse.h"
#include "meshmosaic/core/cli.h"
#include "meshmosaic/kernels/kernels.h"
#include "meshmosaic/model/bench.h"
#include "meshmosaic/model/quality.h"

namespace {
constexpr const char* kTool = "meshmosaic-bench";
}

int main(int argc, char** argv) {
  CLI::App app{"meshmosaic-bench: encoder time, prefill and decoding throughput, roofline fraction, memory; "
               "with --quality REF: logit difference, KL and greedy agreement of --model against REF"};
  app.set_version_flag("--version", std::string(kTool) + " " + mm::version_string());
  mm::BenchOptions o;
  bool json = false, no_full = false;
  std::string isa;
  mm::QualityOptions q;
  app.add_option("--model", o.model_path, ".mmw model file (with --quality: the model under test)")->required();
  app.add_option("--threads", o.n_threads, "threads (default 1)")->check(CLI::Range(1, 1024));
  CLI::Option* steps = app.add_option("--steps", o.decode_steps,
                                      "decoding steps timed per context (default 90); with --quality: teacher-forced steps "
                                      "compared (default window + 100)")
                           ->check(CLI::Range(1, 100000));
  CLI::Option* quality = app.add_option("--quality", q.reference_path,
                                        "compare --model against this reference model (same config, usually f32) "
                                        "instead of timing it");
  CLI::Option* mesh = app.add_option("--mesh", q.mesh_path, "with --quality: tokens and points from this mesh (default random)");
  CLI::Option* seed = app.add_option("--seed", q.seed, "with --quality: seed of the points and random tokens (default 0)");
  CLI::Option* prefill = app.add_option("--prefill-tokens", o.prefill_tokens, "prompt length of the prefill (default window - slide + 1)")
      ->check(CLI::Range(1, 1 << 24));
  app.add_option("--points", o.n_points, "points of the encoder input (default: the config's)")->check(CLI::Range(1, 1 << 24));
  CLI::Option* no_full_flag = app.add_flag("--no-full-window", no_full, "skip the full-window decoding figure (it needs a window-long prefill)");
  app.add_option("--kv-type", o.kv_dtype, "KV cache dtype: f32 (default) | f16 (with --quality: of --model)");
  app.add_option("--isa", isa, "force the kernels' instruction set: avx512 | avx2 | portable");
  app.add_flag("--json", json, "print one JSON object instead of the table");
  if (const auto exit_code = mm::parse_command_line(app, argc, argv, kTool)) return *exit_code;
  if (!isa.empty()) {
    if (isa == "avx512") {
      mm::kernels::set_isa(mm::kernels::Isa::avx512);
    } else if (isa == "avx2") {
      mm::kernels::set_isa(mm::kernels::Isa::avx2);
    } else if (isa == "portable") {
      mm::kernels::set_isa(mm::kernels::Isa::portable);
    } else {
      return mm::report_error(kTool, mm::usage_error("--isa: unknown instruction set '" + isa + "'"));
    }
  }
  if (quality->count() == 0) {
    for (const CLI::Option* only : {mesh, seed}) {
      if (only->count() > 0) return mm::report_error(kTool, mm::usage_error(only->get_name() + " needs --quality"));
    }
  } else {
    for (const CLI::Option* timing : {prefill, no_full_flag}) {
      if (timing->count() > 0) {
        return mm::report_error(kTool, mm::usage_error(timing->get_name() + " does not apply to --quality"));
      }
    }
    q.test_path = o.model_path;
    q.steps = steps->count() > 0 ? o.decode_steps : 0;
    q.n_points = o.n_points;
    q.n_threads = o.n_threads;
    const auto kv = mm::parse_dtype(o.kv_dtype);
    if (!kv) return mm::report_error(kTool, mm::usage_error("--kv-type: unknown dtype '" + o.kv_dtype + "' (f32, f16)"));
    q.test_kv_dtype = *kv;
    auto r = mm::compare_models(q);
    if (!r.ok()) return mm::report_error(kTool, r.status());
    const std::string out = json ? r->to_json() + "\n" : r->to_table();
    std::fwrite(out.data(), 1, out.size(), stdout);
    return 0;
  }
  o.full_window = !no_full;
  auto r = mm::run_bench(o);
  if (!r.ok()) return mm::report_error(kTool, r.status());
  const std::string out = json ? r->to_json() + "\n" : r->to_table();
  std::fwrite(out.data(), 1, out.size(), stdout);
  return 0;
}
