// Writer + loader round trips, random initialisation, tools.
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <type_traits>

#include "meshmosaic/weights/tools.h"
#include "meshmosaic/weights/weights.h"
#include "meshmosaic/weights/writer.h"
#include "mmw_test_util.h"

namespace mm {
namespace {

using json = nlohmann::json;
using test::TempDir;

ModelConfig tiny() { return *preset_config("tiny"); }

// tiny with widths that are multiples of 32, so q8_0 applies to most matrices.
ModelConfig tiny32() {
  ModelConfig c = tiny();
  c.decoder.n_embd = 32;
  c.decoder.head_size = 16;
  c.decoder.intermediate_size = 64;
  c.encoder.width = 32;
  c.encoder.cond_dim = 64;
  return c;
}

Weights open_ok(const std::string& path) {
  auto w = Weights::open(path);
  EXPECT_TRUE(w.ok()) << w.status().message();
  return std::move(w).value();
}

std::string write_random(const TempDir& dir, const std::string& name, const ModelConfig& c, uint64_t seed = 1,
                         DType dtype = DType::f32, bool zero_ext = false) {
  const std::string path = dir.file(name);
  RandomInit init;
  init.seed = seed;
  init.zero_extensions = zero_ext;
  const Status s = write_random_weights(path, c, init, dtype, R"({"init":"random"})");
  EXPECT_TRUE(s.ok()) << s.message();
  return path;
}

std::vector<float> expected_values(const ModelConfig& c, const TensorSpec& spec, uint64_t seed, bool zero_ext = false) {
  std::vector<float> v(static_cast<size_t>(spec.numel()));
  RandomInit init;
  init.seed = seed;
  init.zero_extensions = zero_ext;
  random_tensor_values(c, init, spec, v.data());
  return v;
}

TEST(WeightsRoundTrip, RandomTinyF32) {
  TempDir dir;
  const ModelConfig c = tiny();
  const std::string path = write_random(dir, "tiny.mmw", c, 5);
  EXPECT_LT(std::filesystem::file_size(path), 1000000u);
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir.path()), std::filesystem::directory_iterator()), 1);
  const Weights w = open_ok(path);
  EXPECT_EQ(config_to_json_text(w.config()), config_to_json_text(c));
  EXPECT_EQ(w.version(), 1u);
  EXPECT_EQ(w.alignment(), 64u);
  EXPECT_EQ(json::parse(w.provenance_json())["init"], "random");
  const auto specs = expected_tensors(c);
  ASSERT_EQ(w.tensors().size(), specs.size());
  const auto* base = static_cast<const unsigned char*>(w.tensors().front().data);
  for (size_t i = 0; i < specs.size(); ++i) {
    const TensorView& t = w.tensors()[i];
    EXPECT_EQ(t.name, specs[i].name);
    EXPECT_TRUE(std::equal(t.shape.begin(), t.shape.end(), specs[i].shape.begin(), specs[i].shape.end())) << t.name;
    EXPECT_EQ(t.role, specs[i].role);
    EXPECT_EQ(t.dtype, DType::f32);
    EXPECT_EQ(reinterpret_cast<uintptr_t>(t.data) % 64, 0u) << t.name;
    EXPECT_EQ(static_cast<const unsigned char*>(t.data) - base, static_cast<std::ptrdiff_t>(t.offset));
    ASSERT_NE(t.f32(), nullptr);
    EXPECT_EQ(t.to_f32(), expected_values(c, specs[i], 5)) << t.name;
    EXPECT_EQ(w.find(t.name), &t);
  }
}

TEST(WeightsRoundTrip, DeterministicPerSeedAndIndependentOfExtensions) {
  TempDir dir;
  const auto a = test::read_bytes(write_random(dir, "a.mmw", tiny(), 1));
  const auto b = test::read_bytes(write_random(dir, "b.mmw", tiny(), 1));
  const auto c = test::read_bytes(write_random(dir, "c.mmw", tiny(), 2));
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
  // The same base tensors whether or not extensions are on (streams are keyed by name).
  ModelConfig ext = tiny();
  ASSERT_TRUE(enable_extensions(ext, "gru,global,prefix").ok());
  const Weights base = open_ok(dir.file("a.mmw"));
  const Weights with = open_ok(write_random(dir, "e.mmw", ext, 1));
  EXPECT_EQ(with.tensors().size(), base.tensors().size() + 8);
  for (const TensorView& t : base.tensors()) {
    const TensorView* u = with.find(t.name);
    ASSERT_NE(u, nullptr) << t.name;
    EXPECT_EQ(u->to_f32(), t.to_f32()) << t.name;
  }
}

