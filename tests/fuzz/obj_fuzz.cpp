#include "mesh_reader_fuzz.h"

MM_MESH_FUZZ_TARGET(mm::MeshFormat::obj, mm::kReadBudgetPerByte)
