#include "meshmosaic/model/patch_engine.h"

#include <algorithm>
#include <chrono>
#include <string>

#include "meshmosaic/model/encoder.h"
#include "meshmosaic/model/grammar_filter.h"
#include "meshmosaic/model/session.h"

namespace mm {
namespace {

// A face that is a fan of its own is the longest: P(*) B O for the centre, then at most P B O for
// each of its two neighbours.
constexpr int kMaxTokensPerFace = 9;

double seconds_since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// Index of the first boundary token the prefix keeps so that prefix + BOS fits one window: 0 when
// it all fits, else the first fan start (P*) at or after size − (window − 1); −1 if there is none.
int64_t prefix_cut(const ModelConfig& config, std::span<const int32_t> tokens) {
  const int64_t n = static_cast<int64_t>(tokens.size());
  const int64_t room = std::max(config.decoder.window - 1, 0);
  if (n <= room) return 0;
  const VocabConfig& v = config.vocab;
  const int32_t fan_begin = v.n_patch + v.n_block + v.n_offset;
  const int32_t fan_end = fan_begin + v.n_patch;
  for (int64_t i = n - room; i < n; ++i) {
    if (tokens[size_t(i)] >= fan_begin && tokens[size_t(i)] < fan_end) return i;
  }
  return -1;
}

}  // namespace

int64_t max_boundary_tokens(const ModelConfig& config) {
  return int64_t(kMaxTokensPerFace) * config.extensions.max_boundary_faces;
}

Status check_boundary_tokens(const ModelConfig& config, std::span<const int32_t> boundary_tokens) {
  const ExtensionsConfig& x = config.extensions;
  if (!x.boundary_gru && !x.boundary_prefix) return {};
  const int64_t n = static_cast<int64_t>(boundary_tokens.size());
  if (n > max_boundary_tokens(config)) {
    return input_error("the boundary has " + std::to_string(n) + " tokens, more than " +
                       std::to_string(x.max_boundary_faces) + " boundary faces can give (" +
                       std::to_string(max_boundary_tokens(config)) + ")");
  }
  for (int64_t i = 0; i < n; ++i) {
    const int32_t t = boundary_tokens[size_t(i)];
    if (t < 0 || t >= config.vocab.bos) {
      return input_error("boundary token " + std::to_string(i) + " (" + std::to_string(t) +
                         ") is not a mesh token [0, " + std::to_string(config.vocab.bos) + ")");
    }
  }
  if (x.boundary_prefix && prefix_cut(config, boundary_tokens) < 0) {
    return input_error("the boundary prefix (" + std::to_string(n) + " tokens) does not fit the window of " +
                       std::to_string(config.decoder.window) + " tokens and has no fan start to cut it at");
  }
  return {};
}

Result<Condition> build_patch_condition(const Model& model, const PatchInputs& inputs, int n_threads) {
  const ModelConfig& config = model.config();
  const ExtensionsConfig& x = config.extensions;
  if (inputs.local_points == nullptr || inputs.n_local <= 0) {
    return input_error("patch has no local point cloud");
  }
  if (x.global_condition && (inputs.global_points == nullptr || inputs.n_global <= 0)) {
    return input_error("the model needs a global point cloud (extensions.global_condition is on)");
  }
  if (x.boundary_gru) MM_RETURN_IF_ERROR(check_boundary_tokens(config, inputs.boundary_tokens));
  MM_ASSIGN_OR_RETURN(Condition condition, encode_condition(model, inputs.local_points, inputs.n_local, n_threads));
  if (!x.global_condition && !x.boundary_gru) return condition;  // the DeepMesh path, untouched

  // Concatenate along the token axis: local, global, GRU.
  const int C = config.decoder.n_embd;
  condition.data.reserve(size_t(config.context_tokens()) * C);  // (context_tokens, C)
  if (x.global_condition) {
    MM_ASSIGN_OR_RETURN(const Condition global,
                        encode_global_condition(model, inputs.global_points, inputs.n_global, n_threads));
    condition.data.insert(condition.data.end(), global.data.begin(), global.data.end());
    condition.n_tokens += global.n_tokens;
  }
  if (x.boundary_gru) {
    MM_ASSIGN_OR_RETURN(const std::vector<float> token, boundary_gru_token(model, inputs.boundary_tokens, n_threads));
    condition.data.insert(condition.data.end(), token.begin(), token.end());
    condition.n_tokens += 1;
  }
  if (condition.n_tokens != config.context_tokens()) {
    return internal_error("the patch condition has " + std::to_string(condition.n_tokens) + " tokens, the config says " +
                          std::to_string(config.context_tokens()));
  }
  return condition;
}

std::vector<int32_t> build_patch_prompt(const ModelConfig& config, std::span<const int32_t> boundary_tokens) {
  std::vector<int32_t> prompt;
  if (config.extensions.boundary_prefix) {
    const int64_t cut = prefix_cut(config, boundary_tokens);
    const size_t room = static_cast<size_t>(std::max(config.decoder.window - 1, 0));
    const size_t first = cut >= 0 ? size_t(cut) : boundary_tokens.size() - std::min(boundary_tokens.size(), room);
    prompt.assign(boundary_tokens.begin() + static_cast<std::ptrdiff_t>(first), boundary_tokens.end());
  }
  prompt.push_back(config.vocab.bos);
  return prompt;
}

Result<PatchOutput> generate_patch(const Model& model, const PatchInputs& inputs, const PatchSampling& sampling,
                                   int n_threads, DType kv_dtype) {
  MM_ASSIGN_OR_RETURN(std::vector<PatchOutput> out,
                      generate_patch_candidates(model, inputs, std::span<const PatchSampling>(&sampling, 1), n_threads,
                                                kv_dtype));
  return std::move(out[0]);
}

Result<std::vector<PatchOutput>> generate_patch_candidates(const Model& model, const PatchInputs& inputs,
                                                           std::span<const PatchSampling> samplings, int n_threads,
                                                           DType kv_dtype) {
  const ModelConfig& config = model.config();
  const size_t n = samplings.size();
  if (n == 0) return internal_error("generate_patch_candidates: no candidate");
  // Fail on a bad boundary before any encoder work.
  MM_RETURN_IF_ERROR(check_boundary_tokens(config, inputs.boundary_tokens));
  auto start = std::chrono::steady_clock::now();
  MM_ASSIGN_OR_RETURN(const Condition condition, build_patch_condition(model, inputs, n_threads));
  MM_ASSIGN_OR_RETURN(std::shared_ptr<const ConditionKV> condition_kv, encode_condition_kv(model, condition, n_threads));
  std::vector<Session> sessions;
  for (size_t i = 0; i < n; ++i) {
    MM_ASSIGN_OR_RETURN(Session session, Session::create(model, condition_kv, n_threads, kv_dtype));
    sessions.push_back(std::move(session));
  }
  const double encode_seconds = seconds_since(start);

  start = std::chrono::steady_clock::now();
  const std::vector<int32_t> prompt = build_patch_prompt(config, inputs.boundary_tokens);
  std::vector<Sampler> samplers;
  std::vector<GenerateOptions> options(n);
  std::vector<Session*> session_ptrs;
  std::vector<Sampler*> sampler_ptrs;
  const std::vector<std::span<const int32_t>> prompts(n, prompt);
  samplers.reserve(n);
  for (size_t i = 0; i < n; ++i) {
    samplers.emplace_back(samplings[i].sampler);
    options[i].max_new_tokens = samplings[i].max_new_tokens;
    options[i].on_token = samplings[i].on_token;
    if (samplings[i].grammar) options[i].filter = make_grammar_filter(static_cast<int64_t>(prompt.size()));
    session_ptrs.push_back(&sessions[i]);
    sampler_ptrs.push_back(&samplers[i]);
  }
  MM_ASSIGN_OR_RETURN(std::vector<Generation> generations, generate_batch(session_ptrs, sampler_ptrs, prompts, options));
  const double decode_seconds = seconds_since(start);

  std::vector<PatchOutput> out(n);
  for (size_t i = 0; i < n; ++i) {
    PatchOutput& o = out[i];
    o.prompt_tokens = static_cast<int64_t>(prompt.size());
    if (config.extensions.boundary_prefix) {
      o.boundary_tokens_cut = static_cast<int64_t>(inputs.boundary_tokens.size()) - (o.prompt_tokens - 1);
    }
    o.encode_seconds = encode_seconds;
    o.decode_seconds = decode_seconds;
    o.stop = generations[i].stop;
    o.tokens = std::move(generations[i].tokens);
    if (o.stop == StopReason::eos) o.tokens.pop_back();
  }
  return out;
}

}  // namespace mm
