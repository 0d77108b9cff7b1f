// Sequences decoded together (Session::step_batch): every sequence's logits are bitwise those of
// decoding it alone, for every weight and KV dtype, at any batch size and thread count, with
// sequences at different positions and hourglass phases, sliding their windows inside the batch,
// joining late and leaving early.
#include <gtest/gtest.h>

#include <map>
#include <vector>

#include "../mesh/test_util.h"
#include "meshmosaic/core/random.h"
#include "meshmosaic/model/loader.h"
#include "meshmosaic/model/session.h"
#include "meshmosaic/weights/writer.h"
#include "model_test_util.h"

namespace mm {
namespace {

Condition random_condition(int n_embd, int n_tokens, uint64_t seed) {
  Condition cond;
  cond.n_tokens = n_tokens;
  cond.n_embd = n_embd;
  cond.data.resize(size_t(n_tokens) * n_embd);
  Rng rng(seed);
  for (float& v : cond.data) v = float(rng.uniform() * 2 - 1);
  return cond;
}

// One sequence of the test: its condition, prompt and the tokens it is fed after the prompt, and
// the batch step at which it joins. Sequences of one condition group share one encoded condition
// K/V when batched (as the candidates of a patch do).
struct Script {
  Condition condition;
  int condition_group = 0;
  std::vector<int32_t> prompt, tokens;
  int join = 0;
};

std::vector<Script> scripts(const ModelConfig& c, uint64_t seed) {
  // Prompt lengths put the sequences at different hourglass phases (shorten 3 at two levels) and
  // near a slide (window 90, slide 45: the 89-token prompt slides at its second step); lengths
  // and join steps make sequences enter and leave while others run.
  const int prompt_lengths[] = {1, 3, 7, 46, 89, 2};
  const int lengths[] = {140, 60, 100, 120, 30, 75};
  const int joins[] = {0, 0, 5, 17, 40, 90};
  // Groups 0 (three sequences) and 2 (two) share their condition; group 3 is one sequence's own.
  const int groups[] = {0, 2, 0, 2, 0, 3};
  std::vector<Script> out;
  Rng rng(seed);
  for (int i = 0; i < 6; ++i) {
    Script s;
    s.condition_group = groups[i];
    s.condition = random_condition(c.decoder.n_embd, 5 + 7 * groups[i], seed + 100 + groups[i]);
    s.prompt.push_back(c.vocab.bos);
    for (int p = 1; p < prompt_lengths[i]; ++p) s.prompt.push_back(int32_t(rng.below(uint64_t(c.vocab.bos))));
    for (int t = 0; t < lengths[i]; ++t) s.tokens.push_back(int32_t(rng.below(uint64_t(c.decoder.vocab_size))));
    s.join = joins[i];
    out.push_back(std::move(s));
  }
  return out;
}

// Logits after the prompt and after every token, decoding the sequence on its own.
std::vector<std::vector<float>> alone(const Model& model, const Script& s, DType kv) {
  auto session = Session::create(model, s.condition, 1, kv);
  EXPECT_TRUE(session.ok()) << session.status().message();
  std::vector<std::vector<float>> logits;
  auto first = session->begin(s.prompt);
  EXPECT_TRUE(first.ok());
  logits.emplace_back(first->begin(), first->end());
  for (int32_t t : s.tokens) {
    auto next = session->step(t);
    EXPECT_TRUE(next.ok());
    logits.emplace_back(next->begin(), next->end());
  }
  return logits;
}

// The same sequences stepped together: sequence i begins at batch step join[i] and then takes one
// token per batch step until its tokens run out.
std::vector<std::vector<std::vector<float>>> batched(const Model& model, const std::vector<Script>& all, DType kv,
                                                     int threads) {
  std::vector<Session> sessions;
  std::vector<std::vector<std::vector<float>>> logits(all.size());
  std::vector<size_t> fed(all.size(), 0);
  std::map<int, std::shared_ptr<const ConditionKV>> condition_of;
  for (const Script& s : all) {
    std::shared_ptr<const ConditionKV>& kv_of = condition_of[s.condition_group];
    if (!kv_of) {
      auto encoded = encode_condition_kv(model, s.condition, threads);
      EXPECT_TRUE(encoded.ok());
      kv_of = *encoded;
    }
    auto session = Session::create(model, kv_of, threads, kv);
    EXPECT_TRUE(session.ok());
    sessions.push_back(std::move(*session));
  }
  for (int step = 0;; ++step) {
    std::vector<Session*> live;
    std::vector<int32_t> tokens;
    bool pending = false;
    for (size_t i = 0; i < all.size(); ++i) {
      if (step == all[i].join) {
        auto first = sessions[i].begin(all[i].prompt);
        EXPECT_TRUE(first.ok());
        logits[i].emplace_back(first->begin(), first->end());
      } else if (step > all[i].join && fed[i] < all[i].tokens.size()) {
        live.push_back(&sessions[i]);
        tokens.push_back(all[i].tokens[fed[i]++]);
      }
      pending = pending || step < all[i].join || fed[i] < all[i].tokens.size();
    }
    if (!live.empty()) {
      const Status status = Session::step_batch(live, tokens);
      EXPECT_TRUE(status.ok()) << status.message();
      for (Session* s : live) {
        const size_t i = size_t(s - sessions.data());
        logits[i].emplace_back(s->logits().begin(), s->logits().end());
      }
    }
    if (!pending) break;
  }
  return logits;
}

void expect_batch_equals_alone(const Model& model, const ModelConfig& config, const std::vector<DType>& kv_dtypes,
                               const std::vector<int>& thread_counts, const std::string& what) {
  const std::vector<Script> all = scripts(config, 7);
  for (DType kv : kv_dtypes) {
    std::vector<std::vector<std::vector<float>>> want;
    for (const Script& s : all) want.push_back(alone(model, s, kv));
    for (int threads : thread_counts) {
      const auto got = batched(model, all, kv, threads);
      for (size_t i = 0; i < all.size(); ++i) {
        ASSERT_EQ(got[i].size(), want[i].size()) << what;
        for (size_t p = 0; p < want[i].size(); ++p)
          ASSERT_EQ(got[i][p], want[i][p]) << what << ", KV " << dtype_name(kv) << ", " << threads
                                           << " threads: sequence " << i << " after token " << p;
      }
    }
  }
}

TEST(BatchedStep, EachSequenceDecodesAsAlone) {
  testing_util::TempDir dir;
  ModelConfig wide = testing_util::blocked_tiny_config();
  // Wide enough that every product splits its rows between threads.
  wide.decoder.n_embd = 128;
  wide.decoder.n_head = 4;
  wide.decoder.head_size = 32;
  wide.decoder.intermediate_size = 256;
  // Every dtype with f32 and f16 KV on one thread; the wide model (heads of 32, which a q8_0 KV
  // cache needs) with f32 and q8_0 KV on 3 threads, more than the
  // cores here, which is slow (each of the many small parallel regions waits for a core).
  for (DType dtype : {DType::f32, DType::f16, DType::bf16, DType::q8_0}) {
    for (const bool is_wide : {false, true}) {
      const ModelConfig& config = is_wide ? wide : testing_util::blocked_tiny_config();
      const std::string name = std::string(is_wide ? "wide " : "tiny ") + dtype_name(dtype);
      const std::string path = dir.file(name + ".mmw");
      ASSERT_TRUE(write_random_weights(path, config, RandomInit{3}, dtype, "{}").ok());
      auto loaded = load_model(path);
      ASSERT_TRUE(loaded.ok()) << loaded.status().message();
      if (is_wide) expect_batch_equals_alone(loaded->model, config, {DType::f32, DType::q8_0}, {3}, name);
      else expect_batch_equals_alone(loaded->model, config, {DType::f32, DType::f16}, {1}, name);
    }
  }
}

TEST(BatchedStep, BadBatchesChangeNoSession) {
  const ModelConfig config = testing_util::blocked_tiny_config();
  testing_util::TempDir dir;
  ASSERT_TRUE(write_random_weights(dir.file("m.mmw"), config, RandomInit{3}, DType::f32, "{}").ok());
  auto loaded = load_model(dir.file("m.mmw"));
  ASSERT_TRUE(loaded.ok());
  const Condition cond = random_condition(config.decoder.n_embd, 9, 1);
  auto a = Session::create(loaded->model, cond, 1);
  auto b = Session::create(loaded->model, cond, 1);
  ASSERT_TRUE(a.ok() && b.ok());
  const std::vector<int32_t> bos{config.vocab.bos};
  ASSERT_TRUE(a->begin(bos).ok());
  std::vector<Session*> both{&*a, &*b};
  // b has not begun; a token out of range; a session twice; counts that differ.
  EXPECT_FALSE(Session::step_batch(both, std::vector<int32_t>{1, 2}).ok());
  ASSERT_TRUE(b->begin(bos).ok());
  EXPECT_FALSE(Session::step_batch(both, std::vector<int32_t>{1, config.decoder.vocab_size}).ok());
  std::vector<Session*> twice{&*a, &*a};
  EXPECT_FALSE(Session::step_batch(twice, std::vector<int32_t>{1, 2}).ok());
  EXPECT_FALSE(Session::step_batch(both, std::vector<int32_t>{1}).ok());
  EXPECT_EQ(a->n_tokens(), 1);
  EXPECT_EQ(b->n_tokens(), 1);
  EXPECT_TRUE(Session::step_batch(both, std::vector<int32_t>{1, 2}).ok());
  EXPECT_EQ(a->n_tokens(), 2);
  EXPECT_EQ(b->tokens().back(), 2);
}

}  // namespace
}  // namespace mm
