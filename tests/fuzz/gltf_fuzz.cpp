#include "mesh_reader_fuzz.h"

// From memory, no folder: external buffers are refused, data URIs are read (io.h).
MM_MESH_FUZZ_TARGET(mm::MeshFormat::gltf, mm::kGltfReadBudgetPerByte)
