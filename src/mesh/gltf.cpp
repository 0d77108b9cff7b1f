// glTF 2.0 (.gltf and .glb) through tinygltf, which parses the JSON and loads the buffers. What
// tinygltf leaves unchecked is checked here before it is used: the GLB header and chunks, every
// index into the file's arrays, every accessor against its buffer view and every view against its
// buffer, the node hierarchy (a tree, no cycles), and the size of what the file asks us to build.
// External files are read through our own callbacks: relative paths inside the file's folder only.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "gltf_library.h"
#include "io_common.h"

namespace mm::mesh_io {

namespace {

namespace fs = std::filesystem;

// tinygltf turns "extras" into its own value tree recursively: deep nesting would exhaust the stack.
constexpr size_t kMaxJsonDepth = 64;

// Brackets outside strings, deepest level.
size_t json_depth(std::string_view text) {
  size_t depth = 0, deepest = 0;
  bool in_string = false;
  for (size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (in_string) {
      if (c == '\\') ++i;
      else if (c == '"') in_string = false;
    } else if (c == '"') {
      in_string = true;
    } else if (c == '[' || c == '{') {
      deepest = std::max(deepest, ++depth);
    } else if ((c == ']' || c == '}') && depth > 0) {
      --depth;
    }
  }
  return deepest;
}

// What the file-system callbacks see: the folder external files may come from, the first URI
// refused and the bytes read, which count towards the memory budget.
struct Resources {
  std::string folder;  // with a trailing '/', or empty: no external file may be read
  std::string refusal;
  uint64_t bytes_read = 0;
};

// Why `uri` (already URL-decoded, relative to the file's folder) may not be read, or "".
std::string uri_problem(const std::string& uri) {
  if (uri.empty()) return "an empty URI";
  if (uri.front() == '/' || uri.front() == '\\') return "an absolute path";
  const size_t colon = uri.find(':');
  if (colon != std::string::npos && uri.find('/') > colon) return "a URI with a scheme (nothing is fetched)";
  for (const auto& part : fs::path(uri))
    if (part == "..") return "a path leaving the file's folder";
  return "";
}

bool file_exists(const std::string& path, void* user) {
  auto* res = static_cast<Resources*>(user);
  // tinygltf tries the folder we gave it, then the working directory: only the first is ours.
  if (res->folder.empty() || path.compare(0, res->folder.size(), res->folder) != 0) {
    if (res->refusal.empty() && res->folder.empty())
      res->refusal = "external file '" + printable(path) + "' cannot be read here (embedded data only)";
    return false;
  }
  const std::string uri = path.substr(res->folder.size());
  if (const std::string problem = uri_problem(uri); !problem.empty()) {
    if (res->refusal.empty()) res->refusal = "refused URI '" + printable(uri) + "': " + problem;
    return false;
  }
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) {
    if (res->refusal.empty()) res->refusal = "missing external file '" + printable(uri) + "'";
    return false;
  }
  return true;
}

std::string expand_path(const std::string& path, void*) { return path; }  // no shell expansion

bool read_whole_file(std::vector<unsigned char>* out, std::string* err, const std::string& path, void* user) {
  auto* res = static_cast<Resources*>(user);
  auto data = read_file(path);
  if (!data.ok()) {
    *err = data.status().message();
    return false;
  }
  res->bytes_read += data->size();
  out->assign(data->begin(), data->end());
  return true;
}

bool refuse_write(std::string* err, const std::string&, const std::vector<unsigned char>&, void*) {
  *err = "writing is not allowed while reading";
  return false;
}

// The GLB container, checked before tinygltf sees it (its own check reads past a short BIN chunk).
Status check_glb(const std::string& path, std::string_view data) {
  const auto u32 = [&](size_t at) {
    uint32_t v;
    std::memcpy(&v, data.data() + at, 4);
    return v;
  };
  if (data.size() < 20) return input_error(path + ": GLB file shorter than its 20-byte header");
  if (data.substr(0, 4) != "glTF") return input_error(path + ": not a GLB file (wrong magic)");
  if (u32(4) != 2) return input_error(path + ": GLB version " + std::to_string(u32(4)) + " (only 2 is read)");
  if (u32(8) != data.size())
    return input_error(path + ": GLB header gives length " + std::to_string(u32(8)) + " but the file has " +
                       std::to_string(data.size()) + " bytes");
  const uint64_t json_length = u32(12);
  if (u32(16) != 0x4E4F534Au) return input_error(path + ": GLB first chunk is not JSON");
  if (json_length == 0 || 20 + json_length > data.size())
    return input_error(path + ": GLB JSON chunk length " + std::to_string(json_length) + " is out of the file");
  const uint64_t bin_at = 20 + json_length;
  if (bin_at == data.size()) return {};
  if (bin_at % 4 != 0) return input_error(path + ": GLB JSON chunk is not padded to 4 bytes");
  if (bin_at + 8 > data.size()) return input_error(path + ": GLB truncated in a chunk header");
  const uint64_t bin_length = u32(bin_at);
  if (bin_at + 8 + bin_length > data.size())
    return input_error(path + ": GLB chunk length " + std::to_string(bin_length) + " is out of the file");
  if (u32(bin_at + 4) != 0x004E4942u) return input_error(path + ": GLB second chunk is not BIN");
  return {};
}

// tinygltf 2.7 refuses a primitive whose indices accessor has no buffer view, which is how
// KHR_draco_mesh_compression primitives are written: their indices are in the Draco data. Such
// primitives lose "indices" before tinygltf reads the JSON; "" when nothing had to change.
std::string without_draco_indices(std::string_view json) {
  if (json.find("KHR_draco_mesh_compression") == std::string_view::npos) return "";
  nlohmann::json doc = nlohmann::json::parse(json, nullptr, false);
  if (doc.is_discarded() || !doc.is_object() || !doc.contains("meshes") || !doc["meshes"].is_array()) return "";
  bool changed = false;
  for (nlohmann::json& mesh : doc["meshes"]) {
    if (!mesh.is_object() || !mesh.contains("primitives") || !mesh["primitives"].is_array()) continue;
    for (nlohmann::json& p : mesh["primitives"])
      if (p.is_object() && p.contains("extensions") && p["extensions"].is_object() &&
          p["extensions"].contains("KHR_draco_mesh_compression"))
        changed |= p.erase("indices") > 0;
  }
  return changed ? doc.dump() : "";
}

// The GLB `glb` with its JSON chunk replaced by `json`.
std::string glb_with_json(std::string_view glb, std::string_view json) {
  uint32_t old_length;
  std::memcpy(&old_length, glb.data() + 12, 4);
  std::string padded(json);
  padded.resize((padded.size() + 3) / 4 * 4, ' ');
  std::string out(glb.substr(0, 12));
  append_binary<uint32_t>(out, static_cast<uint32_t>(padded.size()));
  append_binary<uint32_t>(out, 0x4E4F534Au);
  out += padded;
  out += glb.substr(20 + old_length);
  const uint32_t total = static_cast<uint32_t>(out.size());
  std::memcpy(out.data() + 8, &total, 4);
  return out;
}

using Matrix4 = Eigen::Matrix4d;

// Reads the file's geometry into one mesh, node by node.
class GltfReader {
 public:
  GltfReader(const std::string& path, const tinygltf::Model& model, uint64_t budget, const ReadOptions& options)
      : path_(path), model_(model), budget_(budget), options_(options) {}

