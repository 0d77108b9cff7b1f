#include "meshmosaic/model/sampler.h"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace mm {

Sampler::Sampler(const SamplerOptions& options) : options_(options), rng_(options.seed, 0x73616d706c6572ULL) {}

int32_t Sampler::sample(std::span<const float> logits, std::span<const uint8_t> allowed) {
  const int n = static_cast<int>(logits.size());
  const bool masked = !allowed.empty();
  auto ok = [&](int t) { return (!masked || allowed[t] != 0) && std::isfinite(logits[t]); };
  // A draw is made for every call, so the RNG stream position depends only on the call count.
  const double u = rng_.uniform();

  if (!(options_.temperature > 0.0f)) {
    int best = -1;
    for (int t = 0; t < n; ++t) {
      if (ok(t) && (best < 0 || logits[t] > logits[best])) best = t;
    }
    return best;
  }

  ids_.clear();
  for (int t = 0; t < n; ++t) {
    if (ok(t)) ids_.push_back(t);
  }
  if (ids_.empty()) return -1;
  // Most likely first (ties: lower id first) when a truncation needs the order.
  auto by_logit = [&](int32_t a, int32_t b) { return logits[a] > logits[b] || (logits[a] == logits[b] && a < b); };
  if (options_.top_k > 0 && options_.top_k < static_cast<int>(ids_.size())) {
    std::partial_sort(ids_.begin(), ids_.begin() + options_.top_k, ids_.end(), by_logit);
    ids_.resize(static_cast<size_t>(options_.top_k));
  }
  const double inv_t = 1.0 / double(options_.temperature);
  double mx = -INFINITY;
  for (int32_t t : ids_) mx = std::max(mx, double(logits[t]) * inv_t);
  probs_.resize(ids_.size());
  double sum = 0.0;
  for (size_t i = 0; i < ids_.size(); ++i) {
    probs_[i] = std::exp(double(logits[ids_[i]]) * inv_t - mx);
    sum += probs_[i];
  }
  if (options_.top_p < 1.0f) {
    std::vector<size_t> order(ids_.size());
    std::iota(order.begin(), order.end(), size_t(0));
    std::sort(order.begin(), order.end(), [&](size_t a, size_t b) {
      return probs_[a] > probs_[b] || (probs_[a] == probs_[b] && ids_[a] < ids_[b]);
    });
    const double target = std::max(0.0, double(options_.top_p)) * sum;
    double acc = 0.0;
    size_t keep = 0;
    while (keep < order.size() && (keep == 0 || acc < target)) acc += probs_[order[keep++]];
    std::vector<int32_t> ids;
    std::vector<double> probs;
    for (size_t i = 0; i < keep; ++i) {
      ids.push_back(ids_[order[i]]);
      probs.push_back(probs_[order[i]]);
    }
    ids_ = std::move(ids);
    probs_ = std::move(probs);
    sum = acc;
  }
  // Inverse CDF over the candidates in their current order.
  const double target = u * sum;
  double acc = 0.0;
  for (size_t i = 0; i < ids_.size(); ++i) {
    acc += probs_[i];
    if (target < acc) return ids_[i];
  }
  return ids_.back();
}

const char* stop_reason_name(StopReason reason) {
  switch (reason) {
    case StopReason::eos: return "eos";
    case StopReason::budget: return "budget";
    case StopReason::no_token: return "no_token";
    case StopReason::interrupted: return "interrupted";
    case StopReason::decode_failure: return "decode_failure";
  }
  return "unknown";
}

SamplingLoop::SamplingLoop(const ModelConfig& config, Sampler& sampler, const GenerateOptions& options)
    : eos_(config.vocab.eos), sampler_(&sampler), options_(&options) {}

Result<int32_t> SamplingLoop::start(Session& session, std::span<const int32_t> prompt) {
  if (options_->max_new_tokens <= 0) return -1;
  MM_ASSIGN_OR_RETURN(std::span<const float> logits, session.begin(prompt));
  return next(session, logits);
}

int32_t SamplingLoop::next(const Session& session, std::span<const float> logits) {
  const GenerateOptions& o = *options_;
  if (o.filter) {
    allowed_.assign(logits.size(), 1);
    o.filter(session.tokens(), allowed_);
  }
  int32_t token = sampler_->sample(logits, allowed_);
  const size_t n_before = generation.tokens.size();
  if (!o.forced.empty()) {
    if (n_before >= o.forced.size()) return end(StopReason::budget);
    token = o.forced[n_before];
  }
  if (token < 0) return end(StopReason::no_token);
  generation.tokens.push_back(token);
  const int64_t n = static_cast<int64_t>(n_before + 1);
  if (o.on_token && !o.on_token(token, n)) return end(StopReason::interrupted);
  if (token == eos_) return end(StopReason::eos);
  if (n >= o.max_new_tokens) return end(StopReason::budget);
  return token;
}

int32_t SamplingLoop::end(StopReason reason) {
  generation.stop = reason;
  return -1;
}

Result<Generation> generate(Session& session, Sampler& sampler, std::span<const int32_t> prompt,
                            const GenerateOptions& options) {
  SamplingLoop loop(session.model().config(), sampler, options);
  MM_ASSIGN_OR_RETURN(int32_t token, loop.start(session, prompt));
  while (token >= 0) {
    MM_ASSIGN_OR_RETURN(const std::span<const float> logits, session.step(token));
    token = loop.next(session, logits);
  }
  return std::move(loop.generation);
}

}  // namespace mm