TEST(WeightsRoundTrip, ExtensionsRandomOrZero) {
  TempDir dir;
  ModelConfig c = tiny();
  ASSERT_TRUE(enable_extensions(c, "global,gru", 12).ok());
  EXPECT_TRUE(c.extensions.global_condition);
  EXPECT_TRUE(c.extensions.boundary_gru);
  EXPECT_FALSE(c.extensions.boundary_prefix);
  EXPECT_EQ(c.extensions.gru_hidden, 12);
  for (bool zero : {false, true}) {
    const Weights w = open_ok(write_random(dir, zero ? "z.mmw" : "r.mmw", c, 3, DType::f32, zero));
    EXPECT_TRUE(w.config()->extensions.boundary_gru);
    for (const char* name : {"global_condition.proj.weight", "global_condition.proj.bias", "boundary_gru.proj.weight", "boundary_gru.proj.bias"}) {
      auto t = w.get(name);
      ASSERT_TRUE(t.ok()) << name;
      double sum_abs = 0;
      for (float v : t->to_f32()) sum_abs += std::fabs(v);
      if (zero) {
        EXPECT_EQ(sum_abs, 0.0) << name;
      } else {
        EXPECT_GT(sum_abs, 0.0) << name;
      }
    }
    // The GRU itself is never zero (only the output projection is zero-initialised).
    auto gru = w.get("boundary_gru.gru.weight_hh_l0", {36, 12});
    ASSERT_TRUE(gru.ok()) << gru.status().message();
    const auto v = gru->to_f32();
    const float bound = 1.0f / std::sqrt(12.0f);
    float amax = 0;
    for (float x : v) amax = std::max(amax, std::fabs(x));
    EXPECT_GT(amax, 0.5f * bound);
    EXPECT_LE(amax, bound);
  }
  EXPECT_FALSE(enable_extensions(c, "gru,bogus").ok());
}

TEST(WeightsRoundTrip, HalfAndQuantisedDtypes) {
  TempDir dir;
  const ModelConfig c = tiny32();
  ASSERT_TRUE(validate_config(c).ok()) << validate_config(c).message();
  for (DType dt : {DType::f16, DType::bf16, DType::q8_0}) {
    const Weights w = open_ok(write_random(dir, std::string(dtype_name(dt)) + ".mmw", c, 9, dt));
    int n_converted = 0;
    for (const TensorView& t : w.tensors()) {
      const DType want = storage_dtype(dt, t.shape);
      EXPECT_EQ(t.dtype, want) << t.name;
      if (t.rank() == 1) {
        EXPECT_EQ(t.dtype, DType::f32) << t.name;
      }
      n_converted += t.dtype == dt;
      // Values are exactly the f32 values converted once.
      TensorSpec spec{std::string(t.name), std::vector<int64_t>(t.shape.begin(), t.shape.end()), t.role};
      const std::vector<float> f = expected_values(c, spec, 9);
      std::vector<unsigned char> packed(*tensor_bytes(t.dtype, t.shape));
      f32_to_dtype(t.dtype, f.data(), t.numel(), packed.data());
      ASSERT_EQ(packed.size(), t.n_bytes);
      EXPECT_EQ(std::memcmp(packed.data(), t.data, t.n_bytes), 0) << t.name;
    }
    EXPECT_GT(n_converted, 50) << dtype_name(dt);
  }
}

TEST(WeightsRoundTrip, InitStatistics) {
  const ModelConfig c = *preset_config("small");
  for (const TensorSpec& s : expected_tensors(c)) {
    if (s.name != "transformer.h.pre_layer.0.mlp.swiglu.w1.weight" && s.name != "transformer.h.pre_layer.0.mlp.swiglu.w3.weight" &&
        s.name != "transformer.h.pre_layer.0.norm_1.weight" && s.name != "transformer.wte.weight") {
      continue;
    }
    const std::vector<float> v = expected_values(c, s, 1);
    double sum = 0, sum2 = 0;
    float lo = v[0], hi = v[0];
    for (float x : v) {
      sum += x;
      sum2 += static_cast<double>(x) * x;
      lo = std::min(lo, x);
      hi = std::max(hi, x);
    }
    const double mean = sum / static_cast<double>(v.size());
    const double sd = std::sqrt(sum2 / static_cast<double>(v.size()) - mean * mean);
    if (s.role == TensorRole::norm_weight) {
      EXPECT_GE(lo, 0.9f);
      EXPECT_LE(hi, 1.1f);
      EXPECT_NEAR(mean, 1.0, 0.03);
    } else if (s.role == TensorRole::embedding) {
      EXPECT_NEAR(sd, 1.0, 0.02);
    } else if (s.role == TensorRole::residual_out) {
      // 1/sqrt(512) / sqrt(2 * 10 blocks)
      EXPECT_NEAR(sd, 1.0 / std::sqrt(512.0) / std::sqrt(20.0), 0.002);
    } else {
      EXPECT_NEAR(sd, 1.0 / std::sqrt(128.0), 0.003);
      EXPECT_NEAR(mean, 0.0, 0.003);
    }
  }
}

