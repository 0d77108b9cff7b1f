// The .mmw loader: read-only mmap plus a validation pass over everything (SPEC.md §7).
#include "meshmosaic/weights/weights.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <unordered_map>

#include "meshmosaic/core/printable.h"

namespace mm {

namespace {

using json = nlohmann::json;

constexpr int kMaxJsonDepth = 16;
constexpr size_t kMaxJsonValues = 1u << 20;  // DOM nodes: bounds the parser's memory (a model has ~10 per tensor)
constexpr size_t kMaxNameBytes = 256;
constexpr size_t kMaxRank = 4;
constexpr int64_t kMaxDim = int64_t{1} << 40;
constexpr uint64_t kMaxNumel = uint64_t{1} << 53;
constexpr size_t kMaxListed = 5;  // names listed in a missing/unexpected message

uint64_t read_u64(const unsigned char* p) {
  uint64_t v = 0;
  for (int i = 7; i >= 0; --i) v = (v << 8) | p[i];
  return v;
}
uint32_t read_u32(const unsigned char* p) {
  uint32_t v = 0;
  for (int i = 3; i >= 0; --i) v = (v << 8) | p[i];
  return v;
}
uint64_t align_up(uint64_t v, uint64_t a) { return (v + a - 1) / a * a; }

std::string shape_str(std::span<const int64_t> shape) {
  std::string s = "[";
  for (size_t i = 0; i < shape.size(); ++i) s += (i ? ", " : "") + std::to_string(shape[i]);
  return s + "]";
}

// Thrown from the parser callback to stop a hostile document early; never leaves this file.
struct JsonLimit {
  std::string what;
};

// Parses with limits on depth and node count and rejects repeated keys in any object.
Result<json> parse_header_json(const char* text, size_t size) {
  std::vector<std::set<std::string>> keys;  // one set per open object
  size_t n_values = 0;
  auto callback = [&](int depth, json::parse_event_t event, json& parsed) -> bool {
    if (depth > kMaxJsonDepth) throw JsonLimit{"nested deeper than " + std::to_string(kMaxJsonDepth) + " levels"};
    if (++n_values > kMaxJsonValues) throw JsonLimit{"more than " + std::to_string(kMaxJsonValues) + " values"};
    switch (event) {
      case json::parse_event_t::object_start:
        keys.emplace_back();
        break;
      case json::parse_event_t::object_end:
        if (!keys.empty()) keys.pop_back();
        break;
      case json::parse_event_t::key:
        if (!keys.empty() && !keys.back().insert(parsed.get<std::string>()).second) {
          throw JsonLimit{"repeated key \"" + printable(parsed.get<std::string>()) + "\""};
        }
        break;
      default:
        break;
    }
    return true;
  };
  try {
    return json::parse(text, text + size, callback, /*allow_exceptions=*/true);
  } catch (const JsonLimit& e) {
    return model_error("JSON header: " + e.what);
  } catch (const json::exception& e) {
    // nlohmann's messages are one line: "[json.exception.parse_error.101] parse error at line 1, ..."
    std::string what = e.what();
    const size_t close = what.find("] ");
    if (close != std::string::npos) what = what.substr(close + 2);
    return model_error("JSON header: invalid JSON: " + printable(what, what.size()));
  } catch (const std::exception& e) {
    return model_error(std::string("JSON header: ") + e.what());
  }
}

bool valid_name(const std::string& name) {
  if (name.empty() || name.size() > kMaxNameBytes) return false;
  for (char c : name) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' || c == '.';
    if (!ok) return false;
  }
  return true;
}

bool get_u64(const json& v, uint64_t& out) {
  if (!v.is_number_unsigned()) return false;
  out = v.get<uint64_t>();
  return true;
}

std::string list_names(const std::vector<std::string>& names) {
  std::string s;
  for (size_t i = 0; i < names.size() && i < kMaxListed; ++i) s += (i ? ", " : "") + names[i];
  if (names.size() > kMaxListed) s += ", ... (" + std::to_string(names.size() - kMaxListed) + " more)";
  return s;
}

}  // namespace

// ---- TensorView --------------------------------------------------------------------------------

int64_t TensorView::numel() const {
  int64_t n = 1;
  for (int64_t d : shape) n *= d;
  return n;
}

