// One mesh reader on the bytes of one input: read_mesh_data never crashes, hangs or leaks, keeps
// the memory budget, and either fails with a clean message or returns a mesh whose faces index
// its vertices and whose coordinates are finite.
#pragma once

#include <cstdint>
#include <cstdlib>
#include <string>
#include <string_view>

#include "fuzz_budget.h"
#include "meshmosaic/mesh/io.h"

namespace mm::fuzz {

inline int read_mesh_input(const uint8_t* data, size_t size, MeshFormat format, uint64_t per_byte) {
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  PeakScope scope;
  {
    auto mesh = read_mesh_data(bytes, format, "input");
    if (!mesh.ok()) {
      check_message(mesh.status().message());
    } else {
      for (const Vec3& v : mesh->vertices)
        if (!v.allFinite()) std::abort();
      for (const Face& f : mesh->faces)
        for (int32_t i : f)
          if (i < 0 || static_cast<size_t>(i) >= mesh->vertices.size()) std::abort();
    }
  }
  check_budget("read_mesh_data", scope.growth(), size, per_byte, kReadBudgetSlack);
  return 0;
}

}  // namespace mm::fuzz

#define MM_MESH_FUZZ_TARGET(format, per_byte)                                      \
  extern "C" int LLVMFuzzerInitialize(int*, char***) {                             \
    mm::fuzz::install_hooks();                                                     \
    return 0;                                                                      \
  }                                                                                \
  extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {        \
    return mm::fuzz::read_mesh_input(data, size, format, per_byte);                \
  }
