#include "meshmosaic/model/bench.h"

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "meshmosaic/core/process.h"
#include "meshmosaic/core/random.h"
#include "meshmosaic/kernels/bandwidth.h"
#include "meshmosaic/kernels/kernels.h"
#include "meshmosaic/model/encoder.h"
#include "meshmosaic/model/loader.h"
#include "meshmosaic/model/patch_engine.h"
#include "meshmosaic/model/session.h"
#include "meshmosaic/weights/tools.h"

namespace mm {

namespace {

double now_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}


std::vector<int32_t> random_tokens(int n, int vocab, int bos, uint64_t seed) {
  Rng rng(seed);
  std::vector<int32_t> t(static_cast<size_t>(n));
  t[0] = bos;
  // Real ids only (no BOS/EOS): the engine does not care, but it keeps the sequence plausible.
  for (int i = 1; i < n; ++i) t[i] = static_cast<int32_t>(rng.below(uint64_t(vocab - 2)));
  return t;
}

// Memory a bandwidth pass may read between timed steps: the mapped model file when it is large
// enough (BenchOptions::interleave_min_bytes) to stay out of the caches; nothing extra becomes
// resident. Else none.
struct BandwidthProbe {
  const void* data = nullptr;
  size_t bytes = 0;
  int n_threads = 1;
  explicit operator bool() const { return data != nullptr; }
  double pass() const { return kernels::measure_read_bandwidth_of(data, bytes, n_threads); }
};

BandwidthProbe model_file_probe(const Weights& file, size_t min_bytes, int n_threads) {
  const char* lo = nullptr;
  const char* hi = nullptr;
  for (const TensorView& t : file.tensors()) {
    const char* p = static_cast<const char*>(t.data);
    if (!lo || p < lo) lo = p;
    if (!hi || p + t.n_bytes > hi) hi = p + t.n_bytes;
  }
  BandwidthProbe probe;
  if (lo && size_t(hi - lo) >= min_bytes) probe = {lo, size_t(hi - lo), n_threads};
  return probe;
}

// Times `steps` single-token steps continuing `session`, in rounds of kRoundSteps. The roofline
// compares the best round with the best bandwidth pass of the whole run (best of N for both, as
// STREAM reports): a shared machine's bandwidth drifts by tens of per cent within seconds, so
// a mean step time against one bandwidth figure taken at another moment mixes the two noises.
// With a probe, a bandwidth pass runs before the first round (after an unused one: the first
// pass after a prefill is often far slower than the rest) and after each round.
Result<DecodeFigure> time_steps(Session& session, int steps, double weight_bytes, uint64_t seed,
                                const BandwidthProbe& probe) {
  constexpr int kRoundSteps = 9;  // the hourglass stride (3 · 3): every round sees the same mix
  const ModelConfig& c = session.model().config();
  Rng rng(seed);
  DecodeFigure f;
  f.context = window_start(c.decoder, session.n_tokens()) > 0 ? session.n_tokens() - window_start(c.decoder, session.n_tokens()) + 1
                                                                  : session.n_tokens() + 1;
  auto note_pass = [&f](double bw) {
    f.bandwidth_min = f.bandwidth_min > 0 ? std::min(f.bandwidth_min, bw) : bw;
    f.bandwidth_max = std::max(f.bandwidth_max, bw);
  };
  if (probe) {
    probe.pass();
    note_pass(probe.pass());
  }
  double kv = 0.0, dt = 0.0, cpu = 0.0;
  for (int done = 0; done < steps;) {
    const int n = std::min(kRoundSteps, steps - done);
    const double t0 = now_seconds(), c0 = process_cpu_seconds();
    for (int i = 0; i < n; ++i) {
      MM_RETURN_IF_ERROR(session.step(static_cast<int32_t>(rng.below(uint64_t(c.decoder.vocab_size - 2)))).status());
      kv += session.last_step_kv_bytes();
    }
    const double round_seconds = now_seconds() - t0;
    cpu += process_cpu_seconds() - c0;
    dt += round_seconds;
    done += n;
    // A short last round does not count (noisier), unless it is the only one.
    if (n == kRoundSteps || done == n) f.best_round_tokens_per_s = std::max(f.best_round_tokens_per_s, n / round_seconds);
    if (probe) note_pass(probe.pass());
  }
  f.cpu_share = cpu / (dt * session.n_threads());
  f.tokens_per_s = steps / dt;
  f.bytes_per_token = weight_bytes + kv / steps;
  return f;
}

// `batch` sequences from [BOS] over one shared condition K/V, stepped together for `steps` steps
// (random tokens); the aggregate rate over the whole run.
Result<BatchFigure> time_batch(const Model& model, const std::shared_ptr<const ConditionKV>& condition, int batch,
                               int steps, int n_threads, DType kv_dtype, double weight_bytes) {
  const ModelConfig& c = model.config();
  std::vector<Session> sessions;
  std::vector<Session*> live;
  const std::vector<int32_t> bos = {c.vocab.bos};
  for (int i = 0; i < batch; ++i) {
    MM_ASSIGN_OR_RETURN(Session session, Session::create(model, condition, n_threads, kv_dtype));
    MM_RETURN_IF_ERROR(session.begin(bos).status());
    sessions.push_back(std::move(session));
  }
  for (Session& s : sessions) live.push_back(&s);
  Rng rng(7);
  std::vector<int32_t> tokens(size_t(batch), 0);
  double kv = 0.0;
  const double t0 = now_seconds();
  for (int step = 0; step < steps; ++step) {
    for (int32_t& t : tokens) t = static_cast<int32_t>(rng.below(uint64_t(c.decoder.vocab_size - 2)));
    MM_RETURN_IF_ERROR(Session::step_batch(live, tokens));
    for (const Session& s : sessions) kv += s.last_step_kv_bytes();
  }
  const double seconds = now_seconds() - t0;
  BatchFigure f;
  f.batch = batch;
  f.tokens_per_s = double(batch) * steps / seconds;
  f.sequence_tokens_per_s = steps / seconds;
  f.bytes_per_token = weight_bytes / batch + kv / (double(batch) * steps);
  f.flops_per_token = 2.0 * model.decode_multiply_adds_per_token();
  return f;
}

nlohmann::json figure_json(const DecodeFigure& f) {
  return {{"context", f.context},
          {"tokens_per_s", f.tokens_per_s},
          {"bytes_per_token", f.bytes_per_token},
          {"best_round_tokens_per_s", f.best_round_tokens_per_s},
          {"roofline_fraction", f.roofline_fraction},
          {"bandwidth_min_bytes_per_s", f.bandwidth_min},
          {"bandwidth_max_bytes_per_s", f.bandwidth_max},
          {"cpu_share", f.cpu_share}};
}

}  // namespace