TEST(WeightsRoundTrip, FromBufferMatchesOpen) {
  TempDir dir;
  const std::string path = write_random(dir, "t.mmw", tiny());
  const test::AlignedBytes bytes(test::read_bytes(path));
  auto w = Weights::from_buffer(bytes.data(), bytes.size(), "mem.mmw");
  ASSERT_TRUE(w.ok()) << w.status().message();
  EXPECT_EQ(w->path(), "mem.mmw");
  EXPECT_EQ(w->file_size(), bytes.size());
  const Weights f = open_ok(path);
  const uint64_t data_offset = test::get_u64(test::read_bytes(path), 24);
  ASSERT_EQ(w->tensors().size(), f.tensors().size());
  for (size_t i = 0; i < f.tensors().size(); ++i) {
    EXPECT_EQ(std::memcmp(w->tensors()[i].data, f.tensors()[i].data, f.tensors()[i].n_bytes), 0);
    EXPECT_EQ(static_cast<const unsigned char*>(w->tensors()[i].data) - bytes.data(),
              static_cast<std::ptrdiff_t>(data_offset + w->tensors()[i].offset));
  }
  EXPECT_TRUE(validate_mmw_buffer(bytes.data(), bytes.size()).ok());
  // Misaligned: from_buffer refuses (views would be misaligned), validation alone is fine.
  std::vector<unsigned char> shifted(bytes.size() + 1);
  std::memcpy(shifted.data() + 1, bytes.data(), bytes.size());
  EXPECT_TRUE(validate_mmw_buffer(shifted.data() + 1, bytes.size()).ok());
  const auto* p = shifted.data() + 1;
  if (reinterpret_cast<uintptr_t>(p) % 64 != 0) {
    EXPECT_FALSE(Weights::from_buffer(p, bytes.size(), "x").ok());
  }
}

TEST(WeightsLookup, GetChecksShapeAndDtype) {
  TempDir dir;
  const Weights w = open_ok(write_random(dir, "t.mmw", tiny()));
  EXPECT_TRUE(w.get("lm_head.weight", {4738, 16}).ok());
  auto bad = w.get("lm_head.weight", {16, 4738});
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("lm_head.weight"), std::string::npos);
  EXPECT_NE(bad.status().message().find("[4738, 16]"), std::string::npos);
  auto none = w.get("nope.weight");
  ASSERT_FALSE(none.ok());
  EXPECT_EQ(none.status().code(), ErrorCode::model);
  EXPECT_EQ(w.find("nope.weight"), nullptr);
  auto f = w.get_f32("transformer.ln_f.weight", {16});
  ASSERT_TRUE(f.ok());
  EXPECT_EQ(*f, w.find("transformer.ln_f.weight")->f32());
  // Copies share the mapping; views stay valid after the original is gone.
  const TensorView* view = nullptr;
  std::vector<float> before;
  Weights copy = w;
  {
    const Weights moved = std::move(copy);
    view = moved.find("norm.weight");
    before = view->to_f32();
  }
  EXPECT_EQ(w.find("norm.weight")->to_f32(), before);

  const Weights h = open_ok(write_random(dir, "h.mmw", tiny(), 1, DType::bf16));
  auto not_f32 = h.get_f32("lm_head.weight", {4738, 16});
  ASSERT_FALSE(not_f32.ok());
  EXPECT_NE(not_f32.status().message().find("dtype bf16"), std::string::npos);
}