  Status read(Mesh& mesh) {
    MM_RETURN_IF_ERROR(check_extensions());
    for (size_t i = 0; i < model_.bufferViews.size(); ++i) MM_RETURN_IF_ERROR(check_view(static_cast<int>(i)));
    if (model_.defaultScene >= 0) {
      if (static_cast<size_t>(model_.defaultScene) >= model_.scenes.size())
        return error("default scene " + std::to_string(model_.defaultScene) + " does not exist");
      MM_RETURN_IF_ERROR(read_scene(model_.scenes[model_.defaultScene].nodes, mesh));
    } else if (!model_.scenes.empty()) {
      for (const tinygltf::Scene& scene : model_.scenes) MM_RETURN_IF_ERROR(read_scene(scene.nodes, mesh));
    } else if (!model_.nodes.empty()) {
      MM_RETURN_IF_ERROR(read_scene(parentless_nodes(), mesh));
    } else {
      for (size_t m = 0; m < model_.meshes.size(); ++m)
        MM_RETURN_IF_ERROR(read_mesh(static_cast<int>(m), Matrix4::Identity(), mesh));
    }
    if (mesh.faces.empty()) return error("no triangle primitive in the scene");
    if (options_.notes && skipped_primitives_ > 0)
      options_.notes->push_back(path_ + ": skipped " + std::to_string(skipped_primitives_) +
                                " point or line primitive(s); only triangles are read");
    return {};
  }

 private:
  Status error(const std::string& what) const { return input_error(path_ + ": " + what); }

  // Extensions the file requires that change its geometry and that we do not read.
  Status check_extensions() const {
    for (const std::string& name : model_.extensionsRequired) {
      if (name == "KHR_draco_mesh_compression" || name == "KHR_mesh_quantization") continue;
      if (name.rfind("KHR_materials_", 0) == 0 || name.rfind("KHR_texture_", 0) == 0 ||
          name.rfind("EXT_texture_", 0) == 0 || name == "KHR_lights_punctual")
        continue;  // appearance only
      return error("requires extension " + printable(name) + ", which is not supported");
    }
    return {};
  }

