// run_bench on a tiny model: every figure is filled in and consistent (the roofline is the best
// round against the best bandwidth of the run), with and without bandwidth passes between rounds.
#include <gtest/gtest.h>

#include <cstdint>
#include <vector>

#include "../mesh/test_util.h"
#include "model_test_util.h"
#include "meshmosaic/kernels/bandwidth.h"
#include "meshmosaic/kernels/kernels.h"
#include "meshmosaic/model/bench.h"
#include "meshmosaic/weights/writer.h"

namespace mm {
namespace {

TEST(ReadBandwidth, OverExistingMemory) {
  std::vector<float> buf(1 << 22, 1.0f);  // 16 MiB
  EXPECT_GT(kernels::measure_read_bandwidth_of(buf.data(), buf.size() * sizeof(float), 2), 0.0);
  // An unaligned start is rounded up, and less than one 4 KiB block after it reads nothing.
  EXPECT_GT(kernels::measure_read_bandwidth_of(reinterpret_cast<const char*>(buf.data()) + 1, 1 << 20, 1), 0.0);
  EXPECT_EQ(kernels::measure_read_bandwidth_of(buf.data(), 4095, 1), 0.0);
  EXPECT_GT(kernels::measure_read_bandwidth(size_t(1) << 20, 2, 1), 0.0);
}

// Any bit pattern is read (weights included): the sums wrap, in every form and across passes,
// without a signed overflow (the sanitizer build fails on one). One pass sums to 2047 · 2^20, just
// under 2^31, so two passes' sum does not fit an int32.
TEST(ReadBandwidth, LargeSumsWrapWithoutOverflow) {
  std::vector<int32_t> buf(1 << 20, 2047);  // 4 MiB
  for (const kernels::Isa isa : {kernels::Isa::portable, kernels::Isa::avx2, kernels::Isa::avx512}) {
    kernels::set_isa(isa);  // clamped to what the CPU has
    EXPECT_GT(kernels::measure_read_bandwidth_of(buf.data(), buf.size() * sizeof(int32_t), 2, 3), 0.0);
  }
  kernels::set_isa(kernels::best_isa());
}

BenchOptions tiny_options(const std::string& path) {
  BenchOptions o;
  o.model_path = path;
  o.n_threads = 2;
  o.decode_steps = 18;  // whole rounds of 9: the best round is at least the mean
  o.n_points = 256;
  o.bandwidth_gib = 0.01;
  return o;
}

void expect_filled(const BenchResult& r) {
  EXPECT_GT(r.encoder_seconds, 0.0);
  EXPECT_GT(r.prefill_tokens_per_s, 0.0);
  EXPECT_GT(r.read_bandwidth, 0.0);
  EXPECT_GT(r.peak_rss_bytes, 0);
  for (const DecodeFigure* f : {&r.short_ctx, &r.mid_ctx, &r.full_ctx}) {
    EXPECT_GT(f->context, 0);
    EXPECT_GT(f->tokens_per_s, 0.0);
    EXPECT_GE(f->best_round_tokens_per_s, f->tokens_per_s * (1 - 1e-9));
    EXPECT_GT(f->bytes_per_token, r.weight_bytes_per_token);  // the KV cache is read too
    // Best round against the best bandwidth seen anywhere in the run.
    EXPECT_NEAR(f->roofline_fraction, f->best_round_tokens_per_s * f->bytes_per_token / r.read_bandwidth, 1e-9);
    EXPECT_GE(r.read_bandwidth, f->bandwidth_max);
  }
  EXPECT_LT(r.short_ctx.context, r.mid_ctx.context);
  EXPECT_LT(r.mid_ctx.context, r.full_ctx.context);
}

TEST(Bench, FiguresOfATinyModel) {
  testing_util::TempDir dir;
  const std::string path = dir.file("tiny.mmw");
  ASSERT_TRUE(write_random_weights(path, *preset_config("tiny"), RandomInit{1}, DType::f32, "{}").ok());

  auto plain = run_bench(tiny_options(path));
  ASSERT_TRUE(plain.ok()) << plain.status().message();
  expect_filled(*plain);
  EXPECT_FALSE(plain->bandwidth_interleaved);  // far below 1 GiB
  EXPECT_EQ(plain->short_ctx.bandwidth_max, 0.0);

  BenchOptions o = tiny_options(path);
  o.interleave_min_bytes = 0;
  auto interleaved = run_bench(o);
  ASSERT_TRUE(interleaved.ok()) << interleaved.status().message();
  expect_filled(*interleaved);
  EXPECT_TRUE(interleaved->bandwidth_interleaved);
  for (const DecodeFigure* f : {&interleaved->short_ctx, &interleaved->mid_ctx, &interleaved->full_ctx}) {
    EXPECT_GT(f->bandwidth_min, 0.0);
    EXPECT_LE(f->bandwidth_min, f->bandwidth_max);
  }
  EXPECT_NE(interleaved->to_table().find("passes over the model file"), std::string::npos);
}

// The dtype is reported and the bytes per token follow it: bf16 matrices are half of f32,
// q8_0 matrices 34/128 (norms stay f32 in both).
TEST(Bench, ReportsTheWeightsDtypeAndItsBytes) {
  testing_util::TempDir dir;
  double f32_bytes = 0.0;
  for (DType dtype : {DType::f32, DType::bf16, DType::q8_0}) {
    const std::string path = dir.file(std::string(dtype_name(dtype)) + ".mmw");
    ASSERT_TRUE(write_random_weights(path, testing_util::blocked_tiny_config(), RandomInit{1}, dtype, "{}").ok());
    BenchOptions o = tiny_options(path);
    o.decode_steps = 9;
    o.full_window = false;
    auto r = run_bench(o);
    ASSERT_TRUE(r.ok()) << r.status().message();
    EXPECT_EQ(r->weights_dtype, dtype_name(dtype));
    EXPECT_EQ(r->kv_dtype, "f32");
    EXPECT_NE(r->to_table().find(std::string("weights ") + dtype_name(dtype)), std::string::npos);
    if (dtype == DType::f32) f32_bytes = r->weight_bytes_per_token;
    const double ratio = r->weight_bytes_per_token / f32_bytes;
    if (dtype == DType::bf16) {
      EXPECT_GT(ratio, 0.5);
      EXPECT_LT(ratio, 0.52);
    }
    if (dtype == DType::q8_0) {
      EXPECT_GT(ratio, 34.0 / 128);
      EXPECT_LT(ratio, 34.0 / 128 + 0.02);
    }
  }
}

TEST(Bench, OptionErrors) {
  testing_util::TempDir dir;
  const std::string path = dir.file("tiny.mmw");
  ASSERT_TRUE(write_random_weights(path, *preset_config("tiny"), RandomInit{1}, DType::f32, "{}").ok());
  BenchOptions o = tiny_options(path);
  o.decode_steps = 0;
  EXPECT_FALSE(run_bench(o).ok());
  o = tiny_options(path);
  o.prefill_tokens = 1 << 20;
  EXPECT_FALSE(run_bench(o).ok());
  o = tiny_options(dir.file("missing.mmw"));
  auto missing = run_bench(o);
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.status().message().find("missing.mmw"), std::string::npos);
}

}  // namespace
}  // namespace mm