TEST(WeightsOpen, FileLevelErrors) {
  TempDir dir;
  auto missing = Weights::open(dir.file("missing.mmw"));
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), ErrorCode::model);
  EXPECT_EQ(missing.status().message().rfind(dir.file("missing.mmw") + ": cannot open", 0), 0u) << missing.status().message();
  auto directory = Weights::open(dir.path());
  ASSERT_FALSE(directory.ok());
  EXPECT_NE(directory.status().message().find("not a regular file"), std::string::npos);
  test::write_bytes(dir.file("empty.mmw"), {});
  auto empty = Weights::open(dir.file("empty.mmw"));
  ASSERT_FALSE(empty.ok());
  EXPECT_NE(empty.status().message().find("0 bytes"), std::string::npos);
  // A FIFO must be refused at once, not waited on.
  const std::string fifo = dir.file("fifo.mmw");
  ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
  auto f = Weights::open(fifo);
  ASSERT_FALSE(f.ok());
  EXPECT_NE(f.status().message().find("not a regular file"), std::string::npos);
}

// The config of an open file was validated while it was read (config_from_json); nothing
// validates it again: the writer and the model take the ValidConfig the file holds.
static_assert(std::is_same_v<decltype(std::declval<const Weights&>().config()), const ValidConfig&>);
static_assert(!std::is_invocable_v<decltype(&write_weights), const std::string&, const ModelConfig&, DType,
                                   const std::string&, const TensorFill&>);

// The shipped demo model loads unchanged, and the config text written for what was read is the
// file's own, byte for byte.
TEST(WeightsOpen, DemoModelConfigTextUnchanged) {
  const std::string path = std::string(MESHMOSAIC_SOURCE_DIR) + "/models/demo.mmw";
  const Weights w = open_ok(path);
  std::ifstream in(path, std::ios::binary);
  std::string fixed(kMmwFixedHeaderBytes, '\0');
  ASSERT_TRUE(in.read(fixed.data(), static_cast<std::streamsize>(fixed.size())));
  uint64_t json_size = 0;
  std::memcpy(&json_size, fixed.data() + 16, sizeof(json_size));
  ASSERT_LT(json_size, kMmwMaxJsonBytes);
  std::string header(static_cast<size_t>(json_size), '\0');
  ASSERT_TRUE(in.read(header.data(), static_cast<std::streamsize>(header.size())));
  json config;
  config_to_json(w.config(), config);
  EXPECT_EQ(header.rfind("{\"config\":" + config.dump() + ",", 0), 0u) << header.substr(0, 200);
}

TEST(WeightsWriter, ErrorsLeaveNoFile) {
  TempDir dir;
  const ModelConfig c = tiny();
  const std::string in_missing_dir = dir.file("no/such/dir/x.mmw");
  const Status s = write_random_weights(in_missing_dir, c, {}, DType::f32, "{}");
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.code(), ErrorCode::usage);
  EXPECT_NE(s.message().find(in_missing_dir), std::string::npos);
  EXPECT_FALSE(write_random_weights(dir.file("p.mmw"), c, {}, DType::f32, "[1]").ok());  // provenance must be an object
  EXPECT_FALSE(std::filesystem::exists(dir.file("p.mmw")));
  ModelConfig bad = c;
  bad.decoder.n_head = 3;
  EXPECT_FALSE(write_random_weights(dir.file("b.mmw"), bad, {}, DType::f32, "{}").ok());
  EXPECT_FALSE(std::filesystem::exists(dir.file("b.mmw")));

  const std::string path = dir.file("w.mmw");
  {
    auto w = MmwWriter::create(path, c, "{}", {{"a", DType::f32, {2}}, {"b", DType::f16, {3}}});
    ASSERT_TRUE(w.ok()) << w.status().message();
    const float a[2] = {1, 2};
    EXPECT_FALSE(w->write_tensor(a, 4).ok());   // wrong size
  }
  EXPECT_TRUE(std::filesystem::is_empty(dir.path()));  // neither the output nor its temporary
  {
    auto w = MmwWriter::create(path, c, "{}", {{"a", DType::f32, {2}}, {"b", DType::f16, {3}}});
    ASSERT_TRUE(w.ok());
    const float a[2] = {1, 2};
    EXPECT_TRUE(w->write_tensor(a, 8).ok());
    EXPECT_FALSE(w->finish().ok());  // b not written
  }
  EXPECT_TRUE(std::filesystem::is_empty(dir.path()));  // neither the output nor its temporary
  // The writer writes what it is told; the loader then rejects the tensor set.
  {
    auto w = MmwWriter::create(path, c, "{}", {{"a", DType::f32, {2}}});
    ASSERT_TRUE(w.ok());
    const float a[2] = {1, 2};
    ASSERT_TRUE(w->write_tensor(a, 8).ok());
    ASSERT_TRUE(w->finish().ok());
  }
  auto r = Weights::open(path);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("missing"), std::string::npos);
  EXPECT_NE(r.status().message().find("unexpected tensor(s) for this config: a"), std::string::npos) << r.status().message();
}

