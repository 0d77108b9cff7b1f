// meshmosaic-probe: raw encoder / condition / incremental-logit dumps for parity checks.
// Argument parsing only; the work is run_probe (src/model/probe.cpp).
#include <CLI/CLI.hpp>

#include "../common/parse.h"
#include "meshmosaic/core/cli.h"
#include "meshmosaic/model/probe.h"

namespace {
constexpr const char* kTool = "meshmosaic-probe";
}

int main(int argc, char** argv) {
  CLI::App app{"meshmosaic-probe: run the encoder on a point file and incremental decoding over a token file, "
               "writing raw little-endian float32 outputs (one row of vocab logits per input token)"};
  app.set_version_flag("--version", std::string(kTool) + " " + mm::version_string());
  mm::ProbeOptions o;
  app.add_option("--model", o.model_path, ".mmw model file")->required();
  app.add_option("--points", o.points_path, "point file: one 'x y z nx ny nz' per line, used as given")->required();
  app.add_option("--tokens", o.tokens_path, "token file: whitespace-separated ids, usually starting with BOS")->required();
  app.add_option("--logits", o.logits_path, "output: (n_tokens, vocab) float32, row i = logits after token i")->required();
  app.add_option("--global-points", o.global_points_path,
                 "global point file (same format as --points); required when the model has a global condition");
  app.add_option("--boundary-tokens", o.boundary_tokens_path,
                 "boundary token file (ids, no BOS/EOS) for the boundary GRU and prefix; with the prefix the prompt is "
                 "these tokens then the first id of --tokens, and logits rows are written for --tokens only");
  app.add_option("--cond", o.cond_path, "output: the cross-attention context (context_tokens, n_embd) float32");
  app.add_option("--latents", o.latents_path, "output: the encoder output (n_latents + 1, width) float32");
  app.add_option("--threads", o.n_threads, "threads (default 1)")->check(CLI::Range(1, 1024));
  if (const auto exit_code = mm::parse_command_line(app, argc, argv, kTool)) return *exit_code;
  const mm::Status s = mm::run_probe(o);
  if (!s.ok()) return mm::report_error(kTool, s);
  return 0;
}
