#include "meshmosaic/model/patch_engine.h"

#include <algorithm>
#include <chrono>
#include <deque>
#include <memory>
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
  if (samplings.empty()) return internal_error("generate_patch_candidates: no candidate");
  PatchJob job;
  job.inputs = inputs;
  job.candidates = static_cast<int>(samplings.size());
  job.sampling = [samplings](int candidate, int) { return samplings[size_t(candidate)]; };
  MM_ASSIGN_OR_RETURN(std::vector<std::vector<PatchOutput>> out,
                      generate_patches(model, std::span<const PatchJob>(&job, 1), job.candidates, n_threads, kv_dtype));
  return std::move(out[0]);
}

namespace {

// One running sequence: a candidate's attempt.
struct Sequence {
  size_t job = 0;
  int candidate = 0, attempt = 0;
  PatchSampling sampling;
  GenerateOptions options;
  std::unique_ptr<Sampler> sampler;
  std::unique_ptr<SamplingLoop> loop;
  std::unique_ptr<Session> session;
  int32_t token = -1;  // the next one to step
};

struct Pending {
  size_t job = 0;
  int candidate = 0, attempt = 0;
};

}  // namespace

Result<std::vector<std::vector<PatchOutput>>> generate_patches(const Model& model, std::span<const PatchJob> jobs,
                                                               int max_sequences, int n_threads, DType kv_dtype) {
  const ModelConfig& config = model.config();
  if (max_sequences < 1 || max_sequences > kMaxBatchSequences)
    return internal_error("generate_patches: max_sequences must be in [1, " + std::to_string(kMaxBatchSequences) + "]");
  std::vector<std::vector<PatchOutput>> out(jobs.size());
  std::deque<Pending> pending;
  for (size_t j = 0; j < jobs.size(); ++j) {
    const PatchJob& job = jobs[j];
    if (job.candidates < 1 || job.max_attempts < 1 || !job.sampling)
      return internal_error("generate_patches: a job needs candidates, attempts and a sampling");
    // A bad boundary fails before any encoder work.
    MM_RETURN_IF_ERROR(check_boundary_tokens(config, job.inputs.boundary_tokens));
    out[j].resize(size_t(job.candidates));
    for (int c = 0; c < job.candidates; ++c) pending.push_back({j, c, 0});
  }
  std::vector<std::shared_ptr<const ConditionKV>> conditions(jobs.size());  // while the job has sequences
  std::vector<int> unfinished(jobs.size());
  std::vector<std::vector<int32_t>> prompts(jobs.size());
  for (size_t j = 0; j < jobs.size(); ++j) unfinished[j] = jobs[j].candidates;

  std::vector<std::unique_ptr<Sequence>> live;
  // Starts pending sequences while there is room; the job's condition is encoded on its first.
  const auto fill = [&]() -> Status {
    while (static_cast<int>(live.size()) < max_sequences && !pending.empty()) {
      const Pending next = pending.front();
      pending.pop_front();
      const PatchJob& job = jobs[next.job];
      PatchOutput& o = out[next.job][size_t(next.candidate)];
      if (!conditions[next.job]) {
        const auto start = std::chrono::steady_clock::now();
        MM_ASSIGN_OR_RETURN(const Condition condition, build_patch_condition(model, job.inputs, n_threads));
        MM_ASSIGN_OR_RETURN(conditions[next.job], encode_condition_kv(model, condition, n_threads));
        prompts[next.job] = build_patch_prompt(config, job.inputs.boundary_tokens);
        const double seconds = seconds_since(start);
        for (PatchOutput& candidate : out[next.job]) candidate.encode_seconds = seconds;
      }
      const auto start = std::chrono::steady_clock::now();
      auto s = std::make_unique<Sequence>();
      s->job = next.job;
      s->candidate = next.candidate;
      s->attempt = next.attempt;
      s->sampling = job.sampling(next.candidate, next.attempt);
      s->options.max_new_tokens = s->sampling.max_new_tokens;
      s->options.on_token = s->sampling.on_token;
      s->options.forced = s->sampling.forced;
      const std::vector<int32_t>& prompt = prompts[next.job];
      if (s->sampling.grammar) s->options.filter = make_grammar_filter(static_cast<int64_t>(prompt.size()));
      s->sampler = std::make_unique<Sampler>(s->sampling.sampler);
      s->loop = std::make_unique<SamplingLoop>(config, *s->sampler, s->options);
      MM_ASSIGN_OR_RETURN(Session session, Session::create(model, conditions[next.job], n_threads, kv_dtype));
      s->session = std::make_unique<Session>(std::move(session));
      MM_ASSIGN_OR_RETURN(s->token, s->loop->start(*s->session, prompt));
      const double seconds = seconds_since(start);
      o.prefill_seconds += seconds;
      o.decode_seconds += seconds;
      live.push_back(std::move(s));
    }
    return {};
  };
  // A sequence that has ended: its output, then a retry or the end of the candidate.
  const auto finish = [&](Sequence& s) {
    const PatchJob& job = jobs[s.job];
    PatchOutput& o = out[s.job][size_t(s.candidate)];
    const std::vector<int32_t>& prompt = prompts[s.job];
    o.prompt_tokens = static_cast<int64_t>(prompt.size());
    o.boundary_tokens_cut =
        config.extensions.boundary_prefix ? static_cast<int64_t>(job.inputs.boundary_tokens.size()) - (o.prompt_tokens - 1) : 0;
    o.attempts = s.attempt + 1;
    o.stop = s.loop->generation.stop;
    o.tokens = std::move(s.loop->generation.tokens);
    if (o.stop == StopReason::eos) o.tokens.pop_back();
    // Every kept output passed accept (its caller may keep what it computed there).
    if (o.stop != StopReason::interrupted && job.accept && !job.accept(s.candidate, o) &&
        s.attempt + 1 < job.max_attempts) {
      pending.push_front({s.job, s.candidate, s.attempt + 1});
      return;
    }
    if (--unfinished[s.job] == 0) conditions[s.job].reset();
  };

  std::vector<Session*> batch;
  std::vector<int32_t> tokens;
  for (;;) {
    MM_RETURN_IF_ERROR(fill());
    // Sequences that ended at their first draw leave before any step.
    size_t kept = 0;
    for (auto& s : live) {
      if (s->token < 0) {
        finish(*s);
      } else {
        live[kept++] = std::move(s);
      }
    }
    live.resize(kept);
    if (live.empty()) {
      if (pending.empty()) break;
      continue;
    }
    if (static_cast<int>(live.size()) < max_sequences && !pending.empty()) continue;  // a retry joins first

    const auto start = std::chrono::steady_clock::now();
    batch.clear();
    tokens.clear();
    for (auto& s : live) {
      batch.push_back(s->session.get());
      tokens.push_back(s->token);
    }
    MM_RETURN_IF_ERROR(Session::step_batch(batch, tokens));
    for (auto& s : live) s->token = s->loop->next(*s->session, s->session->logits());
    const double share = seconds_since(start) / static_cast<double>(live.size());
    for (auto& s : live) out[s->job][size_t(s->candidate)].decode_seconds += share;
  }
  return out;
}

}  // namespace mm
