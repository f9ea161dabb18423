# igasa_synth (internal, not installed): synthetic scenes, simulated depth camera and LiDAR, registration pairs with
# exact ground truth. PCL-free; furniture archives need libzip, which is optional (primitives only without it).
file(GLOB IGASA_SYNTH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(igasa_synth STATIC ${IGASA_SYNTH_SOURCES})
target_link_libraries(igasa_synth PUBLIC igasa_core PRIVATE nlohmann_json::nlohmann_json)
igasa_target_options(igasa_synth)

option(IGASA_SYNTH_USE_LIBZIP "Read Sweet Home 3D furniture archives with libzip when found" ON)
if(IGASA_SYNTH_USE_LIBZIP)
  find_package(PkgConfig QUIET)
  if(PkgConfig_FOUND)
    pkg_check_modules(IGASA_LIBZIP QUIET IMPORTED_TARGET libzip)
  endif()
endif()
if(IGASA_LIBZIP_FOUND)
  find_package(ZLIB REQUIRED)  # libzip's own dependency; sizes simplified models as write_subset stores them
  target_link_libraries(igasa_synth PRIVATE PkgConfig::IGASA_LIBZIP ZLIB::ZLIB)
  target_compile_definitions(igasa_synth PRIVATE IGASA_SYNTH_HAVE_LIBZIP=1)
  message(STATUS "igasa_synth: libzip ${IGASA_LIBZIP_VERSION} found, furniture archives enabled")
else()
  message(STATUS "igasa_synth: libzip not found, furniture archives disabled (primitive scenes only)")
endif()