  // Counts `count` things of `bytes_each` against the budget before they are built.
  Status charge(uint64_t count, uint64_t bytes_each, const std::string& what) {
    if (count > (budget_ - used_) / bytes_each) return error(what + ", more than the file's size allows");
    used_ += count * bytes_each;
    return {};
  }

  Status check_view(int index) const {
    const tinygltf::BufferView& view = model_.bufferViews[index];
    const std::string name = "buffer view " + std::to_string(index);
    if (view.buffer < 0 || static_cast<size_t>(view.buffer) >= model_.buffers.size())
      return error(name + " names buffer " + std::to_string(view.buffer) + ", which does not exist");
    const size_t size = model_.buffers[view.buffer].data.size();
    if (view.byteOffset > size || view.byteLength > size - view.byteOffset)
      return error(name + " (bytes " + std::to_string(view.byteOffset) + " + " + std::to_string(view.byteLength) +
                   ") is out of its buffer's " + std::to_string(size) + " bytes");
    if (view.byteStride != 0 && (view.byteStride < 4 || view.byteStride > 252))
      return error(name + " has byte stride " + std::to_string(view.byteStride));
    return {};
  }

  std::string_view view_bytes(int index) const {
    const tinygltf::BufferView& view = model_.bufferViews[index];
    const auto& data = model_.buffers[view.buffer].data;
    return {reinterpret_cast<const char*>(data.data()) + view.byteOffset, view.byteLength};
  }

  static int component_size(int type) {
    switch (type) {
      case TINYGLTF_COMPONENT_TYPE_BYTE:
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return 1;
      case TINYGLTF_COMPONENT_TYPE_SHORT:
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: return 2;
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT:
      case TINYGLTF_COMPONENT_TYPE_FLOAT: return 4;
      default: return 0;  // DOUBLE and INT are not glTF 2.0 accessor types
    }
  }

