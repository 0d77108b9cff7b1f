#include "meshmosaic/weights/writer.h"

#include <omp.h>

#include <cmath>
#include <cstring>
#include <nlohmann/json.hpp>

#include "meshmosaic/core/atomic_file.h"
#include "meshmosaic/core/random.h"
#include "meshmosaic/weights/weights.h"

namespace mm {

namespace {

using json = nlohmann::json;

uint64_t align_up(uint64_t v, uint64_t a) { return (v + a - 1) / a * a; }

void put_u32(unsigned char* p, uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<unsigned char>(v >> (8 * i));
}
void put_u64(unsigned char* p, uint64_t v) {
  for (int i = 0; i < 8; ++i) p[i] = static_cast<unsigned char>(v >> (8 * i));
}

// FNV-1a: the tensor's name picks its random stream, so a tensor's values do not depend on
// which other tensors the model has.
uint64_t name_hash(const std::string& s) {
  uint64_t h = 0xcbf29ce484222325ULL;
  for (unsigned char c : s) h = (h ^ c) * 0x100000001b3ULL;
  return h;
}

}  // namespace

// ---- MmwWriter ---------------------------------------------------------------------------------

struct MmwWriter::Impl {
  AtomicFile file;  // closed once finished or failed
  std::vector<TensorRecord> tensors;
  std::vector<uint64_t> sizes;
  uint32_t alignment = 64;
  size_t next = 0;
  uint64_t written = 0;  // bytes of the data section written so far

