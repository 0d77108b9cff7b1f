#include "meshmosaic/model/probe.h"

#include <charconv>
#include <cmath>
#include <fstream>
#include <sstream>

#include "meshmosaic/core/atomic_file.h"
#include "meshmosaic/core/printable.h"
#include "meshmosaic/model/encoder.h"
#include "meshmosaic/model/loader.h"
#include "meshmosaic/model/patch_engine.h"
#include "meshmosaic/model/session.h"
#include "meshmosaic/tokenizer/token_io.h"

namespace mm {

namespace {

constexpr int64_t kMaxPoints = int64_t(1) << 24;
constexpr int64_t kMaxPointFileBytes = int64_t(4) << 30;

// A raw f32 output.
Status write_f32(AtomicFile& out, const float* data, size_t n) { return out.write(data, n * sizeof(float)); }

static_assert(sizeof(float) == 4, "float32 outputs");

}  // namespace

Result<std::vector<float>> read_points_text(const std::string& path, int n_columns) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) return input_error(path + ": cannot open the point file");
  const std::streamoff size = in.tellg();
  if (size < 0 || size > kMaxPointFileBytes) return input_error(path + ": point file too large");
  in.seekg(0);
  std::string text(static_cast<size_t>(size), '\0');
  if (!in.read(text.data(), size)) return input_error(path + ": cannot read the point file");

  std::vector<float> points;
  int64_t line_no = 0;
  size_t pos = 0;
  while (pos < text.size()) {
    size_t end = text.find('\n', pos);
    if (end == std::string::npos) end = text.size();
    ++line_no;
    const char* p = text.data() + pos;
    const char* e = text.data() + end;
    pos = end + 1;
    int n = 0;
    while (true) {
      while (p < e && (*p == ' ' || *p == '\t' || *p == '\r')) ++p;
      if (p == e) break;
      float v = 0.0f;
      const char* start = (*p == '+') ? p + 1 : p;  // from_chars rejects a leading '+'
      const auto r = std::from_chars(start, e, v);
      if (r.ec != std::errc() || (r.ptr < e && *r.ptr != ' ' && *r.ptr != '\t' && *r.ptr != '\r')) {
        return input_error(path + ":" + std::to_string(line_no) + ": not a number: '" +
                           printable(std::string_view(p, size_t(e - p)), 32) + "'");
      }
      if (!std::isfinite(v)) return input_error(path + ":" + std::to_string(line_no) + ": non-finite value");
      if (++n > n_columns) break;
      points.push_back(v);
      p = r.ptr;
    }
    if (n == 0) continue;
    if (n != n_columns) {
      return input_error(path + ":" + std::to_string(line_no) + ": expected " + std::to_string(n_columns) +
                         " values (x y z and " + std::to_string(n_columns - 3) + " point features), found " +
                         (n > n_columns ? "more" : std::to_string(n)));
    }
    if (int64_t(points.size()) / n_columns > kMaxPoints) {
      return input_error(path + ": more than " + std::to_string(kMaxPoints) + " points");
    }
  }
  if (points.empty()) return input_error(path + ": no points");
  return points;
}

Status run_probe(const ProbeOptions& o) {
  MM_ASSIGN_OR_RETURN(LoadedModel loaded, load_model(o.model_path));
  const Model& model = loaded.model;
  const ModelConfig& config = model.config();
  const ExtensionsConfig& x = config.extensions;
  const int n_columns = 3 + config.encoder.point_feats;
  if (!o.global_points_path.empty() && !x.global_condition) {
    return input_error("--global-points: the model has no global condition (extensions.global_condition is off)");
  }
  if (o.global_points_path.empty() && x.global_condition) {
    return input_error("the model has a global condition (extensions.global_condition): --global-points is needed");
  }
  if (!o.boundary_tokens_path.empty() && !x.boundary_gru && !x.boundary_prefix) {
    return input_error("--boundary-tokens: the model reads no boundary (extensions.boundary_gru and boundary_prefix are off)");
  }
  MM_ASSIGN_OR_RETURN(std::vector<float> points, read_points_text(o.points_path, n_columns));
  std::vector<float> global_points;
  if (!o.global_points_path.empty()) {
    MM_ASSIGN_OR_RETURN(global_points, read_points_text(o.global_points_path, n_columns));
  }
  std::vector<Token> boundary;
  if (!o.boundary_tokens_path.empty()) {
    MM_ASSIGN_OR_RETURN(boundary, read_tokens(o.boundary_tokens_path));
    const Status s = check_boundary_tokens(config, boundary);
    if (!s.ok()) return Status(s.code(), o.boundary_tokens_path + ": " + s.message());
  }
  MM_ASSIGN_OR_RETURN(std::vector<Token> tokens, read_tokens(o.tokens_path));
  if (tokens.empty()) return input_error(o.tokens_path + ": no tokens");
  for (size_t i = 0; i < tokens.size(); ++i) {
    if (tokens[i] < 0 || tokens[i] >= config.decoder.vocab_size) {
      return input_error(o.tokens_path + ": token " + std::to_string(i) + " (" + std::to_string(tokens[i]) +
                         ") is outside the vocabulary [0, " + std::to_string(config.decoder.vocab_size) + ")");
    }
  }
  // The prompt as generate_patch builds it, with TOK.txt's first id in place of BOS.
  std::vector<Token> prompt = build_patch_prompt(config, boundary);
  prompt.back() = tokens[0];

  // Opened before the network runs, so a bad output path fails early.
  MM_ASSIGN_OR_RETURN(AtomicFile logits_out, AtomicFile::open(o.logits_path));
  AtomicFile cond_out, latents_out;
  if (!o.cond_path.empty()) {
    MM_ASSIGN_OR_RETURN(cond_out, AtomicFile::open(o.cond_path));
  }
  if (!o.latents_path.empty()) {
    MM_ASSIGN_OR_RETURN(latents_out, AtomicFile::open(o.latents_path));
  }

  const int64_t n_points = int64_t(points.size()) / n_columns;
  if (latents_out.is_open()) {
    MM_ASSIGN_OR_RETURN(std::vector<float> latents, encode_points(model, points.data(), n_points, o.n_threads));
    MM_RETURN_IF_ERROR(write_f32(latents_out, latents.data(), latents.size()));
  }
  PatchInputs inputs;
  inputs.local_points = points.data();
  inputs.n_local = n_points;
  if (!global_points.empty()) {
    inputs.global_points = global_points.data();
    inputs.n_global = int64_t(global_points.size()) / n_columns;
  }
  inputs.boundary_tokens = boundary;
  MM_ASSIGN_OR_RETURN(const Condition cond, build_patch_condition(model, inputs, o.n_threads));
  if (cond_out.is_open()) MM_RETURN_IF_ERROR(write_f32(cond_out, cond.data.data(), cond.data.size()));

  MM_ASSIGN_OR_RETURN(Session session, Session::create(model, cond, o.n_threads));
  MM_ASSIGN_OR_RETURN(std::span<const float> logits, session.begin(prompt));
  MM_RETURN_IF_ERROR(write_f32(logits_out, logits.data(), logits.size()));
  for (size_t i = 1; i < tokens.size(); ++i) {
    MM_ASSIGN_OR_RETURN(logits, session.step(tokens[i]));
    MM_RETURN_IF_ERROR(write_f32(logits_out, logits.data(), logits.size()));
  }
  MM_RETURN_IF_ERROR(logits_out.commit());
  if (cond_out.is_open()) MM_RETURN_IF_ERROR(cond_out.commit());
  if (latents_out.is_open()) MM_RETURN_IF_ERROR(latents_out.commit());
  return {};
}

}  // namespace mm
