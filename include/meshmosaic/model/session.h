// Per-generation decoder state and incremental decoding (deepmesh-model.md §5, formulated as
// in §5.6): per hourglass level a window start, KV caches indexed by level-local position,
// the carry of the last (shorten − 1) pre-block outputs and the last up-sampled group; the
// cross-attention K/V of the condition computed once.
//
// Exact semantics (the stateless definition of §5.4): the logits returned after the token at
// position p equal the last-position logits of a full, uncached forward (§2.4) over tokens
// [s(p) … p] with RoPE offsets s(p) / stride(level) at each level, where s = window_start().
// The schedule depends only on p: how the sequence is split between begin() and step() does
// not change the result (up to float rounding of batched vs single-row products).
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string_view>
#include <vector>

#include "meshmosaic/core/status.h"
#include "meshmosaic/model/model.h"

namespace mm {

// Level-0 window start for the token at position p. With window W and slide S:
// 0 for p < W, else S · (floor((p − W) / S) + 1): the window slides by S whenever p reaches
// W + k·S and then holds tokens [s, p], between W − S + 1 and W of them. For DeepMesh
// (9000 / 4500) this is 4500 · (floor(p / 4500) − 1), deepmesh-model.md §5.4.
int64_t window_start(const DecoderConfig& decoder, int64_t p);

// "f32", "f16" or "q8_0", the KV cache dtypes a Session supports; anything else is a usage error that
// names the option (e.g. "--kv-type").
Result<DType> parse_kv_dtype(std::string_view name, std::string_view option);

// The cross-attention keys and values of every decoder block for one condition (the condition's
// projections through each block's cross_kv): computed once, read by every session decoding
// against that condition (the candidates of a patch, a retry), never modified.
struct ConditionKV;
// The condition may have any number of tokens (the context length is not fixed).
Result<std::shared_ptr<const ConditionKV>> encode_condition_kv(const Model& model, const Condition& condition,
                                                                int n_threads);

// Most bytes a session over `model` can hold (Session::allocated_bytes), for a sequence of at
// most max_tokens tokens: the up-front memory check of a batch. Its condition K/V is apart:
// condition_kv_bytes, for a condition of n_ctx tokens.
uint64_t session_bytes(const Model& model, DType kv_dtype, int64_t max_tokens);
uint64_t condition_kv_bytes(const Model& model, int64_t n_ctx);

// Whether sessions of `model` can hold their KV caches in kv_dtype (f32, f16 and q8_0; q8_0 needs
// a head size that is a multiple of 32): a usage error that says why, else ok.
Status check_kv_dtype(const Model& model, DType kv_dtype);

class Session {
 public:
  // Allocates the caches (they are filled lazily) over the condition K/V of `model` (shared: the
  // session keeps it alive). The self-attention KV caches hold f32, f16 (half the bytes read per
  // step at long context) or q8_0 (a little over a quarter; the head size must be a multiple of
  // 32): keys and values are rounded to the dtype as they are stored, everything else stays f32.
  static Result<Session> create(const Model& model, std::shared_ptr<const ConditionKV> condition, int n_threads,
                                DType kv_dtype = DType::f32);
  // The same, encoding the condition's K/V for this session alone.
  static Result<Session> create(const Model& model, const Condition& condition, int n_threads,
                                DType kv_dtype = DType::f32);

  Session(Session&&) noexcept;
  Session& operator=(Session&&) noexcept;
  ~Session();

  // Starts the sequence: the prompt (1 ≤ length ≤ window, usually [BOS] or boundary tokens +
  // BOS) in batched passes (chunks of at most 2304 tokens). Returns the logits (vocab_size) for
  // the token after the prompt.
  // May be called again to start over with the same condition.
  Result<std::span<const float>> begin(std::span<const int32_t> prompt);
  // Appends one token and returns the logits for the next one. When the new token's position
  // reaches a slide point, the window is rebuilt from the stored tokens in batched passes.
  Result<std::span<const float>> step(int32_t token);

  // Advances every session by one token (tokens[i] appended to sessions[i]), each exactly as its
  // own step() would (logits bitwise the same, at any batch size and thread count), with one
  // read of the weights for all the sessions that take a plain step; a session whose window
  // slides rebuilds on its own. Sessions must be distinct, started and of one Model; products run
  // on the first one's thread count. Each one's logits() are then those of its next token. On an
  // error no session has changed.
  static Status step_batch(std::span<Session* const> sessions, std::span<const int32_t> tokens);

  // Tokens of the sequence so far (prompt included).
  std::span<const int32_t> tokens() const;
  int64_t n_tokens() const { return static_cast<int64_t>(tokens().size()); }
  // Logits of the last begin()/step().
  std::span<const float> logits() const;
  const Model& model() const;
  int n_threads() const;
  DType kv_dtype() const;
  // Bytes of the KV cache slots read by the last single-token step (for the roofline).
  double last_step_kv_bytes() const;
  // Bytes the session's buffers hold now (caches, carries, scratch; not the shared condition K/V).
  size_t allocated_bytes() const;

 private:
  struct Impl;
  explicit Session(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace mm
