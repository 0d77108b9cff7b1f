// meshmosaic-bench: engine throughput on a model file. Argument parsing only; the work is
// run_bench (src/model/bench.cpp).
#include <CLI/CLI.hpp>
#include <cstdio>

#include "../common/parse.h"
#include "meshmosaic/core/cli.h"
#include "meshmosaic/kernels/kernels.h"
#include "meshmosaic/model/bench.h"

namespace {
constexpr const char* kTool = "meshmosaic-bench";
}

int main(int argc, char** argv) {
  CLI::App app{"meshmosaic-bench: encoder time, prefill and decoding throughput, roofline fraction, memory"};
  app.set_version_flag("--version", std::string(kTool) + " " + mm::version_string());
  mm::BenchOptions o;
  bool json = false, no_full = false;
  std::string isa;
  app.add_option("--model", o.model_path, ".mmw model file")->required();
  app.add_option("--threads", o.n_threads, "threads (default 1)")->check(CLI::Range(1, 1024));
  app.add_option("--steps", o.decode_steps, "decoding steps timed per context (default 90)")->check(CLI::Range(1, 100000));
  app.add_option("--prefill-tokens", o.prefill_tokens, "prompt length of the prefill (default window - slide + 1)")
      ->check(CLI::Range(1, 1 << 24));
  app.add_option("--points", o.n_points, "points of the encoder input (default: the config's)")->check(CLI::Range(1, 1 << 24));
  app.add_flag("--no-full-window", no_full, "skip the full-window decoding figure (it needs a window-long prefill)");
  app.add_option("--kv-type", o.kv_dtype, "KV cache dtype: f32 (default) | f16");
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
  o.full_window = !no_full;
  auto r = mm::run_bench(o);
  if (!r.ok()) return mm::report_error(kTool, r.status());
  const std::string out = json ? r->to_json() + "\n" : r->to_table();
  std::fwrite(out.data(), 1, out.size(), stdout);
  return 0;
}