  const std::string& path() const { return file.path(); }
  Status pad_to(uint64_t target) {
    static const unsigned char zeros[4096] = {};
    while (written < target) {
      const uint64_t n = std::min<uint64_t>(sizeof(zeros), target - written);
      MM_RETURN_IF_ERROR(file.write(zeros, n));
      written += n;
    }
    return {};
  }
};

MmwWriter::MmwWriter(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
MmwWriter::MmwWriter(MmwWriter&&) noexcept = default;
MmwWriter& MmwWriter::operator=(MmwWriter&&) noexcept = default;
MmwWriter::~MmwWriter() = default;

const std::vector<TensorRecord>& MmwWriter::tensors() const { return impl_->tensors; }
size_t MmwWriter::next_tensor() const { return impl_->next; }

Result<MmwWriter> MmwWriter::create(const std::string& path, const ModelConfig& config, const std::string& provenance_json,
                                    std::vector<TensorRecord> tensors, uint32_t alignment) {
  if (alignment < 64 || alignment > 65536 || (alignment & (alignment - 1)) != 0) {
    return internal_error(path + ": alignment " + std::to_string(alignment) + " is not a power of two in [64, 65536]");
  }
  json provenance = json::parse(provenance_json, nullptr, /*allow_exceptions=*/false);
  if (provenance.is_discarded() || !provenance.is_object()) return internal_error(path + ": provenance is not a JSON object");

  auto impl = std::make_unique<Impl>();
  impl->alignment = alignment;
  json index = json::array();
  uint64_t offset = 0;
  for (const TensorRecord& t : tensors) {
    const auto bytes = tensor_bytes(t.dtype, t.shape);
    if (!bytes) return internal_error(path + ": tensor '" + t.name + "' cannot be stored as " + dtype_name(t.dtype));
    index.push_back({{"name", t.name}, {"dtype", dtype_name(t.dtype)}, {"shape", t.shape}, {"offset", offset}, {"size", *bytes}});
    impl->sizes.push_back(*bytes);
    offset = align_up(offset + *bytes, alignment);
  }
  const uint64_t data_size = offset;
  json root = json::object();
  root["format"] = "meshmosaic-weights";
  json config_json;
  config_to_json(config, config_json);
  root["config"] = std::move(config_json);
  root["provenance"] = std::move(provenance);
  root["tensors"] = std::move(index);
  std::string text;
  try {
    text = root.dump();
  } catch (const std::exception& e) {  // invalid UTF-8 in a name or the provenance
    return internal_error(path + ": cannot serialise the header: " + e.what());
  }
  if (text.size() > kMmwMaxJsonBytes) return internal_error(path + ": JSON header larger than 16 MiB");

  const uint64_t data_offset = align_up(kMmwFixedHeaderBytes + text.size(), alignment);
  std::vector<unsigned char> head(static_cast<size_t>(data_offset), 0);
  std::memcpy(head.data(), kMmwMagic, sizeof(kMmwMagic));
  put_u32(head.data() + 8, kMmwVersion);
  put_u32(head.data() + 12, alignment);
  put_u64(head.data() + 16, text.size());
  put_u64(head.data() + 24, data_offset);
  put_u64(head.data() + 32, data_size);
  std::memcpy(head.data() + kMmwFixedHeaderBytes, text.data(), text.size());

  auto file = AtomicFile::open(path);
  if (!file.ok()) {
    // A path that cannot name a new file is the caller's mistake (the tools' usage error).
    const Status& s = file.status();
    return s.code() == ErrorCode::bad_input ? usage_error(s.message()) : s;
  }
  impl->file = std::move(file).value();
  impl->tensors = std::move(tensors);
  MM_RETURN_IF_ERROR(impl->file.write(head.data(), head.size()));
  return MmwWriter(std::move(impl));
}

Status MmwWriter::write_tensor(const void* bytes, uint64_t n) {
  Impl& w = *impl_;
  if (!w.file.is_open()) return internal_error(w.path() + ": writer is closed");
  if (w.next >= w.tensors.size()) return internal_error(w.path() + ": more tensors written than declared");
  if (n != w.sizes[w.next]) {
    return internal_error(w.path() + ": tensor '" + w.tensors[w.next].name + "': " + std::to_string(n) + " bytes given, " +
                          std::to_string(w.sizes[w.next]) + " declared");
  }
  MM_RETURN_IF_ERROR(w.file.write(bytes, n));
  w.written += n;
  ++w.next;
  return w.pad_to(align_up(w.written, w.alignment));
}

Status MmwWriter::finish() {
  Impl& w = *impl_;
  if (!w.file.is_open()) return internal_error(w.path() + ": writer is closed");
  if (w.next != w.tensors.size()) {
    return internal_error(w.path() + ": " + std::to_string(w.tensors.size() - w.next) + " declared tensor(s) not written");
  }
  return w.file.commit();
}

// ---- whole models --------------------------------------------------------------------------------

DType storage_dtype(DType requested, std::span<const int64_t> shape) {
  if (shape.size() <= 1) return DType::f32;
  if (requested == DType::q8_0 && shape.back() % kQ8Block != 0) return DType::f32;
  return requested;
}

Status write_weights(const std::string& path, const ValidConfig& config, DType dtype, const std::string& provenance_json,
                     const TensorFill& fill) {
  const std::vector<TensorSpec> specs = expected_tensors(config);
  std::vector<TensorRecord> records;
  records.reserve(specs.size());
  for (const TensorSpec& s : specs) records.push_back({s.name, storage_dtype(dtype, s.shape), s.shape});
  MM_ASSIGN_OR_RETURN(MmwWriter writer, MmwWriter::create(path, config, provenance_json, records));

  std::vector<float> values;         // (numel) of the current tensor
  std::vector<unsigned char> packed;  // its bytes when the dtype is not f32
  for (size_t i = 0; i < specs.size(); ++i) {
    const TensorSpec& s = specs[i];
    const int64_t n = s.numel();
    values.resize(static_cast<size_t>(n));
    fill(s, i, values.data());
    const DType dt = records[i].dtype;
    const uint64_t bytes = *tensor_bytes(dt, s.shape);
    if (dt == DType::f32) {
      MM_RETURN_IF_ERROR(writer.write_tensor(values.data(), bytes));
      continue;
    }
    packed.resize(static_cast<size_t>(bytes));
    // Convert in chunks of whole q8_0 blocks / rows, in parallel.
    const int64_t chunk = 1 << 16;  // multiple of 32
    const int64_t n_chunks = (n + chunk - 1) / chunk;
    const uint64_t bytes_per_chunk = dt == DType::q8_0 ? static_cast<uint64_t>(chunk / kQ8Block) * kQ8BlockBytes : static_cast<uint64_t>(chunk) * 2;
#pragma omp parallel for schedule(static) if (n >= (1 << 18))
    for (int64_t c = 0; c < n_chunks; ++c) {
      const int64_t begin = c * chunk;
      const int64_t count = std::min(chunk, n - begin);
      f32_to_dtype(dt, values.data() + begin, count, packed.data() + static_cast<uint64_t>(c) * bytes_per_chunk);
    }
    MM_RETURN_IF_ERROR(writer.write_tensor(packed.data(), bytes));
  }
  return writer.finish();
}

void random_tensor_values(const ModelConfig& config, const RandomInit& init, const TensorSpec& spec, float* values) {
  const int64_t n = spec.numel();
  const int64_t fan_in = spec.shape.size() >= 2 ? spec.shape.back() : 1;
  const bool in_encoder = spec.name.rfind(kEncoderPrefix, 0) == 0;
  const int stack_blocks = in_encoder ? config.encoder.n_layers + 1 : config.n_blocks();
  float center = 0.0f;
  float std_dev = 0.0f;
  switch (spec.role) {
    case TensorRole::embedding:
    case TensorRole::latent_query:
      std_dev = 1.0f;
      break;
    case TensorRole::linear:
      std_dev = 1.0f / std::sqrt(static_cast<float>(fan_in));
      break;
    case TensorRole::residual_out:
      std_dev = 1.0f / std::sqrt(static_cast<float>(fan_in)) / std::sqrt(2.0f * static_cast<float>(stack_blocks));
      break;
    case TensorRole::lm_head:
      std_dev = 1.0f / std::sqrt(static_cast<float>(config.decoder.n_embd));
      break;
    case TensorRole::bias:
    case TensorRole::norm_bias:
      std_dev = 0.05f;
      break;
    case TensorRole::norm_weight:
      center = 1.0f;
      std_dev = 0.1f / std::sqrt(3.0f);  // uniform [0.9, 1.1]
      break;
    case TensorRole::gru_weight:
    case TensorRole::gru_bias:
      std_dev = 1.0f / std::sqrt(static_cast<float>(config.extensions.gru_hidden > 0 ? config.extensions.gru_hidden : 1)) /
                std::sqrt(3.0f);  // U(-1/sqrt(H), 1/sqrt(H))
      break;
    case TensorRole::extension_out:
      std_dev = init.zero_extensions ? 0.0f : 1.0f / std::sqrt(static_cast<float>(fan_in));
      break;
    case TensorRole::extension_out_bias:
      std_dev = init.zero_extensions ? 0.0f : 0.05f;
      break;
  }
  const float half_width = std_dev * std::sqrt(3.0f);  // uniform on [-a, a] has std a/sqrt(3)
  const uint64_t key = mix64(init.seed) ^ name_hash(spec.name);
#pragma omp parallel for schedule(static) if (n >= (1 << 18))
  for (int64_t i = 0; i < n; ++i) {
    // 24 random bits -> exactly representable u in [-1, 1).
    const uint64_t r = mix64(key + static_cast<uint64_t>(i));
    const float u = static_cast<float>(r >> 40) * 0x1.0p-23f - 1.0f;
    values[i] = center + half_width * u;
  }
}

Status write_random_weights(const std::string& path, const ModelConfig& config, const RandomInit& init, DType dtype,
                            const std::string& provenance_json) {
  MM_ASSIGN_OR_RETURN(const ValidConfig valid, ValidConfig::make(config));
  return write_weights(path, valid, dtype, provenance_json,
                       [&](const TensorSpec& spec, size_t, float* values) { random_tensor_values(config, init, spec, values); });
}

TensorMap random_tensor_map(const ModelConfig& config, uint64_t seed, bool zero_extensions) {
  TensorMap map;
  RandomInit init;
  init.seed = seed;
  init.zero_extensions = zero_extensions;
  for (const TensorSpec& s : expected_tensors(config)) {
    TensorMap::Tensor tensor;
    tensor.shape = s.shape;
    tensor.data.resize(static_cast<size_t>(s.numel()));
    random_tensor_values(config, init, s, tensor.data.data());
    map.tensors.emplace(s.name, std::move(tensor));
  }
  return map;
}

}  // namespace mm
