// The per-patch engine with the MeshMosaic extensions (meshmosaic.md §3): flags off is exactly
// the DeepMesh path; the context layout (local, global, GRU); the GRU against a double-precision
// transcription of PyTorch's equations; zero-initialised projections only add zero context
// tokens; the boundary prefix and its cut; errors. Parity with torch.nn.GRU and the PyTorch
// reference is tests/model/parity_test.py.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <set>
#include <vector>

#include "meshmosaic/core/random.h"
#include "meshmosaic/model/encoder.h"
#include "meshmosaic/model/patch_engine.h"
#include "meshmosaic/model/sampler.h"
#include "meshmosaic/model/session.h"
#include "meshmosaic/weights/writer.h"
#include "model_test_util.h"

namespace mm {
namespace {

struct TestModel {
  ModelConfig config;
  TensorMap tensors;
  Model model;
};

// Built in place: the model's weight views point into `tensors`.
std::unique_ptr<TestModel> make_model(const ModelConfig& config, uint64_t seed, bool zero_extensions = false) {
  auto t = std::make_unique<TestModel>();
  t->config = config;
  t->tensors = random_tensor_map(config, seed, zero_extensions);
  auto weights = bind_weights(testing_util::valid(t->config), t->tensors);
  EXPECT_TRUE(weights.ok()) << weights.status().message();
  auto model = Model::create(testing_util::valid(t->config), *weights);
  EXPECT_TRUE(model.ok()) << model.status().message();
  t->model = std::move(*model);
  return t;
}

ModelConfig tiny(std::string_view extensions = "none") {
  ModelConfig c = *preset_config("tiny");
  EXPECT_TRUE(enable_extensions(c, extensions).ok());
  return c;
}

std::vector<float> random_points(int n, uint64_t seed) {
  Rng rng(seed);
  std::vector<float> p(size_t(n) * 6);  // (n, 6)
  for (float& v : p) v = float(rng.uniform() * 1.9 - 0.95);
  return p;
}

// n ids in [0, BOS); with fan_every > 0 a fan start (P*) every fan_every tokens, else none.
std::vector<int32_t> mesh_tokens(const ModelConfig& c, int n, uint64_t seed, int fan_every = 0) {
  Rng rng(seed);
  const int32_t fan_begin = c.vocab.n_patch + c.vocab.n_block + c.vocab.n_offset;
  std::vector<int32_t> t(static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) {
    t[i] = fan_every > 0 && i % fan_every == 0 ? fan_begin + int32_t(rng.below(uint64_t(c.vocab.n_patch)))
                                               : int32_t(rng.below(uint64_t(fan_begin)));
  }
  return t;
}

std::vector<int32_t> random_tokens(const ModelConfig& c, int n, uint64_t seed) {
  Rng rng(seed);
  std::vector<int32_t> t(static_cast<size_t>(n));
  for (int32_t& v : t) v = int32_t(rng.below(uint64_t(c.decoder.vocab_size)));
  return t;
}

// Logits after every token of prompt + rest (rows: the prompt's last token, then each of rest).
std::vector<std::vector<float>> run_logits(const Model& model, const Condition& cond, const std::vector<int32_t>& prompt,
                                           const std::vector<int32_t>& rest) {
  std::vector<std::vector<float>> rows;
  auto session = Session::create(model, cond, 2);
  EXPECT_TRUE(session.ok()) << session.status().message();
  auto r = session->begin(prompt);
  EXPECT_TRUE(r.ok()) << r.status().message();
  rows.emplace_back(r->begin(), r->end());
  for (int32_t t : rest) {
    r = session->step(t);
    EXPECT_TRUE(r.ok()) << r.status().message();
    rows.emplace_back(r->begin(), r->end());
  }
  return rows;
}

const float* tensor(const TestModel& t, const std::string& name) { return t.tensors.tensors.at(name).data.data(); }

// PyTorch's GRU equations transcribed literally, in double: h0 = 0, gate rows r | z | n.
std::vector<double> naive_gru_token(const TestModel& t, const std::vector<int32_t>& ids) {
  const int C = t.config.decoder.n_embd, H = t.config.extensions.gru_hidden;
  const float* wte = tensor(t, "transformer.wte.weight");
  const float* w_ih = tensor(t, "boundary_gru.gru.weight_ih_l0");
  const float* w_hh = tensor(t, "boundary_gru.gru.weight_hh_l0");
  const float* b_ih = tensor(t, "boundary_gru.gru.bias_ih_l0");
  const float* b_hh = tensor(t, "boundary_gru.gru.bias_hh_l0");
  const float* pw = tensor(t, "boundary_gru.proj.weight");
  const float* pb = tensor(t, "boundary_gru.proj.bias");
  auto sigmoid = [](double v) { return 1.0 / (1.0 + std::exp(-v)); };
  std::vector<double> h(static_cast<size_t>(H), 0.0);
  for (int32_t id : ids) {
    const float* x = wte + int64_t(id) * C;
    std::vector<double> gi(size_t(3) * H), gh(size_t(3) * H);
    for (int j = 0; j < 3 * H; ++j) {
      double a = b_ih[j], b = b_hh[j];
      for (int c = 0; c < C; ++c) a += double(w_ih[int64_t(j) * C + c]) * x[c];
      for (int c = 0; c < H; ++c) b += double(w_hh[int64_t(j) * H + c]) * h[size_t(c)];
      gi[size_t(j)] = a;
      gh[size_t(j)] = b;
    }
    std::vector<double> next(static_cast<size_t>(H));
    for (int i = 0; i < H; ++i) {
      const double r = sigmoid(gi[i] + gh[i]);
      const double z = sigmoid(gi[H + i] + gh[H + i]);
      const double n = std::tanh(gi[2 * H + i] + r * gh[2 * H + i]);
      next[size_t(i)] = (1.0 - z) * n + z * h[size_t(i)];
    }
    h = next;
  }
  std::vector<double> out(static_cast<size_t>(C));
  for (int j = 0; j < C; ++j) {
    double a = pb[j];
    for (int i = 0; i < H; ++i) a += double(pw[int64_t(j) * H + i]) * h[size_t(i)];
    out[size_t(j)] = a;
  }
  return out;
}

TEST(PatchEngine, FlagsOffIsTheDeepMeshPath) {
  const auto t = make_model(tiny(), 3);
  const std::vector<float> local = random_points(120, 1);
  const std::vector<int32_t> boundary = {5, 4736, -7};  // ignored (no extension reads it), even invalid
  PatchInputs in;
  in.local_points = local.data();
  in.n_local = 120;
  in.boundary_tokens = boundary;
  auto cond = build_patch_condition(t->model, in, 2);
  ASSERT_TRUE(cond.ok()) << cond.status().message();
  auto direct = encode_condition(t->model, local.data(), 120, 2);
  ASSERT_TRUE(direct.ok());
  EXPECT_EQ(cond->n_tokens, t->config.encoder.n_latents + 1);
  EXPECT_EQ(cond->data, direct->data);  // bitwise
  EXPECT_EQ(build_patch_prompt(t->config, boundary), std::vector<int32_t>{t->config.vocab.bos});

  PatchSampling sampling;
  sampling.sampler.seed = 9;
  sampling.max_new_tokens = 120;  // crosses the slide at p = 90
  auto out = generate_patch(t->model, in, sampling, 2);
  ASSERT_TRUE(out.ok()) << out.status().message();
  auto session = Session::create(t->model, *direct, 2);
  ASSERT_TRUE(session.ok());
  Sampler sampler(sampling.sampler);
  GenerateOptions opt;
  opt.max_new_tokens = 120;
  const std::vector<int32_t> bos = {t->config.vocab.bos};
  auto gen = generate(*session, sampler, bos, opt);
  ASSERT_TRUE(gen.ok());
  if (gen->stop == StopReason::eos) gen->tokens.pop_back();
  EXPECT_EQ(out->tokens, gen->tokens);
  EXPECT_EQ(out->stop, gen->stop);
  EXPECT_EQ(out->prompt_tokens, 1);
}

TEST(PatchEngine, ContextIsLocalThenGlobalThenGru) {
  const auto t = make_model(tiny("gru,global"), 4);
  const int Q = t->config.encoder.n_latents + 1, C = t->config.decoder.n_embd;
  const std::vector<float> local = random_points(100, 2), global = random_points(80, 3);
  const std::vector<int32_t> boundary = mesh_tokens(t->config, 40, 4, 5);
  PatchInputs in{local.data(), 100, global.data(), 80, boundary};
  auto cond = build_patch_condition(t->model, in, 2);
  ASSERT_TRUE(cond.ok()) << cond.status().message();
  ASSERT_EQ(cond->n_tokens, t->config.context_tokens());
  ASSERT_EQ(cond->n_tokens, 2 * Q + 1);
  auto l = encode_condition(t->model, local.data(), 100, 1);
  auto g = encode_global_condition(t->model, global.data(), 80, 1);
  auto gru = boundary_gru_token(t->model, boundary, 1);
  ASSERT_TRUE(l.ok() && g.ok() && gru.ok());
  const std::vector<float>& d = cond->data;
  EXPECT_TRUE(std::equal(l->data.begin(), l->data.end(), d.begin()));
  EXPECT_TRUE(std::equal(g->data.begin(), g->data.end(), d.begin() + int64_t(Q) * C));
  EXPECT_TRUE(std::equal(gru->begin(), gru->end(), d.begin() + int64_t(2) * Q * C));
  // The global rows are the Linear C->C of the plain condition of the global cloud.
  auto plain = encode_condition(t->model, global.data(), 80, 1);
  ASSERT_TRUE(plain.ok());
  const float* w = tensor(*t, "global_condition.proj.weight");
  const float* b = tensor(*t, "global_condition.proj.bias");
  double worst = 0;
  for (int q = 0; q < Q; ++q) {
    for (int j = 0; j < C; ++j) {
      double a = b[j];
      for (int c = 0; c < C; ++c) a += double(w[j * C + c]) * plain->data[size_t(q) * C + c];
      worst = std::max(worst, std::fabs(a - g->data[size_t(q) * C + j]));
    }
  }
  EXPECT_LT(worst, 1e-5);
  // The global cloud matters: another cloud changes the global rows only.
  const std::vector<float> other = random_points(80, 30);
  PatchInputs in2 = in;
  in2.global_points = other.data();
  auto cond2 = build_patch_condition(t->model, in2, 2);
  ASSERT_TRUE(cond2.ok());
  EXPECT_TRUE(std::equal(d.begin(), d.begin() + int64_t(Q) * C, cond2->data.begin()));
  EXPECT_FALSE(std::equal(d.begin() + int64_t(Q) * C, d.begin() + int64_t(2) * Q * C, cond2->data.begin() + int64_t(Q) * C));
}

TEST(PatchEngine, GruFollowsPyTorchEquations) {
  ModelConfig c = tiny();
  ASSERT_TRUE(enable_extensions(c, "gru", 12).ok());  // H = 12 != C / 2
  const auto t = make_model(c, 5);
  for (int n : {1, 7, 300}) {
    SCOPED_TRACE(n);
    const std::vector<int32_t> ids = mesh_tokens(c, n, 10 + n, 4);
    auto got = boundary_gru_token(t->model, ids, 2);
    ASSERT_TRUE(got.ok()) << got.status().message();
    const std::vector<double> want = naive_gru_token(*t, ids);
    double worst = 0, mag = 0;
    for (size_t j = 0; j < want.size(); ++j) {
      worst = std::max(worst, std::fabs((*got)[j] - want[j]));
      mag = std::max(mag, std::fabs(want[j]));
    }
    EXPECT_GT(mag, 0.05);  // a real signal, not a vanishing one
    EXPECT_LT(worst, 2e-6 * std::max(1.0, mag));
  }
  // No boundary: the GRU reads one EOS.
  auto empty = boundary_gru_token(t->model, {}, 1);
  const std::vector<int32_t> eos = {c.vocab.eos};
  auto with_eos = boundary_gru_token(t->model, eos, 1);
  ASSERT_TRUE(empty.ok() && with_eos.ok());
  EXPECT_EQ(*empty, *with_eos);
  // The token depends on the order of the boundary (a recurrence, not a bag of tokens).
  std::vector<int32_t> ids = mesh_tokens(c, 20, 77, 4), rev = ids;
  std::reverse(rev.begin(), rev.end());
  auto a = boundary_gru_token(t->model, ids, 1), b = boundary_gru_token(t->model, rev, 1);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_NE(*a, *b);
}

// Zero-initialised extension projections (the start of fine-tuning) give exactly zero context
// tokens. Their keys and values are zero (kv_proj has no bias), so each adds exp(0) = 1 to every
// softmax denominator and nothing to the numerator: the output differs from the flags-off model
// only through that dilution, which is what the concatenated context implies.
TEST(PatchEngine, ZeroExtensionsOnlyAddZeroContextTokens) {
  const auto base = make_model(tiny(), 6);
  const auto ext = make_model(tiny("gru,global,prefix"), 6, /*zero_extensions=*/true);
  const int Q = base->config.encoder.n_latents + 1, C = base->config.decoder.n_embd;
  const std::vector<float> local = random_points(90, 7), global = random_points(60, 8);
  PatchInputs in{local.data(), 90, global.data(), 60, {}};  // no boundary: the prompt is [BOS]
  auto cond_base = build_patch_condition(base->model, in, 2);
  auto cond_ext = build_patch_condition(ext->model, in, 2);
  ASSERT_TRUE(cond_base.ok() && cond_ext.ok());
  ASSERT_EQ(cond_ext->n_tokens, 2 * Q + 1);
  EXPECT_TRUE(std::equal(cond_base->data.begin(), cond_base->data.end(), cond_ext->data.begin()));
  EXPECT_TRUE(std::all_of(cond_ext->data.begin() + int64_t(Q) * C, cond_ext->data.end(), [](float v) { return v == 0.0f; }));

  Condition padded = *cond_base;
  padded.n_tokens = 2 * Q + 1;
  padded.data.resize(size_t(padded.n_tokens) * C, 0.0f);
  const std::vector<int32_t> prompt = build_patch_prompt(ext->config, {});
  ASSERT_EQ(prompt, std::vector<int32_t>{ext->config.vocab.bos});
  const std::vector<int32_t> rest = random_tokens(base->config, 110, 9);  // crosses the slide at 90
  const auto with_ext = run_logits(ext->model, *cond_ext, prompt, rest);
  const auto base_padded = run_logits(base->model, padded, prompt, rest);
  const auto plain = run_logits(base->model, *cond_base, prompt, rest);
  double diff = 0;
  for (size_t i = 0; i < with_ext.size(); ++i) {
    ASSERT_EQ(with_ext[i], base_padded[i]) << "row " << i;  // bitwise: the same computation
    for (size_t j = 0; j < plain[i].size(); ++j) diff = std::max(diff, double(std::fabs(with_ext[i][j] - plain[i][j])));
  }
  EXPECT_GT(diff, 1e-4) << "the zero tokens should dilute the cross-attention";
}

TEST(PatchEngine, PrefixPromptAndCut) {
  const ModelConfig c = tiny("prefix");  // window 90
  const int32_t bos = c.vocab.bos;
  const int32_t fan_begin = c.vocab.n_patch + c.vocab.n_block + c.vocab.n_offset;
  // Fits: the whole boundary, then BOS.
  const std::vector<int32_t> small = mesh_tokens(c, 89, 1);
  std::vector<int32_t> want = small;
  want.push_back(bos);
  EXPECT_EQ(build_patch_prompt(c, small), want);
  EXPECT_TRUE(check_boundary_tokens(c, small).ok());
  // Too long: cut at the first fan start that leaves at most 89 tokens.
  const std::vector<int32_t> big = mesh_tokens(c, 300, 2, 7);  // P* at 0, 7, 14, ...
  ASSERT_TRUE(check_boundary_tokens(c, big).ok());
  const std::vector<int32_t> cut = build_patch_prompt(c, big);
  ASSERT_LE(cut.size(), size_t(c.decoder.window));
  const size_t first = (300 - 89 + 6) / 7 * 7;  // 217
  ASSERT_EQ(cut.size(), 300 - first + 1);
  EXPECT_GE(cut.front(), fan_begin);
  EXPECT_TRUE(std::equal(cut.begin(), cut.end() - 1, big.begin() + int64_t(first)));
  EXPECT_EQ(cut.back(), bos);
  // Too long and no fan start in the last 89 tokens: an error.
  const std::vector<int32_t> no_fan = mesh_tokens(c, 120, 3);
  const Status s = check_boundary_tokens(c, no_fan);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.code(), ErrorCode::bad_input);
  EXPECT_NE(s.message().find("window"), std::string::npos) << s.message();
}

TEST(PatchEngine, GeneratesAfterTheBoundaryPrefix) {
  const auto t = make_model(tiny("gru,prefix"), 10);
  const std::vector<float> local = random_points(70, 11);
  const std::vector<int32_t> boundary = mesh_tokens(t->config, 150, 12, 6);
  PatchInputs in{local.data(), 70, nullptr, 0, boundary};
  PatchSampling sampling;
  sampling.sampler.seed = 3;
  sampling.max_new_tokens = 80;  // prompt + 80 crosses the slides at 90 and 135
  auto out = generate_patch(t->model, in, sampling, 2);
  ASSERT_TRUE(out.ok()) << out.status().message();
  const std::vector<int32_t> prompt = build_patch_prompt(t->config, boundary);
  EXPECT_EQ(out->prompt_tokens, int64_t(prompt.size()));
  EXPECT_EQ(out->boundary_tokens_cut, int64_t(boundary.size() + 1 - prompt.size()));
  EXPECT_GT(out->boundary_tokens_cut, 0);
  // The same as by hand: the context with the GRU token over the whole (uncut) boundary.
  auto cond = build_patch_condition(t->model, in, 1);
  ASSERT_TRUE(cond.ok());
  auto session = Session::create(t->model, *cond, 1);
  ASSERT_TRUE(session.ok());
  Sampler sampler(sampling.sampler);
  GenerateOptions opt;
  opt.max_new_tokens = 80;
  auto gen = generate(*session, sampler, prompt, opt);
  ASSERT_TRUE(gen.ok());
  if (gen->stop == StopReason::eos) gen->tokens.pop_back();
  EXPECT_EQ(out->tokens, gen->tokens);
}

// Best of N: the candidates decoded together are each exactly the patch generated alone with that
// sampling (seed, budget, grammar), whatever the others do, and they leave the batch at different
// steps (EOS, budgets of 30 to 120 tokens across the slides at 90 and 135).
TEST(PatchEngine, CandidatesAreEachTheSingleGeneration) {
  const auto t = make_model(tiny("gru,prefix"), 20);
  const std::vector<float> local = random_points(70, 21);
  const std::vector<int32_t> boundary = mesh_tokens(t->config, 40, 22, 6);
  const PatchInputs in{local.data(), 70, nullptr, 0, boundary};
  std::vector<PatchSampling> samplings(5);
  for (size_t i = 0; i < samplings.size(); ++i) {
    samplings[i].sampler.seed = 100 + i;
    samplings[i].sampler.temperature = 0.9f;
    samplings[i].max_new_tokens = 30 + 30 * int64_t(i % 4);
    samplings[i].grammar = i % 2 == 1;
  }
  for (int threads : {1, 2}) {
    auto candidates = generate_patch_candidates(t->model, in, samplings, threads);
    ASSERT_TRUE(candidates.ok()) << candidates.status().message();
    ASSERT_EQ(candidates->size(), samplings.size());
    std::set<std::vector<int32_t>> distinct;
    for (size_t i = 0; i < samplings.size(); ++i) {
      auto alone = generate_patch(t->model, in, samplings[i], 1);
      ASSERT_TRUE(alone.ok());
      EXPECT_EQ((*candidates)[i].tokens, alone->tokens) << "candidate " << i << ", " << threads << " threads";
      EXPECT_EQ((*candidates)[i].stop, alone->stop) << "candidate " << i;
      EXPECT_EQ((*candidates)[i].prompt_tokens, alone->prompt_tokens);
      distinct.insert(alone->tokens);
    }
    EXPECT_GT(distinct.size(), 3u);  // the seeds make different candidates
  }
}

// Several patches with their candidates, at most max_sequences stepping together: sequences
// join as others end (continuous batching), a rejected attempt is retried on the same condition,
// and every output is exactly the patch generated alone with the sampling of its last attempt.
TEST(PatchEngine, ManyJobsAreEachTheSingleGeneration) {
  const auto t = make_model(tiny("gru,prefix"), 30);
  struct JobData {
    std::vector<float> local;
    std::vector<int32_t> boundary;
  };
  std::vector<JobData> data;
  for (int j = 0; j < 3; ++j) data.push_back({random_points(60 + 5 * j, 31 + j), mesh_tokens(t->config, 20 + 10 * j, 40 + j, 6)});
  const auto sampling = [](size_t job, int candidate, int attempt) {
    PatchSampling s;
    s.sampler.seed = 1000 * job + 10 * candidate + attempt;
    s.sampler.temperature = 0.9f;
    s.max_new_tokens = 25 + 40 * int64_t((job + candidate + attempt) % 3);
    s.grammar = candidate == 1;
    return s;
  };
  std::vector<PatchJob> jobs(3);
  for (size_t j = 0; j < jobs.size(); ++j) {
    jobs[j].inputs = PatchInputs{data[j].local.data(), int64_t(data[j].local.size() / 6), nullptr, 0, data[j].boundary};
    jobs[j].candidates = j == 1 ? 1 : 2;
    jobs[j].max_attempts = 3;
    jobs[j].sampling = [&sampling, j](int c, int a) { return sampling(j, c, a); };
  }
  // Job 0's candidate 1 is rejected twice (its third attempt is kept: no attempts are left), job
  // 2's candidate 0 once.
  jobs[0].accept = [](int c, const PatchOutput&) { return c != 1; };
  int rejected = 0;
  jobs[2].accept = [&rejected](int c, const PatchOutput&) { return c != 0 || rejected++ > 0; };
  const int expected_attempts[3][2] = {{1, 3}, {1, 0}, {2, 1}};
  for (int max_sequences : {1, 2, 3, 5}) {
    for (int threads : {1, 2}) {
      rejected = 0;
      auto out = generate_patches(t->model, jobs, max_sequences, threads);
      ASSERT_TRUE(out.ok()) << out.status().message();
      ASSERT_EQ(out->size(), jobs.size());
      for (size_t j = 0; j < jobs.size(); ++j) {
        ASSERT_EQ((*out)[j].size(), size_t(jobs[j].candidates));
        for (int c = 0; c < jobs[j].candidates; ++c) {
          const PatchOutput& o = (*out)[j][size_t(c)];
          EXPECT_EQ(o.attempts, expected_attempts[j][c]) << "job " << j << " candidate " << c;
          auto alone = generate_patch(t->model, jobs[j].inputs, sampling(j, c, o.attempts - 1), 1);
          ASSERT_TRUE(alone.ok());
          EXPECT_EQ(o.tokens, alone->tokens) << "job " << j << " candidate " << c << ", batch " << max_sequences
                                             << ", " << threads << " threads";
          EXPECT_EQ(o.stop, alone->stop);
          EXPECT_EQ(o.prompt_tokens, alone->prompt_tokens);
          EXPECT_GT(o.encode_seconds, 0.0);
        }
      }
    }
  }
}

// Teacher forcing: the forced tokens are taken in place of the draws, up to a forced EOS, the
// budget, or their end; the sampler still draws (the replay benchmark's work per token).
TEST(PatchEngine, ForcedTokensReplaceTheDraws) {
  const auto t = make_model(tiny(), 33);
  const std::vector<float> local = random_points(50, 34);
  const PatchInputs in{local.data(), 50, nullptr, 0, {}};
  std::vector<int32_t> forced = random_tokens(t->config, 30, 35);
  for (int32_t& id : forced) id = id % t->config.vocab.bos;  // mesh tokens only: no early EOS
  PatchSampling sampling;
  sampling.sampler.seed = 3;
  sampling.max_new_tokens = 100;
  sampling.forced = forced;
  auto ran_out = generate_patch(t->model, in, sampling, 1);
  ASSERT_TRUE(ran_out.ok());
  EXPECT_EQ(ran_out->tokens, forced);
  EXPECT_EQ(ran_out->stop, StopReason::budget);

  std::vector<int32_t> with_eos = forced;
  with_eos.push_back(t->config.vocab.eos);
  sampling.forced = with_eos;
  auto eos = generate_patch(t->model, in, sampling, 1);
  ASSERT_TRUE(eos.ok());
  EXPECT_EQ(eos->tokens, forced);
  EXPECT_EQ(eos->stop, StopReason::eos);

  sampling.max_new_tokens = 12;
  auto cut = generate_patch(t->model, in, sampling, 1);
  ASSERT_TRUE(cut.ok());
  EXPECT_EQ(cut->tokens, std::vector<int32_t>(forced.begin(), forced.begin() + 12));
  EXPECT_EQ(cut->stop, StopReason::budget);
}

// session_bytes bounds what a session holds, and is what it holds after a pass over a whole window.
TEST(PatchEngine, SessionBytesBoundTheSession) {
  const auto t = make_model(tiny(), 36);
  const std::vector<float> local = random_points(50, 37);
  auto condition = build_patch_condition(t->model, PatchInputs{local.data(), 50, nullptr, 0, {}}, 1);
  ASSERT_TRUE(condition.ok());
  const int64_t window = t->config.decoder.window;
  for (DType kv : {DType::f32, DType::f16}) {
    auto session = Session::create(t->model, *condition, 1, kv);
    ASSERT_TRUE(session.ok());
    const uint64_t bound = session_bytes(t->model, kv, window);
    EXPECT_LE(session->allocated_bytes(), bound);
    std::vector<int32_t> prompt = random_tokens(t->config, int(window), 38);
    for (int32_t& id : prompt) id = id % t->config.vocab.bos;
    ASSERT_TRUE(session->begin(prompt).ok());
    EXPECT_LE(session->allocated_bytes(), bound);
    EXPECT_GE(session->allocated_bytes() + uint64_t(window) * 2 * sizeof(int32_t), bound) << dtype_name(kv);
  }
  EXPECT_LT(session_bytes(t->model, DType::f16, window), session_bytes(t->model, DType::f32, window));
  EXPECT_GT(condition_kv_bytes(t->model, t->config.context_tokens()), 0u);
}

TEST(PatchEngine, SameResultForAnyThreadCount) {
  const auto t = make_model(tiny("gru,global,prefix"), 16);
  const std::vector<float> local = random_points(64, 17), global = random_points(64, 18);
  const std::vector<int32_t> boundary = mesh_tokens(t->config, 50, 19, 5);
  const PatchInputs in{local.data(), 64, global.data(), 64, boundary};
  PatchSampling sampling;
  sampling.sampler.seed = 4;
  sampling.max_new_tokens = 60;
  auto ref_cond = build_patch_condition(t->model, in, 1);
  auto ref_out = generate_patch(t->model, in, sampling, 1);
  ASSERT_TRUE(ref_cond.ok() && ref_out.ok());
  for (int nt : {2, 3}) {
    auto cond = build_patch_condition(t->model, in, nt);
    auto out = generate_patch(t->model, in, sampling, nt);
    ASSERT_TRUE(cond.ok() && out.ok());
    EXPECT_EQ(cond->data, ref_cond->data) << nt << " threads";
    EXPECT_EQ(out->tokens, ref_out->tokens) << nt << " threads";
  }
}

TEST(PatchEngine, Errors) {
  const auto t = make_model(tiny("gru,global,prefix"), 13);
  const ModelConfig& c = t->config;
  const std::vector<float> local = random_points(50, 14), global = random_points(50, 15);
  PatchSampling sampling;
  sampling.max_new_tokens = 4;
  auto expect_bad = [&](const PatchInputs& in, const char* needle) {
    auto out = generate_patch(t->model, in, sampling, 1);
    ASSERT_FALSE(out.ok()) << needle;
    EXPECT_EQ(out.status().code(), ErrorCode::bad_input);
    EXPECT_NE(out.status().message().find(needle), std::string::npos) << out.status().message();
  };
  expect_bad(PatchInputs{nullptr, 0, global.data(), 50, {}}, "local point cloud");
  expect_bad(PatchInputs{local.data(), 50, nullptr, 0, {}}, "global point cloud");
  ASSERT_EQ(max_boundary_tokens(c), 9 * 512);
  const std::vector<int32_t> too_long(size_t(max_boundary_tokens(c) + 1), c.vocab.n_patch + c.vocab.n_block + c.vocab.n_offset);
  expect_bad(PatchInputs{local.data(), 50, global.data(), 50, too_long}, "512 boundary faces");
  for (int32_t bad : {-1, c.vocab.bos, c.vocab.eos, c.decoder.vocab_size}) {
    const std::vector<int32_t> ids = {3, 70, bad, 600};
    expect_bad(PatchInputs{local.data(), 50, global.data(), 50, ids}, "not a mesh token");
  }
  // The GRU alone (prefix off) checks the same limits.
  const auto g = make_model(tiny("gru"), 13);
  auto cond = build_patch_condition(g->model, PatchInputs{local.data(), 50, nullptr, 0, too_long}, 1);
  ASSERT_FALSE(cond.ok());
  EXPECT_EQ(cond.status().code(), ErrorCode::bad_input);
  // Extensions off in the model: the extension entry points say so.
  const auto off = make_model(tiny(), 13);
  EXPECT_EQ(encode_global_condition(off->model, global.data(), 50, 1).status().code(), ErrorCode::model);
  EXPECT_EQ(boundary_gru_token(off->model, {}, 1).status().code(), ErrorCode::model);
}

TEST(PatchEngine, ExtensionTensorsAreBoundByName) {
  const ModelConfig c = tiny("gru,global");
  TensorMap tensors = random_tensor_map(c, 1);
  const ValidConfig valid = testing_util::valid(c);
  ASSERT_TRUE(bind_weights(valid, tensors).ok());
  TensorMap missing = tensors;
  missing.tensors.erase("boundary_gru.gru.weight_hh_l0");
  auto w = bind_weights(valid, missing);
  ASSERT_FALSE(w.ok());
  EXPECT_NE(w.status().message().find("boundary_gru.gru.weight_hh_l0"), std::string::npos) << w.status().message();
  TensorMap shaped = tensors;
  shaped.tensors["global_condition.proj.weight"].shape = {16, 8};
  EXPECT_FALSE(bind_weights(valid, shaped).ok());
  // Extension tensors in a source whose config has the extensions off: a mismatch.
  auto extra = bind_weights(testing_util::valid(tiny()), tensors);
  ASSERT_FALSE(extra.ok());
  EXPECT_NE(extra.status().message().find("tensors"), std::string::npos) << extra.status().message();
}

}  // namespace
}  // namespace mm
