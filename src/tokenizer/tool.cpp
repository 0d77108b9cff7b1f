#include "meshmosaic/tokenizer/tool.h"

#include <nlohmann/json.hpp>

#include "meshmosaic/core/atomic_file.h"
#include "meshmosaic/mesh/io.h"
#include "meshmosaic/tokenizer/detokenizer.h"
#include "meshmosaic/tokenizer/serializer.h"
#include "meshmosaic/tokenizer/token_io.h"

namespace mm {
namespace {

Result<std::string> run_encode(const TokenizeToolOptions& o) {
  if (!o.out.empty()) {
    // Fail before any work when the output cannot be written.
    MM_RETURN_IF_ERROR(check_output_file(o.out));
  }
  MM_ASSIGN_OR_RETURN(const Mesh mesh, read_mesh(o.input));
  auto tok = tokenize(mesh, o.no_preprocess ? TokenizeMode::raw : TokenizeMode::deepmesh);
  if (!tok.ok()) return input_error(o.input + ": " + tok.status().message());
  const Serialization& s = tok->serialization;
  if (!o.out.empty()) MM_RETURN_IF_ERROR(write_tokens(o.out, s.tokens));
  if (o.stats) {
    nlohmann::ordered_json j;
    j["vertices"] = s.stats.vertices;
    j["faces"] = s.stats.faces;
    j["fans"] = s.stats.fans;
    j["tokens"] = s.stats.tokens;
    j["tokens_per_face"] = s.stats.tokens_per_face();
    j["input_vertices"] = tok->preprocess.input_vertices;
    j["input_faces"] = tok->preprocess.input_faces;
    j["merged_vertices"] = tok->preprocess.merged_vertices;
    j["dropped_faces"] = s.stats.dropped_faces;
    return j.dump() + "\n";
  }
  return o.out.empty() ? format_tokens(s.tokens) : std::string();
}

Result<std::string> run_decode(const TokenizeToolOptions& o) {
  MM_RETURN_IF_ERROR(check_output_path(o.decode_mesh));
  MM_ASSIGN_OR_RETURN(const std::vector<Token> stream, read_tokens(o.decode_tokens));
  const Framing framing = frame_stream(stream);
  const Detokenized d = decode_stream(stream);
  if (d.n_faces() == 0) {
    return input_error(o.decode_tokens + ": no face can be decoded from " + std::to_string(stream.size()) +
                       " tokens");
  }
  PostprocessOptions post_options;
  post_options.swap_xz = o.swap_xz;
  if (o.no_postprocess) {
    post_options.merge_vertices = post_options.unique_faces = post_options.fix_orientation = false;
  }
  const PostprocessedMesh post = postprocess_decoded(d.soup(), post_options);
  MM_RETURN_IF_ERROR(write_mesh(o.decode_mesh, post.mesh));
  if (!o.stats) return std::string();
  nlohmann::ordered_json j;
  j["vertices"] = post.mesh.vertices.size();
  j["faces"] = post.mesh.faces.size();
  j["fans"] = d.stats.segments;
  j["tokens"] = d.stats.tokens;
  j["tokens_per_face"] = d.stats.faces ? static_cast<double>(d.stats.tokens) / d.stats.faces : 0.0;
  j["decoded_faces"] = d.stats.faces;
  j["had_bos"] = framing.had_bos;
  j["terminated"] = framing.terminated;
  j["dropped_fans"] = d.stats.dropped_segments;
  j["dropped_vertices"] = d.stats.dropped_vertices;
  j["ignored_tokens"] = d.stats.ignored_tokens;
  j["outside_vertices"] = d.stats.outside_vertices;
  j["merged_vertices"] = post.report.merged_vertices;
  j["duplicate_faces"] = post.report.duplicate_faces;
  j["degenerate_faces"] = post.report.degenerate_faces;
  j["flipped_faces"] = post.report.flipped_faces;
  return j.dump() + "\n";
}

}  // namespace

Result<std::string> run_tokenize_tool(const TokenizeToolOptions& o) {
  const bool decode = !o.decode_tokens.empty() || !o.decode_mesh.empty();
  if (decode) {
    if (!o.input.empty()) return usage_error("give either a mesh to tokenize or --decode, not both");
    if (o.decode_tokens.empty() || o.decode_mesh.empty()) {
      return usage_error("--decode needs TOKENS_FILE and OUT_MESH");
    }
    if (o.no_preprocess || !o.out.empty()) {
      return usage_error("--no-preprocess and --out apply to tokenizing, not to --decode");
    }
    try {
      return run_decode(o);
    } catch (const std::exception& e) {
      return internal_error(std::string("decode failed: ") + e.what());
    }
  }
  if (o.input.empty()) return usage_error("an input mesh (or --decode TOKENS_FILE OUT_MESH) is required");
  if (o.swap_xz || o.no_postprocess) {
    return usage_error("--swap-xz and --no-postprocess apply to --decode only");
  }
  try {
    return run_encode(o);
  } catch (const std::exception& e) {
    return internal_error(std::string("tokenize failed: ") + e.what());
  }
}

}  // namespace mm
