// `meshmosaic-weights random | info | dump | verify | convert | quantize`: argument parsing only; the work is in
// src/arch/ and src/weights/.
#include <CLI/CLI.hpp>

#include <chrono>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "../common/parse.h"
#include "meshmosaic/core/cli.h"
#include "meshmosaic/weights/tools.h"
#include "meshmosaic/weights/weights.h"
#include "meshmosaic/weights/writer.h"

namespace {

constexpr const char* kTool = "meshmosaic-weights";

struct RandomArgs {
  std::string preset;
  uint64_t seed = 0;
  std::string extensions = "none";
  int gru_hidden = 0;
  bool zero_extensions = false;
  std::string dtype = "f32";
  std::string output;
  bool quiet = false;
};

int run_random(const RandomArgs& a) {
  auto config = mm::preset_config(a.preset);
  if (!config.ok()) return mm::report_error(kTool, config.status());
  const mm::Status ext = mm::enable_extensions(*config, a.extensions, a.gru_hidden);
  if (!ext.ok()) return mm::report_error(kTool, ext);
  const auto dtype = mm::parse_dtype(a.dtype);
  if (!dtype) return mm::report_error(kTool, mm::usage_error("--dtype: unknown dtype '" + a.dtype + "' (f32, f16, bf16, q8_0)"));
  nlohmann::json provenance = {{"init", "random"},
                               {"preset", a.preset},
                               {"seed", a.seed},
                               {"extensions", a.extensions},
                               {"zero_extensions", a.zero_extensions},
                               {"dtype", a.dtype},
                               {"writer", std::string(kTool) + " " + mm::version_string()}};
  mm::RandomInit init;
  init.seed = a.seed;
  init.zero_extensions = a.zero_extensions;
  const auto t0 = std::chrono::steady_clock::now();
  const mm::Status s = mm::write_random_weights(a.output, *config, init, *dtype, provenance.dump());
  if (!s.ok()) return mm::report_error(kTool, s);
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!a.quiet) {
    std::fprintf(stderr, "%s: wrote %s: preset %s, %lld parameters, %s, in %.2f s\n", kTool, a.output.c_str(), a.preset.c_str(),
                 static_cast<long long>(mm::parameter_count(*config)), a.dtype.c_str(), secs);
  }
  return 0;
}

int run_info(const std::string& path, bool as_json) {
  auto w = mm::Weights::open(path);
  if (!w.ok()) return mm::report_error(kTool, w.status());
  const std::string text = as_json ? mm::weights_info_json(*w) + "\n" : mm::weights_info_text(*w);
  std::fwrite(text.data(), 1, text.size(), stdout);
  return 0;
}

int run_dump(const std::string& path, const std::string& output) {
  auto w = mm::Weights::open(path);
  if (!w.ok()) return mm::report_error(kTool, w.status());
  const mm::Status s = mm::dump_weights_f32(*w, output);
  if (!s.ok()) return mm::report_error(kTool, s);
  return 0;
}

int run_verify(const std::string& path, bool quiet) {
  const auto t0 = std::chrono::steady_clock::now();
  auto w = mm::Weights::open(path);
  if (!w.ok()) return mm::report_error(kTool, w.status());
  const double open_secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  int64_t bad_tensors = 0;
  std::string first_bad;
  for (const mm::TensorValueStats& st : mm::scan_weight_values(*w)) {
    if (st.n_nan + st.n_inf > 0) {
      if (bad_tensors++ == 0) {
        first_bad = st.name + " (" + std::to_string(st.n_nan) + " NaN, " + std::to_string(st.n_inf) + " inf)";
      }
    }
  }
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (bad_tensors > 0) {
    return mm::report_error(kTool, mm::model_error(path + ": " + std::to_string(bad_tensors) +
                                                       " tensor(s) hold non-finite values, first: " + first_bad));
  }
  if (!quiet) {
    std::fprintf(stderr, "%s: %s: valid, %zu tensors, all values finite (open %.3f s, scan %.2f s)\n", kTool, path.c_str(),
                 w->tensors().size(), open_secs, secs - open_secs);
  }
  return 0;
}

