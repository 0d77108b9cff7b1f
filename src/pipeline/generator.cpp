#include "meshmosaic/pipeline/generator.h"

#include <chrono>

#include "meshmosaic/pipeline/segment.h"
#include "meshmosaic/tokenizer/serializer.h"

namespace mm {

PatchInputs PatchRequest::inputs() const {
  constexpr int64_t kColumns = 6;
  PatchInputs in;
  in.local_points = local_points.data();
  in.n_local = static_cast<int64_t>(local_points.size()) / kColumns;
  if (!global_points.empty()) {
    in.global_points = global_points.data();
    in.n_global = static_cast<int64_t>(global_points.size()) / kColumns;
  }
  in.boundary_tokens = boundary_tokens;
  return in;
}

PatchJob PatchRequest::job() const {
  PatchJob job;
  job.inputs = inputs();
  job.candidates = candidates;
  job.max_attempts = max_attempts;
  job.sampling = [this](int candidate, int attempt) {
    PatchSampling s = sampling;
    if (vary) vary(candidate, attempt, s);
    return s;
  };
  job.accept = accept;
  return job;
}

namespace {

class OracleGenerator final : public PatchGenerator {
 public:
  Result<std::vector<std::vector<PatchResult>>> generate(std::span<const PatchRequest> requests, int) override {
    std::vector<std::vector<PatchResult>> out;
    for (const PatchRequest& request : requests) {
      std::vector<PatchResult>& candidates = out.emplace_back();
      for (int c = 0; c < request.candidates; ++c) {
        // The oracle's answer is the same at every attempt; a rejected one is retried as a
        // model's would be, for the counts.
        MM_ASSIGN_OR_RETURN(PatchResult result, tokens_of(request));
        bool kept = !request.accept || request.accept(c, result);
        while (!kept && result.attempts < request.max_attempts) {
          ++result.attempts;
          kept = request.accept(c, result);
        }
        candidates.push_back(std::move(result));
      }
    }
    return out;
  }

  int points_per_cloud() const override { return 0; }
  bool wants_global_points() const override { return false; }
  bool global_points_in_patch_frame() const override { return false; }
  bool decode_swaps_xz() const override { return false; }
  int max_boundary_faces() const override { return stands_in_for_.extensions.max_boundary_faces; }
  int patch_faces() const override { return patch_faces_for_window(stands_in_for_.decoder.window); }
  uint64_t sequence_bytes(int64_t) const override { return 0; }
  uint64_t condition_bytes() const override { return 0; }
  std::string description() const override { return "oracle (tokenizer self-test, no network)"; }

 private:
  static Result<PatchResult> tokens_of(const PatchRequest& request) {
    const auto start = std::chrono::steady_clock::now();
    if (!request.patch_local) return internal_error("oracle generation needs the patch's faces");
    MM_ASSIGN_OR_RETURN(Tokenization tokenization, tokenize(*request.patch_local, TokenizeMode::in_frame));
    PatchResult result;
    result.tokens = std::move(tokenization.serialization.tokens);
    result.stop = StopReason::eos;
    result.prompt_tokens = static_cast<int64_t>(request.boundary_tokens.size()) + 1;
    const int64_t budget = request.sampling.max_new_tokens;
    if (budget > 0 && result.tokens.size() > static_cast<size_t>(budget)) {
      result.tokens.resize(budget);
      result.stop = StopReason::budget;
    }
    result.decode_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return result;
  }

  const ModelConfig stands_in_for_ = *preset_config("deepmesh-0.5b");
};

}  // namespace

std::unique_ptr<PatchGenerator> make_oracle_generator() { return std::make_unique<OracleGenerator>(); }

}  // namespace mm