  // One component at `p`, normalized to [-1, 1] or [0, 1] when asked (glTF's rules).
  static double component(const char* p, int type, bool normalized) {
    switch (type) {
      case TINYGLTF_COMPONENT_TYPE_BYTE: {
        int8_t v;
        std::memcpy(&v, p, 1);
        return normalized ? std::max(v / 127.0, -1.0) : v;
      }
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: {
        uint8_t v;
        std::memcpy(&v, p, 1);
        return normalized ? v / 255.0 : v;
      }
      case TINYGLTF_COMPONENT_TYPE_SHORT: {
        int16_t v;
        std::memcpy(&v, p, 2);
        return normalized ? std::max(v / 32767.0, -1.0) : v;
      }
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
        uint16_t v;
        std::memcpy(&v, p, 2);
        return normalized ? v / 65535.0 : v;
      }
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
        uint32_t v;
        std::memcpy(&v, p, 4);
        return v;
      }
      default: {
        float v;
        std::memcpy(&v, p, 4);
        return v;
      }
    }
  }

  // Checks that `count` elements of `element_size` bytes, `stride` apart from `offset`, lie in view
  // `view_index`, and returns where they start.
  Result<const char*> elements(int view_index, uint64_t offset, uint64_t count, uint64_t element_size,
                               uint64_t stride, const std::string& name) const {
    if (view_index < 0 || static_cast<size_t>(view_index) >= model_.bufferViews.size())
      return error(name + " names buffer view " + std::to_string(view_index) + ", which does not exist");
    const std::string_view bytes = view_bytes(view_index);
    if (count > 0 && (offset > bytes.size() || (count - 1) > (bytes.size() - offset) / stride ||
                      (count - 1) * stride + element_size > bytes.size() - offset))
      return error(name + " (" + std::to_string(count) + " elements from byte " + std::to_string(offset) +
                   ") is out of buffer view " + std::to_string(view_index));
    return bytes.data() + offset;
  }

  // The values of accessor `index` as doubles, (count, components); `components` is what the
  // caller needs (3 for positions, 1 for indices; 0: 3 or 4, for colours, set to the accessor's).
  Result<std::vector<double>> read_accessor(int index, int& components, const std::string& what) {
    const std::string name = what + " accessor " + std::to_string(index);
    if (index < 0 || static_cast<size_t>(index) >= model_.accessors.size())
      return error(what + " accessor " + std::to_string(index) + " does not exist");
    const tinygltf::Accessor& a = model_.accessors[index];
    const int type_components = a.type == TINYGLTF_TYPE_SCALAR ? 1
                                : a.type == TINYGLTF_TYPE_VEC3 ? 3
                                : a.type == TINYGLTF_TYPE_VEC4 ? 4
                                                               : 0;
    if (components == 0 && (type_components == 3 || type_components == 4)) components = type_components;
    if (type_components != components) return error(name + " has the wrong type for " + what);
    const int size = component_size(a.componentType);
    if (size == 0) return error(name + " has component type " + std::to_string(a.componentType));
    const uint64_t count = a.count;
    MM_RETURN_IF_ERROR(charge(count, components * sizeof(double), name + " declares " + std::to_string(count) + " elements"));
    std::vector<double> values(count * components, 0.0);
    const uint64_t element_size = static_cast<uint64_t>(size) * components;
    if (a.bufferView >= 0) {
      const int view_stride = static_cast<size_t>(a.bufferView) < model_.bufferViews.size()
                                  ? model_.bufferViews[a.bufferView].byteStride
                                  : 0;
      const uint64_t stride = view_stride != 0 ? view_stride : element_size;
      MM_ASSIGN_OR_RETURN(const char* base, elements(a.bufferView, a.byteOffset, count, element_size, stride, name));
      for (uint64_t i = 0; i < count; ++i)
        for (int c = 0; c < components; ++c)
          values[i * components + c] = component(base + i * stride + c * size, a.componentType, a.normalized);
    }
    if (a.sparse.isSparse) MM_RETURN_IF_ERROR(apply_sparse(a, name, size, components, values));
    return values;
  }

  Status apply_sparse(const tinygltf::Accessor& a, const std::string& name, int size, int components,
                      std::vector<double>& values) const {
    const auto& s = a.sparse;
    const int index_size = component_size(s.indices.componentType);
    if (s.count < 0 || static_cast<uint64_t>(s.count) > a.count || index_size == 0 ||
        s.indices.componentType == TINYGLTF_COMPONENT_TYPE_BYTE ||
        s.indices.componentType == TINYGLTF_COMPONENT_TYPE_SHORT ||
        s.indices.componentType == TINYGLTF_COMPONENT_TYPE_FLOAT || s.indices.byteOffset < 0 ||
        s.values.byteOffset < 0)
      return error(name + " has a malformed sparse part");
    const uint64_t n = static_cast<uint64_t>(s.count), element_size = static_cast<uint64_t>(size) * components;
    MM_ASSIGN_OR_RETURN(const char* indices, elements(s.indices.bufferView, s.indices.byteOffset, n, index_size,
                                                      index_size, name + " sparse indices"));
    MM_ASSIGN_OR_RETURN(const char* replaced, elements(s.values.bufferView, s.values.byteOffset, n, element_size,
                                                       element_size, name + " sparse values"));
    for (uint64_t k = 0; k < n; ++k) {
      const double at = component(indices + k * index_size, s.indices.componentType, false);
      if (at >= static_cast<double>(a.count)) return error(name + " has a sparse index out of range");
      const size_t i = static_cast<size_t>(at);
      for (int c = 0; c < components; ++c)
        values[i * components + c] = component(replaced + k * element_size + c * size, a.componentType, a.normalized);
    }
    return {};
  }

  std::vector<int> parentless_nodes() const {
    std::vector<char> is_child(model_.nodes.size(), 0);
    for (const tinygltf::Node& node : model_.nodes)
      for (int c : node.children)
        if (c >= 0 && static_cast<size_t>(c) < is_child.size()) is_child[c] = 1;
    std::vector<int> roots;
    for (size_t i = 0; i < model_.nodes.size(); ++i)
      if (!is_child[i]) roots.push_back(static_cast<int>(i));
    return roots;
  }

  Result<Matrix4> local_transform(int index) const {
    const tinygltf::Node& node = model_.nodes[index];
    const std::string name = "node " + std::to_string(index);
    Matrix4 m = Matrix4::Identity();
    if (!node.matrix.empty()) {
      if (node.matrix.size() != 16) return error(name + " has a matrix of " + std::to_string(node.matrix.size()) + " numbers");
      for (int k = 0; k < 16; ++k) m(k % 4, k / 4) = node.matrix[k];  // column-major
    } else {
      if ((!node.translation.empty() && node.translation.size() != 3) ||
          (!node.rotation.empty() && node.rotation.size() != 4) || (!node.scale.empty() && node.scale.size() != 3))
        return error(name + " has a malformed translation, rotation or scale");
      Eigen::Affine3d t = Eigen::Affine3d::Identity();
      if (!node.translation.empty()) t.translate(Eigen::Vector3d(node.translation[0], node.translation[1], node.translation[2]));
      if (!node.rotation.empty()) {
        const Eigen::Quaterniond q(node.rotation[3], node.rotation[0], node.rotation[1], node.rotation[2]);
        if (!(q.norm() > 1e-12)) return error(name + " has a zero rotation");
        t.rotate(q.normalized());
      }
      if (!node.scale.empty()) t.scale(Eigen::Vector3d(node.scale[0], node.scale[1], node.scale[2]));
      m = t.matrix();
    }
    if (!m.allFinite()) return error(name + " has a NaN or infinite transform");
    return m;
  }

  // Depth first with an explicit stack; a node met twice makes the hierarchy not a tree.
  Status read_scene(const std::vector<int>& roots, Mesh& mesh) {
    ++scene_stamp_;
    seen_.resize(model_.nodes.size(), 0);
    std::vector<std::pair<int, Matrix4>> stack;
    for (auto it = roots.rbegin(); it != roots.rend(); ++it) stack.emplace_back(*it, Matrix4::Identity());
    while (!stack.empty()) {
      const auto [index, parent] = stack.back();
      stack.pop_back();
      if (index < 0 || static_cast<size_t>(index) >= model_.nodes.size())
        return error("node " + std::to_string(index) + " does not exist");
      if (seen_[index] == scene_stamp_)
        return error("node " + std::to_string(index) + " is reached twice (the node hierarchy is not a tree)");
      seen_[index] = scene_stamp_;
      MM_RETURN_IF_ERROR(charge(1, 64, "the node hierarchy is visited too often"));
      MM_ASSIGN_OR_RETURN(const Matrix4 local, local_transform(index));
      const Matrix4 world = parent * local;
      if (!world.allFinite()) return error("node " + std::to_string(index) + " has a NaN or infinite world transform");
      const tinygltf::Node& node = model_.nodes[index];
      if (node.mesh >= 0) MM_RETURN_IF_ERROR(read_mesh(node.mesh, world, mesh));
      for (auto it = node.children.rbegin(); it != node.children.rend(); ++it) stack.emplace_back(*it, world);
    }
    return {};
  }

  Status read_mesh(int index, const Matrix4& world, Mesh& mesh) {
    if (static_cast<size_t>(index) >= model_.meshes.size())
      return error("mesh " + std::to_string(index) + " does not exist");
    const auto& primitives = model_.meshes[index].primitives;
    for (size_t p = 0; p < primitives.size(); ++p)
      MM_RETURN_IF_ERROR(read_primitive(primitives[p], "mesh " + std::to_string(index) + " primitive " +
                                                           std::to_string(p), world, mesh));
    return {};
  }

  Status read_primitive(const tinygltf::Primitive& prim, const std::string& name, const Matrix4& world, Mesh& mesh) {
    const int mode = prim.mode < 0 ? TINYGLTF_MODE_TRIANGLES : prim.mode;
    if (mode == TINYGLTF_MODE_POINTS || mode == TINYGLTF_MODE_LINE || mode == TINYGLTF_MODE_LINE_LOOP ||
        mode == TINYGLTF_MODE_LINE_STRIP) {
      ++skipped_primitives_;
      return {};
    }
    if (mode != TINYGLTF_MODE_TRIANGLES && mode != TINYGLTF_MODE_TRIANGLE_STRIP && mode != TINYGLTF_MODE_TRIANGLE_FAN)
      return error(name + " has unknown mode " + std::to_string(mode));

    Mesh part;
    if (const auto draco = prim.extensions.find("KHR_draco_mesh_compression"); draco != prim.extensions.end()) {
      MM_RETURN_IF_ERROR(read_draco(draco->second, name, part));
    } else {
      const auto position = prim.attributes.find("POSITION");
      if (position == prim.attributes.end()) return error(name + " has no POSITION attribute");
      int three = 3, one = 1;
      MM_ASSIGN_OR_RETURN(const std::vector<double> xyz, read_accessor(position->second, three, "POSITION"));
      const size_t n_vertices = xyz.size() / 3;
      if (n_vertices >= (1ull << 31)) return error(name + " has too many vertices");
      part.vertices.resize(n_vertices);
      for (size_t v = 0; v < n_vertices; ++v) part.vertices[v] = Vec3(xyz[3 * v], xyz[3 * v + 1], xyz[3 * v + 2]);
      if (const auto color = prim.attributes.find("COLOR_0"); color != prim.attributes.end()) {
        int width = 0;
        MM_ASSIGN_OR_RETURN(const std::vector<double> rgb, read_accessor(color->second, width, "COLOR_0"));
        if (rgb.size() / width != n_vertices) return error(name + " has a COLOR_0 of another length than POSITION");
        part.vertex_colors.resize(n_vertices);
        for (size_t v = 0; v < n_vertices; ++v)
          for (int c = 0; c < 3; ++c)
            part.vertex_colors[v][c] = static_cast<uint8_t>(std::lround(std::clamp(rgb[width * v + c], 0.0, 1.0) * 255.0));
      }
      std::vector<double> order;
      if (prim.indices >= 0) {
        MM_ASSIGN_OR_RETURN(order, read_accessor(prim.indices, one, "index"));
        const int type = model_.accessors[prim.indices].componentType;
        if (type != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE && type != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
            type != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT)
          return error(name + " has indices of component type " + std::to_string(type));
        for (const double i : order)
          if (i >= static_cast<double>(n_vertices))
            return error(name + " has index " + std::to_string(static_cast<uint64_t>(i)) + " out of range (" +
                         std::to_string(n_vertices) + " vertices)");
      } else {
        MM_RETURN_IF_ERROR(charge(n_vertices, sizeof(double), name + " declares " + std::to_string(n_vertices) + " vertices"));
        order.resize(n_vertices);
        for (size_t v = 0; v < n_vertices; ++v) order[v] = static_cast<double>(v);
      }
      MM_RETURN_IF_ERROR(assemble(order, mode, name, part));
    }
    return append(part, world, name, mesh);
  }

  // Triangles from an index order in the primitive's mode (glTF 2.0 section 3.7.2.1).
  Status assemble(const std::vector<double>& order, int mode, const std::string& name, Mesh& part) {
    const size_t n = order.size();
    const size_t n_faces = mode == TINYGLTF_MODE_TRIANGLES ? n / 3 : (n >= 3 ? n - 2 : 0);
    MM_RETURN_IF_ERROR(charge(n_faces, sizeof(Face), name + " declares " + std::to_string(n_faces) + " triangles"));
    part.faces.reserve(n_faces);
    const auto at = [&](size_t k) { return static_cast<int32_t>(order[k]); };
    for (size_t f = 0; f < n_faces; ++f) {
      if (mode == TINYGLTF_MODE_TRIANGLES) part.faces.push_back({at(3 * f), at(3 * f + 1), at(3 * f + 2)});
      else if (mode == TINYGLTF_MODE_TRIANGLE_STRIP)
        part.faces.push_back(f % 2 == 0 ? Face{at(f), at(f + 1), at(f + 2)} : Face{at(f + 1), at(f), at(f + 2)});
      else part.faces.push_back({at(f + 1), at(f + 2), at(0)});
    }
    return {};
  }

  Status read_draco(const tinygltf::Value& ext, const std::string& name, Mesh& part) {
    if (!ext.IsObject() || !ext.Get("bufferView").IsInt() || !ext.Get("attributes").IsObject() ||
        !ext.Get("attributes").Get("POSITION").IsInt())
      return error(name + " has a malformed KHR_draco_mesh_compression extension");
    const int view = ext.Get("bufferView").Get<int>();
    if (view < 0 || static_cast<size_t>(view) >= model_.bufferViews.size())
      return error(name + " names buffer view " + std::to_string(view) + ", which does not exist");
    const int position_id = ext.Get("attributes").Get("POSITION").Get<int>();
    if (position_id < 0) return error(name + " names Draco attribute " + std::to_string(position_id));
    MM_RETURN_IF_ERROR(decode_draco(path_ + ": " + name, view_bytes(view), position_id, part, options_));
    return charge(1, part.vertices.size() * sizeof(Vec3) + part.faces.size() * sizeof(Face) + 1,
                  name + " decodes to " + std::to_string(part.faces.size()) + " triangles");
  }

  // Places `part` by `world` and appends it; a mirroring transform flips the winding.
  Status append(const Mesh& part, const Matrix4& world, const std::string& name, Mesh& mesh) {
    MM_RETURN_IF_ERROR(charge(1, part.vertices.size() * sizeof(Vec3) + part.faces.size() * sizeof(Face) + 1,
                              name + " is instanced too often"));
    if (mesh.vertices.size() + part.vertices.size() >= (1ull << 31) ||
        mesh.faces.size() + part.faces.size() > options_.max_elements)
      return error("too many elements");
    const int32_t base = static_cast<int32_t>(mesh.vertices.size());
    const Eigen::Matrix3d linear = world.topLeftCorner<3, 3>();
    const Vec3 offset = world.topRightCorner<3, 1>();
    for (const Vec3& v : part.vertices) mesh.vertices.push_back(linear * v + offset);
    // COLOR_0 where a primitive has it; white for the others once one has.
    if (!mesh.vertex_colors.empty() || !part.vertex_colors.empty()) {
      mesh.vertex_colors.resize(base, Rgb{255, 255, 255});
      if (part.vertex_colors.empty()) mesh.vertex_colors.resize(mesh.vertices.size(), Rgb{255, 255, 255});
      else mesh.vertex_colors.insert(mesh.vertex_colors.end(), part.vertex_colors.begin(), part.vertex_colors.end());
    }
    const bool flip = linear.determinant() < 0;
    for (const Face& f : part.faces)
      mesh.faces.push_back(flip ? Face{base + f[0], base + f[2], base + f[1]} : Face{base + f[0], base + f[1], base + f[2]});
    return {};
  }

  const std::string& path_;
  const tinygltf::Model& model_;
  const uint64_t budget_;
  const ReadOptions& options_;
  uint64_t used_ = 0;
  size_t skipped_primitives_ = 0;
  std::vector<uint32_t> seen_;
  uint32_t scene_stamp_ = 0;
};

}  // namespace

