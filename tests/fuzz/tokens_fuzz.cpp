// The token decoder on untrusted ids: token text -> ids -> triangles -> DeepMesh's
// post-processing (merge, unique faces, orientation fix).
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "fuzz_budget.h"
#include "meshmosaic/mesh/io.h"
#include "meshmosaic/tokenizer/detokenizer.h"
#include "meshmosaic/tokenizer/token_io.h"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  mm::fuzz::install_hooks();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  mm::fuzz::PeakScope scope;
  {
    auto tokens = mm::parse_tokens(text, "input");
    if (!tokens.ok()) {
      mm::fuzz::check_message(tokens.status().message());
    } else {
      const mm::Detokenized decoded = mm::decode_stream(*tokens);
      if (decoded.corners.size() != 3 * decoded.n_faces()) std::abort();
      const mm::PostprocessedMesh post = mm::postprocess_decoded(decoded.soup());
      if (post.face_source.size() != post.mesh.faces.size()) std::abort();
      for (const mm::Face& f : post.mesh.faces)
        for (int32_t i : f)
          if (i < 0 || static_cast<size_t>(i) >= post.mesh.vertices.size()) std::abort();
    }
  }
  // A token takes at least two bytes of text and yields at most one face.
  mm::fuzz::check_budget("token decoding", scope.growth(), size, 256, mm::kReadBudgetSlack);
  return 0;
}
