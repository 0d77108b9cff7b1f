// What `meshmosaic-bench` measures, as a library call: encoder time, prefill throughput (one
// batched pass over a window-rebuild-sized prompt), decoding speed at short, mid and full-window
// context, the memory read bandwidth and the resulting roofline fraction, and resident memory.
#pragma once

#include <string>
#include <vector>

#include "meshmosaic/core/status.h"
#include "meshmosaic/kernels/dtype.h"

namespace mm {

// Most sequences a batched figure may step together.
constexpr int kMaxBenchBatch = 64;

struct BenchOptions {
  std::string model_path;
  int n_threads = 1;
  int decode_steps = 90;      // steps timed per context (a multiple of the hourglass stride is fair)
  int prefill_tokens = 0;     // 0: window − slide + 1 (the rebuild length, 4501 for DeepMesh)
  int n_points = 0;           // 0: the config's n_points
  bool full_window = true;    // also time decoding near the end of a full window (needs a long prefill)
  double bandwidth_gib = 2.0; // buffer of the bandwidth measurement
  DType kv_dtype = DType::f32;   // of the KV cache: f32 | f16 | q8_0
  // Batched decoding: sequences stepped together (Session::step_batch), one figure per size.
  std::vector<int> batch_sizes;
  // Model files at least this large serve as the buffer of bandwidth passes between timed rounds
  // (smaller ones would sit in the caches and measure those).
  size_t interleave_min_bytes = size_t(1) << 30;
};

struct DecodeFigure {
  int64_t context = 0;          // attended level-0 tokens at the first timed step
  double tokens_per_s = 0.0;            // over all timed steps
  double best_round_tokens_per_s = 0.0; // fastest round of 9 steps
  double bytes_per_token = 0.0;  // weights + KV cache + condition K/V read per token (average)
  double roofline_fraction = 0.0;       // best round · bytes per token / BenchResult::read_bandwidth
  double bandwidth_min = 0.0;    // range of the bandwidth passes between the timed rounds (0: none)
  double bandwidth_max = 0.0;
  double cpu_share = 0.0;        // process CPU time / (wall time · threads) while timing
};

// Decoding with `batch` sequences stepped together from [BOS] (one condition K/V shared, as the
// candidates of a patch), decode_steps steps each.
struct BatchFigure {
  int batch = 0;
  double tokens_per_s = 0.0;               // aggregate: tokens of all sequences per second
  double sequence_tokens_per_s = 0.0;      // one sequence's rate
  double speedup = 0.0;                    // aggregate rate / the batch-1 figure's
  double bytes_per_token = 0.0;            // weights / batch + each sequence's KV and condition
  double flops_per_token = 0.0;            // 2 · multiply-adds of the weight products
  double compute_fraction = 0.0;           // tokens_per_s · flops_per_token / fma_rate
};

struct BenchResult {
  std::string isa;
  std::string weights_dtype;          // the file's dtype (file_dtype), or "mixed"
  std::string kv_dtype = "f32";       // of the KV cache
  int n_threads = 1;
  std::string omp_wait_policy;        // OMP_WAIT_POLICY as set in the environment, or "default"
  double load_average_start = 0.0;    // 1-minute load average of the machine before and after
  double load_average_end = 0.0;
  double load_seconds = 0.0;          // open, validate and bind the model file (mmap, no copy)
  int64_t rss_after_load_bytes = 0;   // resident set right after loading
  double encoder_seconds = 0.0;
  int n_points = 0;
  int prefill_tokens = 0;
  double prefill_seconds = 0.0;
  double prefill_tokens_per_s = 0.0;
  double prefill_cpu_share = 0.0;  // process CPU time / (wall time · threads) during the prefill
  DecodeFigure short_ctx, mid_ctx, full_ctx;  // full_ctx.context == 0 when skipped
  double read_bandwidth = 0.0;   // bytes/s: best of the passes between rounds and of the measurement
                                 // after all timings (own buffer of bandwidth_gib)
  // true: bandwidth passes over the mapped model file ran between the timed rounds (files of at
  // least interleave_min_bytes).
  bool bandwidth_interleaved = false;
  double weight_bytes_per_token = 0.0;
  int64_t peak_rss_bytes = 0;
  int64_t rss_file_bytes = 0;    // resident pages of the mapped model file (shared, not copied)
  int64_t rss_anon_bytes = 0;    // private memory: KV caches, scratch, condition
  int64_t model_file_bytes = 0;
  std::vector<BatchFigure> batches;  // one per BenchOptions::batch_sizes
  double fma_rate = 0.0;             // FLOP/s: measured peak of FMA chains on all threads (0: not measured)

  std::string to_json() const;
  std::string to_table() const;
};

Result<BenchResult> run_bench(const BenchOptions& options);

}  // namespace mm