Status read_gltf(const std::string& path, std::string_view data, bool binary, Mesh& mesh, const ReadOptions& options) {
  if (binary) MM_RETURN_IF_ERROR(check_glb(path, data));
  if (data.size() > 0xFFFFFFFFull) return input_error(path + ": glTF file larger than 4 GiB");
  std::string_view json = data;
  if (binary) {
    uint32_t json_length;
    std::memcpy(&json_length, data.data() + 12, 4);
    json = data.substr(20, json_length);
  }
  if (json_depth(json) > kMaxJsonDepth)
    return input_error(path + ": glTF JSON nested deeper than " + std::to_string(kMaxJsonDepth) + " levels");

  Resources resources;
  if (!options.resource_folder.empty()) {
    resources.folder = options.resource_folder;
    if (resources.folder.back() != '/') resources.folder += '/';
  }
  tinygltf::TinyGLTF loader;
  loader.SetFsCallbacks({file_exists, expand_path, read_whole_file, refuse_write, &resources});
  tinygltf::Model model;
  std::string err, warn;
  const std::string base = resources.folder.empty() ? "" : resources.folder.substr(0, resources.folder.size() - 1);
  bool loaded = false;
  std::string patched;
  try {
    patched = without_draco_indices(json);
    if (!patched.empty()) {
      if (binary) patched = glb_with_json(data, patched);
      data = patched;
    }
    const auto* bytes = reinterpret_cast<const unsigned char*>(data.data());
    loaded = binary ? loader.LoadBinaryFromMemory(&model, &err, &warn, bytes, static_cast<unsigned>(data.size()), base)
                    : loader.LoadASCIIFromString(&model, &err, &warn, data.data(), static_cast<unsigned>(data.size()), base);
  } catch (const std::bad_alloc&) {
    throw;  // read_mesh_data's message
  } catch (const std::exception& e) {
    return input_error(path + ": malformed glTF: " + printable(e.what(), 200));
  }
  if (!loaded) {
    if (!resources.refusal.empty()) return input_error(path + ": " + resources.refusal);
    std::string first = err.substr(0, err.find('\n'));
    if (first.empty()) first = "cannot be loaded";
    return input_error(path + ": malformed glTF: " + printable(first, 200));
  }
  const uint64_t input_bytes = data.size() + resources.bytes_read;
  GltfReader reader(path, model, kReadBudgetPerByte * input_bytes + kReadBudgetSlack, options);
  return reader.read(mesh);
}

