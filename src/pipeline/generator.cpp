#include "meshmosaic/pipeline/generator.h"

#include <chrono>

#include "meshmosaic/tokenizer/serializer.h"

namespace mm {

const char* stop_reason_name(StopReason reason) {
  switch (reason) {
    case StopReason::eos: return "eos";
    case StopReason::budget: return "budget";
    case StopReason::no_token: return "no_token";
    case StopReason::decode_failure: return "decode_failure";
    case StopReason::interrupted: return "interrupted";
  }
  return "unknown";
}

namespace {

class OracleGenerator final : public PatchGenerator {
 public:
  Result<PatchResult> generate(const PatchRequest& request) override {
    const auto start = std::chrono::steady_clock::now();
    if (!request.patch_local) return internal_error("oracle generation needs the patch's faces");
    MM_ASSIGN_OR_RETURN(Tokenization tokenization, tokenize(*request.patch_local, TokenizeMode::in_frame));
    PatchResult result;
    result.tokens = std::move(tokenization.serialization.tokens);
    result.prompt_tokens = static_cast<int>(request.boundary_tokens.size()) + 1;
    if (request.max_tokens > 0 && result.tokens.size() > static_cast<size_t>(request.max_tokens)) {
      result.tokens.resize(request.max_tokens);
      result.stop = StopReason::budget;
    }
    result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return result;
  }
  int points_per_cloud() const override { return 0; }
  bool wants_global_points() const override { return false; }
  bool global_points_in_patch_frame() const override { return false; }
  bool decode_swaps_xz() const override { return false; }
  int max_boundary_faces() const override { return 512; }
  int patch_faces() const override { return 2000; }
  std::string description() const override { return "oracle (tokenizer self-test, no network)"; }
};

}  // namespace

std::unique_ptr<PatchGenerator> make_oracle_generator() { return std::make_unique<OracleGenerator>(); }

}  // namespace mm
