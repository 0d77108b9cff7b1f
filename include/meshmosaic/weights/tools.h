// What `meshmosaic-weights info | dump | verify | convert` print and write, as library functions.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "meshmosaic/core/status.h"
#include "meshmosaic/weights/weights.h"

namespace mm {

// Human-readable: the config, the provenance and a table (name, dtype, shape, bytes, offset).
std::string weights_info_text(const Weights& weights);
// Machine-readable: {"file", "file_size", "version", "alignment", "parameters", "config",
// "provenance", "tensors": [{"name", "dtype", "shape", "offset", "size", "role"}]}.
std::string weights_info_json(const Weights& weights);

// Writes every tensor's values converted to little-endian f32, in file order, back to back
// (numel * 4 bytes each, no padding) to `path` (through a temporary file).
Status dump_weights_f32(const Weights& weights, const std::string& path);

// Writes `weights` again with every tensor stored as `dtype` (storage_dtype rules: tensors that
// cannot be stored so stay f32); config and provenance are kept, the provenance's "dtype" set.
// Values go through f32, so f32 -> f16 -> f32 round-trips exactly what f16 holds.
Status convert_weights(const Weights& weights, DType dtype, const std::string& path);

// The dtype a file is stored "in": the first of f32, f16, bf16, q8_0 that convert_weights would
// have given every one of its tensors (storage_dtype). nullopt for a file of mixed dtypes.
std::optional<DType> file_dtype(const Weights& weights);

// Reads every value (so it touches the whole file) and counts NaN and infinite values.
struct TensorValueStats {
  std::string name;
  int64_t n_nan = 0;
  int64_t n_inf = 0;
  double max_abs = 0.0;  // over the finite values
};
std::vector<TensorValueStats> scan_weight_values(const Weights& weights);

}  // namespace mm
