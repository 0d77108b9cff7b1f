// The loader against an enumerated matrix of malformed files (one case per way a file can be
// wrong), plus truncation at every header byte and random byte flips. Every case must fail
// with one line "<file>: ..." naming the field or tensor, and never crash, hang or allocate
// from an unchecked size.
#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <nlohmann/json.hpp>

#include "meshmosaic/core/random.h"
#include "meshmosaic/weights/weights.h"
#include "meshmosaic/weights/writer.h"
#include "mmw_test_util.h"

namespace mm {
namespace {

using json = nlohmann::json;
using Bytes = std::vector<unsigned char>;
constexpr const char* kName = "corrupt.mmw";

// A valid tiny model with the GRU extension, whose JSON is followed by at least one padding
// byte (so the padding case has something to corrupt).
struct Base {
  Bytes file;
  test::MmwParts parts;
  uint64_t json_size = 0;
  uint64_t data_offset = 0;
};

const Base& base() {
  static const Base b = [] {
    test::TempDir dir;
    ModelConfig c = *preset_config("tiny");
    EXPECT_TRUE(enable_extensions(c, "gru").ok());
    const std::string path = dir.file("base.mmw");
    EXPECT_TRUE(write_random_weights(path, c, {}, DType::f32, R"({"init":"random"})").ok());
    Base out;
    out.parts = test::split_mmw(test::read_bytes(path));
    std::string text = out.parts.header.dump();
    while ((40 + text.size()) % 64 == 0) text += ' ';
    out.file = test::join_mmw(text, out.parts.data);
    out.json_size = text.size();
    out.data_offset = test::get_u64(out.file, 24);
    return out;
  }();
  return b;
}

Status load(const Bytes& bytes) {
  const test::AlignedBytes aligned(bytes);
  auto w = Weights::from_buffer(aligned.data(), aligned.size(), kName);
  // The fuzz entry point must agree with the loader.
  const Status v = validate_mmw_buffer(bytes.data(), bytes.size());
  EXPECT_EQ(v.ok(), w.ok());
  return w.ok() ? Status{} : w.status();
}

// Expect failure with a one-line message "corrupt.mmw: ..." containing one of the
// '|'-separated alternatives of `expected`.
void expect_rejected(const Bytes& bytes, const std::string& expected, const std::string& what) {
  const Status s = load(bytes);
  ASSERT_FALSE(s.ok()) << what << ": accepted";
  EXPECT_EQ(s.code(), ErrorCode::model) << what;
  EXPECT_EQ(s.message().rfind(std::string(kName) + ": ", 0), 0u) << what << ": " << s.message();
  EXPECT_EQ(s.message().find('\n'), std::string::npos) << what;
  EXPECT_LT(s.message().size(), 600u) << what;
  bool found = false;
  size_t start = 0;
  while (start <= expected.size()) {
    const size_t bar = expected.find('|', start);
    const std::string alt = expected.substr(start, bar == std::string::npos ? std::string::npos : bar - start);
    if (s.message().find(alt) != std::string::npos) found = true;
    if (bar == std::string::npos) break;
    start = bar + 1;
  }
  EXPECT_TRUE(found) << what << ": message \"" << s.message() << "\" lacks \"" << expected << "\"";
}

// ---- the matrix -----------------------------------------------------------------------------------

struct Case {
  std::string name;
  std::function<Bytes()> make;
  std::string expected;
};

Bytes with_bytes(std::function<void(Bytes&)> edit) {
  Bytes b = base().file;
  edit(b);
  return b;
}

Bytes with_header(std::function<void(json&)> edit) {
  test::MmwParts p = base().parts;
  edit(p.header);
  return test::join_mmw(p);
}

Bytes with_tensor(size_t i, std::function<void(json&)> edit) {
  return with_header([&](json& h) { edit(h["tensors"][i]); });
}

Bytes with_json_text(const std::string& text) { return test::join_mmw(text, base().parts.data); }

// Rewrites the file with the tensor list changed (data re-laid consistently).
Bytes with_tensor_list(std::function<void(std::vector<TensorRecord>&, std::vector<Bytes>&)> edit) {
  const test::MmwParts& p = base().parts;
  std::vector<TensorRecord> records;
  std::vector<Bytes> datas;
  for (const json& t : p.header["tensors"]) {
    records.push_back({t["name"], *parse_dtype(t["dtype"].get<std::string>()), t["shape"].get<std::vector<int64_t>>()});
    const auto off = t["offset"].get<size_t>(), size = t["size"].get<size_t>();
    datas.emplace_back(p.data.begin() + static_cast<std::ptrdiff_t>(off), p.data.begin() + static_cast<std::ptrdiff_t>(off + size));
  }
  edit(records, datas);
  json tensors = json::array();
  Bytes data;
  for (size_t i = 0; i < records.size(); ++i) {
    tensors.push_back({{"name", records[i].name}, {"dtype", dtype_name(records[i].dtype)}, {"shape", records[i].shape},
                       {"offset", data.size()}, {"size", datas[i].size()}});
    data.insert(data.end(), datas[i].begin(), datas[i].end());
    data.resize((data.size() + 63) / 64 * 64, 0);
  }
  json h = p.header;
  h["tensors"] = tensors;
  return test::join_mmw(h.dump(), data);
}

std::string nested(int depth) {
  std::string s;
  for (int i = 0; i < depth; ++i) s += '[';
  for (int i = 0; i < depth; ++i) s += ']';
  return s;
}

std::vector<Case> corrupt_cases() {
  std::vector<Case> c;
  const uint64_t size = base().file.size();
  const uint64_t data_size = size - base().data_offset;

  // Fixed header.
  for (size_t n : {0, 1, 7, 8, 20, 39}) {
    c.push_back({"HEADER_TOO_SHORT_" + std::to_string(n), [n] { return Bytes(base().file.begin(), base().file.begin() + static_cast<std::ptrdiff_t>(n)); },
                 "smaller than the 40-byte header"});
  }
  for (size_t i = 0; i < 8; ++i) {
    c.push_back({"BAD_MAGIC_" + std::to_string(i), [i] { return with_bytes([i](Bytes& b) { b[i] ^= 0x20; }); }, "bad magic"});
  }
  for (uint32_t v : {0u, 2u, 0xffffffffu}) {
    c.push_back({"BAD_VERSION_" + std::to_string(v), [v] { return with_bytes([v](Bytes& b) { test::set_u32(b, 8, v); }); }, "unsupported version"});
  }
  for (uint32_t a : {0u, 1u, 32u, 63u, 96u, 1u << 17, 0x80000000u}) {
    c.push_back({"BAD_ALIGNMENT_" + std::to_string(a), [a] { return with_bytes([a](Bytes& b) { test::set_u32(b, 12, a); }); }, "header.alignment"});
  }
  for (uint64_t j : {uint64_t{0}, uint64_t{1}, uint64_t{17} << 20, uint64_t{1} << 63, ~uint64_t{0}}) {
    c.push_back({"JSON_SIZE_" + std::to_string(j), [j] { return with_bytes([j](Bytes& b) { test::set_u64(b, 16, j); }); }, "header.json_size"});
  }
  c.push_back({"JSON_SIZE_PAST_EOF", [size] { return with_bytes([size](Bytes& b) { test::set_u64(b, 16, size); }); }, "run past the end of the file"});
  c.push_back({"JSON_SIZE_MINUS_ONE", [] { return with_bytes([](Bytes& b) { test::set_u64(b, 16, base().json_size - 1); }); },
               "padding after the JSON|invalid JSON|header.data_offset"});
  for (int64_t d : {-64, 64, 1}) {
    c.push_back({"DATA_OFFSET_" + std::to_string(d), [d] {
                   return with_bytes([d](Bytes& b) { test::set_u64(b, 24, base().data_offset + static_cast<uint64_t>(d)); });
                 },
                 "header.data_offset"});
  }
  c.push_back({"DATA_OFFSET_HUGE", [] { return with_bytes([](Bytes& b) { test::set_u64(b, 24, ~uint64_t{0}); }); }, "header.data_offset"});
  for (int64_t d : {-1, 1, -64}) {
    c.push_back({"DATA_SIZE_" + std::to_string(d), [data_size, d] {
                   return with_bytes([data_size, d](Bytes& b) { test::set_u64(b, 32, data_size + static_cast<uint64_t>(d)); });
                 },
                 "header.data_size"});
  }
  c.push_back({"DATA_SIZE_HUGE", [] { return with_bytes([](Bytes& b) { test::set_u64(b, 32, ~uint64_t{0}); }); }, "truncated?"});
  c.push_back({"TRAILING_BYTE", [] { return with_bytes([](Bytes& b) { b.push_back(0); }); }, "bytes follow the tensor data"});
  c.push_back({"TRAILING_PAGE", [] { return with_bytes([](Bytes& b) { b.resize(b.size() + 4096, 0); }); }, "bytes follow the tensor data"});
  c.push_back({"NONZERO_PADDING", [] { return with_bytes([](Bytes& b) { b[40 + base().json_size] = 'x'; }); }, "padding after the JSON"});

  // JSON syntax and limits.
  c.push_back({"JSON_TRUNCATED_TEXT", [] { return with_json_text(base().parts.header.dump().substr(0, 500)); }, "invalid JSON"});
  c.push_back({"JSON_GARBAGE", [] { return with_json_text("{\"format\": meshmosaic}"); }, "invalid JSON"});
  c.push_back({"JSON_NUL_INSIDE", [] { std::string t = base().parts.header.dump(); t[10] = '\0'; return with_json_text(t); }, "invalid JSON"});
  c.push_back({"JSON_BAD_UTF8", [] {
                 std::string t = base().parts.header.dump();
                 const size_t at = t.find("random");
                 t[at] = static_cast<char>(0xff);
                 return with_json_text(t);
               },
               "invalid JSON"});
  c.push_back({"JSON_ARRAY", [] { return with_json_text("[1, 2, 3]"); }, "expected an object"});
  c.push_back({"JSON_NUMBER", [] { return with_json_text("42"); }, "expected an object"});
  c.push_back({"JSON_TOO_DEEP", [] { return with_header([](json& h) { h["provenance"]["deep"] = json::parse(nested(40)); }); }, "nested deeper"});
  c.push_back({"JSON_TOO_DEEP_RAW", [] { return with_json_text(nested(100000)); }, "nested deeper"});
  c.push_back({"JSON_TOO_MANY_VALUES", [] {
                 std::string t = "{\"big\": [0";
                 for (int i = 0; i < (1 << 20); ++i) t += ",0";
                 return with_json_text(t + "]}");
               },
               "more than 1048576 values"});
  c.push_back({"JSON_REPEATED_KEY", [] {
                 std::string t = base().parts.header.dump();
                 t.insert(1, "\"format\":\"meshmosaic-weights\",");
                 return with_json_text(t);
               },
               "repeated key \"format\""});
  c.push_back({"JSON_REPEATED_KEY_IN_TENSOR", [] {
                 std::string t = base().parts.header.dump();
                 const size_t at = t.find("{\"dtype\"");
                 t.insert(at + 1, "\"size\":4,");
                 return with_json_text(t);
               },
               "repeated key \"size\""});
  c.push_back({"FORMAT_MISSING", [] { return with_header([](json& h) { h.erase("format"); }); }, "\"format\""});
  c.push_back({"FORMAT_WRONG", [] { return with_header([](json& h) { h["format"] = "gguf"; }); }, "\"format\""});
  c.push_back({"CONFIG_MISSING", [] { return with_header([](json& h) { h.erase("config"); }); }, "config: missing"});
  c.push_back({"CONFIG_NOT_OBJECT", [] { return with_header([](json& h) { h["config"] = "tiny"; }); }, "config: expected a JSON object"});
  c.push_back({"CONFIG_KEY_MISSING", [] { return with_header([](json& h) { h["config"]["encoder"].erase("width"); }); }, "config.encoder.width: missing"});
  c.push_back({"CONFIG_INCONSISTENT", [] { return with_header([](json& h) { h["config"]["decoder"]["n_head"] = 3; }); }, "config.decoder.n_embd"});
  c.push_back({"CONFIG_HUGE_WIDTH", [] { return with_header([](json& h) { h["config"]["decoder"]["n_embd"] = 1 << 30; }); }, "config.decoder.n_embd"});
  c.push_back({"CONFIG_HUGE_LAYERS", [] { return with_header([](json& h) { h["config"]["decoder"]["levels"][0]["n_pre"] = 1 << 30; }); },
               "config.decoder.levels[0].n_pre"});
  c.push_back({"CONFIG_MANY_LEVELS", [] {
                 return with_header([](json& h) {
                   json levels = json::array();
                   for (int i = 0; i < 1000; ++i) levels.push_back({{"n_pre", 1}, {"n_post", 1}, {"shorten", 3}});
                   h["config"]["decoder"]["levels"] = levels;
                 });
               },
               "config.decoder.levels"});
  c.push_back({"PROVENANCE_NOT_OBJECT", [] { return with_header([](json& h) { h["provenance"] = 3; }); }, "provenance: expected an object"});
  c.push_back({"TENSORS_MISSING", [] { return with_header([](json& h) { h.erase("tensors"); }); }, "tensors: missing"});
  c.push_back({"TENSORS_NOT_ARRAY", [] { return with_header([](json& h) { h["tensors"] = json::object(); }); }, "tensors: expected an array"});

  // Tensor entries.
  c.push_back({"TENSOR_NOT_OBJECT", [] { return with_tensor(3, [](json& t) { t = 5; }); }, "tensors[3]: expected an object"});
  c.push_back({"TENSOR_NAME_MISSING", [] { return with_tensor(3, [](json& t) { t.erase("name"); }); }, "tensors[3].name"});
  c.push_back({"TENSOR_NAME_NOT_STRING", [] { return with_tensor(3, [](json& t) { t["name"] = 7; }); }, "tensors[3].name"});
  c.push_back({"TENSOR_NAME_EMPTY", [] { return with_tensor(3, [](json& t) { t["name"] = ""; }); }, "tensors[3].name"});
  c.push_back({"TENSOR_NAME_BAD_CHARS", [] { return with_tensor(3, [](json& t) { t["name"] = "a b/c"; }); }, "tensors[3].name"});
  c.push_back({"TENSOR_NAME_TOO_LONG", [] { return with_tensor(3, [](json& t) { t["name"] = std::string(300, 'a'); }); }, "tensors[3].name"});
  c.push_back({"TENSOR_NAME_DUPLICATE", [] {
                 return with_header([](json& h) { h["tensors"][5]["name"] = h["tensors"][4]["name"]; });
               },
               "appears twice"});
  c.push_back({"TENSOR_DTYPE_MISSING", [] { return with_tensor(2, [](json& t) { t.erase("dtype"); }); }, "dtype missing"});
  c.push_back({"TENSOR_DTYPE_UNKNOWN", [] { return with_tensor(2, [](json& t) { t["dtype"] = "f64"; }); }, "unknown dtype \"f64\""});
  c.push_back({"TENSOR_DTYPE_NUMBER", [] { return with_tensor(2, [](json& t) { t["dtype"] = 0; }); }, "dtype missing or not a string"});
  c.push_back({"TENSOR_SHAPE_MISSING", [] { return with_tensor(2, [](json& t) { t.erase("shape"); }); }, "shape missing"});
  c.push_back({"TENSOR_SHAPE_NOT_ARRAY", [] { return with_tensor(2, [](json& t) { t["shape"] = 16; }); }, "shape missing or not an array"});
  c.push_back({"TENSOR_RANK_5", [] { return with_tensor(2, [](json& t) { t["shape"] = {1, 1, 1, 1, 16}; }); }, "rank 5"});
  c.push_back({"TENSOR_DIM_NEGATIVE", [] { return with_tensor(2, [](json& t) { t["shape"] = {-16}; }); }, "non-negative integers"});
  c.push_back({"TENSOR_DIM_FLOAT", [] { return with_tensor(2, [](json& t) { t["shape"] = {16.0}; }); }, "non-negative integers"});
  c.push_back({"TENSOR_DIM_STRING", [] { return with_tensor(2, [](json& t) { t["shape"] = {"16"}; }); }, "non-negative integers"});
  c.push_back({"TENSOR_DIM_HUGE", [] { return with_tensor(2, [](json& t) { t["shape"] = {uint64_t{1} << 41}; }); }, "too large"});
  c.push_back({"TENSOR_NUMEL_OVERFLOW", [] {
                 return with_tensor(2, [](json& t) { t["shape"] = {uint64_t{1} << 40, uint64_t{1} << 40}; });
               },
               "element count overflows"});
  c.push_back({"TENSOR_Q8_BAD_SHAPE", [] { return with_tensor(2, [](json& t) { t["dtype"] = "q8_0"; }); }, "cannot be stored as q8_0"});
  c.push_back({"TENSOR_SIZE_MISSING", [] { return with_tensor(2, [](json& t) { t.erase("size"); }); }, "size missing"});
  c.push_back({"TENSOR_SIZE_WRONG", [] { return with_tensor(2, [](json& t) { t["size"] = t["size"].get<uint64_t>() + 4; }); }, "size"});
  c.push_back({"TENSOR_SIZE_NEGATIVE", [] { return with_tensor(2, [](json& t) { t["size"] = -64; }); }, "size missing or not a non-negative"});
  c.push_back({"TENSOR_DTYPE_SIZE_MISMATCH", [] { return with_tensor(2, [](json& t) { t["dtype"] = "f16"; }); }, "bytes of f16"});
  c.push_back({"TENSOR_OFFSET_MISSING", [] { return with_tensor(2, [](json& t) { t.erase("offset"); }); }, "offset missing"});
  c.push_back({"TENSOR_OFFSET_NEGATIVE", [] { return with_tensor(2, [](json& t) { t["offset"] = -64; }); }, "offset missing or not a non-negative"});
  c.push_back({"TENSOR_OFFSET_FLOAT", [] { return with_tensor(2, [](json& t) { t["offset"] = 606464.0; }); }, "offset missing or not a non-negative"});
  c.push_back({"TENSOR_OFFSET_MISALIGNED", [] { return with_tensor(2, [](json& t) { t["offset"] = t["offset"].get<uint64_t>() + 4; }); },
               "not a multiple of the alignment"});
  c.push_back({"TENSOR_OVERLAP", [] { return with_tensor(1, [](json& t) { t["offset"] = 0; }); }, "overlaps the previous tensor"});
  c.push_back({"TENSOR_OUT_OF_ORDER", [] {
                 return with_header([](json& h) { std::swap(h["tensors"][1]["offset"], h["tensors"][2]["offset"]); });
               },
               "leaves a hole|overlaps"});
  c.push_back({"TENSOR_HOLE", [] { return with_tensor(1, [](json& t) { t["offset"] = t["offset"].get<uint64_t>() + 64; }); }, "leaves a hole"});
  c.push_back({"TENSOR_OFFSET_HUGE", [] { return with_tensor(1, [](json& t) { t["offset"] = uint64_t{1} << 62; }); }, "leaves a hole"});
  c.push_back({"TENSOR_PAST_END", [] {
                 // Cut the last 64 bytes of data and make the header agree: the last tensor runs past the end.
                 test::MmwParts p = base().parts;
                 p.data.resize(p.data.size() - 64);
                 return test::join_mmw(p);
               },
               "runs past the end of the data section"});
  c.push_back({"TENSOR_HUGE_SIZE", [] {
                 return with_tensor(0, [](json& t) {
                   t["shape"] = {uint64_t{1} << 40, 4096};  // 2^54 bytes claimed
                   t["size"] = uint64_t{1} << 54;
                 });
               },
               "runs past the end of the data section"});
  c.push_back({"DATA_AFTER_LAST_TENSOR", [] {
                 test::MmwParts p = base().parts;
                 p.data.resize(p.data.size() + 64, 0);
                 return test::join_mmw(p);
               },
               "but the tensors end at"});
  c.push_back({"MANY_TENSORS", [] {
                 return with_header([](json& h) {
                   json t = json::array();
                   for (int i = 0; i < 20000; ++i) {
                     t.push_back({{"name", std::string("t").append(std::to_string(i))}, {"dtype", "f32"}, {"shape", {0}}, {"offset", 0}, {"size", 0}});
                   }
                   h["tensors"] = t;
                 });
               },
               "but the tensors end at 0"});

  // Tensor set and shapes against the config.
  c.push_back({"TENSOR_MISSING", [] {
                 return with_tensor_list([](std::vector<TensorRecord>& r, std::vector<Bytes>& d) {
                   r.erase(r.begin() + 7);
                   d.erase(d.begin() + 7);
                 });
               },
               "1 tensor(s) the config needs are missing: transformer.h.pre_layer.0.mlp.swiglu.w2.weight"});
  c.push_back({"TENSOR_EXTRA", [] {
                 return with_tensor_list([](std::vector<TensorRecord>& r, std::vector<Bytes>& d) {
                   r.push_back({"extra.weight", DType::f32, {4}});
                   d.emplace_back(16, 0);
                 });
               },
               "1 unexpected tensor(s) for this config: extra.weight"});
  c.push_back({"TENSOR_RENAMED", [] {
                 return with_tensor_list([](std::vector<TensorRecord>& r, std::vector<Bytes>&) { r[0].name = "lm_head.weights"; });
               },
               "missing: lm_head.weight; 1 unexpected tensor(s) for this config: lm_head.weights"});
  c.push_back({"TENSOR_TRANSPOSED", [] {
                 return with_tensor_list([](std::vector<TensorRecord>& r, std::vector<Bytes>&) { std::swap(r[3].shape[0], r[3].shape[1]); });
               },
               "tensor 'transformer.h.pre_layer.0.attn.attn.weight': shape [16, 48], the config implies [48, 16]"});
  c.push_back({"TENSOR_WRONG_RANK", [] {
                 return with_tensor_list([](std::vector<TensorRecord>& r, std::vector<Bytes>&) { r[2].shape = {4, 4}; });
               },
               "shape [4, 4], the config implies [16]"});
  c.push_back({"EXTENSION_FLAG_WITHOUT_TENSORS", [] {
                 return with_header([](json& h) { h["config"]["extensions"]["global_condition"] = true; });
               },
               "2 tensor(s) the config needs are missing: global_condition.proj.weight, global_condition.proj.bias"});
  c.push_back({"EXTENSION_TENSORS_WITHOUT_FLAG", [] {
                 return with_header([](json& h) { h["config"]["extensions"]["boundary_gru"] = false; });
               },
               "6 unexpected tensor(s) for this config: boundary_gru.gru.weight_ih_l0"});
  c.push_back({"GRU_HIDDEN_MISMATCH", [] { return with_header([](json& h) { h["config"]["extensions"]["gru_hidden"] = 9; }); },
               "tensor 'boundary_gru.gru.weight_ih_l0': shape [24, 16], the config implies [27, 16]"});
  return c;
}

TEST(CorruptFiles, BaseIsValid) {
  const Status s = load(base().file);
  EXPECT_TRUE(s.ok()) << s.message();
  // The rebuild helpers reproduce a valid file when nothing is edited.
  EXPECT_TRUE(load(with_header([](json&) {})).ok());
  EXPECT_TRUE(load(with_tensor_list([](std::vector<TensorRecord>&, std::vector<Bytes>&) {})).ok());
}

TEST(CorruptFiles, Matrix) {
  const std::vector<Case> cases = corrupt_cases();
  EXPECT_GT(cases.size(), 90u);
  for (const Case& tc : cases) {
    SCOPED_TRACE(tc.name);
    const auto t0 = std::chrono::steady_clock::now();
    expect_rejected(tc.make(), tc.expected, tc.name);
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    if (std::getenv("MM_CASE_TIMES")) std::printf("%-40s %8.1f ms\n", tc.name.c_str(), ms);
  }
}

TEST(CorruptFiles, UnknownKeysAreIgnored) {
  const Bytes b = with_header([](json& h) {
    h["future"] = {{"a", 1}};
    h["config"]["decoder"]["future"] = true;
    h["tensors"][0]["checksum"] = "abc";
  });
  const Status s = load(b);
  EXPECT_TRUE(s.ok()) << s.message();
}

TEST(CorruptFiles, TruncatedEverywhere) {
  const Bytes& file = base().file;
  const size_t header_end = static_cast<size_t>(base().data_offset) + 256;
  size_t n_checked = 0;
  for (size_t n = 0; n < file.size(); n += (n < header_end ? 1 : 509)) {
    const Status s = validate_mmw_buffer(file.data(), n);
    ASSERT_FALSE(s.ok()) << n;
    ASSERT_TRUE(s.message().find(n < 40 ? "smaller than the 40-byte header" : "truncated?") != std::string::npos) << n << ": " << s.message();
    ++n_checked;
  }
  EXPECT_FALSE(validate_mmw_buffer(file.data(), file.size() - 1).ok());
  EXPECT_GT(n_checked, 1000u);
}

TEST(CorruptFiles, TruncatedFileOnDisk) {
  test::TempDir dir;
  const Bytes& file = base().file;
  for (size_t n : {size_t{0}, size_t{39}, size_t{100}, file.size() / 2, file.size() - 1}) {
    const std::string path = dir.file(std::string("t").append(std::to_string(n)).append(".mmw"));
    test::write_bytes(path, Bytes(file.begin(), file.begin() + static_cast<std::ptrdiff_t>(n)));
    auto w = Weights::open(path);
    ASSERT_FALSE(w.ok()) << n;
    EXPECT_EQ(w.status().message().rfind(path + ": ", 0), 0u) << w.status().message();
  }
}

// Random flips of 1-4 bytes in the fixed header and the JSON: whatever happens, no crash, and a
// failure is one line naming the file. (Values in the data section are not validated, so flips
// there are accepted: checked too.)
TEST(CorruptFiles, RandomByteFlips) {
  const Bytes& file = base().file;
  const size_t header_bytes = 40 + static_cast<size_t>(base().json_size);
  Rng rng(2024);
  int n_rejected = 0;
  const int n_iter = 1500;
  for (int it = 0; it < n_iter; ++it) {
    Bytes b = file;
    const int n_flips = 1 + static_cast<int>(rng.below(4));
    for (int f = 0; f < n_flips; ++f) {
      const size_t at = static_cast<size_t>(rng.below(header_bytes));
      b[at] = static_cast<unsigned char>(b[at] ^ (1u << rng.below(8)));
    }
    const Status s = load(b);
    if (!s.ok()) {
      ++n_rejected;
      ASSERT_EQ(s.message().rfind(std::string(kName) + ": ", 0), 0u) << s.message();
      ASSERT_EQ(s.message().find('\n'), std::string::npos) << s.message();
    }
  }
  EXPECT_GT(n_rejected, n_iter / 2);  // most flips in structure must be caught
  for (int it = 0; it < 50; ++it) {
    Bytes b = file;
    const size_t at = static_cast<size_t>(base().data_offset + rng.below(file.size() - base().data_offset));
    b[at] ^= 0xff;
    EXPECT_TRUE(load(b).ok());
  }
}

}  // namespace
}  // namespace mm
