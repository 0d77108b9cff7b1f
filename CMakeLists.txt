cmake_minimum_required(VERSION 3.25)
project(meshmosaic VERSION 0.1.0 LANGUAGES CXX)

# Every module lives in include/meshmosaic/<module>/ and src/<module>/; every app in apps/<name>/;
# every test suite in tests/<module>/. New files are picked up without editing this file.

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(MESHMOSAIC_WERROR "Treat warnings as errors" OFF)
option(MESHMOSAIC_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(MESHMOSAIC_NATIVE "Optimise for the build machine's CPU (-march=native)" ON)
option(MESHMOSAIC_TESTS "Build the test suites" ON)
option(MESHMOSAIC_FUZZ "Build the libFuzzer targets of tests/fuzz (clang, with MESHMOSAIC_SANITIZE)" OFF)
set(MESHMOSAIC_MARCH "" CACHE STRING "Target CPU for -march= (e.g. x86-64-v3); overrides MESHMOSAIC_NATIVE")
set(MESHMOSAIC_FUZZ_SECONDS 20 CACHE STRING "Seconds ctest runs each fuzz target")
if(MESHMOSAIC_FUZZ AND NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "MESHMOSAIC_FUZZ needs clang (libFuzzer): use the fuzz preset")
endif()

include(cmake/Dependencies.cmake)
include(cmake/CompilerOptions.cmake)

# ---- core library -------------------------------------------------------------------------------
file(GLOB_RECURSE MM_LIB_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/src/*.cpp)
add_library(meshmosaic_core STATIC ${MM_LIB_SOURCES})
target_include_directories(meshmosaic_core PUBLIC ${CMAKE_SOURCE_DIR}/include)
target_compile_definitions(meshmosaic_core PUBLIC
  MESHMOSAIC_VERSION="${PROJECT_VERSION}"
  MESHMOSAIC_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
target_link_libraries(meshmosaic_core PUBLIC
  Eigen3::Eigen nlohmann_json::nlohmann_json OpenMP::OpenMP_CXX nanoflann::nanoflann mm_openmesh mm_draco PNG::PNG)
target_include_directories(meshmosaic_core SYSTEM PRIVATE ${TINYGLTF_INCLUDE_DIR})
mm_target_options(meshmosaic_core)

# ---- apps: apps/meshmosaic -> meshmosaic, apps/<name> -> meshmosaic-<name> ----------------------
file(GLOB MM_APP_DIRS LIST_DIRECTORIES true ${CMAKE_SOURCE_DIR}/apps/*)
foreach(app_dir ${MM_APP_DIRS})
  if(IS_DIRECTORY ${app_dir})
    get_filename_component(app_name ${app_dir} NAME)
    if(app_name STREQUAL "meshmosaic")
      set(exe meshmosaic)
    else()
      set(exe meshmosaic-${app_name})
    endif()
    file(GLOB app_sources CONFIGURE_DEPENDS ${app_dir}/*.cpp)
    if(NOT app_sources)
      continue()
    endif()
    add_executable(${exe} ${app_sources})
    target_link_libraries(${exe} PRIVATE meshmosaic_core CLI11::CLI11)
    mm_target_options(${exe})
    install(TARGETS ${exe})
  endif()
endforeach()

# The built-in demo model (docs/demo-model.md): `meshmosaic` without --model finds it here.
if(EXISTS ${CMAKE_SOURCE_DIR}/models/demo.mmw)
  install(FILES models/demo.mmw DESTINATION share/meshmosaic)
endif()

# ---- tests: tests/<module>/*_test.cpp -> test_<module>, tests/<module>/*_test.py via python --------
if(MESHMOSAIC_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
