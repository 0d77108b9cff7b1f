# All dependencies come from Debian packages (cmake/install-deps.sh installs them).
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(CLI11 2.1 REQUIRED)
find_package(OpenMP REQUIRED)
find_package(nanoflann REQUIRED)

# OpenMesh: Debian ships the libraries and headers; its CMake config is not always installed.
find_package(OpenMesh QUIET CONFIG)
if(TARGET OpenMeshCore)
  add_library(mm_openmesh INTERFACE)
  target_link_libraries(mm_openmesh INTERFACE OpenMeshCore OpenMeshTools)
else()
  find_path(OPENMESH_INCLUDE_DIR OpenMesh/Core/Mesh/TriMeshT.hh REQUIRED)
  find_library(OPENMESH_CORE_LIBRARY NAMES OpenMeshCore REQUIRED)
  find_library(OPENMESH_TOOLS_LIBRARY NAMES OpenMeshTools REQUIRED)
  add_library(mm_openmesh INTERFACE)
  target_include_directories(mm_openmesh SYSTEM INTERFACE ${OPENMESH_INCLUDE_DIR})
  target_link_libraries(mm_openmesh INTERFACE ${OPENMESH_CORE_LIBRARY} ${OPENMESH_TOOLS_LIBRARY})
endif()
target_compile_definitions(mm_openmesh INTERFACE _USE_MATH_DEFINES)

# Draco (libdraco-dev).
find_package(draco QUIET CONFIG)
add_library(mm_draco INTERFACE)
if(TARGET draco::draco)
  target_link_libraries(mm_draco INTERFACE draco::draco)
elseif(TARGET draco::draco_static)
  target_link_libraries(mm_draco INTERFACE draco::draco_static)
else()
  find_path(DRACO_INCLUDE_DIR draco/compression/decode.h REQUIRED)
  find_library(DRACO_LIBRARY NAMES draco REQUIRED)
  target_include_directories(mm_draco SYSTEM INTERFACE ${DRACO_INCLUDE_DIR})
  target_link_libraries(mm_draco INTERFACE ${DRACO_LIBRARY})
endif()

# libpng (libpng-dev): the pictures of meshmosaic-render.
find_package(PNG REQUIRED)

# tinygltf (libtinygltf-dev): its header only; src/mesh/gltf_library.h says why.
find_path(TINYGLTF_INCLUDE_DIR tiny_gltf.h REQUIRED)

if(MESHMOSAIC_TESTS)
  find_package(GTest REQUIRED)
endif()

# The Python side (converter, PyTorch reference) uses Debian's interpreter, which sees python3-torch.
find_program(MESHMOSAIC_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