Result<BenchResult> run_bench(const BenchOptions& o) {
  BenchResult r;
  r.load_average_start = load_average();
  const char* policy = std::getenv("OMP_WAIT_POLICY");
  r.omp_wait_policy = policy ? policy : "default";
  r.isa = kernels::isa_name(kernels::active_isa());
  r.n_threads = o.n_threads;
  double t0 = now_seconds();
  MM_ASSIGN_OR_RETURN(LoadedModel loaded, load_model(o.model_path));
  r.load_seconds = now_seconds() - t0;
  // Open + validate + bind maps the file and copies nothing: this is the resident set before any
  // weight is read.
  r.rss_after_load_bytes = process_status_bytes("VmRSS");
  const Model& model = loaded.model;
  const ModelConfig& c = model.config();
  const DecoderConfig& d = c.decoder;
  r.model_file_bytes = static_cast<int64_t>(loaded.file.file_size());
  const std::optional<DType> dtype = file_dtype(loaded.file);
  r.weights_dtype = dtype ? dtype_name(*dtype) : "mixed";
  if (o.decode_steps < 1) return usage_error("--steps must be at least 1");
  r.prefill_tokens = o.prefill_tokens > 0 ? o.prefill_tokens : d.window - d.slide + 1;
  if (r.prefill_tokens > d.window) return usage_error("--prefill-tokens is larger than the window");

  r.weight_bytes_per_token = model.decode_weight_bytes_per_token();

  // Encoder on a random cloud of the configured size.
  r.n_points = o.n_points > 0 ? o.n_points : c.encoder.n_points;
  std::vector<float> points(size_t(r.n_points) * (3 + c.encoder.point_feats));
  Rng rng(1);
  for (float& v : points) v = static_cast<float>(rng.uniform() * 1.9 - 0.95);
  t0 = now_seconds();
  // The whole per-patch context: with the MeshMosaic extensions the same cloud serves as the global
  // one and the GRU reads its no-boundary placeholder (flags off: encode_condition alone).
  PatchInputs inputs;
  inputs.local_points = points.data();
  inputs.n_local = r.n_points;
  inputs.global_points = points.data();
  inputs.n_global = r.n_points;
  MM_ASSIGN_OR_RETURN(Condition cond, build_patch_condition(model, inputs, o.n_threads));
  r.encoder_seconds = now_seconds() - t0;

  MM_ASSIGN_OR_RETURN(Session session, Session::create(model, cond, o.n_threads, o.kv_dtype));
  r.kv_dtype = dtype_name(o.kv_dtype);
  const BandwidthProbe probe = model_file_probe(loaded.file, o.interleave_min_bytes, o.n_threads);
  r.bandwidth_interleaved = bool(probe);
  // Short context: from [BOS].
  const std::vector<int32_t> bos = {c.vocab.bos};
  MM_RETURN_IF_ERROR(session.begin(bos).status());
  MM_ASSIGN_OR_RETURN(r.short_ctx, time_steps(session, o.decode_steps, r.weight_bytes_per_token, 2, probe));

  // Prefill of a rebuild-sized prompt, then decoding after it.
  const auto prompt = random_tokens(r.prefill_tokens, d.vocab_size, c.vocab.bos, 3);
  t0 = now_seconds();
  const double c0 = process_cpu_seconds();
  MM_RETURN_IF_ERROR(session.begin(prompt).status());
  r.prefill_seconds = now_seconds() - t0;
  r.prefill_cpu_share = (process_cpu_seconds() - c0) / (r.prefill_seconds * o.n_threads);
  r.prefill_tokens_per_s = r.prefill_tokens / r.prefill_seconds;
  if (r.prefill_tokens + o.decode_steps <= d.window) {
    MM_ASSIGN_OR_RETURN(r.mid_ctx, time_steps(session, o.decode_steps, r.weight_bytes_per_token, 4, probe));
  }

  // Full window: prefill up to window − steps, then step to the window's end.
  if (o.full_window && d.window - o.decode_steps >= 1) {
    const auto long_prompt = random_tokens(d.window - o.decode_steps, d.vocab_size, c.vocab.bos, 5);
    MM_RETURN_IF_ERROR(session.begin(long_prompt).status());
    MM_ASSIGN_OR_RETURN(r.full_ctx, time_steps(session, o.decode_steps, r.weight_bytes_per_token, 6, probe));
  }

  if (!o.batch_sizes.empty()) {
    MM_ASSIGN_OR_RETURN(std::shared_ptr<const ConditionKV> condition_kv, encode_condition_kv(model, cond, o.n_threads));
    for (int batch : o.batch_sizes) {
      if (batch < 1 || batch > kMaxBenchBatch)
        return usage_error("--batch: sizes must be 1 to " + std::to_string(kMaxBenchBatch));
      MM_ASSIGN_OR_RETURN(BatchFigure f, time_batch(model, condition_kv, batch, o.decode_steps, o.n_threads, o.kv_dtype,
                                                    r.weight_bytes_per_token));
      r.batches.push_back(f);
    }
    for (BatchFigure& f : r.batches)
      for (const BatchFigure& one : r.batches)
        if (one.batch == 1) f.speedup = f.tokens_per_s / one.tokens_per_s;
    r.fma_rate = kernels::measure_fma_rate(o.n_threads);
    for (BatchFigure& f : r.batches) f.compute_fraction = f.tokens_per_s * f.flops_per_token / r.fma_rate;
  }

  r.peak_rss_bytes = peak_rss_bytes();
  r.rss_file_bytes = process_status_bytes("RssFile");
  r.rss_anon_bytes = process_status_bytes("RssAnon");

  r.load_average_end = load_average();
  // Last, so that its buffer does not count in the peak resident memory above.
  r.read_bandwidth = kernels::measure_read_bandwidth(size_t(o.bandwidth_gib * double(1 << 30)), o.n_threads);
  for (DecodeFigure* f : {&r.short_ctx, &r.mid_ctx, &r.full_ctx}) r.read_bandwidth = std::max(r.read_bandwidth, f->bandwidth_max);
  for (DecodeFigure* f : {&r.short_ctx, &r.mid_ctx, &r.full_ctx}) {
    if (f->context > 0) f->roofline_fraction = f->best_round_tokens_per_s * f->bytes_per_token / r.read_bandwidth;
  }
  return r;
}

