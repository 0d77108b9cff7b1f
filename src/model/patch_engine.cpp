#include "meshmosaic/model/patch_engine.h"

#include <algorithm>
#include <chrono>

#include "meshmosaic/model/encoder.h"
#include "meshmosaic/model/grammar_filter.h"
#include "meshmosaic/model/session.h"

namespace mm {
namespace {

double seconds_since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

}  // namespace

Result<Condition> build_patch_condition(const Model& model, const PatchInputs& inputs, int n_threads) {
  const ModelConfig& config = model.config();
  if (inputs.local_points == nullptr || inputs.n_local <= 0) {
    return input_error("patch has no local point cloud");
  }
  MM_ASSIGN_OR_RETURN(Condition condition, encode_condition(model, inputs.local_points, inputs.n_local, n_threads));
  if (config.extensions.global_condition || config.extensions.boundary_gru) {
    return model_error("the global condition and the boundary GRU are not supported by this engine yet");
  }
  return condition;
}

std::vector<int32_t> build_patch_prompt(const ModelConfig& config, std::span<const int32_t> boundary_tokens) {
  std::vector<int32_t> prompt;
  if (config.extensions.boundary_prefix) {
    // The prompt must fit one window; the tokens nearest the end (the prefix's last faces) stay.
    const size_t room = static_cast<size_t>(std::max(config.decoder.window - 1, 0));
    const size_t n = std::min(boundary_tokens.size(), room);
    prompt.assign(boundary_tokens.end() - static_cast<std::ptrdiff_t>(n), boundary_tokens.end());
  }
  prompt.push_back(config.vocab.bos);
  return prompt;
}

Result<PatchOutput> generate_patch(const Model& model, const PatchInputs& inputs, const PatchSampling& sampling,
                                   int n_threads) {
  const ModelConfig& config = model.config();
  PatchOutput out;
  auto start = std::chrono::steady_clock::now();
  MM_ASSIGN_OR_RETURN(const Condition condition, build_patch_condition(model, inputs, n_threads));
  MM_ASSIGN_OR_RETURN(Session session, Session::create(model, condition, n_threads));
  out.encode_seconds = seconds_since(start);

  start = std::chrono::steady_clock::now();
  const std::vector<int32_t> prompt = build_patch_prompt(config, inputs.boundary_tokens);
  out.prompt_tokens = static_cast<int64_t>(prompt.size());
  Sampler sampler(sampling.sampler);
  GenerateOptions options;
  options.max_new_tokens = sampling.max_new_tokens;
  options.on_token = sampling.on_token;
  if (sampling.grammar) options.filter = make_grammar_filter(out.prompt_tokens);
  MM_ASSIGN_OR_RETURN(Generation generation, generate(session, sampler, prompt, options));
  out.decode_seconds = seconds_since(start);

  out.stop = generation.stop;
  out.tokens = std::move(generation.tokens);
  if (out.stop == GenerateStop::eos) out.tokens.pop_back();
  return out;
}

}  // namespace mm
