# One GoogleTest executable per suite folder (test/<suite>/*_test.cpp), each case registered with CTest.
find_package(GTest REQUIRED)
include(GoogleTest)

# Real pairs (evaluation only, never committed): tests that read them skip when the folder is absent.
get_filename_component(IGASA_SHARED_DATA_DEFAULT "${PROJECT_SOURCE_DIR}/../shared/data" ABSOLUTE)
set(IGASA_SHARED_DATA "${IGASA_SHARED_DATA_DEFAULT}" CACHE PATH "Folder of real evaluation pairs (optional)")

function(igasa_add_suite suite)
  cmake_parse_arguments(S "" "TIMEOUT" "LIBS" ${ARGN})
  file(GLOB srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${suite}/*.cpp)
  if(NOT srcs)
    return()
  endif()
  set(exe igasa_test_${suite})
  add_executable(${exe} ${srcs})
  target_link_libraries(${exe} PRIVATE ${S_LIBS} GTest::gtest GTest::gtest_main)
  target_include_directories(${exe} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(${exe} PRIVATE
    IGASA_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data"
    IGASA_SHARED_DATA_DIR="${IGASA_SHARED_DATA}"
    IGASA_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    IGASA_BINARY_DIR="${PROJECT_BINARY_DIR}")
  if("igasa_pcl" IN_LIST S_LIBS)
    igasa_pcl_target_options(${exe})
  else()
    igasa_target_options(${exe})
  endif()
  if(NOT S_TIMEOUT)
    set(S_TIMEOUT 300)
  endif()
  gtest_discover_tests(${exe} WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR} DISCOVERY_TIMEOUT 60
    PROPERTIES TIMEOUT ${S_TIMEOUT} LABELS ${suite})
endfunction()

igasa_add_suite(core LIBS igasa_core)
igasa_add_suite(pipeline LIBS igasa_core)
igasa_add_suite(nn LIBS igasa_core)
igasa_add_suite(model LIBS igasa_core)
if(TARGET igasa_synth)
  igasa_add_suite(synth LIBS igasa_synth igasa_core nlohmann_json::nlohmann_json)
endif()
if(IGASA_BUILD_PCL)
  set(_pcl_libs igasa_pcl)
  if(TARGET igasa_synth)
    list(APPEND _pcl_libs igasa_synth)
  endif()
  igasa_add_suite(pcl LIBS ${_pcl_libs} TIMEOUT 600)
  if(TARGET igasa_bench)
    igasa_add_suite(bench LIBS igasa_bench igasa_pcl TIMEOUT 600)
    if(TARGET igasa_test_bench AND TARGET igasa_benchmark)
      add_dependencies(igasa_test_bench igasa_benchmark)  # the end-to-end test runs the app
    endif()
  endif()
  # Bad input, memory caps, determinism, concurrency (the CLI cases run igasa_register).
  igasa_add_suite(reliability LIBS igasa_pcl igasa_synth TIMEOUT 900)
  if(TARGET igasa_test_reliability AND TARGET igasa_register)
    add_dependencies(igasa_test_reliability igasa_register)
  endif()
  if(IGASA_BUILD_APPS)
    igasa_add_suite(cli LIBS ${_pcl_libs} TIMEOUT 600)
    foreach(app igasa_register igasa_synth_app igasa_benchmark)
      if(TARGET ${app} AND TARGET igasa_test_cli)
        add_dependencies(igasa_test_cli ${app})
      endif()
    endforeach()
  endif()
endif()

# Training smoke test (label training): train.py for 2 steps on the tiny config, export, load with igasa_register.
# Registered only where the training venv exists (IGASA_PYTHON, from -D or the environment, else
# ~/.cache/igasa/venv/bin/python); otherwise nothing is registered and the C++ suites stay Python-free.
set(_igasa_python "")
if(IGASA_PYTHON AND EXISTS "${IGASA_PYTHON}")
  set(_igasa_python "${IGASA_PYTHON}")
elseif(DEFINED ENV{IGASA_PYTHON} AND EXISTS "$ENV{IGASA_PYTHON}")
  set(_igasa_python "$ENV{IGASA_PYTHON}")
elseif(EXISTS "$ENV{HOME}/.cache/igasa/venv/bin/python")
  set(_igasa_python "$ENV{HOME}/.cache/igasa/venv/bin/python")
elseif(EXISTS "/root/.cache/igasa/venv/bin/python")
  set(_igasa_python "/root/.cache/igasa/venv/bin/python")
endif()
if(_igasa_python AND TARGET igasa_register AND TARGET igasa_capi)
  add_test(NAME training_smoke
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/training/train_smoke.sh ${_igasa_python}
      $<TARGET_FILE:igasa_register> $<TARGET_FILE:igasa_capi> ${CMAKE_CURRENT_BINARY_DIR}/training_smoke
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(training_smoke PROPERTIES TIMEOUT 120 LABELS training)
  message(STATUS "training_smoke test: ${_igasa_python}")
else()
  message(STATUS "training_smoke test: not registered (no training venv python; set IGASA_PYTHON)")
endif()

# The ROS manifest agrees with the build and the installer (no ROS needed).
add_test(NAME package_manifest
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DVERSION=${PROJECT_VERSION}
    -P ${CMAKE_CURRENT_SOURCE_DIR}/package/check_manifest.cmake)
set_tests_properties(package_manifest PROPERTIES TIMEOUT 60 LABELS package)

# The package test: a tiny consumer project built against the install tree with find_package(igasa).
if(IGASA_BUILD_PCL)
  add_test(NAME package_consumer
    COMMAND ${CMAKE_COMMAND}
      -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
      -DBUILD_DIR=${PROJECT_BINARY_DIR}
      -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/package_consumer
      -DGENERATOR=${CMAKE_GENERATOR}
      -P ${CMAKE_CURRENT_SOURCE_DIR}/package/run_package_test.cmake)
  set_tests_properties(package_consumer PROPERTIES TIMEOUT 900 LABELS package)
endif()
