include(GoogleTest)

# One GoogleTest executable per module folder: tests/<module>/*_test.cpp -> test_<module>.
# Sanitizer builds run these only; the Python tests (*_test.py) run in the normal build.
file(GLOB MM_TEST_DIRS LIST_DIRECTORIES true ${CMAKE_CURRENT_SOURCE_DIR}/*)
foreach(test_dir ${MM_TEST_DIRS})
  if(NOT IS_DIRECTORY ${test_dir})
    continue()
  endif()
  get_filename_component(module ${test_dir} NAME)
  file(GLOB cpp_tests CONFIGURE_DEPENDS ${test_dir}/*_test.cpp)
  if(cpp_tests)
    add_executable(test_${module} ${cpp_tests})
    target_link_libraries(test_${module} PRIVATE meshmosaic_core GTest::gtest GTest::gtest_main GTest::gmock)
    target_compile_definitions(test_${module} PRIVATE
      MM_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data"
      MM_BINARY_DIR="${CMAKE_BINARY_DIR}")
    mm_target_options(test_${module})
    # ctest runs tests side by side on few cores: spinning OpenMP workers would steal the time of
    # the threads doing the work.
    gtest_discover_tests(test_${module} DISCOVERY_TIMEOUT 60
      PROPERTIES LABELS "unit;${module}" ENVIRONMENT "OMP_WAIT_POLICY=passive")
  endif()
  file(GLOB py_tests CONFIGURE_DEPENDS ${test_dir}/*_test.py)
  if(py_tests AND MESHMOSAIC_PYTHON AND NOT MESHMOSAIC_SANITIZE)
    foreach(py_test ${py_tests})
      get_filename_component(py_name ${py_test} NAME_WE)
      add_test(NAME py_${module}_${py_name}
               COMMAND ${MESHMOSAIC_PYTHON} ${py_test}
               WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
      set_tests_properties(py_${module}_${py_name} PROPERTIES LABELS "python;${module}"
        ENVIRONMENT "MESHMOSAIC_BUILD_DIR=${CMAKE_BINARY_DIR};MESHMOSAIC_SOURCE_DIR=${CMAKE_SOURCE_DIR};PYTHONPATH=${CMAKE_SOURCE_DIR}/weights-format")
    endforeach()
  endif()
endforeach()

# Fuzz targets (fuzz preset, docs/fuzzing.md): tests/fuzz/<name>_fuzz.cpp -> fuzz_<name>. ctest runs
# each for MESHMOSAIC_FUZZ_SECONDS from its seeds (tests/fuzz/<name>/) and dictionary
# (tests/fuzz/<name>.dict), label "fuzz"; any crash, leak, timeout or memory excess fails it.
if(MESHMOSAIC_FUZZ)
  file(GLOB MM_FUZZ_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/*_fuzz.cpp)
  foreach(fuzz_source ${MM_FUZZ_SOURCES})
    get_filename_component(fuzz_name ${fuzz_source} NAME_WE)
    string(REGEX REPLACE "_fuzz$" "" fuzz_name ${fuzz_name})
    add_executable(fuzz_${fuzz_name} ${fuzz_source})
    target_link_libraries(fuzz_${fuzz_name} PRIVATE meshmosaic_core)
    mm_target_options(fuzz_${fuzz_name})
    target_link_options(fuzz_${fuzz_name} PRIVATE -fsanitize=fuzzer)
    add_test(NAME fuzz_${fuzz_name}
             COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/run.sh $<TARGET_FILE:fuzz_${fuzz_name}> ${fuzz_name}
                     ${MESHMOSAIC_FUZZ_SECONDS} ${CMAKE_BINARY_DIR}/fuzz)
    set_tests_properties(fuzz_${fuzz_name} PROPERTIES LABELS "fuzz;${fuzz_name}"
      TIMEOUT 600 ENVIRONMENT "OMP_NUM_THREADS=1;OMP_WAIT_POLICY=passive")
  endforeach()
endif()

# Benchmarks: tests/bench/<name>[_bench].cpp -> bench_<name>, built but never run by ctest
# (and not at all in sanitizer builds).
set(MM_BENCHES "")
if(NOT MESHMOSAIC_SANITIZE)
  file(GLOB MM_BENCHES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench/*.cpp)
endif()
foreach(bench ${MM_BENCHES})
  get_filename_component(bench_name ${bench} NAME_WE)
  string(REGEX REPLACE "_bench$" "" bench_name ${bench_name})
  add_executable(bench_${bench_name} ${bench})
  target_link_libraries(bench_${bench_name} PRIVATE meshmosaic_core)
  target_compile_definitions(bench_${bench_name} PRIVATE MM_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data")
  mm_target_options(bench_${bench_name})
endforeach()