TEST(WeightsTools, InfoAndDump) {
  TempDir dir;
  ModelConfig c = tiny();
  ASSERT_TRUE(enable_extensions(c, "gru").ok());
  const Weights w = open_ok(write_random(dir, "t.mmw", c, 4, DType::f16));
  const std::string text = weights_info_text(w);
  EXPECT_NE(text.find("boundary_gru on (H 8)"), std::string::npos) << text;
  EXPECT_NE(text.find("window 90 / slide 45"), std::string::npos);
  EXPECT_NE(text.find("boundary_gru.gru.weight_ih_l0"), std::string::npos);
  const json j = json::parse(weights_info_json(w));
  EXPECT_EQ(j["tensors"].size(), w.tensors().size());
  EXPECT_EQ(j["parameters"].get<int64_t>(), parameter_count(c));
  EXPECT_EQ(j["config"]["extensions"]["gru_hidden"], 8);
  EXPECT_EQ(j["tensors"][0]["dtype"], "f16");
  const std::string out = dir.file("dump.f32");
  ASSERT_TRUE(dump_weights_f32(w, out).ok());
  const auto dumped = test::read_bytes(out);
  ASSERT_EQ(dumped.size(), static_cast<size_t>(parameter_count(c)) * 4);
  size_t at = 0;
  for (const TensorView& t : w.tensors()) {
    const std::vector<float> v = t.to_f32();
    EXPECT_EQ(std::memcmp(dumped.data() + at, v.data(), v.size() * 4), 0) << t.name;
    at += v.size() * 4;
  }
  for (const TensorValueStats& st : scan_weight_values(w)) {
    EXPECT_EQ(st.n_nan + st.n_inf, 0) << st.name;
  }
}

// f32 -> f16 keeps config and provenance and stores each value as the f16 writer would; f16 -> f32
// then gives back exactly those values; the same file converted to its own dtype is byte-identical.
TEST(WeightsTools, Convert) {
  TempDir dir;
  ModelConfig c = tiny();
  ASSERT_TRUE(enable_extensions(c, "gru,global").ok());
  const std::string f32_path = write_random(dir, "a.mmw", c, 3);
  const Weights a = open_ok(f32_path);
  ASSERT_TRUE(convert_weights(a, DType::f16, dir.file("b.mmw")).ok());
  const Weights b = open_ok(dir.file("b.mmw"));
  EXPECT_EQ(json::parse(b.provenance_json())["init"], "random");
  EXPECT_EQ(json::parse(b.provenance_json())["dtype"], "f16");
  EXPECT_EQ(json::parse(weights_info_json(b))["config"], json::parse(weights_info_json(a))["config"]);
  ASSERT_EQ(a.tensors().size(), b.tensors().size());
  const Weights direct = open_ok(write_random(dir, "direct.mmw", c, 3, DType::f16));
  for (size_t i = 0; i < a.tensors().size(); ++i) {
    const TensorView &ta = a.tensors()[i], &tb = b.tensors()[i];
    EXPECT_EQ(ta.name, tb.name);
    EXPECT_EQ(tb.dtype, direct.tensors()[i].dtype) << tb.name;
    const std::vector<float> va = ta.to_f32(), vb = tb.to_f32();
    EXPECT_EQ(vb, direct.tensors()[i].to_f32()) << tb.name;
    for (size_t k = 0; k < va.size(); ++k) {
      const float want = tb.dtype == DType::f16 ? f16_to_f32(f32_to_f16(va[k])) : va[k];  // 1-D tensors stay f32
      ASSERT_EQ(vb[k], want) << tb.name << " " << k;
    }
  }
  ASSERT_TRUE(convert_weights(b, DType::f32, dir.file("c.mmw")).ok());
  const Weights back = open_ok(dir.file("c.mmw"));
  for (size_t i = 0; i < b.tensors().size(); ++i) EXPECT_EQ(back.tensors()[i].to_f32(), b.tensors()[i].to_f32());
  ASSERT_TRUE(convert_weights(b, DType::f16, dir.file("d.mmw")).ok());
  EXPECT_EQ(test::read_bytes(dir.file("d.mmw")), test::read_bytes(dir.file("b.mmw")));
}

}  // namespace
}  // namespace mm
