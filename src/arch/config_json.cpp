// The "config" object of a .mmw header: reading and writing walk the schema's rows.
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

#include "config_schema.h"
#include "meshmosaic/arch/config.h"

namespace mm {

namespace {

using json = nlohmann::json;
using namespace config_schema;

// The JSON value a float is written as: the double of its shortest decimal, so the text reads
// "1e-05", not "9.999999747378752e-06".
double float_to_json(float v) { return std::strtod(float_text(v).c_str(), nullptr); }

// Writes each row at its path. nlohmann::json objects keep their keys sorted, so the text does
// not depend on the table's order.
class Writer {
 public:
  explicit Writer(json& out) : out_(out) {}

  void operator()(const IntKey& k, int v) { at(k.path) = v; }
  void operator()(const FloatKey& k, float v) { at(k.path) = float_to_json(v); }
  void operator()(const BoolKey& k, bool v) { at(k.path) = v; }
  void operator()(const TextKey& k, const std::string& v) { at(k.path) = v; }
  void operator()(const DerivedKey& k, int v) { at(k.path) = v; }
  template <class Element>
  void operator()(const ListKey& k, const std::vector<Element>& list) {
    json& array = at(k.path);
    array = json::array();
    for (const Element& element : list) {
      json item = json::object();
      Writer w(item);
      visit_fields(element, w);
      array.push_back(std::move(item));
    }
  }

 private:
  json& at(std::string_view path) {
    json* node = &out_;
    for (size_t start = 0;;) {
      const size_t dot = path.find('.', start);
      node = &(*node)[std::string(path.substr(start, dot == std::string_view::npos ? dot : dot - start))];
      if (dot == std::string_view::npos) return *node;
      start = dot + 1;
    }
  }

  json& out_;
};

// Reads each row from its path into the config; the first error is kept. Every message names the
// full key, e.g. "config.decoder.levels[1].shorten: missing".
class Reader {
 public:
  // `prefix`: the path of `root` below "config" ("" for the config object itself).
  Reader(const json& root, std::string prefix) : root_(root), prefix_(std::move(prefix)) {}

  void operator()(const IntKey& k, int& out) {
    const json* v = find(k.path, k.presence);
    if (v == nullptr) return;
    if (!v->is_number_integer()) return fail(k.path, "expected an integer");
    if (v->is_number_unsigned()) {
      const auto u = v->get<uint64_t>();
      if (u > static_cast<uint64_t>(std::numeric_limits<int>::max())) return fail(k.path, "integer out of range");
      out = static_cast<int>(u);
    } else {
      const auto i = v->get<int64_t>();
      if (i < std::numeric_limits<int>::min() || i > std::numeric_limits<int>::max()) return fail(k.path, "integer out of range");
      out = static_cast<int>(i);
    }
  }
  void operator()(const FloatKey& k, float& out) {
    const json* v = find(k.path, k.presence);
    if (v == nullptr) return;
    if (!v->is_number()) return fail(k.path, "expected a number");
    const double d = v->get<double>();
    if (!std::isfinite(d) || std::fabs(d) > 3.0e38) return fail(k.path, "number out of range");
    out = static_cast<float>(d);
  }
  void operator()(const BoolKey& k, bool& out) {
    const json* v = find(k.path, k.presence);
    if (v == nullptr) return;
    if (!v->is_boolean()) return fail(k.path, "expected true or false");
    out = v->get<bool>();
  }
  void operator()(const TextKey& k, std::string& out) {
    const json* v = find(k.path, k.presence);
    if (v == nullptr) return;
    if (!v->is_string()) return fail(k.path, "expected a string");
    out = v->get<std::string>();
  }
  template <class Element>
  void operator()(const ListKey& k, std::vector<Element>& out) {
    const json* v = find(k.path, k.presence);
    if (v == nullptr) return;
    if (!v->is_array()) return fail(k.path, "expected an array");
    if (v->size() > static_cast<size_t>(k.max_count)) {
      return fail(k.path, std::to_string(v->size()) + " " + k.items + ", at most " + std::to_string(k.max_count));
    }
    out.clear();
    for (size_t i = 0; i < v->size() && status_.ok(); ++i) {
      const std::string path = full(k.path) + "[" + std::to_string(i) + "]";
      if (!(*v)[i].is_object()) return fail_at(path, "expected an object");
      Reader element((*v)[i], path);
      Element e;
      visit_fields(e, element);
      status_ = element.status();
      out.push_back(e);
    }
  }
  // Kept for DerivedCheck: a derived value is compared once the config it follows from is
  // complete and valid.
  void operator()(const DerivedKey& k, int /*implied*/) {
    if (find(k.path, optional) == nullptr) return;
    int written = 0;
    (*this)(IntKey{k.path, optional}, written);  // typed like any integer
    if (status_.ok()) derived_[k.path] = written;
  }