std::string BenchResult::to_json() const {
  nlohmann::json j = {{"isa", isa},
                      {"weights_dtype", weights_dtype},
                      {"kv_dtype", kv_dtype},
                      {"threads", n_threads},
                      {"omp_wait_policy", omp_wait_policy},
                      {"load_average_start", load_average_start},
                      {"load_average_end", load_average_end},
                      {"decode_tokens_per_s", short_ctx.tokens_per_s},
                      {"decode_tokens_per_s_full_window", full_ctx.tokens_per_s},
                      {"prefill_tokens_per_s", prefill_tokens_per_s},
                      {"prefill_tokens", prefill_tokens},
                      {"prefill_seconds", prefill_seconds},
                      {"prefill_cpu_share", prefill_cpu_share},
                      {"encoder_seconds", encoder_seconds},
                      {"encoder_points", n_points},
                      {"load_seconds", load_seconds},
                      {"rss_after_load_bytes", rss_after_load_bytes},
                      {"peak_rss_bytes", peak_rss_bytes},
                      {"rss_file_bytes", rss_file_bytes},
                      {"rss_anon_bytes", rss_anon_bytes},
                      {"model_file_bytes", model_file_bytes},
                      {"read_bandwidth_bytes_per_s", read_bandwidth},
                      {"bandwidth_interleaved", bandwidth_interleaved},
                      {"weight_bytes_per_token", weight_bytes_per_token},
                      {"decode_short", figure_json(short_ctx)},
                      {"decode_mid", figure_json(mid_ctx)},
                      {"decode_full_window", figure_json(full_ctx)}};
  if (!batches.empty()) {
    nlohmann::json b = nlohmann::json::array();
    for (const BatchFigure& f : batches)
      b.push_back({{"batch", f.batch},
                   {"tokens_per_s", f.tokens_per_s},
                   {"sequence_tokens_per_s", f.sequence_tokens_per_s},
                   {"speedup", f.speedup},
                   {"bytes_per_token", f.bytes_per_token},
                   {"flops_per_token", f.flops_per_token},
                   {"compute_fraction", f.compute_fraction}});
    j["batched_decode"] = b;
    j["fma_flops_per_s"] = fma_rate;
  }
  return j.dump(2);
}

