#include "mesh_reader_fuzz.h"

// Draco decodes compressed data: its budget per byte is larger (io.h).
MM_MESH_FUZZ_TARGET(mm::MeshFormat::drc, mm::kDracoReadBudgetPerByte)
