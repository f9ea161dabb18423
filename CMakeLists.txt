cmake_minimum_required(VERSION 3.16)
project(igasa VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

# Release by default, but never override a user's choice.
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

if(CMAKE_SOURCE_DIR STREQUAL PROJECT_SOURCE_DIR)
  set(IGASA_TOP_LEVEL ON)
else()
  set(IGASA_TOP_LEVEL OFF)
endif()

option(IGASA_BUILD_PCL "Build the PCL layer (igasa::pcl), the apps and PCL tests" ON)
option(IGASA_BUILD_APPS "Build igasa_register, igasa_synth, igasa_benchmark" ON)
option(IGASA_BUILD_TESTS "Build the GoogleTest suites" ${IGASA_TOP_LEVEL})
option(IGASA_BUILD_BENCHMARKS "Build the speed benchmarks" OFF)
option(IGASA_USE_OPENMP "Use OpenMP when found" ON)
option(IGASA_MARCH_NATIVE "Compile igasa's own targets with -march=native (never exported)" OFF)
option(IGASA_PRECOMPILE "Precompile igasa::Registration for the common PCL point types" ON)
option(IGASA_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(IGASA_WERROR "Treat warnings as errors" OFF)
option(IGASA_BUILD_FUZZERS "Build the libFuzzer targets in fuzz/ (clang only; see scripts/fuzz.sh)" OFF)

list(APPEND CMAKE_MODULE_PATH ${PROJECT_SOURCE_DIR}/cmake)
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
include(CompilerOptions)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(flann REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(ZLIB REQUIRED)
if(IGASA_USE_OPENMP)
  find_package(OpenMP COMPONENTS CXX)
endif()
if(TARGET yaml-cpp::yaml-cpp)
  set(IGASA_YAML_TARGET yaml-cpp::yaml-cpp)
else()
  set(IGASA_YAML_TARGET yaml-cpp)
endif()

set(IGASA_WEIGHTS_INSTALL_DIR ${CMAKE_INSTALL_DATADIR}/igasa/weights)
configure_file(cmake/version.hpp.in ${PROJECT_BINARY_DIR}/include/igasa/version.hpp @ONLY)

# ---------------------------------------------------------------------------------------------------------------
# igasa_core: everything that does not need PCL (pipeline, nn engine, model).
file(GLOB IGASA_CORE_SOURCES CONFIGURE_DEPENDS
  ${PROJECT_SOURCE_DIR}/src/core/*.cpp
  ${PROJECT_SOURCE_DIR}/src/pipeline/*.cpp
  ${PROJECT_SOURCE_DIR}/src/nn/*.cpp
  ${PROJECT_SOURCE_DIR}/src/model/*.cpp)
add_library(igasa_core ${IGASA_CORE_SOURCES})
add_library(igasa::core ALIAS igasa_core)
set_target_properties(igasa_core PROPERTIES EXPORT_NAME core OUTPUT_NAME igasa_core)
target_include_directories(igasa_core PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
  $<BUILD_INTERFACE:${PROJECT_BINARY_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(igasa_core PUBLIC Eigen3::Eigen
  PRIVATE flann::flann_cpp ${IGASA_YAML_TARGET} nlohmann_json::nlohmann_json ZLIB::ZLIB)
if(OpenMP_CXX_FOUND)
  target_link_libraries(igasa_core PUBLIC OpenMP::OpenMP_CXX)
endif()
target_compile_definitions(igasa_core PRIVATE
  IGASA_SOURCE_WEIGHTS_DIR="${PROJECT_SOURCE_DIR}/weights"
  IGASA_INSTALL_WEIGHTS_DIR="${CMAKE_INSTALL_PREFIX}/${IGASA_WEIGHTS_INSTALL_DIR}")
# Only config.cpp needs the preset folders: defined on that file so moving them rebuilds one object.
set_source_files_properties(${PROJECT_SOURCE_DIR}/src/pipeline/config.cpp PROPERTIES COMPILE_DEFINITIONS
  "IGASA_SOURCE_CONFIG_DIR=\"${PROJECT_SOURCE_DIR}/config\";IGASA_INSTALL_CONFIG_DIR=\"${CMAKE_INSTALL_PREFIX}/${CMAKE_INSTALL_DATADIR}/igasa/config\"")
igasa_target_options(igasa_core)
set(IGASA_EXPORT_TARGETS igasa_core)

# igasa_capi: a C ABI over the preprocessing, loaded by the Python training pipeline with ctypes.
add_library(igasa_capi SHARED ${PROJECT_SOURCE_DIR}/src/capi/capi.cpp)
target_link_libraries(igasa_capi PRIVATE igasa_core)
igasa_target_options(igasa_capi)

# igasa_synth (internal, not installed): the synthetic scene and sensor generator used by tests, demo and training.
if(EXISTS ${PROJECT_SOURCE_DIR}/src/synth/CMakeLists.txt)
  add_subdirectory(src/synth)
endif()

# ---------------------------------------------------------------------------------------------------------------
if(IGASA_BUILD_PCL)
  # Debian's VTK config (pulled in by PCL's) references MPI::MPI_C without finding it; igasa uses no VTK, so an
  # empty stand-in satisfies the reference.
  if(NOT TARGET MPI::MPI_C)
    add_library(MPI::MPI_C INTERFACE IMPORTED)
  endif()
  find_package(PCL 1.11 REQUIRED COMPONENTS common io search kdtree features registration filters)
  set(IGASA_PCL_TARGETS pcl_common pcl_io pcl_search pcl_kdtree pcl_features pcl_registration pcl_filters)
  set(IGASA_PCL_SOURCES ${PROJECT_SOURCE_DIR}/src/pcl/fpfh_source.cpp ${PROJECT_SOURCE_DIR}/src/pcl/io.cpp
    ${PROJECT_SOURCE_DIR}/src/pcl/sources.cpp)
  if(IGASA_PRECOMPILE)
    list(APPEND IGASA_PCL_SOURCES ${PROJECT_SOURCE_DIR}/src/pcl/igasa_registration.cpp)
  endif()
  add_library(igasa_pcl ${IGASA_PCL_SOURCES})
  add_library(igasa::pcl ALIAS igasa_pcl)
  set_target_properties(igasa_pcl PROPERTIES EXPORT_NAME pcl OUTPUT_NAME igasa_pcl)
  target_link_libraries(igasa_pcl PUBLIC igasa_core ${IGASA_PCL_TARGETS})
  if(NOT IGASA_PRECOMPILE)
    target_compile_definitions(igasa_pcl PUBLIC IGASA_NO_PRECOMPILE)
  endif()
  igasa_pcl_target_options(igasa_pcl)
  list(APPEND IGASA_EXPORT_TARGETS igasa_pcl)
endif()

if(IGASA_BUILD_APPS AND IGASA_BUILD_PCL)
  add_subdirectory(apps)
endif()

if(IGASA_BUILD_TESTS)
  enable_testing()
  add_subdirectory(test)
endif()

if(IGASA_BUILD_BENCHMARKS AND IGASA_BUILD_PCL)
  add_subdirectory(bench)
endif()

if(IGASA_BUILD_FUZZERS)
  add_subdirectory(fuzz)
endif()

# ---------------------------------------------------------------------------------------------------------------
# Install and export.
install(TARGETS ${IGASA_EXPORT_TARGETS} EXPORT igasaTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR}
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(DIRECTORY include/igasa DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(FILES ${PROJECT_BINARY_DIR}/include/igasa/version.hpp DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/igasa)
install(DIRECTORY weights/ DESTINATION ${IGASA_WEIGHTS_INSTALL_DIR} FILES_MATCHING PATTERN "*.safetensors" PATTERN "README.md")
install(DIRECTORY config/ DESTINATION ${CMAKE_INSTALL_DATADIR}/igasa/config FILES_MATCHING PATTERN "*.yaml")
# The ROS manifest, where catkin, colcon and rospack look for an installed package's.
install(FILES package.xml DESTINATION ${CMAKE_INSTALL_DATADIR}/igasa)
install(EXPORT igasaTargets NAMESPACE igasa:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/igasa)
get_target_property(IGASA_CORE_TYPE igasa_core TYPE)
set(IGASA_HAS_PCL ${IGASA_BUILD_PCL})
set(IGASA_HAS_OPENMP ${OpenMP_CXX_FOUND})
configure_package_config_file(cmake/igasaConfig.cmake.in ${PROJECT_BINARY_DIR}/igasaConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/igasa)
write_basic_package_version_file(${PROJECT_BINARY_DIR}/igasaConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMajorVersion)
install(FILES ${PROJECT_BINARY_DIR}/igasaConfig.cmake ${PROJECT_BINARY_DIR}/igasaConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/igasa)
