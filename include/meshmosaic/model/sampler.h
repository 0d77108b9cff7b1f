// Token sampling (deepmesh-model.md §6) and the generation loop.
//
// With the defaults (temperature 0.5, no top-k, no top-p, no filter) a token is drawn from
// softmax(logits / T) over the whole vocabulary, which is the distribution DeepMesh's float64
// Gumbel-max trick samples from. The draw uses one number from a seeded counter-based RNG per
// token, so the same seed and inputs give the same tokens at any thread count.
#pragma once

#include <cstdint>
#include <functional>
#include <span>
#include <vector>

#include "meshmosaic/core/random.h"
#include "meshmosaic/core/status.h"
#include "meshmosaic/model/session.h"

namespace mm {

struct SamplerOptions {
  float temperature = 0.5f;  // 0 (or less) = greedy: the lowest-index maximum
  int top_k = 0;             // keep the k most likely tokens; 0 = off
  float top_p = 1.0f;        // keep the smallest most-likely set with mass >= top_p; 1 = off
  uint64_t seed = 0;
};

class Sampler {
 public:
  explicit Sampler(const SamplerOptions& options = {});

  // One token from `logits` (vocab) among the tokens with allowed[t] != 0 (`allowed` empty:
  // all). Returns -1 when no token is allowed (or every allowed logit is -inf/NaN).
  int32_t sample(std::span<const float> logits, std::span<const uint8_t> allowed = {});

  const SamplerOptions& options() const { return options_; }

 private:
  SamplerOptions options_;
  Rng rng_;
  std::vector<int32_t> ids_;    // candidate tokens
  std::vector<double> probs_;   // their probabilities
};

// The grammar mask hook: given the sequence so far (prompt included), clear allowed[t] for
// every token t that may not come next (allowed arrives all ones, vocab-sized). The tokenizer's
// "what may follow" function plugs in here; no filter reproduces DeepMesh.
using TokenFilter = std::function<void(std::span<const int32_t> sequence, std::span<uint8_t> allowed)>;

// Why a generation ended: one list from the sampling loop up to the pipeline's report.
enum class StopReason {
  eos,             // the sampler drew EOS
  budget,          // max_new_tokens reached
  no_token,        // the filter allowed no token
  interrupted,     // on_token returned false
  decode_failure,  // set by the pipeline: the tokens decode to no face
};
const char* stop_reason_name(StopReason reason);

struct GenerateOptions {
  int64_t max_new_tokens = 90000;  // token budget after the prompt
  TokenFilter filter;              // optional
  // Called after every drawn token with the count so far; return false to stop. Optional.
  std::function<bool(int32_t token, int64_t n_generated)> on_token;
  // Teacher forcing (benchmarks): the i-th token taken is forced[i] in place of the draw, which is
  // still made (and the filter still run) as in a real generation. The generation ends at a forced
  // EOS, at the budget, or with stop `budget` when the forced tokens run out. Empty: off.
  std::span<const int32_t> forced;
};

struct Generation {
  std::vector<int32_t> tokens;  // generated tokens (EOS included when drawn), prompt excluded
  StopReason stop = StopReason::budget;
};

// One sequence's sampling loop, a token at a time: generate and the patch engine's batched
// scheduler (generate_patches) drive it. `sampler` and `options` must outlive it.
class SamplingLoop {
 public:
  SamplingLoop(const ModelConfig& config, Sampler& sampler, const GenerateOptions& options);

  // session.begin(prompt) and the first draw: the first token to step, or -1 when the generation
  // has already ended (a budget of 0 ends it before the prompt is run).
  Result<int32_t> start(Session& session, std::span<const int32_t> prompt);
  // The token to step after `logits`, or -1 when the generation has ended (generation.stop says why).
  int32_t next(const Session& session, std::span<const float> logits);

  Generation generation;

 private:
  int32_t end(StopReason reason);

  int32_t eos_;
  Sampler* sampler_;
  const GenerateOptions* options_;
  std::vector<uint8_t> allowed_;
};

// begin(prompt), then sample / step until EOS, the budget, no allowed token or cancellation.
Result<Generation> generate(Session& session, Sampler& sampler, std::span<const int32_t> prompt,
                            const GenerateOptions& options);

}  // namespace mm
