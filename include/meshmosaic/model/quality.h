// What `meshmosaic-bench --quality` measures, as a library call: how far a test model's
// next-token distributions are from a reference model's (usually the same weights in f32 against
// f16 / bf16 / q8_0). Both models get the same condition input (each encodes it itself, so the
// encoder's error is part of the measurement) and are teacher-forced over the same token sequence,
// one step() at a time as generation runs them, long enough to cross the window rebuild.
//
// Per step i (the logits after token i of the sequence, i = 0 … steps − 1):
//   max |Δlogit|   max over the vocabulary of |l_test − l_ref|
//   KL             KL(p_ref ‖ p_test) = Σ p_ref (log p_ref − log p_test), p = softmax(l), in double
//   greedy         argmax (lowest index of the maximum, as the greedy sampler) of both equal
//   top-5 overlap  |top5(ref) ∩ top5(test)| / 5
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "meshmosaic/core/status.h"
#include "meshmosaic/kernels/dtype.h"

namespace mm {

struct QualityOptions {
  std::string reference_path;  // .mmw, usually f32
  std::string test_path;       // .mmw with the same config
  // Token sequence and condition from this mesh: BOS, then its DeepMesh tokens (the whole mesh,
  // cleaned and normalised to [-0.95, 0.95] as the pipeline does, tokenized in that frame),
  // repeated end to end until `steps` tokens; points area-weighted from its surface (seeded).
  // Empty: BOS then seeded random ids (0 … vocab − 3, no BOS/EOS), points on a sphere of radius
  // 0.95 with their radial normals.
  std::string mesh_path;
  uint64_t seed = 0;   // points (and random ids)
  int64_t steps = 0;   // logits rows compared; 0: window + 100 (crosses the first window rebuild)
  int n_points = 0;    // points of the condition input; 0: the config's n_points
  int n_threads = 1;
  DType test_kv_dtype = DType::f32;  // KV cache of the model under test (the reference's is f32)
};

struct QualityReport {
  std::string reference_path, test_path;
  std::string reference_dtypes, test_dtypes;  // tensor dtypes of each file, e.g. "q8_0+f32"
  std::string test_kv_dtype = "f32";
  std::string token_source;       // "mesh" or "random"
  int64_t source_tokens = 0;      // mesh: its token count before the cut/repetition (no BOS)
  int n_points = 0;
  int64_t window = 0, slide = 0;  // of the config
  int64_t steps = 0;              // logits rows compared
  int64_t rebuilds = 0;           // window rebuilds inside the sequence
  int64_t first_rebuild_step = -1;  // step whose token starts the first rebuilt window (-1: none)

  int condition_tokens = 0, condition_width = 0;
  double condition_max_abs_diff = 0.0;   // over the whole cross-attention context

  double max_abs_logit_diff = 0.0;       // over all steps and tokens
  int64_t max_abs_logit_diff_step = 0;
  double mean_abs_logit_diff = 0.0;      // over all steps and tokens
  double mean_kl = 0.0;
  double max_kl = 0.0;
  int64_t max_kl_step = 0;
  double mean_kl_after_rebuild = 0.0;    // steps from first_rebuild_step on (0 when none)
  int64_t greedy_agree_steps = 0;
  double greedy_agreement = 0.0;         // greedy_agree_steps / steps
  int64_t first_greedy_disagreement = -1;
  double top5_overlap = 0.0;             // mean over steps

  // Per step (steps entries each).
  std::vector<double> step_kl;
  std::vector<float> step_max_abs_diff;
  std::vector<uint8_t> step_greedy_agree;

  std::string to_json() const;   // one object, without the per-step vectors
  std::string to_table() const;
};

Result<QualityReport> compare_models(const QualityOptions& options);

// KL(softmax(reference) ‖ softmax(test)) in double with a stable log-sum-exp. The spans must have
// the same, non-zero length. Identical inputs give exactly 0.
double kl_divergence(std::span<const float> reference, std::span<const float> test);

// Lowest index of the maximum (the greedy sampler's choice).
int64_t argmax(std::span<const float> logits);

// |top_k(a) ∩ top_k(b)| / k; ties broken towards the lower index. k is clamped to the length.
double top_k_overlap(std::span<const float> a, std::span<const float> b, int k);

}  // namespace mm
