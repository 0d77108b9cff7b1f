// compare_models on tiny random models: a model against itself (exactly zero), against its f16 /
// bf16 copies (small, non-zero, ordered by precision), against other weights and another config;
// the step count crosses the window rebuild; the KL against its closed form.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>
#include <vector>

#include "../mesh/test_util.h"
#include "meshmosaic/model/quality.h"
#include "meshmosaic/weights/tools.h"
#include "meshmosaic/weights/weights.h"
#include "meshmosaic/weights/writer.h"

namespace mm {
namespace {

using testing_util::TempDir;

std::string write_tiny(const TempDir& dir, const std::string& name, uint64_t seed = 1) {
  const std::string path = dir.file(name);
  EXPECT_TRUE(write_random_weights(path, *preset_config("tiny"), RandomInit{seed}, DType::f32, "{}").ok());
  return path;
}

std::string convert_to(const TempDir& dir, const std::string& from, DType dtype) {
  const std::string path = dir.file(std::string("tiny-") + dtype_name(dtype) + ".mmw");
  auto w = Weights::open(from);
  EXPECT_TRUE(w.ok()) << w.status().message();
  const Status s = convert_weights(*w, dtype, path);
  EXPECT_TRUE(s.ok()) << s.message();
  return path;
}

QualityOptions options(const std::string& ref, const std::string& test) {
  QualityOptions o;
  o.reference_path = ref;
  o.test_path = test;
  o.n_threads = 2;
  return o;
}

TEST(KlDivergence, ClosedForm) {
  // softmax({0, 1, 2}) against softmax({2, 1, 0}): the log-sum-exps are equal, so
  // KL = Σ p_i (l_i − l'_i) = 2 (p_2 − p_0) = 2 (e² − 1) / (1 + e + e²).
  const double e = std::exp(1.0);
  const double expected = 2.0 * (e * e - 1.0) / (1.0 + e + e * e);
  const std::vector<float> a = {0, 1, 2}, b = {2, 1, 0};
  EXPECT_NEAR(kl_divergence(a, b), expected, 1e-12);
  // Shifts change no probability; a naive exp() of these would overflow to inf.
  const std::vector<float> a_big = {1000, 1001, 1002}, b_small = {-498, -499, -500};
  EXPECT_NEAR(kl_divergence(a_big, b_small), expected, 1e-12);
  // Against the uniform distribution: KL(p ‖ u) = Σ p log p + log n.
  const std::vector<float> u = {5, 5, 5};
  const double z = 1.0 + e + e * e;
  double neg_entropy = 0.0;
  for (double l : {0.0, 1.0, 2.0}) neg_entropy += std::exp(l) / z * (l - std::log(z));
  EXPECT_NEAR(kl_divergence(a, u), neg_entropy + std::log(3.0), 1e-12);
  EXPECT_EQ(kl_divergence(a, a), 0.0);
  EXPECT_EQ(kl_divergence(a_big, a_big), 0.0);
  // A token the test model rules out but the reference does not: infinite.
  const std::vector<float> ruled_out = {-std::numeric_limits<float>::infinity(), 1, 2};
  EXPECT_TRUE(std::isinf(kl_divergence(a, ruled_out)));
  EXPECT_TRUE(std::isfinite(kl_divergence(ruled_out, a)));
  EXPECT_TRUE(std::isnan(kl_divergence(a, std::vector<float>{1, 2})));
}

TEST(KlDivergence, ArgmaxAndTopK) {
  const std::vector<float> a = {1, 3, 3, 0, 2, -1};
  EXPECT_EQ(argmax(a), 1);  // lowest index of the maximum
  const std::vector<float> b = {3, 1, 3, 0, 2, -1};
  // top-3: a {1, 2, 4}, b {0, 2, 4} → 2 of 3.
  EXPECT_DOUBLE_EQ(top_k_overlap(a, b, 3), 2.0 / 3.0);
  EXPECT_DOUBLE_EQ(top_k_overlap(a, a, 5), 1.0);
  EXPECT_DOUBLE_EQ(top_k_overlap(a, b, 100), 1.0);  // k clamped to the length: every id
}

TEST(CompareModels, ModelAgainstItselfIsExactlyEqual) {
  TempDir dir;
  const std::string path = write_tiny(dir, "tiny.mmw");
  auto r = compare_models(options(path, path));
  ASSERT_TRUE(r.ok()) << r.status().message();
  const ModelConfig c = *preset_config("tiny");
  EXPECT_EQ(r->steps, c.decoder.window + 100);
  EXPECT_EQ(r->token_source, "random");
  EXPECT_EQ(r->reference_dtypes, "f32");
  EXPECT_EQ(r->condition_tokens, c.context_tokens());
  EXPECT_EQ(r->condition_max_abs_diff, 0.0);
  EXPECT_EQ(r->max_abs_logit_diff, 0.0);
  EXPECT_EQ(r->mean_abs_logit_diff, 0.0);
  EXPECT_EQ(r->mean_kl, 0.0);
  EXPECT_EQ(r->max_kl, 0.0);
  EXPECT_EQ(r->greedy_agreement, 1.0);
  EXPECT_EQ(r->greedy_agree_steps, r->steps);
  EXPECT_EQ(r->first_greedy_disagreement, -1);
  EXPECT_EQ(r->top5_overlap, 1.0);
  // A byte-identical copy under another name: the same.
  const std::string copy = dir.file("copy.mmw");
  testing_util::write_bytes(copy, testing_util::read_bytes(path));
  auto rc = compare_models(options(path, copy));
  ASSERT_TRUE(rc.ok()) << rc.status().message();
  EXPECT_EQ(rc->max_abs_logit_diff, 0.0);
  EXPECT_EQ(rc->mean_kl, 0.0);
}

// The KV cache dtype of the model under test is part of what is measured: the same weights
// with an f16 cache differ (a little) from the f32 reference.
TEST(CompareModels, HalfKvCacheOfTheTestModel) {
  TempDir dir;
  const std::string path = write_tiny(dir, "tiny.mmw");
  QualityOptions o = options(path, path);
  o.test_kv_dtype = DType::f16;
  auto r = compare_models(o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->test_kv_dtype, "f16");
  EXPECT_EQ(r->condition_max_abs_diff, 0.0);  // the encoder does not use the cache
  EXPECT_GT(r->max_abs_logit_diff, 0.0);
  EXPECT_GT(r->mean_kl, 0.0);
  EXPECT_LT(r->mean_kl, 1e-4);
  EXPECT_NE(r->to_table().find("KV f16"), std::string::npos);
}

TEST(CompareModels, StepsCrossTheWindowRebuild) {
  TempDir dir;
  const std::string path = write_tiny(dir, "tiny.mmw");
  const std::string f16 = convert_to(dir, path, DType::f16);
  const ModelConfig c = *preset_config("tiny");
  auto r = compare_models(options(path, f16));
  ASSERT_TRUE(r.ok()) << r.status().message();
  ASSERT_GT(r->steps, c.decoder.window);
  EXPECT_EQ(r->window, c.decoder.window);
  // 190 steps: the window starts move at positions 90, 135 and 180.
  EXPECT_EQ(r->rebuilds, 3);
  EXPECT_EQ(r->first_rebuild_step, c.decoder.window);
  // Every step was compared: each has its own figures, and the f16 rounding shows in all of them.
  ASSERT_EQ(r->step_kl.size(), size_t(r->steps));
  ASSERT_EQ(r->step_max_abs_diff.size(), size_t(r->steps));
  ASSERT_EQ(r->step_greedy_agree.size(), size_t(r->steps));
  for (int64_t i = 0; i < r->steps; ++i) {
    EXPECT_GT(r->step_max_abs_diff[size_t(i)], 0.0f) << "step " << i;
    EXPECT_GE(r->step_kl[size_t(i)], 0.0) << "step " << i;
  }
  EXPECT_GT(r->mean_kl_after_rebuild, 0.0);

  // 300 steps: the window starts move at positions 90, 135, 180, 225 and 270.
  QualityOptions o = options(path, f16);
  o.steps = 300;
  auto longer = compare_models(o);
  ASSERT_TRUE(longer.ok()) << longer.status().message();
  EXPECT_EQ(longer->steps, 300);
  EXPECT_EQ(longer->rebuilds, 5);
  EXPECT_EQ(longer->step_kl.size(), 300u);
  // Teacher forcing over the same sequence: the first 190 steps are the default run's.
  for (size_t i = 0; i < r->step_kl.size(); ++i) ASSERT_EQ(longer->step_kl[i], r->step_kl[i]) << "step " << i;
}

TEST(CompareModels, ReducedPrecisionCopiesDifferALittle) {
  TempDir dir;
  const std::string path = write_tiny(dir, "tiny.mmw");
  auto f16 = compare_models(options(path, convert_to(dir, path, DType::f16)));
  auto bf16 = compare_models(options(path, convert_to(dir, path, DType::bf16)));
  ASSERT_TRUE(f16.ok()) << f16.status().message();
  ASSERT_TRUE(bf16.ok()) << bf16.status().message();
  EXPECT_EQ(f16->test_dtypes, "f16+f32");  // 1-D tensors stay f32
  for (const QualityReport* r : {&*f16, &*bf16}) {
    EXPECT_GT(r->condition_max_abs_diff, 0.0);
    EXPECT_GT(r->max_abs_logit_diff, 0.0);
    EXPECT_LT(r->max_abs_logit_diff, 0.5);
    EXPECT_GE(r->max_abs_logit_diff, r->mean_abs_logit_diff);
    EXPECT_GT(r->mean_kl, 0.0);
    EXPECT_LT(r->max_kl, 1e-2);
    EXPECT_GE(r->max_kl, r->mean_kl);
    EXPECT_GE(r->greedy_agreement, 0.0);
    EXPECT_LE(r->greedy_agreement, 1.0);
    EXPECT_GE(r->top5_overlap, 0.0);
    EXPECT_LE(r->top5_overlap, 1.0);
    EXPECT_EQ(r->greedy_agreement, double(r->greedy_agree_steps) / double(r->steps));
  }
  // bf16 keeps 8 mantissa bits, f16 11: its rounding moves the distributions much further.
  EXPECT_GT(bf16->mean_kl, 4 * f16->mean_kl);
  EXPECT_GT(bf16->max_abs_logit_diff, f16->max_abs_logit_diff);

  // Other weights of the same config: accepted, and far apart.
  auto other = compare_models(options(path, write_tiny(dir, "other.mmw", 2)));
  ASSERT_TRUE(other.ok()) << other.status().message();
  EXPECT_GT(other->mean_kl, 100 * bf16->mean_kl);
  EXPECT_LT(other->greedy_agreement, 0.5);
}

TEST(CompareModels, TokensAndPointsFromAMesh) {
  TempDir dir;
  const std::string path = write_tiny(dir, "tiny.mmw");
  const std::string f16 = convert_to(dir, path, DType::f16);
  QualityOptions o = options(path, f16);
  o.mesh_path = testing_util::data_path("boat.obj");
  auto r = compare_models(o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->token_source, "mesh");
  EXPECT_GT(r->source_tokens, 0);
  EXPECT_EQ(r->steps, 190);
  EXPECT_GT(r->mean_kl, 0.0);
  auto random = compare_models(options(path, f16));
  ASSERT_TRUE(random.ok());
  EXPECT_NE(r->mean_kl, random->mean_kl);  // another sequence and condition
  // The same options again: the same figures (seeded sampling, deterministic engine).
  auto again = compare_models(o);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->step_kl, r->step_kl);
  EXPECT_EQ(again->condition_max_abs_diff, r->condition_max_abs_diff);
  const nlohmann::json j = nlohmann::json::parse(r->to_json());
  EXPECT_EQ(j.at("steps").get<int64_t>(), 190);
  EXPECT_EQ(j.at("token_source").get<std::string>(), "mesh");
  EXPECT_DOUBLE_EQ(j.at("mean_kl").get<double>(), r->mean_kl);
  EXPECT_NE(r->to_table().find("greedy"), std::string::npos);
}

TEST(CompareModels, ExtensionsAreInTheCondition) {
  TempDir dir;
  ModelConfig c = *preset_config("tiny");
  ASSERT_TRUE(enable_extensions(c, "gru,global,prefix").ok());
  const std::string path = dir.file("ext.mmw");
  ASSERT_TRUE(write_random_weights(path, c, RandomInit{3}, DType::f32, "{}").ok());
  auto r = compare_models(options(path, convert_to(dir, path, DType::bf16)));
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->condition_tokens, c.context_tokens());  // local + global + the GRU token
  EXPECT_EQ(r->condition_tokens, 2 * (c.encoder.n_latents + 1) + 1);
  EXPECT_GT(r->condition_max_abs_diff, 0.0);
  EXPECT_GT(r->mean_kl, 0.0);
  // Against the same model without the extensions: another config.
  auto plain = compare_models(options(path, write_tiny(dir, "plain.mmw")));
  ASSERT_FALSE(plain.ok());
  EXPECT_EQ(plain.status().code(), ErrorCode::model);
  EXPECT_NE(plain.status().message().find("extensions."), std::string::npos) << plain.status().message();
}

TEST(CompareModels, Errors) {
  TempDir dir;
  const std::string path = write_tiny(dir, "tiny.mmw");
  ModelConfig wider = *preset_config("tiny");
  wider.decoder.window = 180;
  const std::string other = dir.file("wider.mmw");
  ASSERT_TRUE(write_random_weights(other, wider, RandomInit{1}, DType::f32, "{}").ok());
  auto r = compare_models(options(path, other));
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), ErrorCode::model);
  EXPECT_NE(r.status().message().find("decoder.window: 90 vs 180"), std::string::npos) << r.status().message();

  auto missing = compare_models(options(path, dir.file("missing.mmw")));
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), ErrorCode::model);

  QualityOptions bad_mesh = options(path, path);
  bad_mesh.mesh_path = dir.file("missing.obj");
  auto m = compare_models(bad_mesh);
  ASSERT_FALSE(m.ok());
  EXPECT_EQ(m.status().code(), ErrorCode::bad_input);

  QualityOptions bad_steps = options(path, path);
  bad_steps.steps = -1;
  auto s = compare_models(bad_steps);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), ErrorCode::usage);
}

}  // namespace
}  // namespace mm
