// load_model: every tensor is used from the mapping in its stored dtype (nothing widened or
// copied); a model stored as f16 / bf16 computes bit for bit what the same values given as f32
// compute (bf16 close to it where vdpbf16ps runs), a q8_0 model close to it; files the kernels
// cannot run are refused at load.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <type_traits>
#include <vector>

#include "../mesh/test_util.h"
#include "model_test_util.h"
#include "meshmosaic/core/random.h"
#include "meshmosaic/kernels/kernels.h"
#include "meshmosaic/model/loader.h"
#include "meshmosaic/model/session.h"
#include "meshmosaic/weights/writer.h"

namespace mm {
namespace {

// load_model validates the file's config once, while Weights::open reads it; binding and the
// model take that ValidConfig and cannot be handed an unchecked one.
static_assert(!std::is_invocable_v<decltype(&Model::create), const ModelConfig&, ModelWeights>);
static_assert(std::is_invocable_v<decltype(&Model::create), const ValidConfig&, ModelWeights>);

// Logits after a 4-token prompt (batched prefill), then after each of 6 single steps.
std::vector<std::vector<float>> run_logits(const Model& model, const ModelConfig& config) {
  Condition cond;
  cond.n_tokens = 5;
  cond.n_embd = config.decoder.n_embd;
  cond.data.resize(size_t(cond.n_tokens) * cond.n_embd);
  Rng rng(3);
  for (float& v : cond.data) v = float(rng.uniform() * 2 - 1);
  std::vector<std::vector<float>> out;
  auto session = Session::create(model, cond, 2);
  EXPECT_TRUE(session.ok()) << session.status().message();
  if (!session.ok()) return out;
  const std::vector<int32_t> prompt = {config.vocab.bos, 7, 4672, 11};
  auto logits = session->begin(prompt);
  EXPECT_TRUE(logits.ok()) << logits.status().message();
  if (!logits.ok()) return out;
  out.emplace_back(logits->begin(), logits->end());
  for (int32_t t : {5, 64, 600, 4000, 3, 12}) {
    logits = session->step(t);
    EXPECT_TRUE(logits.ok()) << logits.status().message();
    if (!logits.ok()) return out;
    out.emplace_back(logits->begin(), logits->end());
  }
  return out;
}

bool points_into(const kernels::Matrix& m, const Weights& file) {
  for (const TensorView& t : file.tensors()) {
    if (t.data == m.data) return t.dtype == m.dtype;
  }
  return false;
}

TEST(LoadModel, ComputesInTheStoredDtype) {
  testing_util::TempDir dir;
  const ModelConfig config = testing_util::blocked_tiny_config();
  for (DType dtype : {DType::f32, DType::f16, DType::bf16, DType::q8_0}) {
    SCOPED_TRACE(dtype_name(dtype));
    const std::string path = dir.file(std::string(dtype_name(dtype)) + ".mmw");
    ASSERT_TRUE(write_random_weights(path, config, RandomInit{5}, dtype, "{}").ok());
    auto loaded = load_model(path);
    ASSERT_TRUE(loaded.ok()) << loaded.status().message();
    // The views are the file's tensors, in their dtype.
    const ModelWeights& w = loaded->model.weights();
    EXPECT_TRUE(points_into(w.decoder.wte, loaded->file));
    EXPECT_TRUE(points_into(w.decoder.levels[0].pre[0].mlp_w1, loaded->file));
    EXPECT_TRUE(points_into(w.encoder.blocks[0].c_qkv, loaded->file));
    EXPECT_EQ(w.decoder.lm_head.dtype, dtype);

    // The same stored values as an in-memory f32 model.
    TensorMap values;
    for (const TensorView& t : loaded->file.tensors())
      values.tensors[std::string(t.name)] = {std::vector<int64_t>(t.shape.begin(), t.shape.end()), t.to_f32()};
    const ValidConfig valid = testing_util::valid(config);
    auto bound = bind_weights(valid, values);
    ASSERT_TRUE(bound.ok()) << bound.status().message();
    auto reference = Model::create(valid, *bound);
    ASSERT_TRUE(reference.ok());
    const auto got = run_logits(loaded->model, config), want = run_logits(*reference, config);
    ASSERT_EQ(got.size(), want.size());
    // vdpbf16ps reads the activations rounded to bf16; the widening kernels of lower ISAs are
    // exact, and are checked here too.
    const bool bf16_dot = dtype == DType::bf16 && kernels::best_isa() == kernels::Isa::avx512_bf16;
    if (bf16_dot) {
      kernels::set_isa(kernels::Isa::avx512);
      EXPECT_EQ(run_logits(loaded->model, config), want) << "bf16 widened on avx512";
      kernels::set_isa(kernels::best_isa());
    }
    for (size_t s = 0; s < got.size(); ++s) {
      ASSERT_EQ(got[s].size(), size_t(config.decoder.vocab_size));
      if (dtype != DType::q8_0 && !bf16_dot) {
        EXPECT_EQ(got[s], want[s]) << "step " << s;
        continue;
      }
      // q8_0 decoding quantizes the activations, bf16 on avx512_bf16 rounds them: close, not equal.
      float scale = 0.0f, diff = 0.0f;
      for (size_t i = 0; i < got[s].size(); ++i) {
        scale = std::max(scale, std::fabs(want[s][i]));
        diff = std::max(diff, std::fabs(got[s][i] - want[s][i]));
      }
      EXPECT_GT(diff, 0.0f) << "step " << s;
      EXPECT_LT(diff, 0.05f * scale) << "step " << s;
    }
  }
}

TEST(LoadModel, RefusesANonFiniteQ8Scale) {
  testing_util::TempDir dir;
  const ModelConfig config = testing_util::blocked_tiny_config();
  const std::string path = dir.file("nan.mmw");
  ASSERT_TRUE(write_random_weights(path, config, RandomInit{5}, DType::q8_0, "{}").ok());
  uint64_t offset = 0;  // of the first block of lm_head in the file
  {
    auto file = Weights::open(path);
    ASSERT_TRUE(file.ok());
    const TensorView* t = file->find("lm_head.weight");
    ASSERT_TRUE(t && t->dtype == DType::q8_0);
    // Where its first block is in the file: its 34 bytes are unique in a random model.
    std::ifstream in(path, std::ios::binary);
    std::vector<char> bytes((std::istreambuf_iterator<char>(in)), {});
    const char* block = static_cast<const char*>(t->data);
    auto it = std::search(bytes.begin(), bytes.end(), block, block + kQ8BlockBytes);
    ASSERT_NE(it, bytes.end());
    offset = uint64_t(it - bytes.begin());
  }
  for (uint16_t bad : {uint16_t(0x7e00), uint16_t(0x7c00), uint16_t(0xfc00)}) {  // NaN, +inf, −inf
    std::fstream f(path, std::ios::binary | std::ios::in | std::ios::out);
    f.seekp(std::streamoff(offset));
    f.write(reinterpret_cast<const char*>(&bad), 2);
    f.close();
    auto loaded = load_model(path);
    ASSERT_FALSE(loaded.ok());
    EXPECT_EQ(loaded.status().code(), ErrorCode::model);
    EXPECT_NE(loaded.status().message().find(path), std::string::npos) << loaded.status().message();
    EXPECT_NE(loaded.status().message().find("lm_head.weight': q8_0 block 0 has a non-finite scale"), std::string::npos)
        << loaded.status().message();
  }
}

TEST(LoadModel, RefusesAVectorThatIsNotF32) {
  testing_util::TempDir dir;
  const ModelConfig config = *preset_config("tiny");
  const std::string path = dir.file("norm16.mmw");
  std::vector<TensorRecord> records;
  for (const TensorSpec& s : expected_tensors(config)) {
    records.push_back({s.name, s.name == "transformer.ln_f.weight" ? DType::f16 : DType::f32, s.shape});
  }
  auto writer = MmwWriter::create(path, config, "{}", records);
  ASSERT_TRUE(writer.ok()) << writer.status().message();
  for (const TensorRecord& r : records) {
    std::vector<char> zeros(size_t(*tensor_bytes(r.dtype, r.shape)), 0);
    ASSERT_TRUE(writer->write_tensor(zeros.data(), zeros.size()).ok());
  }
  ASSERT_TRUE(writer->finish().ok());
  auto loaded = load_model(path);
  ASSERT_FALSE(loaded.ok());
  EXPECT_EQ(loaded.status().code(), ErrorCode::model);
  EXPECT_NE(loaded.status().message().find("transformer.ln_f.weight': dtype f16, but 1-D tensors"), std::string::npos)
      << loaded.status().message();
}

}  // namespace
}  // namespace mm
