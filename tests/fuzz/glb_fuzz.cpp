#include "mesh_reader_fuzz.h"

// tinygltf's object tree costs a few hundred bytes per JSON object: the glTF budget (io.h).
MM_MESH_FUZZ_TARGET(mm::MeshFormat::glb, mm::kGltfReadBudgetPerByte)
