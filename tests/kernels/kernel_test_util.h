// Shared by the kernel suites: seeded random vectors and a fixture that runs a test once per
// instruction set (skipped where the CPU lacks it).
#pragma once

#include <gtest/gtest.h>

#include <vector>

#include "meshmosaic/core/random.h"
#include "meshmosaic/kernels/kernels.h"

namespace mm::kernels::testing_util {

inline std::vector<float> random_vec(size_t n, uint64_t seed, float scale = 1.0f) {
  Rng rng(seed);
  std::vector<float> v(n);
  for (auto& x : v) x = static_cast<float>((rng.uniform() * 2.0 - 1.0) * scale);
  return v;
}

class IsaTest : public ::testing::TestWithParam<Isa> {
 protected:
  void SetUp() override {
    if (static_cast<int>(GetParam()) > static_cast<int>(best_isa())) GTEST_SKIP() << "CPU lacks " << isa_name(GetParam());
    set_isa(GetParam());
  }
  void TearDown() override { set_isa(best_isa()); }
};

}  // namespace mm::kernels::testing_util
