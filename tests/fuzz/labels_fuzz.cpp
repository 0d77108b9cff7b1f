// The labels reader (`--segment labels:FILE`) on untrusted bytes, against a fixed 8-face mesh.
// The reader takes a path, so each input goes through a file of this process's own.
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "fuzz_budget.h"
#include "meshmosaic/mesh/io.h"
#include "meshmosaic/pipeline/segment.h"

namespace {

std::string g_path;
mm::Mesh g_mesh;

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  const char* dir = std::getenv("TMPDIR");
  g_path = std::string(dir ? dir : "/tmp") + "/mm_fuzz_labels_" + std::to_string(::getpid()) + ".txt";
  // A 2 x 2 grid of quads, two triangles each: (9 vertices), (8 faces).
  for (int i = 0; i < 9; ++i) g_mesh.vertices.emplace_back(i % 3, i / 3, 0.0);
  for (int y = 0; y < 2; ++y)
    for (int x = 0; x < 2; ++x) {
      const int32_t a = y * 3 + x, b = a + 1, c = a + 3, d = c + 1;
      g_mesh.faces.push_back({a, b, d});
      g_mesh.faces.push_back({a, d, c});
    }
  mm::fuzz::install_hooks();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  std::FILE* file = std::fopen(g_path.c_str(), "wb");
  if (!file) std::abort();
  if (size && std::fwrite(data, 1, size, file) != size) std::abort();
  std::fclose(file);
  mm::fuzz::PeakScope scope;
  {
    mm::SegmentOptions options;
    options.mode = mm::SegmentMode::labels;
    options.labels_path = g_path;
    auto seg = mm::segment_mesh(g_mesh, options);
    if (!seg.ok()) {
      mm::fuzz::check_message(seg.status().message());
    } else if (seg->labels.size() != g_mesh.faces.size()) {
      std::abort();
    }
  }
  mm::fuzz::check_budget("labels reading", scope.growth(), size, mm::kReadBudgetPerByte, mm::kReadBudgetSlack);
  std::remove(g_path.c_str());
  return 0;
}
