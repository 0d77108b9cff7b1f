// What the pipeline asks of a model for one patch, and the two ways it can be answered: the
// network (model-backed, see pipeline/model_generator.h) or the oracle self-test, which returns the
// tokenizer's tokens of the patch's own input faces and so exercises every stage but the network.
#pragma once

#include <cstdint>
#include <functional>
#include <span>
#include <memory>
#include <string>
#include <vector>

#include "meshmosaic/core/status.h"
#include "meshmosaic/mesh/mesh.h"
#include "meshmosaic/model/patch_engine.h"
#include "meshmosaic/tokenizer/vocab.h"

namespace mm {

// One patch asked of the engine, and its results: the engine's own types (PatchInputs,
// PatchSampling, PatchOutput, StopReason), so nothing is translated on the way.
struct PatchRequest {
  std::vector<float> local_points;   // (n_points, 6): x y z nx ny nz in the model's point frame
  std::vector<float> global_points;  // (n_points, 6), or empty
  std::vector<Token> boundary_tokens;
  PatchSampling sampling;            // temperature, grammar, budget, interrupt hook (the seed: below)
  int candidates = 1;                // best of N: sequences sampled for the patch
  int max_attempts = 1;              // per candidate: 1 + retries
  // Sets what differs per attempt in a copy of `sampling` (its seed, a candidate's temperature).
  std::function<void(int candidate, int attempt, PatchSampling& sampling)> vary;
  // Whether an attempt is kept (false: a retry, while attempts remain); called for every
  // attempt, the last included (PatchJob::accept). Optional.
  std::function<bool(int candidate, const PatchOutput&)> accept;
  const Mesh* patch_local = nullptr;  // the patch's input faces in the local frame (oracle only)

  // The engine's view of the clouds and boundary; points into this request.
  PatchInputs inputs() const;
  // The request as the engine takes it; points into this request.
  PatchJob job() const;
};
using PatchResult = PatchOutput;  // tokens without prompt, BOS or EOS; stop; prompt size; attempts; seconds

class PatchGenerator {
 public:
  virtual ~PatchGenerator() = default;
  // Every candidate of every request: result[r][c]. At most max_sequences sequences decode at
  // once; the results do not depend on it (generate_patches).
  virtual Result<std::vector<std::vector<PatchResult>>> generate(std::span<const PatchRequest> requests,
                                                                 int max_sequences) = 0;
  // What the generator needs, so the pipeline can skip work it does not.
  virtual int points_per_cloud() const = 0;       // 0: no point clouds
  virtual bool wants_global_points() const = 0;
  virtual bool global_points_in_patch_frame() const = 0;  // config `global_frame` == "patch"
  virtual bool decode_swaps_xz() const = 0;       // DeepMesh's sample.py convention
  virtual int max_boundary_faces() const = 0;
  // Mean input faces per patch the model is made for (patch_faces_for_window of its window).
  virtual int patch_faces() const = 0;
  // Memory of one decoding sequence of at most max_tokens tokens, and of one patch's condition
  // (the up-front check of a batch); 0 for generators without a network.
  virtual uint64_t sequence_bytes(int64_t max_tokens) const = 0;
  virtual uint64_t condition_bytes() const = 0;
  virtual std::string description() const = 0;
};

// Returns the tokenizer's tokens of request.patch_local (A.5 in the given frame), cut to the
// budget. Needs no model; its limits are those of the model it stands in for (DeepMesh).
std::unique_ptr<PatchGenerator> make_oracle_generator();

}  // namespace mm