std::string TensorView::shape_string() const { return shape_str(shape); }

std::vector<float> TensorView::to_f32() const {
  std::vector<float> out(static_cast<size_t>(numel()));
  dtype_to_f32(dtype, data, numel(), out.data());
  return out;
}

// ---- Impl --------------------------------------------------------------------------------------

struct Weights::Impl {
  std::string path;
  const unsigned char* base = nullptr;  // start of the file (mapping or caller's buffer)
  uint64_t size = 0;
  void* map_addr = nullptr;  // owned mapping, if any
  size_t map_len = 0;
  uint32_t version = 0;
  uint32_t alignment = 0;
  std::optional<ValidConfig> config;  // set by parse_mmw
  std::string provenance;
  // Storage behind the views: filled completely before the views are made, never resized after.
  std::vector<std::string> names;
  std::vector<std::vector<int64_t>> shapes;
  std::vector<TensorView> views;
  std::unordered_map<std::string_view, size_t> index;

  Impl() = default;
  Impl(const Impl&) = delete;
  Impl& operator=(const Impl&) = delete;
  ~Impl() {
    if (map_addr != nullptr) munmap(map_addr, map_len);
  }
};

namespace {

// Validates `data` (size bytes) as a .mmw file and fills `impl` (path = name for messages).
Status parse_mmw(const unsigned char* data, uint64_t size, Weights::Impl& impl) {
  const std::string& file = impl.path;
  auto fail = [&](const std::string& what) { return model_error(file + ": " + what); };

  // 1. Fixed header.
  if (size < kMmwFixedHeaderBytes) {
    return fail("file is " + std::to_string(size) + " bytes, smaller than the 40-byte header (not a .mmw file?)");
  }
  if (std::memcmp(data, kMmwMagic, sizeof(kMmwMagic)) != 0) return fail("bad magic: not a .mmw model file");
  const uint32_t version = read_u32(data + 8);
  if (version != kMmwVersion) {
    return fail("unsupported version " + std::to_string(version) + ", this reader reads version " + std::to_string(kMmwVersion));
  }
  const uint32_t alignment = read_u32(data + 12);
  if (alignment < 64 || alignment > 65536 || (alignment & (alignment - 1)) != 0) {
    return fail("header.alignment: " + std::to_string(alignment) + " is not a power of two in [64, 65536]");
  }
  const uint64_t json_size = read_u64(data + 16);
  const uint64_t data_offset = read_u64(data + 24);
  const uint64_t data_size = read_u64(data + 32);

  // 2. Sizes of the parts against the file size.
  if (json_size < 2 || json_size > kMmwMaxJsonBytes) {
    return fail("header.json_size: " + std::to_string(json_size) + " is outside [2, " + std::to_string(kMmwMaxJsonBytes) + "]");
  }
  if (kMmwFixedHeaderBytes + json_size > size) {
    return fail("header.json_size: " + std::to_string(json_size) + " bytes of JSON run past the end of the file (" +
                std::to_string(size) + " bytes): truncated?");
  }
  const uint64_t expected_data_offset = align_up(kMmwFixedHeaderBytes + json_size, alignment);
  if (data_offset != expected_data_offset) {
    return fail("header.data_offset: " + std::to_string(data_offset) + ", expected " + std::to_string(expected_data_offset));
  }
  if (data_offset > size) {
    return fail("header.data_offset: " + std::to_string(data_offset) + " is past the end of the file (" +
                std::to_string(size) + " bytes): truncated?");
  }
  if (data_size != size - data_offset) {
    if (data_size > size - data_offset) {
      return fail("header.data_size: " + std::to_string(data_size) + " bytes of tensor data, the file holds " +
                  std::to_string(size - data_offset) + ": truncated?");
    }
    return fail("header.data_size: " + std::to_string(data_size) + ", but " + std::to_string(size - data_offset - data_size) +
                " bytes follow the tensor data");
  }
  for (uint64_t i = kMmwFixedHeaderBytes + json_size; i < data_offset; ++i) {
    if (data[i] != 0) return fail("padding after the JSON header is not zero (at byte " + std::to_string(i) + ")");
  }

  // 3. JSON, format, config.
  auto parsed = parse_header_json(reinterpret_cast<const char*>(data + kMmwFixedHeaderBytes), json_size);
  if (!parsed.ok()) return fail(parsed.status().message());
  const json& root = *parsed;
  if (!root.is_object()) return fail("JSON header: expected an object");
  auto format = root.find("format");
  if (format == root.end() || !format->is_string() || format->get<std::string>() != "meshmosaic-weights") {
    return fail("JSON header: \"format\" must be \"meshmosaic-weights\"");
  }
  auto config_it = root.find("config");
  if (config_it == root.end()) return fail("config: missing");
  auto config = config_from_json(*config_it);
  if (!config.ok()) return fail(config.status().message());
  auto prov = root.find("provenance");
  if (prov != root.end()) {
    if (!prov->is_object()) return fail("provenance: expected an object");
    impl.provenance = prov->dump();
  } else {
    impl.provenance = "{}";
  }
  auto tensors_it = root.find("tensors");
  if (tensors_it == root.end()) return fail("tensors: missing");
  if (!tensors_it->is_array()) return fail("tensors: expected an array");
  const json& tensors = *tensors_it;

  // 4. Every tensor entry, in file order, against the running offset.
  const size_t n = tensors.size();
  impl.names.reserve(n);
  impl.shapes.reserve(n);
  std::vector<DType> dtypes;
  std::vector<uint64_t> offsets, sizes;
  dtypes.reserve(n);
  offsets.reserve(n);
  sizes.reserve(n);
  std::unordered_map<std::string, size_t> seen;
  uint64_t expected_offset = 0;
  for (size_t i = 0; i < n; ++i) {
    const json& t = tensors[i];
    const std::string where = "tensors[" + std::to_string(i) + "]";
    if (!t.is_object()) return fail(where + ": expected an object");
    auto name_it = t.find("name");
    if (name_it == t.end() || !name_it->is_string()) return fail(where + ".name: missing or not a string");
    const std::string name = name_it->get<std::string>();
    if (!valid_name(name)) return fail(where + ".name: not 1-256 characters of [A-Za-z0-9_.]");
    const std::string tw = "tensor '" + name + "'";
    if (!seen.emplace(name, i).second) return fail(tw + ": appears twice (tensors[" + std::to_string(seen[name]) + "] and " + where + ")");

    auto dtype_it = t.find("dtype");
    if (dtype_it == t.end() || !dtype_it->is_string()) return fail(tw + ": dtype missing or not a string");
    const auto dtype = parse_dtype(dtype_it->get<std::string>());
    if (!dtype) return fail(tw + ": unknown dtype \"" + printable(dtype_it->get<std::string>()) + "\" (known: f32, f16, bf16, q8_0)");

    auto shape_it = t.find("shape");
    if (shape_it == t.end() || !shape_it->is_array()) return fail(tw + ": shape missing or not an array");
    if (shape_it->size() > kMaxRank) return fail(tw + ": rank " + std::to_string(shape_it->size()) + " > " + std::to_string(kMaxRank));
    std::vector<int64_t> shape;
    uint64_t numel = 1;
    for (const json& d : *shape_it) {
      uint64_t v = 0;
      if (!get_u64(d, v)) return fail(tw + ": shape entries must be non-negative integers");
      if (v > static_cast<uint64_t>(kMaxDim)) return fail(tw + ": dimension " + std::to_string(v) + " is too large");
      shape.push_back(static_cast<int64_t>(v));
      if (__builtin_mul_overflow(numel, v, &numel) || numel > kMaxNumel) return fail(tw + ": element count overflows");
    }
    const auto bytes = tensor_bytes(*dtype, shape);
    if (!bytes) return fail(tw + ": shape " + shape_str(shape) + " cannot be stored as " + dtype_name(*dtype) + " (q8_0 needs the last dimension a multiple of 32)");

    uint64_t offset = 0, tsize = 0;
    auto off_it = t.find("offset");
    if (off_it == t.end() || !get_u64(*off_it, offset)) return fail(tw + ": offset missing or not a non-negative integer");
    auto size_it = t.find("size");
    if (size_it == t.end() || !get_u64(*size_it, tsize)) return fail(tw + ": size missing or not a non-negative integer");
    if (tsize != *bytes) {
      return fail(tw + ": size " + std::to_string(tsize) + " != " + std::to_string(*bytes) + " bytes of " + dtype_name(*dtype) + " " + shape_str(shape));
    }
    if (offset % alignment != 0) return fail(tw + ": offset " + std::to_string(offset) + " is not a multiple of the alignment " + std::to_string(alignment));
    if (offset < expected_offset) {
      return fail(tw + ": offset " + std::to_string(offset) + " overlaps the previous tensor (expected " + std::to_string(expected_offset) + ")");
    }
    if (offset > expected_offset) {
      return fail(tw + ": offset " + std::to_string(offset) + " leaves a hole after the previous tensor (expected " + std::to_string(expected_offset) + ")");
    }
    if (tsize > data_size || offset > data_size - tsize) {
      return fail(tw + ": data [" + std::to_string(offset) + ", +" + std::to_string(tsize) + ") runs past the end of the data section (" +
                  std::to_string(data_size) + " bytes): truncated?");
    }
    expected_offset = align_up(offset + tsize, alignment);
    impl.names.push_back(name);
    impl.shapes.push_back(std::move(shape));
    dtypes.push_back(*dtype);
    offsets.push_back(offset);
    sizes.push_back(tsize);
  }
  // 5. Nothing after the last tensor but its padding.
  if (data_size != expected_offset) {
    return fail("header.data_size: " + std::to_string(data_size) + ", but the tensors end at " + std::to_string(expected_offset));
  }

  // 6. Exactly the tensors the config implies, with their shapes.
  const std::vector<TensorSpec> expected = expected_tensors(*config);
  std::unordered_map<std::string_view, const TensorSpec*> by_name;
  for (const TensorSpec& s : expected) by_name.emplace(s.name, &s);
  std::vector<std::string> missing, unexpected;
  for (const std::string& name : impl.names) {
    if (!by_name.count(name)) unexpected.push_back(name);
  }
  for (const TensorSpec& s : expected) {
    if (!seen.count(s.name)) missing.push_back(s.name);
  }
  if (!missing.empty() || !unexpected.empty()) {
    std::string what;
    if (!missing.empty()) what = std::to_string(missing.size()) + " tensor(s) the config needs are missing: " + list_names(missing);
    if (!unexpected.empty()) {
      what += (what.empty() ? "" : "; ") + std::to_string(unexpected.size()) + " unexpected tensor(s) for this config: " + list_names(unexpected);
    }
    return fail(what);
  }
  std::vector<TensorRole> roles(n);
  for (size_t i = 0; i < n; ++i) {
    const TensorSpec& s = *by_name.at(impl.names[i]);
    if (impl.shapes[i] != s.shape) {
      return fail("tensor '" + impl.names[i] + "': shape " + shape_str(impl.shapes[i]) + ", the config implies " + shape_str(s.shape));
    }
    if (s.shape.size() < 2 && dtypes[i] != DType::f32) {
      return fail("tensor '" + impl.names[i] + "': dtype " + dtype_name(dtypes[i]) +
                  ", but 1-D tensors (norms, biases) are always f32 (SPEC.md §5)");
    }
    roles[i] = s.role;
  }

  // All checked: make the views.
  impl.base = data;
  impl.size = size;
  impl.version = version;
  impl.alignment = alignment;
  impl.config = std::move(*config);
  impl.views.reserve(n);
  for (size_t i = 0; i < n; ++i) {
    TensorView v;
    v.name = impl.names[i];
    v.dtype = dtypes[i];
    v.shape = impl.shapes[i];
    v.data = data + data_offset + offsets[i];
    v.n_bytes = sizes[i];
    v.offset = offsets[i];
    v.role = roles[i];
    impl.views.push_back(v);
  }
  for (size_t i = 0; i < n; ++i) impl.index.emplace(impl.views[i].name, i);
  return {};
}

}  // namespace

