// Helpers shared by the .mmw tests: temporary directories, aligned byte buffers and a way to
// rebuild a file from an edited JSON header.
#pragma once

#include <gtest/gtest.h>

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "meshmosaic/weights/weights.h"

namespace mm::test {

class TempDir {
 public:
  TempDir() {
    std::string tmpl = (std::filesystem::temp_directory_path() / "mmw_test_XXXXXX").string();
    char* p = mkdtemp(tmpl.data());
    EXPECT_NE(p, nullptr);
    path_ = tmpl;
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  std::string file(const std::string& name) const { return path_ + "/" + name; }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

// Bytes at a 64-byte aligned address, as a mapping would give.
class AlignedBytes {
 public:
  AlignedBytes() = default;
  explicit AlignedBytes(const std::vector<unsigned char>& bytes) { assign(bytes.data(), bytes.size()); }
  void assign(const unsigned char* p, size_t n) {
    size_ = n;
    data_.reset(static_cast<unsigned char*>(std::aligned_alloc(64, (n + 63) / 64 * 64 + 64)));
    if (n) std::memcpy(data_.get(), p, n);
  }
  const unsigned char* data() const { return data_.get(); }
  size_t size() const { return size_; }

 private:
  struct Free {
    void operator()(unsigned char* p) const { std::free(p); }
  };
  std::unique_ptr<unsigned char, Free> data_;
  size_t size_ = 0;
};

inline std::vector<unsigned char> read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::vector<unsigned char>((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

inline void write_bytes(const std::string& path, const std::vector<unsigned char>& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
}

inline uint64_t get_u64(const std::vector<unsigned char>& b, size_t at) {
  uint64_t v = 0;
  for (int i = 7; i >= 0; --i) v = (v << 8) | b[at + static_cast<size_t>(i)];
  return v;
}
inline void set_u64(std::vector<unsigned char>& b, size_t at, uint64_t v) {
  for (int i = 0; i < 8; ++i) b[at + static_cast<size_t>(i)] = static_cast<unsigned char>(v >> (8 * i));
}
inline void set_u32(std::vector<unsigned char>& b, size_t at, uint32_t v) {
  for (int i = 0; i < 4; ++i) b[at + static_cast<size_t>(i)] = static_cast<unsigned char>(v >> (8 * i));
}

// A file split into its parts.
struct MmwParts {
  nlohmann::json header;
  std::vector<unsigned char> data;  // the data section
  uint32_t alignment = 64;
};

inline MmwParts split_mmw(const std::vector<unsigned char>& file) {
  MmwParts p;
  const uint64_t json_size = get_u64(file, 16);
  const uint64_t data_offset = get_u64(file, 24);
  p.header = nlohmann::json::parse(file.begin() + 40, file.begin() + 40 + static_cast<std::ptrdiff_t>(json_size));
  p.data.assign(file.begin() + static_cast<std::ptrdiff_t>(data_offset), file.end());
  return p;
}

// Reassembles a file with consistent fixed-header fields around any JSON text and data.
inline std::vector<unsigned char> join_mmw(const std::string& json_text, const std::vector<unsigned char>& data, uint32_t alignment = 64) {
  const uint64_t data_offset = (40 + json_text.size() + alignment - 1) / alignment * alignment;
  std::vector<unsigned char> out(static_cast<size_t>(data_offset), 0);
  std::memcpy(out.data(), kMmwMagic, 8);
  set_u32(out, 8, kMmwVersion);
  set_u32(out, 12, alignment);
  set_u64(out, 16, json_text.size());
  set_u64(out, 24, data_offset);
  set_u64(out, 32, data.size());
  std::memcpy(out.data() + 40, json_text.data(), json_text.size());
  out.insert(out.end(), data.begin(), data.end());
  return out;
}

inline std::vector<unsigned char> join_mmw(const MmwParts& p) { return join_mmw(p.header.dump(), p.data, p.alignment); }

}  // namespace mm::test
