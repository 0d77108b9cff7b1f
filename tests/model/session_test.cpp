// Incremental decoding against the naive uncached forward of §2.4 over [s(p) … p] (the stateless
// definition of deepmesh-model.md §5.4), across several window slides; prompt/step split
// invariance; bitwise determinism across thread counts; errors.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "meshmosaic/core/random.h"
#include "meshmosaic/model/encoder.h"
#include "meshmosaic/model/sampler.h"
#include "meshmosaic/model/session.h"
#include "meshmosaic/weights/writer.h"
#include "model_test_util.h"
#include "naive_model.h"

namespace mm {
namespace {

struct TestModel {
  ModelConfig config;
  TensorMap tensors;
  Model model;
};

TestModel make_model(const ModelConfig& config, uint64_t seed) {
  TestModel t{config, random_tensor_map(config, seed), {}};
  auto weights = bind_weights(testing_util::valid(t.config), t.tensors);
  EXPECT_TRUE(weights.ok()) << weights.status().message();
  auto model = Model::create(testing_util::valid(t.config), *weights);
  EXPECT_TRUE(model.ok()) << model.status().message();
  t.model = std::move(*model);
  return t;
}

ModelConfig tiny() { return *preset_config("tiny"); }

Condition random_condition(const ModelConfig& c, int n_tokens, uint64_t seed) {
  Condition cond;
  cond.n_tokens = n_tokens;
  cond.n_embd = c.decoder.n_embd;
  cond.data.resize(size_t(n_tokens) * cond.n_embd);
  Rng rng(seed);
  for (float& v : cond.data) v = float(rng.uniform() * 2 - 1);
  return cond;
}

std::vector<int32_t> random_tokens(const ModelConfig& c, int n, uint64_t seed) {
  Rng rng(seed);
  std::vector<int32_t> t(static_cast<size_t>(n));
  t[0] = c.vocab.bos;
  for (int i = 1; i < n; ++i) t[i] = int32_t(rng.below(uint64_t(c.decoder.vocab_size)));
  return t;
}

// max |a − b| / max(1, max |b|) over one logits row.
double rel_error(std::span<const float> a, const float* b, int n) {
  double err = 0, mag = 1;
  for (int i = 0; i < n; ++i) {
    err = std::max(err, double(std::fabs(a[i] - b[i])));
    mag = std::max(mag, double(std::fabs(b[i])));
  }
  return err / mag;
}

constexpr double kTol = 2e-5;

// Steps through `tokens` (prompt of `prompt_len` first) and checks every step's logits against
// the naive forward over [s(p) … p].
void check_against_naive(const TestModel& t, const Condition& cond, const std::vector<int32_t>& tokens, int prompt_len,
                         int n_threads) {
  auto session = Session::create(t.model, cond, n_threads);
  ASSERT_TRUE(session.ok()) << session.status().message();
  const int V = t.config.decoder.vocab_size;
  for (int p = prompt_len - 1; p < int(tokens.size()); ++p) {
    std::span<const float> logits;
    if (p == prompt_len - 1) {
      auto r = session->begin(std::span<const int32_t>(tokens.data(), size_t(prompt_len)));
      ASSERT_TRUE(r.ok()) << r.status().message();
      logits = *r;
    } else {
      auto r = session->step(tokens[p]);
      ASSERT_TRUE(r.ok()) << r.status().message();
      logits = *r;
    }
    const int64_t s = window_start(t.config.decoder, p);
    std::vector<int32_t> window(tokens.begin() + s, tokens.begin() + p + 1);
    const naive::Mat ref = naive::forward(t.model, cond, window, s);
    const double err = rel_error(logits, ref.data() + size_t(window.size() - 1) * V, V);
    ASSERT_LT(err, kTol) << "position " << p << " (window start " << s << ")";
  }
}

TEST(WindowSchedule, MatchesDeepMeshTable) {
  DecoderConfig d;  // 9000 / 4500
  EXPECT_EQ(window_start(d, 0), 0);
  EXPECT_EQ(window_start(d, 8999), 0);
  EXPECT_EQ(window_start(d, 9000), 4500);
  EXPECT_EQ(window_start(d, 13499), 4500);
  EXPECT_EQ(window_start(d, 13500), 9000);
  for (int64_t p = 9000; p < 40000; p += 37) EXPECT_EQ(window_start(d, p), 4500 * (p / 4500 - 1)) << p;
  // Attended length stays within [W − S + 1, W].
  d.window = 90;
  d.slide = 36;
  for (int64_t p = 0; p < 1000; ++p) {
    const int64_t len = p - window_start(d, p) + 1;
    EXPECT_LE(len, 90);
    if (p >= 90) {
      EXPECT_GE(len, 90 - 36 + 1);
    }
  }
}

TEST(Session, IncrementalEqualsFullForwardAcrossSlides) {
  const TestModel t = make_model(tiny(), 1);
  const Condition cond = random_condition(t.config, 17, 2);
  // 200 tokens: slides at p = 90, 135, 180 (window 90, slide 45).
  check_against_naive(t, cond, random_tokens(t.config, 200, 3), 1, 2);
}

TEST(Session, PrefillThenStepsEqualsFullForward) {
  const TestModel t = make_model(tiny(), 4);
  const Condition cond = random_condition(t.config, 9, 5);
  for (int prompt : {2, 4, 46, 90}) {
    SCOPED_TRACE(prompt);
    check_against_naive(t, cond, random_tokens(t.config, 100 + prompt / 2, 6 + prompt), prompt, 1);
  }
}

// A prompt longer than the engine's prefill chunk (2304 level-0 rows) runs in several batched
// passes carrying the hourglass state between them: the same logits as feeding it token by token.
TEST(Session, LongPromptRunsInChunks) {
  ModelConfig cfg = tiny();
  cfg.decoder.window = 4608;
  cfg.decoder.slide = 2304;
  const TestModel t = make_model(cfg, 19);
  const Condition cond = random_condition(t.config, 9, 20);
  const auto tokens = random_tokens(t.config, 5000, 21);  // chunks of 2304, 2304, 392
  auto whole = Session::create(t.model, cond, 2);
  auto stepped = Session::create(t.model, cond, 2);
  ASSERT_TRUE(whole.ok() && stepped.ok());
  const int prompt = 4600;
  ASSERT_TRUE(whole->begin(std::span<const int32_t>(tokens.data(), prompt)).ok());
  ASSERT_TRUE(stepped->begin(std::span<const int32_t>(tokens.data(), 1)).ok());
  for (int p = 1; p < prompt; ++p) ASSERT_TRUE(stepped->step(tokens[p]).ok());
  const int V = t.config.decoder.vocab_size;
  EXPECT_LT(rel_error(whole->logits(), stepped->logits().data(), V), kTol);
  // On across the slide at 4608 (a rebuild of 2305 rows: two chunks).
  for (int p = prompt; p < 4700; ++p) {
    ASSERT_TRUE(whole->step(tokens[p]).ok() && stepped->step(tokens[p]).ok());
    ASSERT_LT(rel_error(whole->logits(), stepped->logits().data(), V), kTol) << "position " << p;
  }
}

TEST(Session, OtherHourglassShapes) {
  // Two levels with shorten 2, and four levels with shorten 3 (stride 27), odd slides.
  ModelConfig a = tiny();
  a.decoder.levels = {{2, 1, 2}, {1, 0, 0}};
  a.decoder.window = 40;
  a.decoder.slide = 16;
  ModelConfig b = tiny();
  b.decoder.levels = {{1, 1, 3}, {1, 1, 3}, {1, 2, 3}, {1, 0, 0}};
  b.decoder.window = 108;
  b.decoder.slide = 81;
  ModelConfig c = tiny();
  c.decoder.levels = {{2, 0, 0}};  // a plain transformer
  c.decoder.window = 30;
  c.decoder.slide = 30;
  c.decoder.rope_bf16 = false;
  for (const ModelConfig& cfg : {a, b, c}) {
    const TestModel t = make_model(cfg, 7);
    const Condition cond = random_condition(t.config, 5, 8);
    check_against_naive(t, cond, random_tokens(t.config, 130, 9), 5, 1);
  }
}

TEST(Session, SameLogitsForAnyThreadCount) {
  ModelConfig cfg = tiny();
  // Wide enough that every kernel splits work between threads.
  cfg.decoder.n_embd = 128;
  cfg.decoder.n_head = 4;
  cfg.decoder.head_size = 32;
  cfg.decoder.intermediate_size = 256;
  const TestModel t = make_model(cfg, 10);
  const Condition cond = random_condition(t.config, 33, 11);
  const auto tokens = random_tokens(t.config, 150, 12);
  for (DType kv : {DType::f32, DType::f16, DType::q8_0}) {
    std::vector<float> first;
    for (int threads : {1, 2, 3}) {
      auto session = Session::create(t.model, cond, threads, kv);
      ASSERT_TRUE(session.ok());
      std::vector<float> all;
      auto r = session->begin(std::span<const int32_t>(tokens.data(), 20));
      ASSERT_TRUE(r.ok());
      all.insert(all.end(), r->begin(), r->end());
      for (size_t p = 20; p < tokens.size(); ++p) {
        auto s = session->step(tokens[p]);
        ASSERT_TRUE(s.ok());
        all.insert(all.end(), s->begin(), s->end());
      }
      if (first.empty()) {
        first = all;
      } else {
        ASSERT_EQ(all, first) << threads << " threads, KV " << dtype_name(kv);
      }
    }
  }
}

// An f16 KV cache rounds keys and values as they are stored: logits stay close to the f32
// cache's at every step, across window slides and rebuilds; other dtypes are refused.
TEST(Session, HalfKvCacheStaysCloseAcrossSlides) {
  const TestModel t = make_model(tiny(), 16);
  const Condition cond = random_condition(t.config, 17, 17);
  const auto tokens = random_tokens(t.config, 200, 18);  // window 90, slide 45: three rebuilds
  auto full = Session::create(t.model, cond, 2, DType::f32);
  auto half = Session::create(t.model, cond, 2, DType::f16);
  ASSERT_TRUE(full.ok() && half.ok());
  EXPECT_EQ(half->kv_dtype(), DType::f16);
  const int V = t.config.decoder.vocab_size;
  const std::span<const int32_t> prompt(tokens.data(), 10);
  ASSERT_TRUE(full->begin(prompt).ok() && half->begin(prompt).ok());
  double worst = 0.0;
  for (size_t p = 10; p < tokens.size(); ++p) {
    ASSERT_TRUE(full->step(tokens[p]).ok() && half->step(tokens[p]).ok());
    const double err = rel_error(half->logits(), full->logits().data(), V);
    worst = std::max(worst, err);
    ASSERT_LT(err, 5e-3) << "position " << p;
  }
  EXPECT_GT(worst, 0.0);  // the cache really is f16
  auto bf16 = Session::create(t.model, cond, 1, DType::bf16);
  ASSERT_FALSE(bf16.ok());
  EXPECT_EQ(bf16.status().code(), ErrorCode::usage);
  // q8_0 rows are blocks of 32 values: heads of 16 cannot be stored so.
  auto q8 = Session::create(t.model, cond, 1, DType::q8_0);
  ASSERT_FALSE(q8.ok());
  EXPECT_EQ(q8.status().code(), ErrorCode::usage);
  EXPECT_NE(q8.status().message().find("head size"), std::string::npos) << q8.status().message();
}

// A q8_0 KV cache (heads of 32): logits stay near the f32 cache's at every step, across window
// slides and rebuilds, with a looser bound than f16's (8-bit values and, in the decoding steps,
// an 8-bit query for the scores).
TEST(Session, Q8KvCacheStaysCloseAcrossSlides) {
  ModelConfig cfg = tiny();
  cfg.decoder.n_embd = 64;
  cfg.decoder.n_head = 2;
  cfg.decoder.head_size = 32;
  const TestModel t = make_model(cfg, 19);
  const Condition cond = random_condition(t.config, 17, 20);
  const auto tokens = random_tokens(t.config, 200, 21);  // three rebuilds, as above
  auto full = Session::create(t.model, cond, 2, DType::f32);
  auto q8 = Session::create(t.model, cond, 2, DType::q8_0);
  ASSERT_TRUE(full.ok() && q8.ok()) << q8.status().message();
  EXPECT_EQ(q8->kv_dtype(), DType::q8_0);
  const int V = t.config.decoder.vocab_size;
  const std::span<const int32_t> prompt(tokens.data(), 10);
  ASSERT_TRUE(full->begin(prompt).ok() && q8->begin(prompt).ok());
  double worst = 0.0;
  for (size_t p = 10; p < tokens.size(); ++p) {
    ASSERT_TRUE(full->step(tokens[p]).ok() && q8->step(tokens[p]).ok());
    const double err = rel_error(q8->logits(), full->logits().data(), V);
    worst = std::max(worst, err);
    ASSERT_LT(err, 1e-2) << "position " << p;
  }
  EXPECT_GT(worst, 0.0);
  EXPECT_LT(q8->allocated_bytes(), full->allocated_bytes());
}

TEST(Session, BeginStartsOver) {
  const TestModel t = make_model(tiny(), 13);
  const Condition cond = random_condition(t.config, 17, 14);
  const auto tokens = random_tokens(t.config, 120, 15);
  auto session = Session::create(t.model, cond, 1);
  ASSERT_TRUE(session.ok());
  std::vector<float> first;
  for (int run = 0; run < 2; ++run) {
    ASSERT_TRUE(session->begin(std::span<const int32_t>(tokens.data(), 1)).ok());
    for (size_t p = 1; p < tokens.size(); ++p) ASSERT_TRUE(session->step(tokens[p]).ok());
    const auto l = session->logits();
    if (run == 0) {
      first.assign(l.begin(), l.end());
    } else {
      EXPECT_EQ(std::vector<float>(l.begin(), l.end()), first);
    }
  }
  EXPECT_EQ(session->n_tokens(), 120);
}

TEST(Session, RejectsBadPromptsAndTokens) {
  const TestModel t = make_model(tiny(), 16);
  const Condition cond = random_condition(t.config, 17, 17);
  auto session = Session::create(t.model, cond, 1);
  ASSERT_TRUE(session.ok());
  auto s = session->step(1);
  EXPECT_FALSE(s.ok());
  const std::vector<int32_t> too_long(91, 5);
  auto r = session->begin(too_long);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), ErrorCode::bad_input);
  EXPECT_NE(r.status().message().find("window"), std::string::npos) << r.status().message();
  EXPECT_FALSE(session->begin({}).ok());
  const std::vector<int32_t> bad = {t.config.vocab.bos, t.config.decoder.vocab_size};
  r = session->begin(bad);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("vocabulary"), std::string::npos);
  ASSERT_TRUE(session->begin(std::vector<int32_t>{t.config.vocab.bos}).ok());
  EXPECT_FALSE(session->step(-1).ok());
  // a condition of the wrong width
  Condition wrong = random_condition(t.config, 4, 1);
  wrong.n_embd += 1;
  wrong.data.resize(size_t(4) * wrong.n_embd);
  EXPECT_FALSE(Session::create(t.model, wrong, 1).ok());
}

