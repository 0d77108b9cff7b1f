// Writing .mmw files (weights-format/SPEC.md): a streaming writer, a whole-model writer and
// the deterministic random initialisation behind `meshmosaic-weights random`.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "meshmosaic/core/status.h"
#include "meshmosaic/arch/config.h"
#include "meshmosaic/arch/tensors.h"
#include "meshmosaic/kernels/dtype.h"

namespace mm {

struct TensorRecord {
  std::string name;
  DType dtype = DType::f32;
  std::vector<int64_t> shape;  // outer to inner
};

// Streams one file: the header is written by create(), then the tensors' bytes in order.
// The output is an AtomicFile (core/atomic_file.h) that finish() renames onto `path`; a writer
// destroyed before finish() (or after an error) removes it, so no partial output remains.
// It writes whatever tensor list it is given (tests use that to build files the loader must
// reject); write_weights() below produces exactly the set the config implies.
class MmwWriter {
 public:
  static Result<MmwWriter> create(const std::string& path, const ModelConfig& config, const std::string& provenance_json,
                                  std::vector<TensorRecord> tensors, uint32_t alignment = 64);
  MmwWriter(MmwWriter&&) noexcept;
  MmwWriter& operator=(MmwWriter&&) noexcept;
  ~MmwWriter();

  // The bytes of the next tensor; n must be its exact byte size.
  Status write_tensor(const void* bytes, uint64_t n);
  // After the last tensor: pads, closes, renames into place.
  Status finish();

  const std::vector<TensorRecord>& tensors() const;
  size_t next_tensor() const;  // index of the tensor write_tensor() expects

  struct Impl;

 private:
  explicit MmwWriter(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// The dtype a tensor is stored in when a model is written "in" `requested`: 1-D tensors stay
// f32; q8_0 only for 2-D tensors whose last dimension is a multiple of 32 (others f32).
DType storage_dtype(DType requested, std::span<const int64_t> shape);

// Fills `values` (spec.numel() floats, row-major) for tensor number `index` of
// expected_tensors(config).
using TensorFill = std::function<void(const TensorSpec& spec, size_t index, float* values)>;

// Writes a complete, valid model: every tensor of expected_tensors(config), in that order,
// stored as storage_dtype(dtype, shape). `provenance_json` must be a JSON object.
Status write_weights(const std::string& path, const ValidConfig& config, DType dtype,
                     const std::string& provenance_json, const TensorFill& fill);

struct RandomInit {
  uint64_t seed = 0;
  bool zero_extensions = false;  // extension output projections (and their biases) = 0, as in training
};

// Deterministic random values for one tensor: a pure function of (seed, tensor name, element
// index), filled in parallel, the same at any thread count. Uniform distributions scaled so that
// activations stay O(1) through the whole network:
//   linear (out, in): std 1/sqrt(in); residual_out: additionally / sqrt(2 * blocks in its stack);
//   embedding, latent_query: std 1; lm_head: std 1/sqrt(C); bias, norm_bias: std 0.05;
//   norm_weight: uniform [0.9, 1.1]; GRU tensors: U(-1/sqrt(H), 1/sqrt(H)) as PyTorch;
//   extension_out: std 1/sqrt(in), or 0 with zero_extensions (bias too).
void random_tensor_values(const ModelConfig& config, const RandomInit& init, const TensorSpec& spec, float* values);

// write_weights() with random_tensor_values().
Status write_random_weights(const std::string& path, const ModelConfig& config, const RandomInit& init, DType dtype,
                            const std::string& provenance_json);

// Every tensor of `config` (expected_tensors) with the values write_random_weights writes, in
// memory (tests bind models from it).
TensorMap random_tensor_map(const ModelConfig& config, uint64_t seed, bool zero_extensions = false);

}  // namespace mm
