#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "meshmosaic/core/random.h"
#include "meshmosaic/model/sampler.h"

namespace mm {
namespace {

TEST(Sampler, GreedyTakesTheLowestIndexMaximum) {
  Sampler s({0.0f, 0, 1.0f, 1});
  const std::vector<float> logits = {0.5f, 2.0f, -1.0f, 2.0f};
  EXPECT_EQ(s.sample(logits), 1);
  const std::vector<uint8_t> allowed = {1, 0, 1, 1};
  EXPECT_EQ(s.sample(logits, allowed), 3);
  const std::vector<uint8_t> none = {0, 0, 0, 0};
  EXPECT_EQ(s.sample(logits, none), -1);
}

// Draw frequencies against softmax(logits / T).
void expect_frequencies(const SamplerOptions& opt, const std::vector<float>& logits, const std::vector<double>& want) {
  Sampler s(opt);
  std::vector<int> count(logits.size(), 0);
  const int n = 60000;
  for (int i = 0; i < n; ++i) {
    const int t = s.sample(logits);
    ASSERT_GE(t, 0);
    ++count[size_t(t)];
  }
  for (size_t t = 0; t < logits.size(); ++t) {
    const double sd = std::sqrt(want[t] * (1 - want[t]) / n);
    EXPECT_NEAR(double(count[t]) / n, want[t], 5 * sd + 1e-9) << "token " << t;
  }
}

TEST(Sampler, SamplesSoftmaxOverTemperature) {
  const std::vector<float> logits = {0.0f, std::log(2.0f), std::log(4.0f)};
  expect_frequencies({1.0f, 0, 1.0f, 7}, logits, {1 / 7.0, 2 / 7.0, 4 / 7.0});
  expect_frequencies({0.5f, 0, 1.0f, 8}, logits, {1 / 21.0, 4 / 21.0, 16 / 21.0});
}

TEST(Sampler, TopKAndTopPTruncate) {
  const std::vector<float> logits = {std::log(0.2f), std::log(0.5f), std::log(0.3f)};
  expect_frequencies({1.0f, 2, 1.0f, 9}, logits, {0.0, 0.5 / 0.8, 0.3 / 0.8});
  expect_frequencies({1.0f, 0, 0.6f, 10}, logits, {0.0, 0.5 / 0.8, 0.3 / 0.8});
  expect_frequencies({1.0f, 0, 0.4f, 11}, logits, {0.0, 1.0, 0.0});
  expect_frequencies({1.0f, 1, 1.0f, 12}, logits, {0.0, 1.0, 0.0});
}

TEST(Sampler, MaskIsRespectedAndSeedReproduces) {
  std::vector<float> logits(50);
  Rng rng(3);
  for (float& v : logits) v = float(rng.uniform() * 4);
  std::vector<uint8_t> allowed(50, 0);
  for (int t = 0; t < 50; t += 7) allowed[size_t(t)] = 1;
  Sampler a({0.5f, 0, 1.0f, 42}), b({0.5f, 0, 1.0f, 42}), c({0.5f, 0, 1.0f, 43});
  std::vector<int> sa, sb, sc;
  for (int i = 0; i < 200; ++i) {
    sa.push_back(a.sample(logits, allowed));
    sb.push_back(b.sample(logits, allowed));
    sc.push_back(c.sample(logits, allowed));
    ASSERT_EQ(sa.back() % 7, 0);
  }
  EXPECT_EQ(sa, sb);
  EXPECT_NE(sa, sc);
}

TEST(Sampler, NonFiniteLogitsAreNeverDrawn) {
  const std::vector<float> logits = {-INFINITY, NAN, 1.0f};
  Sampler s({1.0f, 0, 1.0f, 5});
  for (int i = 0; i < 50; ++i) EXPECT_EQ(s.sample(logits), 2);
}

}  // namespace
}  // namespace mm

#include "meshmosaic/model/grammar_filter.h"
#include "meshmosaic/model/model.h"
#include "meshmosaic/model/session.h"
#include "meshmosaic/tokenizer/grammar.h"
#include "meshmosaic/weights/writer.h"
#include "model_test_util.h"

namespace mm {
namespace {

TEST(GrammarFilter, GeneratedStreamsFollowTheGrammar) {
  ModelConfig cfg = *preset_config("tiny");
  TensorMap tensors = random_tensor_map(cfg, 5);
  const ValidConfig valid = testing_util::valid(cfg);
  auto weights = bind_weights(valid, tensors);
  ASSERT_TRUE(weights.ok());
  auto model = Model::create(valid, *weights);
  ASSERT_TRUE(model.ok());
  Condition cond;
  cond.n_tokens = 3;
  cond.n_embd = cfg.decoder.n_embd;
  cond.data.assign(size_t(3) * cond.n_embd, 0.3f);
  int total = 0;
  for (uint64_t seed = 0; seed < 4; ++seed) {
    auto session = Session::create(*model, cond, 1);
    ASSERT_TRUE(session.ok());
    // A prefix of 3 arbitrary tokens before BOS, as MeshMosaic's boundary prefix: the grammar
    // starts after the prompt.
    const std::vector<int32_t> prompt = {700, 65, 3, cfg.vocab.bos};
    Sampler sampler({1.0f, 0, 1.0f, seed});
    GenerateOptions opt;
    opt.max_new_tokens = 150;
    opt.filter = make_grammar_filter(int64_t(prompt.size()));
    auto gen = generate(*session, sampler, prompt, opt);
    ASSERT_TRUE(gen.ok());
    ASSERT_FALSE(gen->tokens.empty());
    // Without the mask a random model draws BOS / stray tokens almost surely within 150 draws;
    // with it, the whole stream replays through the grammar.
    std::vector<int32_t> stream = {cfg.vocab.bos};
    stream.insert(stream.end(), gen->tokens.begin(), gen->tokens.end());
    auto g = TokenGrammar::from_prefix(stream);
    EXPECT_TRUE(g.ok()) << g.status().message();
    for (int32_t t : gen->tokens) EXPECT_NE(t, cfg.vocab.bos);
    total += int(gen->tokens.size());
  }
  EXPECT_GT(total, 40);
}

TEST(GrammarFilter, WithoutTheFilterRandomModelsBreakTheGrammar) {
  // The control for the test above: the same setup without the mask produces a stream the
  // grammar rejects, so the test above can fail.
  ModelConfig cfg = *preset_config("tiny");
  TensorMap tensors = random_tensor_map(cfg, 5);
  const ValidConfig valid = testing_util::valid(cfg);
  auto model = Model::create(valid, *bind_weights(valid, tensors));
  ASSERT_TRUE(model.ok());
  Condition cond;
  cond.n_tokens = 3;
  cond.n_embd = cfg.decoder.n_embd;
  cond.data.assign(size_t(3) * cond.n_embd, 0.3f);
  auto session = Session::create(*model, cond, 1);
  ASSERT_TRUE(session.ok());
  Sampler sampler({1.0f, 0, 1.0f, 0});
  GenerateOptions opt;
  opt.max_new_tokens = 150;
  auto gen = generate(*session, sampler, std::vector<int32_t>{cfg.vocab.bos}, opt);
  ASSERT_TRUE(gen.ok());
  std::vector<int32_t> stream = {cfg.vocab.bos};
  stream.insert(stream.end(), gen->tokens.begin(), gen->tokens.end());
  EXPECT_FALSE(TokenGrammar::from_prefix(stream).ok());
}

}  // namespace
}  // namespace mm