// ---- Weights -----------------------------------------------------------------------------------

Result<Weights> Weights::open(const std::string& path) {
  auto impl = std::make_shared<Impl>();
  impl->path = path;
  // O_NONBLOCK: opening a FIFO must not wait for a writer (it is rejected just below).
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK);
  if (fd < 0) return model_error(path + ": cannot open: " + std::strerror(errno));
  struct stat st {};
  if (fstat(fd, &st) != 0) {
    const int err = errno;
    ::close(fd);
    return model_error(path + ": cannot stat: " + std::strerror(err));
  }
  // Only regular files: a FIFO or device could block or never end.
  if (!S_ISREG(st.st_mode)) {
    ::close(fd);
    return model_error(path + ": not a regular file");
  }
  const uint64_t size = static_cast<uint64_t>(st.st_size);
  if (size < kMmwFixedHeaderBytes) {
    ::close(fd);
    return model_error(path + ": file is " + std::to_string(size) + " bytes, smaller than the 40-byte header (not a .mmw file?)");
  }
  void* addr = mmap(nullptr, static_cast<size_t>(size), PROT_READ, MAP_PRIVATE, fd, 0);
  const int map_err = errno;
  ::close(fd);  // the mapping keeps the file referenced
  if (addr == MAP_FAILED) return model_error(path + ": cannot map: " + std::strerror(map_err));
  impl->map_addr = addr;
  impl->map_len = static_cast<size_t>(size);
  MM_RETURN_IF_ERROR(parse_mmw(static_cast<const unsigned char*>(addr), size, *impl));
  return Weights(std::move(impl));
}

