// load_model: f32 tensors are used from the mapping, other dtypes widened once at load; a model
// stored as f16 / bf16 / q8_0 computes exactly what the same values given as f32 compute.
#include <gtest/gtest.h>

#include <vector>

#include "../mesh/test_util.h"
#include "meshmosaic/core/random.h"
#include "meshmosaic/model/loader.h"
#include "meshmosaic/model/session.h"
#include "meshmosaic/weights/writer.h"

namespace mm {
namespace {

std::vector<float> first_logits(const Model& model, const ModelConfig& config) {
  Condition cond;
  cond.n_tokens = 5;
  cond.n_embd = config.decoder.n_embd;
  cond.data.resize(size_t(cond.n_tokens) * cond.n_embd);
  Rng rng(3);
  for (float& v : cond.data) v = float(rng.uniform() * 2 - 1);
  auto session = Session::create(model, cond, 1);
  EXPECT_TRUE(session.ok()) << session.status().message();
  const std::vector<int32_t> prompt = {config.vocab.bos, 7, 4672, 11};
  auto logits = session->begin(prompt);
  EXPECT_TRUE(logits.ok()) << logits.status().message();
  return logits.ok() ? std::vector<float>(logits->begin(), logits->end()) : std::vector<float>{};
}

TEST(LoadModel, NarrowDtypesAreWidenedToTheStoredValues) {
  testing_util::TempDir dir;
  const ModelConfig config = *preset_config("tiny");
  for (DType dtype : {DType::f32, DType::f16, DType::bf16, DType::q8_0}) {
    SCOPED_TRACE(dtype_name(dtype));
    const std::string path = dir.file(std::string(dtype_name(dtype)) + ".mmw");
    ASSERT_TRUE(write_random_weights(path, config, RandomInit{5}, dtype, "{}").ok());
    auto loaded = load_model(path);
    ASSERT_TRUE(loaded.ok()) << loaded.status().message();
    // f32 files are bound in place; every other file widens each tensor stored narrower.
    size_t narrow = 0;
    for (const TensorView& t : loaded->file.tensors()) narrow += t.dtype != DType::f32;
    EXPECT_EQ(loaded->widened.size(), narrow);
    // (q8_0 keeps rows that are not whole 32-value blocks in f32; the tiny model has none that are.)
    if (dtype == DType::f16 || dtype == DType::bf16) {
      EXPECT_GT(narrow, 0u);
    }

    // The same stored values as an in-memory f32 model.
    TensorMap values;
    for (const TensorView& t : loaded->file.tensors())
      values.tensors[std::string(t.name)] = {std::vector<int64_t>(t.shape.begin(), t.shape.end()), t.to_f32()};
    auto bound = bind_weights(config, values);
    ASSERT_TRUE(bound.ok()) << bound.status().message();
    auto reference = Model::create(config, *bound);
    ASSERT_TRUE(reference.ok());
    const std::vector<float> got = first_logits(loaded->model, config), want = first_logits(*reference, config);
    ASSERT_EQ(got.size(), size_t(config.decoder.vocab_size));
    EXPECT_EQ(got, want);
  }
}

}  // namespace
}  // namespace mm