TEST(Weights, ConfigNotMatchingTensorsIsAnError) {
  const ModelConfig cfg = tiny();
  TensorMap tensors = random_tensor_map(cfg, 1);
  const ValidConfig valid = testing_util::valid(cfg);
  ASSERT_TRUE(bind_weights(valid, tensors).ok());
  {
    TensorMap m = tensors;
    m.tensors.erase("transformer.h.hourglass.pre_layer.0.mlp.swiglu.w3.weight");
    auto w = bind_weights(valid, m);
    ASSERT_FALSE(w.ok());
    EXPECT_EQ(w.status().code(), ErrorCode::model);
    EXPECT_NE(w.status().message().find("transformer.h.hourglass.pre_layer.0.mlp.swiglu.w3.weight"), std::string::npos);
  }
  {
    TensorMap m = tensors;
    m.tensors["transformer.h.downsample.proj.weight"].shape = {16, 47};
    auto w = bind_weights(valid, m);
    ASSERT_FALSE(w.ok());
    EXPECT_NE(w.status().message().find("shape"), std::string::npos) << w.status().message();
  }
  {
    // tensors of a deeper model than the config says
    ModelConfig deeper = cfg;
    deeper.decoder.levels[2].n_pre = 3;
    auto w = bind_weights(valid, random_tensor_map(deeper, 1));
    ASSERT_FALSE(w.ok());
    EXPECT_NE(w.status().message().find("tensors"), std::string::npos) << w.status().message();
    auto w2 = bind_weights(testing_util::valid(deeper), tensors);
    ASSERT_FALSE(w2.ok());
    EXPECT_NE(w2.status().message().find("pre_layer.2"), std::string::npos) << w2.status().message();
  }
}