Result<Weights> Weights::from_buffer(const void* data, size_t size, const std::string& name) {
  if (data == nullptr && size != 0) return internal_error(name + ": null buffer");
  if (reinterpret_cast<uintptr_t>(data) % kMmwAlignment != 0) {
    return internal_error(name + ": buffer is not aligned to " + std::to_string(kMmwAlignment) + " bytes");
  }
  auto impl = std::make_shared<Impl>();
  impl->path = name;
  static const unsigned char empty[1] = {0};
  MM_RETURN_IF_ERROR(parse_mmw(size ? static_cast<const unsigned char*>(data) : empty, size, *impl));
  return Weights(std::move(impl));
}

Status validate_mmw_buffer(const void* data, size_t size) {
  Weights::Impl impl;
  impl.path = "<buffer>";
  static const unsigned char empty[1] = {0};
  return parse_mmw(size && data ? static_cast<const unsigned char*>(data) : empty, data ? size : 0, impl);
}

const ValidConfig& Weights::config() const { return *impl_->config; }
const std::string& Weights::path() const { return impl_->path; }
uint64_t Weights::file_size() const { return impl_->size; }
uint32_t Weights::version() const { return impl_->version; }
uint32_t Weights::alignment() const { return impl_->alignment; }
const std::string& Weights::provenance_json() const { return impl_->provenance; }
const std::vector<TensorView>& Weights::tensors() const { return impl_->views; }

