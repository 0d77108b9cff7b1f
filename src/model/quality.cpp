#include "meshmosaic/model/quality.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iterator>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <numbers>
#include <numeric>
#include <sstream>

#include "meshmosaic/core/random.h"
#include "meshmosaic/mesh/io.h"
#include "meshmosaic/mesh/preprocess.h"
#include "meshmosaic/arch/config.h"
#include "meshmosaic/model/loader.h"
#include "meshmosaic/model/patch_engine.h"
#include "meshmosaic/model/session.h"
#include "meshmosaic/tokenizer/serializer.h"
#include "meshmosaic/kernels/dtype.h"

namespace mm {

namespace {

constexpr int64_t kMaxSteps = int64_t(1) << 24;

double log_sum_exp(std::span<const float> l) {
  double m = -std::numeric_limits<double>::infinity();
  for (float v : l) m = std::max(m, double(v));
  if (!std::isfinite(m)) return m;
  double s = 0.0;
  for (float v : l) s += std::exp(double(v) - m);
  return m + std::log(s);
}

// NaN sorts below everything, so that the ordering stays strict and weak.
double order_key(float v) { return std::isnan(v) ? -std::numeric_limits<double>::infinity() : double(v); }

std::vector<int64_t> top_k_ids(std::span<const float> l, int k) {
  std::vector<int64_t> ids(l.size());
  std::iota(ids.begin(), ids.end(), int64_t(0));
  std::partial_sort(ids.begin(), ids.begin() + k, ids.end(), [&l](int64_t a, int64_t b) {
    const double ka = order_key(l[a]), kb = order_key(l[b]);
    return ka > kb || (ka == kb && a < b);
  });
  ids.resize(static_cast<size_t>(k));
  return ids;
}

// Tensor dtypes of a file, most bytes first: "f16+f32".
std::string dtype_summary(const Weights& file) {
  std::map<std::string, uint64_t> bytes;
  for (const TensorView& t : file.tensors()) bytes[dtype_name(t.dtype)] += t.n_bytes;
  std::vector<std::pair<std::string, uint64_t>> v(bytes.begin(), bytes.end());
  std::stable_sort(v.begin(), v.end(), [](const auto& a, const auto& b) { return a.second > b.second; });
  std::string s;
  for (const auto& [name, n] : v) s += (s.empty() ? "" : "+") + name;
  return s;
}

// The first place where two configs differ, as "decoder.window: 90 vs 180".
std::string first_config_difference(const ModelConfig& a, const ModelConfig& b) {
  nlohmann::json ja, jb;
  config_to_json(a, ja);
  config_to_json(b, jb);
  const nlohmann::json patch = nlohmann::json::diff(ja, jb);
  if (patch.empty()) return {};
  const std::string pointer = patch[0].value("path", std::string());
  std::string field = pointer.substr(pointer.empty() ? 0 : 1);
  std::replace(field.begin(), field.end(), '/', '.');
  const nlohmann::json::json_pointer p(pointer);
  const std::string va = ja.contains(p) ? ja.at(p).dump() : "absent";
  const std::string vb = jb.contains(p) ? jb.at(p).dump() : "absent";
  return field + ": " + va + " vs " + vb;
}

// (n, 3 + point_feats): xyz then normals, columns permuted to (z, x, y) and rounded to float16 as
// the pipeline packs its clouds (DeepMesh's conditioning convention, spec B.1); feature columns
// beyond the three normal components are zero.
std::vector<float> pack_cloud(const std::vector<Vec3>& points, const std::vector<Vec3>& normals, int point_feats) {
  const int cols = 3 + point_feats;
  std::vector<float> packed(points.size() * size_t(cols), 0.0f);
  const int order[3] = {2, 0, 1};
  for (size_t i = 0; i < points.size(); ++i) {
    float* row = packed.data() + i * size_t(cols);
    for (int a = 0; a < 3; ++a) row[a] = round_to_f16(points[i][order[a]]);
    for (int a = 0; a < std::min(3, point_feats); ++a) row[3 + a] = round_to_f16(normals[i][order[a]]);
  }
  return packed;
}

struct Inputs {
  std::vector<int32_t> tokens;  // (steps), BOS first
  std::vector<float> points;    // (n_points, 3 + point_feats)
  int64_t source_tokens = 0;
};

Result<Inputs> mesh_inputs(const QualityOptions& o, const ModelConfig& c, int64_t steps, int n_points) {
  MM_ASSIGN_OR_RETURN(Mesh mesh, read_mesh(o.mesh_path));
  clean_mesh(mesh);
  if (mesh.faces.empty()) return input_error(o.mesh_path + ": no faces left after removing degenerate faces");
  apply_transform(mesh, normalization_transform(bounding_box(mesh), 0.95));
  MM_ASSIGN_OR_RETURN(Tokenization tokenization, tokenize(mesh, TokenizeMode::in_frame));
  const std::vector<Token>& mesh_tokens = tokenization.serialization.tokens;
  if (mesh_tokens.empty()) return input_error(o.mesh_path + ": the mesh serialises to no token");
  for (Token t : mesh_tokens) {
    if (t < 0 || t >= c.decoder.vocab_size) {
      return model_error(o.reference_path + ": mesh token " + std::to_string(t) + " is outside the vocabulary (" +
                         std::to_string(c.decoder.vocab_size) + " ids)");
    }
  }
  Inputs in;
  in.source_tokens = static_cast<int64_t>(mesh_tokens.size());
  in.tokens.resize(size_t(steps));
  in.tokens[0] = c.vocab.bos;
  for (int64_t i = 1; i < steps; ++i) in.tokens[size_t(i)] = mesh_tokens[size_t(i - 1) % mesh_tokens.size()];
  MM_ASSIGN_OR_RETURN(SurfaceSamples samples, sample_surface(mesh, size_t(n_points), o.seed));
  in.points = pack_cloud(samples.points, samples.normals, c.encoder.point_feats);
  return in;
}

Inputs random_inputs(const QualityOptions& o, const ModelConfig& c, int64_t steps, int n_points) {
  Inputs in;
  Rng token_rng(o.seed, 1);
  in.tokens.resize(size_t(steps));
  in.tokens[0] = c.vocab.bos;
  for (int64_t i = 1; i < steps; ++i) in.tokens[size_t(i)] = int32_t(token_rng.below(uint64_t(c.decoder.vocab_size - 2)));
  Rng point_rng(o.seed, 2);
  std::vector<Vec3> points(static_cast<size_t>(n_points)), normals(static_cast<size_t>(n_points));
  for (int i = 0; i < n_points; ++i) {
    const double z = 2.0 * point_rng.uniform() - 1.0;
    const double phi = 2.0 * std::numbers::pi * point_rng.uniform();
    const double r = std::sqrt(std::max(0.0, 1.0 - z * z));
    normals[size_t(i)] = Vec3(r * std::cos(phi), r * std::sin(phi), z);
    points[size_t(i)] = 0.95 * normals[size_t(i)];
  }
  in.points = pack_cloud(points, normals, c.encoder.point_feats);
  return in;
}

Result<Condition> condition_of(const Model& model, const std::vector<float>& points, int n_points, int n_threads) {
  // The whole per-patch context of a patch without boundary: the same cloud serves as the global
  // one, the GRU reads its no-boundary placeholder (extensions off: encode_condition alone).
  PatchInputs inputs;
  inputs.local_points = points.data();
  inputs.n_local = n_points;
  inputs.global_points = points.data();
  inputs.n_global = n_points;
  return build_patch_condition(model, inputs, n_threads);
}

}  // namespace

double kl_divergence(std::span<const float> reference, std::span<const float> test) {
  if (reference.empty() || reference.size() != test.size()) return std::numeric_limits<double>::quiet_NaN();
  const double lse_r = log_sum_exp(reference), lse_t = log_sum_exp(test);
  double kl = 0.0;
  for (size_t i = 0; i < reference.size(); ++i) {
    const double lr = double(reference[i]) - lse_r;
    const double lt = double(test[i]) - lse_t;
    const double pr = std::exp(lr);
    if (pr > 0.0) kl += pr * (lr - lt);
  }
  return kl;
}

int64_t argmax(std::span<const float> logits) {
  int64_t best = 0;
  for (size_t i = 1; i < logits.size(); ++i) {
    if (order_key(logits[i]) > order_key(logits[size_t(best)])) best = int64_t(i);
  }
  return best;
}

double top_k_overlap(std::span<const float> a, std::span<const float> b, int k) {
  k = std::min<int64_t>(k, int64_t(std::min(a.size(), b.size())));
  if (k <= 0) return 0.0;
  std::vector<int64_t> ta = top_k_ids(a, k), tb = top_k_ids(b, k);
  std::sort(ta.begin(), ta.end());
  std::sort(tb.begin(), tb.end());
  std::vector<int64_t> both;
  std::set_intersection(ta.begin(), ta.end(), tb.begin(), tb.end(), std::back_inserter(both));
  return double(both.size()) / double(k);
}

Result<QualityReport> compare_models(const QualityOptions& o) {
  if (o.reference_path.empty()) return usage_error("no reference model given");
  if (o.test_path.empty()) return usage_error("no test model given");
  if (o.steps < 0 || o.steps > kMaxSteps) return usage_error("--steps must be between 1 and " + std::to_string(kMaxSteps));
  if (o.n_threads < 1) return usage_error("--threads must be at least 1");
  if (o.n_points < 0) return usage_error("--points must be at least 1");

  MM_ASSIGN_OR_RETURN(LoadedModel ref, load_model(o.reference_path));
  MM_ASSIGN_OR_RETURN(LoadedModel test, load_model(o.test_path));
  const ModelConfig& c = ref.model.config();
  const std::string difference = first_config_difference(c, test.model.config());
  if (!difference.empty()) {
    return model_error(o.test_path + ": its config differs from the reference's (" + o.reference_path + ") at " + difference);
  }

  QualityReport r;
  r.reference_path = o.reference_path;
  r.test_path = o.test_path;
  r.reference_dtypes = dtype_summary(ref.file);
  r.test_dtypes = dtype_summary(test.file);
  r.window = c.decoder.window;
  r.slide = c.decoder.slide;
  r.steps = o.steps > 0 ? o.steps : int64_t(c.decoder.window) + 100;
  r.n_points = o.n_points > 0 ? o.n_points : c.encoder.n_points;

  Inputs in;
  if (!o.mesh_path.empty()) {
    r.token_source = "mesh";
    MM_ASSIGN_OR_RETURN(in, mesh_inputs(o, c, r.steps, r.n_points));
  } else {
    r.token_source = "random";
    in = random_inputs(o, c, r.steps, r.n_points);
  }
  r.source_tokens = in.source_tokens;

  MM_ASSIGN_OR_RETURN(Condition cond_ref, condition_of(ref.model, in.points, r.n_points, o.n_threads));
  MM_ASSIGN_OR_RETURN(Condition cond_test, condition_of(test.model, in.points, r.n_points, o.n_threads));
  if (cond_ref.data.size() != cond_test.data.size()) return internal_error("the two conditions differ in size");
  r.condition_tokens = cond_ref.n_tokens;
  r.condition_width = cond_ref.n_embd;
  for (size_t i = 0; i < cond_ref.data.size(); ++i) {
    r.condition_max_abs_diff = std::max(r.condition_max_abs_diff, std::fabs(double(cond_test.data[i]) - double(cond_ref.data[i])));
  }

  MM_ASSIGN_OR_RETURN(Session s_ref, Session::create(ref.model, cond_ref, o.n_threads));
  MM_ASSIGN_OR_RETURN(Session s_test, Session::create(test.model, cond_test, o.n_threads, o.test_kv_dtype));
  r.test_kv_dtype = dtype_name(o.test_kv_dtype);
  r.step_kl.resize(size_t(r.steps));
  r.step_max_abs_diff.resize(size_t(r.steps));
  r.step_greedy_agree.resize(size_t(r.steps));
  double sum_abs = 0.0, sum_kl = 0.0, sum_kl_after = 0.0, sum_top5 = 0.0;
  for (int64_t i = 0; i < r.steps; ++i) {
    if (i > 0 && window_start(c.decoder, i) != window_start(c.decoder, i - 1)) {
      ++r.rebuilds;
      if (r.first_rebuild_step < 0) r.first_rebuild_step = i;
    }
    std::span<const float> lr, lt;
    if (i == 0) {
      const std::span<const int32_t> prompt(in.tokens.data(), 1);
      MM_ASSIGN_OR_RETURN(lr, s_ref.begin(prompt));
      MM_ASSIGN_OR_RETURN(lt, s_test.begin(prompt));
    } else {
      MM_ASSIGN_OR_RETURN(lr, s_ref.step(in.tokens[size_t(i)]));
      MM_ASSIGN_OR_RETURN(lt, s_test.step(in.tokens[size_t(i)]));
    }
    double max_abs = 0.0;
    for (size_t t = 0; t < lr.size(); ++t) {
      const double d = std::fabs(double(lt[t]) - double(lr[t]));
      // A NaN difference makes the step's maximum NaN (plain std::max would drop it).
      if (!(d <= max_abs)) max_abs = d;
      sum_abs += d;
    }
    const double kl = kl_divergence(lr, lt);
    const bool agree = argmax(lr) == argmax(lt);
    r.step_kl[size_t(i)] = kl;
    r.step_max_abs_diff[size_t(i)] = float(max_abs);
    r.step_greedy_agree[size_t(i)] = agree ? 1 : 0;
    if (!(max_abs <= r.max_abs_logit_diff)) {
      r.max_abs_logit_diff = max_abs;
      r.max_abs_logit_diff_step = i;
    }
    if (!(kl <= r.max_kl)) {
      r.max_kl = kl;
      r.max_kl_step = i;
    }
    sum_kl += kl;
    if (r.first_rebuild_step >= 0) sum_kl_after += kl;
    if (agree) {
      ++r.greedy_agree_steps;
    } else if (r.first_greedy_disagreement < 0) {
      r.first_greedy_disagreement = i;
    }
    sum_top5 += top_k_overlap(lr, lt, 5);
  }
  const double n = double(r.steps);
  r.mean_abs_logit_diff = sum_abs / (n * double(c.decoder.vocab_size));
  r.mean_kl = sum_kl / n;
  if (r.first_rebuild_step >= 0) r.mean_kl_after_rebuild = sum_kl_after / double(r.steps - r.first_rebuild_step);
  r.greedy_agreement = double(r.greedy_agree_steps) / n;
  r.top5_overlap = sum_top5 / n;
  return r;
}

std::string QualityReport::to_json() const {
  nlohmann::json j = {{"reference", reference_path},
                      {"test", test_path},
                      {"reference_dtypes", reference_dtypes},
                      {"test_dtypes", test_dtypes},
                      {"test_kv_dtype", test_kv_dtype},
                      {"token_source", token_source},
                      {"source_tokens", source_tokens},
                      {"points", n_points},
                      {"window", window},
                      {"slide", slide},
                      {"steps", steps},
                      {"rebuilds", rebuilds},
                      {"first_rebuild_step", first_rebuild_step},
                      {"condition_tokens", condition_tokens},
                      {"condition_width", condition_width},
                      {"condition_max_abs_diff", condition_max_abs_diff},
                      {"max_abs_logit_diff", max_abs_logit_diff},
                      {"max_abs_logit_diff_step", max_abs_logit_diff_step},
                      {"mean_abs_logit_diff", mean_abs_logit_diff},
                      {"mean_kl", mean_kl},
                      {"max_kl", max_kl},
                      {"max_kl_step", max_kl_step},
                      {"mean_kl_after_rebuild", mean_kl_after_rebuild},
                      {"greedy_agree_steps", greedy_agree_steps},
                      {"greedy_agreement", greedy_agreement},
                      {"first_greedy_disagreement", first_greedy_disagreement},
                      {"top5_overlap", top5_overlap}};
  return j.dump(2);
}

std::string QualityReport::to_table() const {
  char buf[1024];
  std::ostringstream s;
  std::snprintf(buf, sizeof(buf), "reference  %s (%s, KV f32)\ntest       %s (%s, KV %s)\n", reference_path.c_str(),
                reference_dtypes.c_str(), test_path.c_str(), test_dtypes.c_str(), test_kv_dtype.c_str());
  s << buf;
  if (token_source == "mesh") {
    std::snprintf(buf, sizeof(buf), "input      mesh tokens (%lld, repeated to fill) after BOS; %d points from its surface\n",
                  static_cast<long long>(source_tokens), n_points);
  } else {
    std::snprintf(buf, sizeof(buf), "input      random tokens after BOS; %d points on a sphere\n", n_points);
  }
  s << buf;
  std::snprintf(buf, sizeof(buf), "steps      %lld teacher-forced (window %lld, slide %lld: ", static_cast<long long>(steps),
                static_cast<long long>(window), static_cast<long long>(slide));
  s << buf;
  if (rebuilds > 0) {
    std::snprintf(buf, sizeof(buf), "%lld window rebuild(s), the first at step %lld)\n", static_cast<long long>(rebuilds),
                  static_cast<long long>(first_rebuild_step));
  } else {
    std::snprintf(buf, sizeof(buf), "no window rebuild: more than %lld steps cross one)\n", static_cast<long long>(window));
  }
  s << buf;
  std::snprintf(buf, sizeof(buf), "condition  max |diff| %.3e over (%d, %d)\n", condition_max_abs_diff, condition_tokens, condition_width);
  s << buf;
  std::snprintf(buf, sizeof(buf), "logits     max |diff| %.3e (step %lld), mean |diff| %.3e\n", max_abs_logit_diff,
                static_cast<long long>(max_abs_logit_diff_step), mean_abs_logit_diff);
  s << buf;
  std::snprintf(buf, sizeof(buf), "KL         KL(ref || test) mean %.3e, max %.3e (step %lld)", mean_kl, max_kl,
                static_cast<long long>(max_kl_step));
  s << buf;
  if (rebuilds > 0) {
    std::snprintf(buf, sizeof(buf), ", mean from the first rebuild on %.3e", mean_kl_after_rebuild);
    s << buf;
  }
  s << "\n";
  std::snprintf(buf, sizeof(buf), "greedy     agreement %.5f (%lld of %lld steps)", greedy_agreement,
                static_cast<long long>(greedy_agree_steps), static_cast<long long>(steps));
  s << buf;
  if (first_greedy_disagreement >= 0) {
    std::snprintf(buf, sizeof(buf), ", first disagreement at step %lld\n", static_cast<long long>(first_greedy_disagreement));
    s << buf;
  } else {
    s << "\n";
  }
  std::snprintf(buf, sizeof(buf), "top-5      mean overlap %.5f\n", top5_overlap);
  s << buf;
  return s.str();
}

}  // namespace mm