namespace {

// Area-weighted vertex normals, unit length ((0, 0, 1) where no face gives one).
std::vector<Vec3> vertex_normals(const Mesh& mesh) {
  std::vector<Vec3> normals(mesh.vertices.size(), Vec3::Zero());
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    const Vec3 n = face_cross(mesh, f);
    for (int32_t v : mesh.faces[f]) normals[v] += n;
  }
  for (Vec3& n : normals) {
    const double length = n.norm();
    n = length > 0 && std::isfinite(length) ? Vec3(n / length) : Vec3(0, 0, 1);
  }
  return normals;
}

// Appends `values` to the buffer as a new view and accessor; returns the accessor's index.
template <class T>
int add_accessor(tinygltf::Model& model, const std::vector<T>& values, int components, int component_type,
                 int type, int target, bool normalized = false) {
  auto& data = model.buffers[0].data;
  tinygltf::BufferView view;
  view.buffer = 0;
  view.byteOffset = data.size();
  view.byteLength = values.size() * sizeof(T);
  view.target = target;
  const auto* bytes = reinterpret_cast<const unsigned char*>(values.data());
  data.insert(data.end(), bytes, bytes + view.byteLength);
  data.resize((data.size() + 3) / 4 * 4, 0);  // every view starts 4-byte aligned
  model.bufferViews.push_back(view);
  tinygltf::Accessor accessor;
  accessor.bufferView = static_cast<int>(model.bufferViews.size()) - 1;
  accessor.byteOffset = 0;
  accessor.componentType = component_type;
  accessor.count = values.size() / components;
  accessor.type = type;
  accessor.normalized = normalized;
  model.accessors.push_back(accessor);
  return static_cast<int>(model.accessors.size()) - 1;
}

}  // namespace