TEST(Encoder, MatchesNaiveEncoder) {
  const TestModel t = make_model(tiny(), 20);
  const int n = 300;
  std::vector<float> pts(size_t(n) * 6);
  Rng rng(21);
  for (float& v : pts) v = float(rng.uniform() * 1.9 - 0.95);
  naive::Mat lat_ref;
  const naive::Mat cond_ref = naive::encode(t.model, pts, n, &lat_ref);
  auto lat = encode_points(t.model, pts.data(), n, 2);
  ASSERT_TRUE(lat.ok());
  ASSERT_EQ(lat->size(), lat_ref.size());
  for (size_t i = 0; i < lat_ref.size(); ++i) ASSERT_NEAR((*lat)[i], lat_ref[i], 2e-5 * (1 + std::fabs(lat_ref[i]))) << i;
  const Condition cond = project_condition(t.model, lat->data(), 2);
  ASSERT_EQ(cond.data.size(), cond_ref.size());
  EXPECT_EQ(cond.n_tokens, t.config.encoder.n_latents + 1);
  for (size_t i = 0; i < cond_ref.size(); ++i) ASSERT_NEAR(cond.data[i], cond_ref[i], 2e-5 * (1 + std::fabs(cond_ref[i]))) << i;
  // non-finite input is rejected
  pts[7] = NAN;
  EXPECT_FALSE(encode_points(t.model, pts.data(), n, 1).ok());
  EXPECT_FALSE(encode_points(t.model, pts.data(), 0, 1).ok());
}

}  // namespace
}  // namespace mm

