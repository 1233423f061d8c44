cmake_minimum_required(VERSION 3.22)
# C is enabled on purpose: Debian's PCL config pulls VTK, whose MPI lookup needs it.
project(fleetmap VERSION 0.1.0 LANGUAGES C CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type (Release by default)" FORCE)
endif()

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(FLEETMAP_BUILD_TESTS "Build the GoogleTest suite" ON)
option(FLEETMAP_BUILD_BENCHMARKS "Build the benchmark targets" ON)
# tests/fuzz as libFuzzer binaries (clang only). Every target is instrumented
# for coverage and built with ASan/UBSan, so the fuzzer sees into the libraries.
option(FLEETMAP_FUZZ "Build tests/fuzz targets with clang's libFuzzer" OFF)
if(FLEETMAP_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "FLEETMAP_FUZZ=ON needs clang: -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_C_COMPILER=clang")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")
include(CompilerOptions)
include(Dependencies)
include(WebDashboard)
include(GitCommit)

# Dependencies run one way: storage <- mapserver <- localizer <- repair;
# api sits on mapserver; tools wires everything.
add_subdirectory(storage)
add_subdirectory(mapserver)
add_subdirectory(localizer)
add_subdirectory(sensors)
add_subdirectory(repair)
add_subdirectory(api)
add_subdirectory(tools)
# cmake --install: the binary and the SDK (find_package(fleetmap)).
include(Install)
# cpack: the Debian package (binary, systemd unit).
include(Packaging)

if(FLEETMAP_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
