// 64-byte aligned arrays (kernels.h, "buffers"): large blocks straight from mmap.
#include <sys/mman.h>

#include <new>

#include "meshmosaic/kernels/kernels.h"

namespace mm::kernels {

void* aligned_allocate(size_t bytes) {
  if (bytes < kMappedBytes) return ::operator new(bytes, std::align_val_t(64));
  void* p = mmap(nullptr, bytes, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (p == MAP_FAILED) throw std::bad_alloc();
  return p;  // page-aligned
}

void aligned_free(void* p, size_t bytes) {
  if (p == nullptr) return;
  if (bytes < kMappedBytes) {
    ::operator delete(p, std::align_val_t(64));
  } else {
    munmap(p, bytes);
  }
}

}  // namespace mm::kernels
