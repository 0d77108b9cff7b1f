// Shared by the fuzz targets: the memory budget for untrusted input (include/meshmosaic/mesh/io.h,
// docs/fuzzing.md), checked on every input. The sanitizer's allocation hooks count the bytes
// live on the heap; the peak while one input is read must stay within the target's budget.
#pragma once

#include <sanitizer/allocator_interface.h>

#include <atomic>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

namespace mm::fuzz {

inline std::atomic<int64_t> g_live{0};
inline std::atomic<int64_t> g_peak{0};

inline void on_malloc(const volatile void*, size_t size) {
  const int64_t now = g_live.fetch_add(static_cast<int64_t>(size), std::memory_order_relaxed) + static_cast<int64_t>(size);
  int64_t peak = g_peak.load(std::memory_order_relaxed);
  while (now > peak && !g_peak.compare_exchange_weak(peak, now, std::memory_order_relaxed)) {
  }
}

inline void on_free(const volatile void* ptr) {
  g_live.fetch_sub(static_cast<int64_t>(__sanitizer_get_allocated_size(const_cast<const void*>(ptr))),
                   std::memory_order_relaxed);
}

inline void install_hooks() { __sanitizer_install_malloc_and_free_hooks(on_malloc, on_free); }

// Measures the peak heap growth of one call, in bytes.
class PeakScope {
 public:
  PeakScope() : base_(g_live.load()) { g_peak.store(base_); }
  uint64_t growth() const {
    const int64_t grown = g_peak.load() - base_;
    return grown > 0 ? static_cast<uint64_t>(grown) : 0;
  }

 private:
  int64_t base_;
};

// Aborts (libFuzzer keeps the input) when `peak` exceeds per_byte * size + slack.
inline void check_budget(const char* what, uint64_t peak, size_t size, uint64_t per_byte, uint64_t slack) {
  const uint64_t limit = per_byte * size + slack;
  // MM_FUZZ_PEAKS=1: one line per input, to measure how close inputs come (docs/fuzzing.md).
  static const bool report = std::getenv("MM_FUZZ_PEAKS") != nullptr;
  if (report) std::fprintf(stderr, "peak %llu size %zu\n", static_cast<unsigned long long>(peak), size);
  if (peak > limit) {
    std::fprintf(stderr, "memory budget exceeded: %s allocated %llu bytes at its peak for a %zu-byte input "
                         "(budget %llu x size + %llu = %llu)\n",
                 what, static_cast<unsigned long long>(peak), size, static_cast<unsigned long long>(per_byte),
                 static_cast<unsigned long long>(slack), static_cast<unsigned long long>(limit));
    std::abort();
  }
}

// Every message is one line of printable text (control bytes from the input escaped).
inline void check_message(const std::string& message) {
  for (const char c : message) {
    const auto b = static_cast<unsigned char>(c);
    if (b < 0x20 || b == 0x7f) {
      std::fprintf(stderr, "error message holds control byte 0x%02x\n", b);
      std::abort();
    }
  }
}

}  // namespace mm::fuzz
