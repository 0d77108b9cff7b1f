// Read-only access to a .mmw model file (weights-format/SPEC.md).
//
//   MM_ASSIGN_OR_RETURN(Weights w, Weights::open("model.mmw"));
//   const ModelConfig& cfg = w.config();  // a ValidConfig, read as a ModelConfig
//   MM_ASSIGN_OR_RETURN(TensorView wte, w.get("transformer.wte.weight", {cfg.decoder.vocab_size, cfg.decoder.n_embd}));
//   const float* rows = wte.f32();  // (vocab, n_embd), points into the mapping
//
// open() maps the file read-only and validates all of it (header, JSON, config, every tensor's
// dtype, shape, offset and size, the exact tensor set the config implies) before it returns.
// Tensor data is never copied: a TensorView points into the mapping, which lives as long as any
// copy of the Weights object. Errors are one line, "<file>: <field or tensor>: <problem>", with
// ErrorCode::model.
#pragma once

#include <cstddef>
#include <cstdint>
#include <initializer_list>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "meshmosaic/arch/config.h"
#include "meshmosaic/arch/tensors.h"
#include "meshmosaic/core/status.h"
#include "meshmosaic/kernels/dtype.h"

namespace mm {

inline constexpr uint32_t kMmwVersion = 1;
inline constexpr uint32_t kMmwAlignment = 64;          // what writers use
inline constexpr size_t kMmwFixedHeaderBytes = 40;
inline constexpr uint64_t kMmwMaxJsonBytes = 16u << 20;  // 16 MiB
inline constexpr unsigned char kMmwMagic[8] = {0x4D, 0x4D, 0x57, 0x00, 0x0D, 0x0A, 0x1A, 0x0A};

// One tensor of a validated file. A view (its data, name and shape) stays valid as long as any
// copy of the Weights it came from lives; Weights copies are cheap and share one mapping.
struct TensorView {
  std::string_view name;
  DType dtype = DType::f32;
  std::span<const int64_t> shape;  // outer to inner
  const void* data = nullptr;      // aligned to the file's alignment (64) when the file is mapped
  uint64_t n_bytes = 0;
  uint64_t offset = 0;             // from the start of the data section
  TensorRole role = TensorRole::linear;

  int rank() const { return static_cast<int>(shape.size()); }
  int64_t dim(int i) const { return shape[static_cast<size_t>(i)]; }
  int64_t numel() const;
  std::string shape_string() const;  // "[4738, 1280]"
  // Typed pointers; nullptr when the dtype differs.
  const float* f32() const { return dtype == DType::f32 ? static_cast<const float*>(data) : nullptr; }
  const uint16_t* f16() const { return dtype == DType::f16 ? static_cast<const uint16_t*>(data) : nullptr; }
  const uint16_t* bf16() const { return dtype == DType::bf16 ? static_cast<const uint16_t*>(data) : nullptr; }
  const BlockQ8_0* q8_0() const { return dtype == DType::q8_0 ? static_cast<const BlockQ8_0*>(data) : nullptr; }
  // All values converted to f32 (a copy; for tests, tools and small tensors).
  std::vector<float> to_f32() const;
};

class Weights {
 public:
  // Maps and validates a file.
  static Result<Weights> open(const std::string& path);
  // Validates a buffer already in memory (not copied; it must outlive the Weights). `data` must be
  // aligned to 64 bytes so that tensor pointers are aligned. `name` is used in messages.
  static Result<Weights> from_buffer(const void* data, size_t size, const std::string& name);

  const ValidConfig& config() const;  // validated once, while the file was opened
  const std::string& path() const;
  uint64_t file_size() const;
  uint32_t version() const;
  uint32_t alignment() const;
  const std::string& provenance_json() const;  // the "provenance" object, serialised
  const std::vector<TensorView>& tensors() const;  // file order (writers use the expected_tensors order)

  // nullptr when absent.
  const TensorView* find(std::string_view name) const;
  // Present with exactly this shape (error names the file and the tensor).
  Result<TensorView> get(std::string_view name, std::initializer_list<int64_t> shape) const;
  Result<TensorView> get(std::string_view name) const;
  // Present with this shape and dtype f32 (the engine's fast path), else an error naming the dtype.
  Result<const float*> get_f32(std::string_view name, std::initializer_list<int64_t> shape) const;

  // Asks the kernel to read the whole mapping ahead (madvise WILLNEED); returns immediately.
  void prefetch() const;

  struct Impl;  // opaque (src/weights/weights.cpp)

 private:
  explicit Weights(std::shared_ptr<const Impl> impl) : impl_(std::move(impl)) {}
  std::shared_ptr<const Impl> impl_;
};

// The same validation as Weights::open on an arbitrary buffer (any alignment), without keeping
// anything: the entry point for fuzzers. Never crashes, hangs or allocates more than a small
// multiple of the JSON size.
Status validate_mmw_buffer(const void* data, size_t size);

}  // namespace mm
