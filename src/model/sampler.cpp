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

Result<Generation> generate(Session& session, Sampler& sampler, std::span<const int32_t> prompt,
                            const GenerateOptions& options) {
  const ModelConfig& config = session.model().config();
  Generation gen;
  if (options.max_new_tokens <= 0) return gen;
  MM_ASSIGN_OR_RETURN(std::span<const float> logits, session.begin(prompt));
  std::vector<uint8_t> allowed;
  for (int64_t i = 0;; ++i) {
    if (options.filter) {
      allowed.assign(logits.size(), 1);
      options.filter(session.tokens(), allowed);
    }
    const int32_t token = sampler.sample(logits, allowed);
    if (token < 0) {
      gen.stop = StopReason::no_token;
      return gen;
    }
    gen.tokens.push_back(token);
    if (options.on_token && !options.on_token(token, static_cast<int64_t>(gen.tokens.size()))) {
      gen.stop = StopReason::interrupted;
      return gen;
    }
    if (token == config.vocab.eos) {
      gen.stop = StopReason::eos;
      return gen;
    }
    if (i + 1 >= options.max_new_tokens) {
      gen.stop = StopReason::budget;
      return gen;
    }
    MM_ASSIGN_OR_RETURN(logits, session.step(token));
  }
}

}  // namespace mm