namespace mm {
namespace {

TEST(Generate, StopsAtEosBudgetOrEmptyMaskAndIsThreadIndependent) {
  ModelConfig cfg = tiny();
  cfg.decoder.n_embd = 128;
  cfg.decoder.n_head = 4;
  cfg.decoder.head_size = 32;
  cfg.decoder.intermediate_size = 256;
  const TestModel t = make_model(cfg, 30);
  const Condition cond = random_condition(t.config, 17, 31);
  const std::vector<int32_t> prompt = {t.config.vocab.bos};
  const int eos = t.config.vocab.eos;

  // The filter sees the sequence so far and forbids EOS: the budget stops it.
  std::vector<std::vector<int32_t>> runs;
  for (int threads : {1, 2}) {
    auto session = Session::create(t.model, cond, threads);
    ASSERT_TRUE(session.ok());
    Sampler sampler({0.5f, 0, 1.0f, 99});
    GenerateOptions opt;
    opt.max_new_tokens = 120;  // crosses the slide at 90
    int64_t expected_len = 1;
    opt.filter = [&](std::span<const int32_t> seq, std::span<uint8_t> allowed) {
      EXPECT_EQ(int64_t(seq.size()), expected_len++);
      allowed[size_t(eos)] = 0;
    };
    auto gen = generate(*session, sampler, prompt, opt);
    ASSERT_TRUE(gen.ok()) << gen.status().message();
    EXPECT_EQ(gen->stop, StopReason::budget);
    ASSERT_EQ(gen->tokens.size(), 120u);
    for (int32_t tok : gen->tokens) EXPECT_NE(tok, eos);
    runs.push_back(gen->tokens);
  }
  EXPECT_EQ(runs[0], runs[1]);

  auto session = Session::create(t.model, cond, 1);
  ASSERT_TRUE(session.ok());
  Sampler sampler({0.5f, 0, 1.0f, 1});
  GenerateOptions only_eos;
  only_eos.filter = [&](std::span<const int32_t>, std::span<uint8_t> allowed) {
    std::fill(allowed.begin(), allowed.end(), 0);
    allowed[size_t(eos)] = 1;
  };
  auto gen = generate(*session, sampler, prompt, only_eos);
  ASSERT_TRUE(gen.ok());
  EXPECT_EQ(gen->stop, StopReason::eos);
  EXPECT_EQ(gen->tokens, std::vector<int32_t>{eos});

  GenerateOptions nothing;
  nothing.filter = [](std::span<const int32_t>, std::span<uint8_t> allowed) { std::fill(allowed.begin(), allowed.end(), 0); };
  gen = generate(*session, sampler, prompt, nothing);
  ASSERT_TRUE(gen.ok());
  EXPECT_EQ(gen->stop, StopReason::no_token);
  EXPECT_TRUE(gen->tokens.empty());

  GenerateOptions cancel;
  cancel.on_token = [](int32_t, int64_t n) { return n < 5; };
  gen = generate(*session, sampler, prompt, cancel);
  ASSERT_TRUE(gen.ok());
  EXPECT_EQ(gen->stop, StopReason::interrupted);
  EXPECT_EQ(gen->tokens.size(), 5u);
}

}  // namespace
}  // namespace mm
