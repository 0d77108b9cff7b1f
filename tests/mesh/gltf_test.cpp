// glTF 2.0 reading and writing: the samples of tests/data/gltf (README there), the bad-input
// table of the glTF formats, and the Khronos validator on what we write (where node is present).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <nlohmann/json.hpp>

#include "meshmosaic/mesh/io.h"
#include "test_util.h"

namespace mm {
namespace {

using nlohmann::json;
using testing_util::data_path;
using testing_util::read_bytes;
using testing_util::TempDir;
using testing_util::write_bytes;

// Six times the signed volume: positive for a closed mesh wound outwards.
double signed_volume(const Mesh& m) {
  double v = 0;
  for (const Face& f : m.faces) v += m.vertices[f[0]].dot(m.vertices[f[1]].cross(m.vertices[f[2]]));
  return v / 6;
}

struct Sample {
  const char* file;
  size_t faces;          // what the default scene shows: validator triangles x instances
  size_t validator_triangles;  // the Khronos validator's count (per mesh primitive, not instance)
  double volume;         // signed volume of what we read (NaN: open, not checked)
};

const Sample kSamples[] = {
    {"cube.glb", 12, 12, 1.0},
    {"cube-external.gltf", 12, 12, 1.0},
    {"modes.gltf", 14, 14, std::nan("")},
    {"hierarchy.glb", 36, 12, 1.0 + 8.0 + 1.0},     // cube, cube x2, mirrored cube
    {"quantized.glb", 24, 24, 27.0 + 1728.0},       // [0,1]^3 and [0,4]^3, both scaled by 3
    {"sparse.glb", 13, 13, std::nan("")},
    {"draco.glb", 156, 156, std::nan("")},
};

std::string gltf_sample(const std::string& name) { return data_path("gltf/" + name); }

TEST(Gltf, SamplesReadWithTheirFaceCountsAndPlacement) {
  for (const Sample& s : kSamples) {
    std::vector<std::string> notes;
    ReadOptions options;
    options.notes = &notes;
    auto mesh = read_mesh(gltf_sample(s.file), options);
    ASSERT_TRUE(mesh.ok()) << s.file << ": " << mesh.status().message();
    EXPECT_EQ(mesh->n_faces(), s.faces) << s.file;
    if (!std::isnan(s.volume)) {
      EXPECT_NEAR(signed_volume(*mesh), s.volume, 1e-9) << s.file;
    }
    EXPECT_EQ(notes.size(), std::string(s.file) == "modes.gltf" ? 1u : 0u) << s.file;
  }
}

TEST(Gltf, NodeTransformsComposeThroughTheHierarchy) {
  auto mesh = read_mesh(gltf_sample("hierarchy.glb"));
  ASSERT_TRUE(mesh.ok()) << mesh.status().message();
  // Root at z + 10; a cube scaled 2, moved 5 along x, turned 90 degrees about z; a mirrored cube
  // at x - 3. The second scene (a cube at x = 100) is not the default one.
  const BoundingBox box = bounding_box(*mesh);
  EXPECT_TRUE(box.min.isApprox(Vec3(-4, 0, 10), 1e-12)) << box.min.transpose();
  EXPECT_TRUE(box.max.isApprox(Vec3(1, 7, 12), 1e-12)) << box.max.transpose();
}

TEST(Gltf, StripsFansAndSkippedPrimitivesAreNoted) {
  std::vector<std::string> notes;
  ReadOptions options;
  options.notes = &notes;
  auto mesh = read_mesh(gltf_sample("modes.gltf"), options);
  ASSERT_TRUE(mesh.ok()) << mesh.status().message();
  ASSERT_EQ(notes.size(), 1u);
  EXPECT_NE(notes[0].find("skipped 2 point or line primitive"), std::string::npos) << notes[0];
  // Every triangle of the strip and the fan faces +z, like the two unindexed ones.
  for (const Face& f : mesh->faces)
    EXPECT_GT(face_cross(*mesh, static_cast<size_t>(&f - mesh->faces.data())).z(), 0.0);
}

TEST(Gltf, SparseAccessorsReplaceTheirElements) {
  auto mesh = read_mesh(gltf_sample("sparse.glb"));
  ASSERT_TRUE(mesh.ok()) << mesh.status().message();
  const auto has = [&](const Vec3& p) {
    for (const Vec3& v : mesh->vertices)
      if (v == p) return true;
    return false;
  };
  EXPECT_TRUE(has(Vec3(1, 1.5, 1.5)));
  EXPECT_FALSE(has(Vec3(1, 1, 1)));    // replaced
  EXPECT_TRUE(has(Vec3(0, 1, 3)));     // the triangle with no buffer view of its own
}

TEST(Gltf, DracoPrimitiveDecodesLikeTheDracoFile) {
  auto from_gltf = read_mesh(gltf_sample("draco.glb"));
  auto from_drc = read_mesh(std::string(MM_TEST_DATA_DIR) + "/../fuzz/drc/boat_edgebreaker.drc");
  ASSERT_TRUE(from_gltf.ok()) << from_gltf.status().message();
  ASSERT_TRUE(from_drc.ok()) << from_drc.status().message();
  EXPECT_EQ(from_gltf->vertices, from_drc->vertices);
  EXPECT_EQ(from_gltf->faces, from_drc->faces);
}

TEST(Gltf, ExternalBuffersNeedTheFilesFolder) {
  const std::string path = gltf_sample("cube-external.gltf");
  auto in_memory = read_mesh_data(read_bytes(path), MeshFormat::gltf, "cube-external.gltf");
  ASSERT_FALSE(in_memory.ok());
  EXPECT_NE(in_memory.status().message().find("embedded data only"), std::string::npos)
      << in_memory.status().message();
  ReadOptions options;
  options.resource_folder = data_path("gltf");
  EXPECT_TRUE(read_mesh_data(read_bytes(path), MeshFormat::gltf, "cube-external.gltf", options).ok());
}

// ---- bad input ----

// A GLB of `doc` with `bin` as its BIN chunk (padded).
std::string glb(const json& doc, std::string bin) {
  std::string text = doc.dump();
  text.resize((text.size() + 3) / 4 * 4, ' ');
  bin.resize((bin.size() + 3) / 4 * 4, '\0');
  std::string out = "glTF";
  const auto u32 = [&](uint32_t v) { out.append(reinterpret_cast<const char*>(&v), 4); };
  u32(2);
  u32(static_cast<uint32_t>(12 + 8 + text.size() + (bin.empty() ? 0 : 8 + bin.size())));
  u32(static_cast<uint32_t>(text.size()));
  u32(0x4E4F534A);
  out += text;
  if (!bin.empty()) {
    u32(static_cast<uint32_t>(bin.size()));
    u32(0x004E4942);
    out += bin;
  }
  return out;
}

// One triangle: positions (36 bytes) then uint16 indices (6 bytes), in buffer 0.
struct Triangle {
  json doc;
  std::string bin;
};

Triangle triangle(const float* coords = nullptr) {
  const float xyz[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  const uint16_t idx[3] = {0, 1, 2};
  Triangle t;
  t.bin.assign(reinterpret_cast<const char*>(coords ? coords : xyz), 36);
  t.bin.append(reinterpret_cast<const char*>(idx), 6);
  t.doc = {
      {"asset", {{"version", "2.0"}}},
      {"buffers", {{{"byteLength", 42}}}},
      {"bufferViews", {{{"buffer", 0}, {"byteOffset", 0}, {"byteLength", 36}},
                       {{"buffer", 0}, {"byteOffset", 36}, {"byteLength", 6}}}},
      {"accessors", {{{"bufferView", 0}, {"componentType", 5126}, {"count", 3}, {"type", "VEC3"}},
                     {{"bufferView", 1}, {"componentType", 5123}, {"count", 3}, {"type", "SCALAR"}}}},
      {"meshes", {{{"primitives", {{{"attributes", {{"POSITION", 0}}}, {"indices", 1}}}}}}},
      {"nodes", {{{"mesh", 0}}}},
      {"scenes", {{{"nodes", {0}}}}},
      {"scene", 0},
  };
  return t;
}

std::string triangle_glb() {
  const Triangle t = triangle();
  return glb(t.doc, t.bin);
}

// The triangle with a NaN x at its second corner.
Triangle nan_triangle() {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float xyz[9] = {0, 0, 0, nan, 0, 0, 0, 1, 0};
  return triangle(xyz);
}

// `bytes` as a base64 data URI, the way a .gltf embeds a buffer.
std::string data_uri(const std::string& bytes) {
  static const char* digits = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out = "data:application/octet-stream;base64,";
  for (size_t i = 0; i < bytes.size(); i += 3) {
    uint32_t v = 0;
    for (size_t k = 0; k < 3; ++k) v = v << 8 | (i + k < bytes.size() ? static_cast<uint8_t>(bytes[i + k]) : 0);
    for (size_t k = 0; k < 4; ++k) out += k <= (bytes.size() - i) ? digits[(v >> (18 - 6 * k)) & 63] : '=';
  }
  return out;
}

struct BadCase {
  const char* name;
  const char* file;
  std::string bytes;
  std::string expected;  // in the message
};

std::vector<BadCase> bad_cases() {
  std::vector<BadCase> cases;
  const std::string good = triangle_glb();
  const auto patched = [&](size_t at, uint32_t value) {
    std::string s = good;
    std::memcpy(s.data() + at, &value, 4);
    return s;
  };
  cases.push_back({"wrong magic", "m.glb", "glTX" + good.substr(4), "wrong magic"});
  cases.push_back({"wrong version", "v.glb", patched(4, 1), "GLB version 1"});
  cases.push_back({"length field", "l.glb", patched(8, static_cast<uint32_t>(good.size() + 4)), "gives length"});
  cases.push_back({"JSON chunk length", "j.glb", patched(12, 1u << 20), "JSON chunk length"});
  {
    uint32_t json_length;
    std::memcpy(&json_length, good.data() + 12, 4);
    cases.push_back({"BIN chunk length", "b.glb", patched(20 + json_length, 4096), "chunk length"});
  }
  {
    std::string s = good;
    s[20] = '[';
    cases.push_back({"broken JSON", "bj.glb", s, "malformed glTF"});
  }
  cases.push_back({"short", "s.glb", good.substr(0, 12), "shorter than"});
  Triangle t = triangle();
  t.doc["bufferViews"][0]["byteLength"] = 4000;
  cases.push_back({"view out of buffer", "vb.glb", glb(t.doc, t.bin), "out of its buffer"});
  t = triangle();
  t.doc["accessors"][0]["count"] = 30;
  cases.push_back({"accessor out of view", "av.glb", glb(t.doc, t.bin), "out of buffer view"});
  t = triangle();
  t.doc["accessors"][0]["byteOffset"] = 4294967290ull;
  cases.push_back({"accessor offset overflow", "ao.glb", glb(t.doc, t.bin), "out of buffer view"});
  t = triangle();
  t.doc["accessors"][0]["bufferView"] = 7;
  cases.push_back({"view index", "vi.glb", glb(t.doc, t.bin), "names buffer view 7, which does not exist"});
  t = triangle();
  t.doc["nodes"][0]["children"] = {0};
  cases.push_back({"node cycle", "nc.glb", glb(t.doc, t.bin), "reached twice"});
  t = triangle();
  t.doc["nodes"][0]["mesh"] = 3;
  cases.push_back({"mesh index", "mi.glb", glb(t.doc, t.bin), "mesh 3 does not exist"});
  t = triangle();
  t.doc["meshes"][0]["primitives"][0]["mode"] = 0;
  cases.push_back({"only points", "p.glb", glb(t.doc, t.bin), "no triangle primitive"});
  t = triangle();
  t.doc["extensionsRequired"] = {"EXT_meshopt_compression"};
  cases.push_back({"unsupported extension", "x.glb", glb(t.doc, t.bin), "requires extension EXT_meshopt_compression"});
  t = triangle();
  t.doc["nodes"] = {{{"scale", {1, 1e300, 1}}, {"children", {1}}}, {{"scale", {1, 1e300, 1}}, {"mesh", 0}}};
  cases.push_back({"infinite transform", "it.glb", glb(t.doc, t.bin), "infinite"});
  t = nan_triangle();
  cases.push_back({"NaN position", "n.glb", glb(t.doc, t.bin), "NaN or infinite"});
  // The same in a .gltf, its buffer embedded as a data URI and external (nan.bin, written by the test).
  t = nan_triangle();
  t.doc["buffers"][0]["uri"] = data_uri(t.bin);
  cases.push_back({"NaN position, data URI", "nd.gltf", t.doc.dump(), "vertex 1 has a NaN or infinite coordinate"});
  t.doc["buffers"][0]["uri"] = "nan.bin";
  cases.push_back({"NaN position, external", "ne.gltf", t.doc.dump(), "vertex 1 has a NaN or infinite coordinate"});
  t = triangle();
  {
    const uint16_t idx[3] = {0, 1, 9};
    t.bin.replace(36, 6, reinterpret_cast<const char*>(idx), 6);
  }
  cases.push_back({"index out of range", "ir.glb", glb(t.doc, t.bin), "out of range"});
  t = triangle();
  t.doc["accessors"][0].erase("bufferView");
  t.doc["accessors"][0]["count"] = 3000000000ull;
  t.doc["meshes"][0]["primitives"][0].erase("indices");
  cases.push_back({"huge count, no data", "hc.glb", glb(t.doc, t.bin), "more than the file's size allows"});
  t = triangle();
  t.doc["meshes"][0]["primitives"][0]["extensions"] = {
      {"KHR_draco_mesh_compression", {{"bufferView", 0}, {"attributes", {{"POSITION", 0}}}}}};
  cases.push_back({"Draco that does not decode", "d.glb", glb(t.doc, t.bin), "Draco"});
  {
    std::string deep = std::string(200, '[') + std::string(200, ']');
    t = triangle();
    t.doc["extras"] = "@";
    std::string text = t.doc.dump();
    text.replace(text.find("\"@\""), 3, deep);
    cases.push_back({"deep JSON", "deep.gltf", text, "nested deeper"});
  }
  // .gltf with external buffers: missing, leaving the folder, absolute, remote.
  for (const auto& [uri, expected] : std::vector<std::pair<std::string, std::string>>{
           {"nope.bin", "missing external file 'nope.bin'"},
           {"../secret.bin", "a path leaving the file's folder"},
           {"sub/../../secret.bin", "a path leaving the file's folder"},
           // Percent-encoded: the URI is decoded before it names a file, so "%2e%2e" is "..".
           {"%2e%2e/secret.bin", "a path leaving the file's folder"},
           {"%2E%2E%2Fsecret.bin", "a path leaving the file's folder"},
           {"sub/%2e%2e/%2e%2e/secret.bin", "a path leaving the file's folder"},
           {"%2Fetc%2Fpasswd", "an absolute path"},
           {"/etc/passwd", "an absolute path"},
           {"http://example.com/a.bin", "a URI with a scheme"},
           {"file:///etc/passwd", "a URI with a scheme"}}) {
    t = triangle();
    t.doc["buffers"][0]["uri"] = uri;
    cases.push_back({"external buffer", "e.gltf", t.doc.dump(), expected});
  }
  return cases;
}

TEST(GltfBadInput, EveryCaseFailsCleanlyWithOneLine) {
  TempDir dir;
  write_bytes(dir.file("../secret.bin"), std::string(42, '\0'));
  write_bytes(dir.file("nan.bin"), nan_triangle().bin);
  for (const BadCase& c : bad_cases()) {
    const std::string path = dir.file(c.file);
    write_bytes(path, c.bytes);
    auto mesh = read_mesh(path);
    ASSERT_FALSE(mesh.ok()) << c.name;
    EXPECT_EQ(mesh.status().code(), ErrorCode::bad_input) << c.name;
    EXPECT_EQ(mesh.status().message().rfind(path + ": ", 0), 0u) << c.name << ": " << mesh.status().message();
    EXPECT_NE(mesh.status().message().find(c.expected), std::string::npos) << c.name << ": " << mesh.status().message();
    EXPECT_EQ(mesh.status().message().find('\n'), std::string::npos) << c.name;
  }
  std::filesystem::remove(dir.file("../secret.bin"));
}

TEST(GltfBadInput, TheTriangleTheCasesBreakIsValid) {
  TempDir dir;
  write_bytes(dir.file("t.glb"), triangle_glb());
  auto mesh = read_mesh(dir.file("t.glb"));
  ASSERT_TRUE(mesh.ok()) << mesh.status().message();
  EXPECT_EQ(mesh->n_faces(), 1u);
  const Triangle t = triangle();
  json external = t.doc;
  external["buffers"][0]["uri"] = "t.bin";
  write_bytes(dir.file("t.bin"), t.bin);
  write_bytes(dir.file("t.gltf"), external.dump());
  EXPECT_TRUE(read_mesh(dir.file("t.gltf")).ok());
}

// ---- accessor types ----

// A quad (two triangles) whose POSITION accessor is of `component_type` (glTF codes), each
// element padded to 4 bytes as vertex attributes must be, placed by a node's scale and
// translation, as KHR_mesh_quantization files place their positions.
Triangle quantized_quad(int component_type, bool normalized, const std::vector<int>& raw) {
  const size_t size = component_type == 5120 || component_type == 5121 ? 1 : 2;
  const size_t stride = (3 * size + 3) / 4 * 4;
  Triangle t;
  t.bin.assign(4 * stride, '\0');
  for (size_t i = 0; i < raw.size(); ++i) {
    const int v = raw[i];
    const uint16_t two = static_cast<uint16_t>(v);  // two's complement for the signed types
    std::memcpy(t.bin.data() + (i / 3) * stride + (i % 3) * size, &two, size);  // little-endian
  }
  const uint16_t idx[6] = {0, 1, 2, 0, 2, 3};
  t.bin.append(reinterpret_cast<const char*>(idx), sizeof(idx));
  t.doc = {
      {"asset", {{"version", "2.0"}}},
      {"extensionsUsed", {"KHR_mesh_quantization"}},
      {"extensionsRequired", {"KHR_mesh_quantization"}},
      {"buffers", {{{"byteLength", t.bin.size()}}}},
      {"bufferViews", {{{"buffer", 0}, {"byteLength", 4 * stride}, {"byteStride", stride}, {"target", 34962}},
                       {{"buffer", 0}, {"byteOffset", 4 * stride}, {"byteLength", sizeof(idx)}, {"target", 34963}}}},
      {"accessors", {{{"bufferView", 0}, {"componentType", component_type}, {"normalized", normalized},
                      {"count", 4}, {"type", "VEC3"}},
                     {{"bufferView", 1}, {"componentType", 5123}, {"count", 6}, {"type", "SCALAR"}}}},
      {"meshes", {{{"primitives", {{{"attributes", {{"POSITION", 0}}}, {"indices", 1}}}}}}},
      {"nodes", {{{"mesh", 0}, {"scale", {0.5, 0.25, 2.0}}, {"translation", {1.0, -2.0, 3.0}}}}},
      {"scenes", {{{"nodes", {0}}}}},
      {"scene", 0},
  };
  return t;
}

// Every integer POSITION type, normalized or not, decodes by glTF 2.0's rules (section 3.11:
// signed c / (2^(b-1) - 1) clamped at -1, unsigned c / (2^b - 1); unnormalized, the integer
// itself) and is then placed by the node, in a .glb and in a .gltf with an external buffer.
TEST(Gltf, IntegerPositionTypesDecodeByTheSpecsRules) {
  struct TypeCase {
    int component_type;
    const char* name;
    double max;  // 2^(b-1) - 1 or 2^b - 1: what normalization divides by
    std::vector<int> raw;  // 4 vertices x 3, the type's extremes included
  };
  const TypeCase types[] = {
      {5120, "byte", 127, {-128, 0, 0, 127, 0, 0, 0, 127, -127, 64, -64, 1}},
      {5121, "unsigned byte", 255, {0, 0, 0, 255, 0, 0, 0, 255, 128, 1, 17, 200}},
      {5122, "short", 32767, {-32768, 0, 0, 32767, 0, 0, 0, 32767, -32767, 1000, -1000, 1}},
      {5123, "unsigned short", 65535, {0, 0, 0, 65535, 0, 0, 0, 65535, 32768, 1, 1000, 50000}},
  };
  const Vec3 scale(0.5, 0.25, 2.0), translation(1.0, -2.0, 3.0);
  TempDir dir;
  for (const TypeCase& type : types)
    for (const bool normalized : {false, true}) {
      const std::string what = std::string(type.name) + (normalized ? " normalized" : "");
      const Triangle t = quantized_quad(type.component_type, normalized, type.raw);
      json external = t.doc;
      external["buffers"][0]["uri"] = "q.bin";
      write_bytes(dir.file("q.bin"), t.bin);
      write_bytes(dir.file("q.gltf"), external.dump());
      write_bytes(dir.file("q.glb"), glb(t.doc, t.bin));
      for (const char* file : {"q.glb", "q.gltf"}) {
        auto mesh = read_mesh(dir.file(file));
        ASSERT_TRUE(mesh.ok()) << what << " " << file << ": " << mesh.status().message();
        EXPECT_EQ(mesh->n_faces(), 2u) << what << " " << file;
        ASSERT_EQ(mesh->n_vertices(), 4u) << what << " " << file;
        for (size_t v = 0; v < 4; ++v)
          for (int a = 0; a < 3; ++a) {
            const double c = type.raw[3 * v + a];
            const double decoded = normalized ? std::max(c / type.max, -1.0) : c;
            EXPECT_NEAR(mesh->vertices[v][a], scale[a] * decoded + translation[a], 1e-12)
                << what << " " << file << " vertex " << v << " axis " << a << " (stored " << c << ")";
          }
      }
    }
}

// COLOR_0 as glTF allows it besides our own normalized unsigned byte VEC4: float VEC3, float
// VEC4 and normalized unsigned short VEC4 (c / 65535), each channel clamped to [0, 1] and
// rounded to 8 bits, alpha dropped. The expected colours are worked out by hand from the values.
TEST(Gltf, ColorAttributesOfEveryTypeBecomeVertexColours) {
  const std::vector<float> float_rgba = {0.0f, 0.5f, 1.0f, 0.2f,  0.25f, 0.75f, 0.1f, 1.0f,  1.5f, -0.2f, 0.333f, 0.0f};
  const std::vector<uint16_t> short_rgba = {0, 65535, 25700, 7,  32768, 257, 65534, 65535,  12345, 0, 1, 40000};
  std::vector<float> float_rgb;
  for (size_t i = 0; i < float_rgba.size(); ++i)
    if (i % 4 != 3) float_rgb.push_back(float_rgba[i]);
  // 0.5 * 255 = 127.5 rounds up; 0.1f * 255 = 25.500000380; 0.333f * 255 = 84.91; 25700 = 257 * 100.
  const std::vector<Rgb> from_floats = {{0, 128, 255}, {64, 191, 26}, {255, 0, 85}};
  const std::vector<Rgb> from_shorts = {{0, 255, 100}, {128, 1, 255}, {48, 0, 0}};
  const auto bytes_of = [](const auto& values) {
    return std::string(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(values[0]));
  };
  struct ColorCase {
    const char* name;
    int component_type;
    const char* type;
    std::string bytes;
    std::vector<Rgb> expected;
  };
  const ColorCase cases[] = {
      {"float VEC3", 5126, "VEC3", bytes_of(float_rgb), from_floats},
      {"float VEC4", 5126, "VEC4", bytes_of(float_rgba), from_floats},
      {"normalized unsigned short VEC4", 5123, "VEC4", bytes_of(short_rgba), from_shorts},
  };
  TempDir dir;
  for (const ColorCase& c : cases) {
    Triangle t = triangle();
    const size_t at = t.bin.size() + 2;  // after the indices, 4-byte aligned
    t.bin.resize(at, '\0');
    t.bin += c.bytes;
    t.doc["buffers"][0]["byteLength"] = t.bin.size();
    t.doc["bufferViews"].push_back({{"buffer", 0}, {"byteOffset", at}, {"byteLength", c.bytes.size()}});
    t.doc["accessors"].push_back({{"bufferView", 2}, {"componentType", c.component_type}, {"count", 3},
                                  {"type", c.type}, {"normalized", c.component_type != 5126}});
    t.doc["meshes"][0]["primitives"][0]["attributes"]["COLOR_0"] = 2;
    write_bytes(dir.file("c.glb"), glb(t.doc, t.bin));
    auto mesh = read_mesh(dir.file("c.glb"));
    ASSERT_TRUE(mesh.ok()) << c.name << ": " << mesh.status().message();
    EXPECT_EQ(mesh->vertex_colors, c.expected) << c.name;
  }
}

// Without a default scene every scene is read; without scenes, every root node; without nodes,
// every mesh once, where it stands.
TEST(Gltf, WithoutADefaultSceneEverySceneIsRead) {
  TempDir dir;
  const std::string bytes = read_bytes(gltf_sample("hierarchy.glb"));
  uint32_t json_length;
  std::memcpy(&json_length, bytes.data() + 12, 4);
  json doc = json::parse(bytes.substr(20, json_length));
  const std::string bin = bytes.substr(20 + json_length + 8);
  doc.erase("scene");
  write_bytes(dir.file("all.glb"), glb(doc, bin));
  auto all = read_mesh(dir.file("all.glb"));
  ASSERT_TRUE(all.ok()) << all.status().message();
  EXPECT_EQ(all->n_faces(), 48u);  // the hidden scene's cube too
  doc.erase("scenes");
  write_bytes(dir.file("roots.glb"), glb(doc, bin));
  auto roots = read_mesh(dir.file("roots.glb"));
  ASSERT_TRUE(roots.ok()) << roots.status().message();
  EXPECT_EQ(roots->n_faces(), 48u);  // two root nodes: the tree of three cubes and the hidden one
  doc.erase("nodes");
  write_bytes(dir.file("meshes.glb"), glb(doc, bin));
  auto meshes = read_mesh(dir.file("meshes.glb"));
  ASSERT_TRUE(meshes.ok()) << meshes.status().message();
  EXPECT_EQ(meshes->n_faces(), 12u);
  EXPECT_NEAR(signed_volume(*meshes), 1.0, 1e-12);
}

// Node instancing cannot build more than the file's size allows: 3000 instances of a mesh of
// 4000 vertices would be 300 MB from a 60 KB file.
TEST(GltfBadInput, InstancingIsBoundedByTheFileSize) {
  TempDir dir;
  std::string bin(4000 * 12, '\0');
  for (size_t i = 0; i < 4000; ++i) {
    const float xyz[3] = {static_cast<float>(i), static_cast<float>(i % 3), static_cast<float>(i % 7)};
    std::memcpy(bin.data() + 12 * i, xyz, 12);
  }
  json doc = {{"asset", {{"version", "2.0"}}},
              {"buffers", {{{"byteLength", bin.size()}}}},
              {"bufferViews", {{{"buffer", 0}, {"byteLength", bin.size()}}}},
              {"accessors", {{{"bufferView", 0}, {"componentType", 5126}, {"count", 4000}, {"type", "VEC3"}}}},
              {"meshes", {{{"primitives", {{{"attributes", {{"POSITION", 0}}}}}}}}}};
  doc["nodes"] = json::array();
  doc["scenes"] = {{{"nodes", json::array()}}};
  for (int i = 0; i < 3000; ++i) {
    doc["nodes"].push_back({{"mesh", 0}});
    doc["scenes"][0]["nodes"].push_back(i);
  }
  write_bytes(dir.file("bomb.glb"), glb(doc, bin));
  auto mesh = read_mesh(dir.file("bomb.glb"));
  ASSERT_FALSE(mesh.ok());
  EXPECT_NE(mesh.status().message().find("instanced too often"), std::string::npos) << mesh.status().message();
}

// ---- writing ----

// The JSON of a .gltf or .glb file.
json gltf_json(const std::string& path) {
  const std::string bytes = read_bytes(path);
  if (bytes.rfind("glTF", 0) != 0) return json::parse(bytes);
  uint32_t length;
  std::memcpy(&length, bytes.data() + 12, 4);
  return json::parse(bytes.substr(20, length));
}

TEST(GltfWrite, GlbAndGltfReadBackWithColoursSplitPerPatch) {
  TempDir dir;
  auto spot = read_mesh(data_path("spot.obj"));
  ASSERT_TRUE(spot.ok());
  Mesh colored = *spot;
  for (size_t f = 0; f < colored.n_faces(); ++f)
    colored.face_colors.push_back({static_cast<uint8_t>(f % 2 ? 200 : 10), 50, 90});
  for (const char* name : {"o.glb", "o.gltf"}) {
    ASSERT_TRUE(write_mesh(dir.file(name), colored).ok());
    auto back = read_mesh(dir.file(name));
    ASSERT_TRUE(back.ok()) << back.status().message();
    EXPECT_EQ(back->n_faces(), spot->n_faces());
    EXPECT_EQ(back->n_vertices(), spot->n_vertices());  // the colour split is welded back
    const json doc = gltf_json(dir.file(name));
    const json& attributes = doc["meshes"][0]["primitives"][0]["attributes"];
    EXPECT_TRUE(attributes.contains("COLOR_0"));
    EXPECT_TRUE(attributes.contains("NORMAL"));
    EXPECT_GT(doc["accessors"][attributes["POSITION"].get<int>()]["count"].get<size_t>(), spot->n_vertices());
  }
}

// The Khronos validator finds no error and no warning in what we write, and counts the samples'
// triangles as the table above says. Runs where node is; cmake/install-deps.sh installs the
// validator (tests/node).
TEST(GltfWrite, KhronosValidatorAcceptsOurOutputAndCountsTheSamples) {
  if (std::system("command -v node > /dev/null 2>&1") != 0) GTEST_SKIP() << "node is not installed";
  const std::string node_dir = std::string(MM_TEST_DATA_DIR) + "/../node";
  ASSERT_TRUE(std::filesystem::exists(node_dir + "/node_modules/gltf-validator"))
      << "the validator is not installed: run cmake/install-deps.sh";
  TempDir dir;
  auto spot = read_mesh(data_path("spot.obj"));
  ASSERT_TRUE(spot.ok());
  Mesh colored = *spot;
  for (size_t f = 0; f < colored.n_faces(); ++f) colored.face_colors.push_back({static_cast<uint8_t>(f / 100), 1, 2});
  ASSERT_TRUE(write_mesh(dir.file("plain.glb"), *spot).ok());
  ASSERT_TRUE(write_mesh(dir.file("colored.glb"), colored).ok());
  ASSERT_TRUE(write_mesh(dir.file("embedded.gltf"), *spot).ok());
  std::string files = dir.file("plain.glb") + " " + dir.file("colored.glb") + " " + dir.file("embedded.gltf");
  for (const Sample& s : kSamples) files += " " + gltf_sample(s.file);
  FILE* pipe = popen(("node " + node_dir + "/validate_gltf.mjs " + files).c_str(), "r");
  ASSERT_NE(pipe, nullptr);
  std::string out;
  char buffer[4096];
  while (size_t n = std::fread(buffer, 1, sizeof(buffer), pipe)) out.append(buffer, n);
  ASSERT_EQ(pclose(pipe), 0) << out;
  size_t lines = 0;
  for (size_t at = 0, end; (end = out.find('\n', at)) != std::string::npos; at = end + 1, ++lines) {
    const json report = json::parse(out.substr(at, end - at));
    const std::string file = report["file"];
    EXPECT_EQ(report["errors"], 0) << report.dump();
    EXPECT_EQ(report["warnings"], 0) << report.dump();
    if (lines < 3) {
      EXPECT_EQ(report["triangles"], spot->n_faces()) << file;
    }
    for (const Sample& s : kSamples) {
      if (file == gltf_sample(s.file)) {
        EXPECT_EQ(report["triangles"], s.validator_triangles) << file;
      }
    }
  }
  EXPECT_EQ(lines, 3 + std::size(kSamples));
}

// Every sample reads with the face count an independent reader gives: glTF Transform, with
// draco3dgltf decoding the Draco primitive (tests/node/count_triangles.mjs), counting each mesh
// instance the node hierarchy reaches, in the scenes our reader picks. Our reader drops no face:
// it assembles every triangle, strip and fan triangle, and read_mesh then only welds vertices
// with identical coordinates (no sample has a degenerate or duplicate triangle either), so its
// face count is the raw triangle count; it is compared here on the unwelded output all the same,
// and so is kSamples' count. Runs where node is; cmake/install-deps.sh installs the modules.
TEST(Gltf, SampleFaceCountsMatchAnIndependentReader) {
  if (std::system("command -v node > /dev/null 2>&1") != 0) GTEST_SKIP() << "node is not installed";
  const std::string node_dir = std::string(MM_TEST_DATA_DIR) + "/../node";
  for (const char* module : {"@gltf-transform/core", "@gltf-transform/extensions", "draco3dgltf"})
    ASSERT_TRUE(std::filesystem::exists(node_dir + "/node_modules/" + module))
        << module << " is not installed: run cmake/install-deps.sh";
  // kSamples names every glTF file of the folder.
  for (const auto& entry : std::filesystem::directory_iterator(data_path("gltf"))) {
    const std::string name = entry.path().filename().string();
    if (entry.path().extension() != ".glb" && entry.path().extension() != ".gltf") continue;
    EXPECT_TRUE(std::any_of(std::begin(kSamples), std::end(kSamples),
                            [&](const Sample& s) { return name == s.file; }))
        << name << " is not in kSamples";
  }
  std::string command = "node " + node_dir + "/count_triangles.mjs";
  for (const Sample& s : kSamples) command.append(" ").append(gltf_sample(s.file));
  FILE* pipe = popen(command.c_str(), "r");
  ASSERT_NE(pipe, nullptr);
  std::string out;
  char buffer[4096];
  while (size_t n = std::fread(buffer, 1, sizeof(buffer), pipe)) out.append(buffer, n);
  ASSERT_EQ(pclose(pipe), 0) << out;
  const json counts = json::parse(out);
  ASSERT_EQ(counts.size(), std::size(kSamples)) << out;
  for (const Sample& s : kSamples) {
    const std::string path = gltf_sample(s.file);
    ASSERT_TRUE(counts.contains(path)) << path << " not in " << out;
    const size_t independent = counts[path].get<size_t>();
    ReadOptions raw;
    raw.weld_exact_duplicates = false;
    auto mesh = read_mesh(path, raw);
    ASSERT_TRUE(mesh.ok()) << s.file << ": " << mesh.status().message();
    EXPECT_EQ(mesh->n_faces(), independent) << s.file;
    EXPECT_EQ(s.faces, independent) << s.file << ": kSamples disagrees with the independent reader";
  }
}

}  // namespace
}  // namespace mm