const TensorView* Weights::find(std::string_view name) const {
  auto it = impl_->index.find(name);
  return it == impl_->index.end() ? nullptr : &impl_->views[it->second];
}

Result<TensorView> Weights::get(std::string_view name) const {
  const TensorView* v = find(name);
  if (v == nullptr) return model_error(impl_->path + ": tensor '" + std::string(name) + "' not found");
  return *v;
}

Result<TensorView> Weights::get(std::string_view name, std::initializer_list<int64_t> shape) const {
  MM_ASSIGN_OR_RETURN(TensorView v, get(name));
  if (!std::equal(v.shape.begin(), v.shape.end(), shape.begin(), shape.end())) {
    return model_error(impl_->path + ": tensor '" + std::string(name) + "': shape " + v.shape_string() + ", expected " +
                       shape_str(std::span<const int64_t>(shape.begin(), shape.size())));
  }
  return v;
}

Result<const float*> Weights::get_f32(std::string_view name, std::initializer_list<int64_t> shape) const {
  MM_ASSIGN_OR_RETURN(TensorView v, get(name, shape));
  if (v.dtype != DType::f32) {
    return model_error(impl_->path + ": tensor '" + std::string(name) + "': dtype " + dtype_name(v.dtype) + ", expected f32");
  }
  return v.f32();
}

void Weights::prefetch() const {
  if (impl_->map_addr != nullptr) madvise(impl_->map_addr, impl_->map_len, MADV_WILLNEED);
}

}  // namespace mm
