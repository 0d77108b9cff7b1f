// The .mmw loader on untrusted bytes: the buffer validation, Weights::from_buffer (header, JSON,
// config, every tensor) and the model binding that load_model does (bind_weights, Model::create).
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <memory>

#include "fuzz_budget.h"
#include "meshmosaic/mesh/io.h"
#include "meshmosaic/model/loader.h"
#include "meshmosaic/model/model.h"
#include "meshmosaic/weights/weights.h"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  mm::fuzz::install_hooks();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  mm::fuzz::PeakScope scope;
  {
    const mm::Status checked = mm::validate_mmw_buffer(data, size);
    if (!checked.ok()) mm::fuzz::check_message(checked.message());
    // from_buffer wants the tensors aligned as a mapping would be.
    const size_t padded = (size + 63) / 64 * 64 + 64;
    std::unique_ptr<unsigned char, decltype(&std::free)> copy(
        static_cast<unsigned char*>(std::aligned_alloc(64, padded)), &std::free);
    if (size) std::memcpy(copy.get(), data, size);
    auto weights = mm::Weights::from_buffer(copy.get(), size, "input");
    if (weights.ok() != checked.ok()) std::abort();  // one validation, two entry points
    if (!weights.ok()) {
      mm::fuzz::check_message(weights.status().message());
    } else {
      const mm::MmwTensorSource source(*weights);
      auto bound = mm::bind_weights(weights->config(), source);
      if (!bound.ok()) {
        mm::fuzz::check_message(bound.status().message());
      } else {
        auto model = mm::Model::create(weights->config(), std::move(*bound));
        if (!model.ok()) mm::fuzz::check_message(model.status().message());
      }
    }
  }
  mm::fuzz::check_budget(".mmw loading", scope.growth(), size, mm::kReadBudgetPerByte, mm::kReadBudgetSlack);
  return 0;
}
