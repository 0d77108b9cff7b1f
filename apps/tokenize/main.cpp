// `meshmosaic-tokenize IN [--out FILE] [--no-preprocess] [--stats]` and
// `meshmosaic-tokenize --decode TOKENS_FILE OUT_MESH [--swap-xz] [--no-postprocess] [--stats]`:
// argument parsing only; the work is mm::run_tokenize_tool.
#include <CLI/CLI.hpp>

#include <cstdio>
#include <string>
#include <vector>

#include "../common/parse.h"
#include "meshmosaic/core/cli.h"
#include "meshmosaic/mesh/io.h"
#include "meshmosaic/tokenizer/tool.h"

int main(int argc, char** argv) {
  constexpr const char* tool = "meshmosaic-tokenize";
  mm::TokenizeToolOptions options;
  std::vector<std::string> decode;
  CLI::App app{"meshmosaic-tokenize: DeepMesh tokens of a mesh (bit-exact with DeepMesh's serializer), and back"};
  app.add_option("input", options.input, "mesh to tokenize (" + mm::mesh_extensions(true) + ")");
  app.add_option("--out", options.out, "write the token ids to FILE instead of stdout");
  app.add_flag("--no-preprocess", options.no_preprocess,
               "coordinates are already in [-1, 1]: quantize only, keep vertex and face order");
  app.add_option("--decode", decode, "decode TOKENS_FILE (BOS/EOS allowed) into OUT_MESH")
      ->expected(2)
      ->type_name("TOKENS_FILE OUT_MESH");
  app.add_flag("--swap-xz", options.swap_xz, "with --decode: swap x and z as DeepMesh's sample.py does");
  app.add_flag("--no-postprocess", options.no_postprocess,
               "with --decode: write the triangle soup (no merge, no duplicate removal, no orientation fix)");
  app.add_flag("--stats", options.stats, "print JSON statistics instead of the token ids");
  app.set_version_flag("--version", std::string(tool) + " " + mm::version_string());
  mm::add_formats_flag(app);
  if (const auto exit_code = mm::parse_command_line(app, argc, argv, tool)) return *exit_code;
  if (decode.size() == 2) {
    options.decode_tokens = decode[0];
    options.decode_mesh = decode[1];
  }
  const auto result = mm::run_tokenize_tool(options);
  if (!result.ok()) return mm::report_error(tool, result.status());
  if (std::fwrite(result->data(), 1, result->size(), stdout) != result->size() || std::fflush(stdout) != 0) {
    return mm::report_error(tool, mm::internal_error("cannot write to stdout"));
  }
  return 0;
}