Result<std::string> write_gltf(const Mesh& input, bool binary, const WriteOptions& options) {
  // glTF colours belong to vertices: with face colours, a vertex is split per colour around it;
  // otherwise vertex colours, if any, are written as they are.
  Mesh mesh;
  std::vector<Rgb> colors;
  if (options.face_colors && input.face_colors.size() == input.faces.size() && !input.faces.empty()) {
    std::map<std::pair<int32_t, Rgb>, int32_t> split;
    mesh.faces.resize(input.faces.size());
    for (size_t f = 0; f < input.faces.size(); ++f)
      for (int c = 0; c < 3; ++c) {
        const auto [it, added] = split.try_emplace({input.faces[f][c], input.face_colors[f]},
                                                   static_cast<int32_t>(mesh.vertices.size()));
        if (added) {
          mesh.vertices.push_back(input.vertices[input.faces[f][c]]);
          colors.push_back(input.face_colors[f]);
        }
        mesh.faces[f][c] = it->second;
      }
  } else {
    mesh.vertices = input.vertices;
    mesh.faces = input.faces;
    if (input.vertex_colors.size() == input.vertices.size()) colors = input.vertex_colors;
  }

  std::vector<float> positions, normal_values;
  positions.reserve(3 * mesh.vertices.size());
  std::vector<double> lo(3, 0.0), hi(3, 0.0);
  for (size_t v = 0; v < mesh.vertices.size(); ++v)
    for (int a = 0; a < 3; ++a) {
      const float x = static_cast<float>(mesh.vertices[v][a]);
      positions.push_back(x);
      lo[a] = v == 0 ? x : std::min<double>(lo[a], x);
      hi[a] = v == 0 ? x : std::max<double>(hi[a], x);
    }
  for (const Vec3& n : vertex_normals(mesh))
    for (int a = 0; a < 3; ++a) normal_values.push_back(static_cast<float>(n[a]));
  std::vector<uint32_t> indices;
  indices.reserve(3 * mesh.faces.size());
  for (const Face& f : mesh.faces)
    for (int32_t v : f) indices.push_back(static_cast<uint32_t>(v));

  tinygltf::Model model;
  model.asset.version = "2.0";
  model.asset.generator = "meshmosaic " MESHMOSAIC_VERSION;
  model.buffers.resize(1);
  tinygltf::Primitive primitive;
  primitive.mode = TINYGLTF_MODE_TRIANGLES;
  primitive.attributes["POSITION"] = add_accessor(model, positions, 3, TINYGLTF_COMPONENT_TYPE_FLOAT,
                                                  TINYGLTF_TYPE_VEC3, TINYGLTF_TARGET_ARRAY_BUFFER);
  model.accessors.back().minValues = lo;
  model.accessors.back().maxValues = hi;
  primitive.attributes["NORMAL"] = add_accessor(model, normal_values, 3, TINYGLTF_COMPONENT_TYPE_FLOAT,
                                                TINYGLTF_TYPE_VEC3, TINYGLTF_TARGET_ARRAY_BUFFER);
  if (!colors.empty()) {
    std::vector<uint8_t> rgba;
    rgba.reserve(4 * colors.size());
    for (const Rgb& c : colors) rgba.insert(rgba.end(), {c[0], c[1], c[2], 255});
    primitive.attributes["COLOR_0"] = add_accessor(model, rgba, 4, TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE,
                                                   TINYGLTF_TYPE_VEC4, TINYGLTF_TARGET_ARRAY_BUFFER, true);
  }
  primitive.indices = add_accessor(model, indices, 1, TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, TINYGLTF_TYPE_SCALAR,
                                   TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
  tinygltf::Mesh gltf_mesh;
  gltf_mesh.primitives.push_back(primitive);
  model.meshes.push_back(gltf_mesh);
  tinygltf::Node node;
  node.mesh = 0;
  model.nodes.push_back(node);
  tinygltf::Scene scene;
  scene.nodes.push_back(0);
  model.scenes.push_back(scene);
  model.defaultScene = 0;

  std::ostringstream out;
  tinygltf::TinyGLTF writer;
  if (!writer.WriteGltfSceneToStream(&model, out, false, binary)) return internal_error("glTF encoding failed");
  return out.str();
}

}  // namespace mm::mesh_io
