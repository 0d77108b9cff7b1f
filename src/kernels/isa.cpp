#if defined(__x86_64__) || defined(__i386__)
#include <cpuid.h>
#endif

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <new>

#include "internal.h"

namespace mm::kernels {

namespace {

#if defined(__x86_64__) || defined(__i386__)
// CPUID leaf 1, ECX bit 29 (clang's __builtin_cpu_supports does not know "f16c").
bool cpu_has_f16c() {
  unsigned eax = 0, ebx = 0, ecx = 0, edx = 0;
  return __get_cpuid(1, &eax, &ebx, &ecx, &edx) && (ecx & (1u << 29)) != 0;
}

// CPUID leaf 7: sub-leaf 0 ECX bit 11 is AVX512_VNNI, sub-leaf 1 EAX bit 5 is AVX512_BF16.
bool cpu_has_avx512_vnni_bf16() {
  unsigned eax = 0, ebx = 0, ecx = 0, edx = 0;
  if (!__get_cpuid_count(7, 0, &eax, &ebx, &ecx, &edx) || (ecx & (1u << 11)) == 0) return false;
  return __get_cpuid_count(7, 1, &eax, &ebx, &ecx, &edx) && (eax & (1u << 5)) != 0;
}
#endif

Isa detect_isa() {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_cpu_init();
  if (__builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl") &&
      __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("avx512bw")) {
    return cpu_has_avx512_vnni_bf16() ? Isa::avx512_bf16 : Isa::avx512;
  }
  if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma") && cpu_has_f16c()) {
    return Isa::avx2;
  }
#endif
  return Isa::portable;
}

Isa& isa_state() {
  static Isa isa = detect_isa();
  return isa;
}

}  // namespace

Isa best_isa() {
  static const Isa best = detect_isa();
  return best;
}

Isa active_isa() { return isa_state(); }

void set_isa(Isa isa) {
  isa_state() = static_cast<int>(isa) <= static_cast<int>(best_isa()) ? isa : best_isa();
}

const char* isa_name(Isa isa) {
  switch (isa) {
    case Isa::avx512_bf16: return "avx512_vnni_bf16";
    case Isa::avx512: return "avx512";
    case Isa::avx2: return "avx2";
    case Isa::portable: return "portable";
  }
  return "?";
}

bool isa_from_name(const char* name, Isa* isa) {
  for (Isa i : {Isa::portable, Isa::avx2, Isa::avx512, Isa::avx512_bf16}) {
    if (std::strcmp(name, isa_name(i)) == 0) {
      *isa = i;
      return true;
    }
  }
  return false;
}

namespace detail {

namespace {
struct ScratchSlot {
  AlignedArray<float> data;
  size_t size = 0;
};
constexpr int kScratchSlots = 6;
}  // namespace

float* thread_scratch(int slot, size_t n_floats) {
  thread_local ScratchSlot slots[kScratchSlots];
  ScratchSlot& s = slots[slot];
  if (s.size < n_floats) {
    // Round up so that slightly larger requests later do not reallocate.
    const size_t size = (n_floats + n_floats / 4 + 63) & ~size_t(63);
    s.data = aligned_array<float>(size);
    s.size = size;
  }
  return s.data.get();
}

float exp_scalar(float x) { return std::exp(x); }

}  // namespace detail
}  // namespace mm::kernels