  const Status& status() const { return status_; }
  const std::map<std::string, int>& derived() const { return derived_; }

 private:
  // The value at `path`, or nullptr when it is absent (an error if required) or an error is
  // already kept. Objects on the way must be objects; a missing one is reported as missing itself.
  const json* find(std::string_view path, Presence presence) {
    if (!status_.ok()) return nullptr;
    const json* node = &root_;
    for (size_t start = 0;;) {
      const size_t dot = path.find('.', start);
      const std::string so_far(path.substr(0, dot));
      auto it = node->find(std::string(path.substr(start, dot == std::string_view::npos ? dot : dot - start)));
      if (it == node->end()) {
        if (presence == Presence::required) fail(so_far, "missing");
        return nullptr;
      }
      if (dot == std::string_view::npos) return &*it;
      if (!it->is_object()) {
        fail(so_far, "expected an object");
        return nullptr;
      }
      node = &*it;
      start = dot + 1;
    }
  }
  std::string full(const std::string& path) const { return prefix_.empty() ? path : prefix_ + "." + path; }
  void fail(const std::string& path, const std::string& what) { fail_at(full(path), what); }
  void fail_at(const std::string& full_path, const std::string& what) {
    status_ = model_error("config." + full_path + ": " + what);
  }

  const json& root_;
  std::string prefix_;
  Status status_;
  std::map<std::string, int> derived_;  // derived keys present in the file: path -> value
};

// The derived values a file holds must equal those of the config read from it.
class DerivedCheck {
 public:
  explicit DerivedCheck(const std::map<std::string, int>& written) : written_(written) {}

  void operator()(const DerivedKey& k, int implied) {
    auto it = written_.find(k.path);
    if (!status_.ok() || it == written_.end() || it->second == implied) return;
    status_ = model_error("config." + std::string(k.path) + ": " + std::to_string(it->second) + " != " + k.formula + " = " +
                          std::to_string(implied));
  }
  template <class Key, class Value>
  void operator()(const Key&, const Value&) {}

  const Status& status() const { return status_; }

 private:
  const std::map<std::string, int>& written_;
  Status status_;
};

}  // namespace

void config_to_json(const ModelConfig& c, json& out) {
  out = json::object();
  Writer w(out);
  config_schema::visit_fields(c, w);
}

std::string config_to_json_text(const ModelConfig& config, int indent) {
  json j;
  config_to_json(config, j);
  return j.dump(indent);
}

Result<ValidConfig> config_from_json(const json& in) {
  if (!in.is_object()) return model_error("config: expected a JSON object");
  ModelConfig c;
  Reader reader(in, "");
  config_schema::visit_fields(c, reader);
  MM_RETURN_IF_ERROR(reader.status());
  MM_ASSIGN_OR_RETURN(ValidConfig valid, ValidConfig::make(std::move(c)));
  DerivedCheck derived(reader.derived());
  config_schema::visit_fields(valid.get(), derived);
  MM_RETURN_IF_ERROR(derived.status());
  return valid;
}

Result<ValidConfig> config_from_json_text(std::string_view text) {
  json j = json::parse(text.begin(), text.end(), nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) return model_error("config: invalid JSON");
  return config_from_json(j);
}

}  // namespace mm