std::string BenchResult::to_table() const {
  char buf[4096];
  std::ostringstream s;
  std::snprintf(buf, sizeof(buf),
                "isa %s, %d threads; weights %s, KV cache %s; read bandwidth %.1f GB/s; weights read per token %.1f MB\n",
                isa.c_str(), n_threads, weights_dtype.c_str(), kv_dtype.c_str(), read_bandwidth * 1e-9,
                weight_bytes_per_token * 1e-6);
  s << buf;
  std::snprintf(buf, sizeof(buf), "OMP_WAIT_POLICY %s; 1-min load average %.2f at start, %.2f at end\n",
                omp_wait_policy.c_str(), load_average_start, load_average_end);
  s << buf;
  std::snprintf(buf, sizeof(buf), "load + validation          %9.3f s (resident after load %.1f MiB)\n", load_seconds,
                rss_after_load_bytes / 1048576.0);
  s << buf;
  std::snprintf(buf, sizeof(buf), "encoder (%d points)        %9.3f s\n", n_points, encoder_seconds);
  s << buf;
  std::snprintf(buf, sizeof(buf), "prefill (%d tokens)       %9.1f tokens/s (%.2f s, CPU share %.2f)\n", prefill_tokens,
                prefill_tokens_per_s, prefill_seconds, prefill_cpu_share);
  s << buf;
  s << "roofline: best round of 9 steps against the best bandwidth pass of the run";
  s << (bandwidth_interleaved ? " (passes over the model file between rounds, and the one above)\n" : " (the one above)\n");
  s << "decode         context   tokens/s   best round   MB/token   roofline tokens/s   fraction   CPU share   bandwidth GB/s\n";
  for (auto [name, f] : {std::pair<const char*, const DecodeFigure*>{"short", &short_ctx}, {"mid", &mid_ctx},
                         {"full window", &full_ctx}}) {
    if (f->context == 0) continue;
    std::snprintf(buf, sizeof(buf), "  %-12s %7lld %10.2f %12.2f %10.1f %19.2f %10.2f %11.2f", name,
                  static_cast<long long>(f->context), f->tokens_per_s, f->best_round_tokens_per_s,
                  f->bytes_per_token * 1e-6, read_bandwidth / f->bytes_per_token, f->roofline_fraction, f->cpu_share);
    s << buf;
    if (bandwidth_interleaved) {
      std::snprintf(buf, sizeof(buf), "   %.1f-%.1f", f->bandwidth_min * 1e-9, f->bandwidth_max * 1e-9);
      s << buf;
    }
    s << "\n";
  }
  if (!batches.empty()) {
    std::snprintf(buf, sizeof(buf),
                  "batched decode from [BOS] (compute roofline: FMA chains %.1f GFLOP/s)\n"
                  "  batch   tokens/s   per sequence   vs batch 1   MB/token   GFLOP/token   of the FMA peak\n",
                  fma_rate * 1e-9);
    s << buf;
    for (const BatchFigure& f : batches) {
      std::snprintf(buf, sizeof(buf), "  %5d %10.2f %14.2f %12.2f %10.1f %13.2f %17.2f\n", f.batch, f.tokens_per_s,
                    f.sequence_tokens_per_s, f.speedup, f.bytes_per_token * 1e-6, f.flops_per_token * 1e-9,
                    f.compute_fraction);
      s << buf;
    }
  }
  std::snprintf(buf, sizeof(buf), "memory: peak RSS %.2f GiB (model file %.2f GiB; resident now: file-backed %.2f GiB, private %.2f GiB)\n",
                peak_rss_bytes / 1073741824.0, model_file_bytes / 1073741824.0, rss_file_bytes / 1073741824.0,
                rss_anon_bytes / 1073741824.0);
  s << buf;
  return s.str();
}

}  // namespace mm