// convert rewrites a file in any dtype, its own included (a byte-identical copy); quantize
// refuses a file already stored in the requested dtype (nothing to do is a mistake there).
int run_convert(const std::string& input, const std::string& dtype_text, const std::string& output,
                bool refuse_same) {
  const auto dtype = mm::parse_dtype(dtype_text);
  if (!dtype) return mm::report_error(kTool, mm::usage_error("--dtype: unknown dtype '" + dtype_text + "' (f32, f16, bf16, q8_0)"));
  auto w = mm::Weights::open(input);
  if (!w.ok()) return mm::report_error(kTool, w.status());
  if (refuse_same && mm::file_dtype(*w) == *dtype) {
    return mm::report_error(kTool, mm::usage_error(input + ": already stored as " + dtype_text));
  }
  const mm::Status s = mm::convert_weights(*w, *dtype, output);
  if (!s.ok()) return mm::report_error(kTool, s);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"meshmosaic-weights: create, inspect and check .mmw model files"};
  app.require_subcommand(1);
  app.set_version_flag("--version", std::string(kTool) + " " + mm::version_string());

  RandomArgs ra;
  CLI::App* random = app.add_subcommand("random", "write a model with deterministic random weights");
  random->add_option("--preset", ra.preset, "tiny | small | deepmesh-0.5b")->required();
  random->add_option("--seed", ra.seed, "random seed (default 0)");
  random->add_option("--extensions", ra.extensions, "comma-separated MeshMosaic extensions: gru,global,prefix (default none)");
  random->add_option("--gru-hidden", ra.gru_hidden, "GRU hidden size (default n_embd/2)");
  random->add_flag("--zero-extensions", ra.zero_extensions, "zero-initialise the extension output projections, as in training");
  random->add_option("--dtype", ra.dtype, "f32 (default) | f16 | bf16 | q8_0 (1-D tensors stay f32)");
  random->add_flag("--quiet,-q", ra.quiet, "print nothing but errors");
  random->add_option("output", ra.output, "output .mmw file")->required();

  std::string info_path;
  bool info_json = false;
  CLI::App* info = app.add_subcommand("info", "validate a file and print its config and tensor table");
  info->add_option("file", info_path, ".mmw file")->required();
  info->add_flag("--json", info_json, "print JSON instead of text");

  std::string dump_path, dump_out;
  CLI::App* dump = app.add_subcommand("dump", "write all tensor values as little-endian f32, in file order, back to back");
  dump->add_option("file", dump_path, ".mmw file")->required();
  dump->add_option("-o,--output", dump_out, "output file")->required();

  std::string verify_path;
  bool verify_quiet = false;
  CLI::App* verify = app.add_subcommand("verify", "validate a file and check that every value is finite (reads all data)");
  verify->add_option("file", verify_path, ".mmw file")->required();
  verify->add_flag("--quiet,-q", verify_quiet, "print nothing but errors");

  std::string convert_in, convert_out, convert_dtype;
  CLI::App* convert = app.add_subcommand("convert", "write a file again with its tensors stored in another dtype");
  convert->add_option("file", convert_in, ".mmw file")->required();
  convert->add_option("output", convert_out, "output .mmw file")->required();
  convert->add_option("--dtype", convert_dtype, "f32 | f16 | bf16 | q8_0 (1-D tensors stay f32)")->required();

  std::string quantize_in, quantize_out, quantize_dtype;
  CLI::App* quantize = app.add_subcommand("quantize", "store a model in another dtype for the engine to compute in (as convert, "
                                                      "but a file already in that dtype is a usage error)");
  quantize->add_option("file", quantize_in, ".mmw file")->required();
  quantize->add_option("output", quantize_out, "output .mmw file")->required();
  quantize->add_option("--dtype", quantize_dtype, "f16 | bf16 | q8_0 | f32 (1-D tensors stay f32)")->required();

  if (const auto exit_code = mm::parse_command_line(app, argc, argv, kTool)) return *exit_code;
  if (random->parsed()) return run_random(ra);
  if (info->parsed()) return run_info(info_path, info_json);
  if (dump->parsed()) return run_dump(dump_path, dump_out);
  if (verify->parsed()) return run_verify(verify_path, verify_quiet);
  if (convert->parsed()) return run_convert(convert_in, convert_dtype, convert_out, false);
  if (quantize->parsed()) return run_convert(quantize_in, quantize_dtype, quantize_out, true);
  return mm::report_error(kTool, mm::usage_error("no subcommand (see --help)"));
}
