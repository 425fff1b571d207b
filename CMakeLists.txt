cmake_minimum_required(VERSION 3.22)
project(rsp VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()

option(RSP_WERROR "Treat compiler warnings as errors (CI)" OFF)
option(RSP_SANITIZE "Build with AddressSanitizer + UBSan" OFF)
option(RSP_TSAN "Build with ThreadSanitizer (use with RSP_SESSION_ONLY: Debian's gRPC is not TSan-built)" OFF)
option(RSP_SESSION_ONLY "Build only core and the gRPC-free session layer with their tests" OFF)
option(RSP_FUZZ "Also build the libFuzzer targets (tests/fuzz; needs clang)" OFF)
option(RSP_NATIVE "Optimise for this machine's CPU (-O3 -march=native): the benchmark figures; not portable" OFF)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

# One place for the warning flags of every RSP target.
function(rsp_set_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic)
  if(RSP_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()

if(RSP_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=address,undefined)
endif()
if(RSP_FUZZ)
  add_compile_options(-fsanitize=fuzzer-no-link)  # Coverage for libFuzzer in every library.
endif()
if(RSP_NATIVE)
  add_compile_options(-O3 -march=native)
endif()
if(RSP_TSAN)
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
endif()

find_package(Eigen3 3.3 REQUIRED CONFIG)
find_package(spdlog REQUIRED CONFIG)
find_package(GTest REQUIRED CONFIG)
find_package(Threads REQUIRED)
find_package(Ceres 2.0 REQUIRED CONFIG)  # The smoother's least squares.
find_package(Boost 1.74 REQUIRED)  # Headers: Asio (Player link), Math (chi-square quantiles).
if(NOT RSP_SESSION_ONLY)
  find_package(Protobuf REQUIRED)
  find_package(gRPC REQUIRED CONFIG)
  find_package(OpenSSL REQUIRED)  # SHA-256 of bearer tokens (gRPC itself uses the same libssl).
  find_package(zstd REQUIRED CONFIG)  # Snapshots in the data directory.
endif()

enable_testing()
include(GoogleTest)

# Tests find ../shared through this path (the project's sibling folder by default).
set(RSP_SHARED_DIR "${CMAKE_SOURCE_DIR}/../shared" CACHE PATH "Read-only shared data folder")

add_subdirectory(core)
add_subdirectory(server)
if(NOT RSP_SESSION_ONLY)
  add_subdirectory(common)
  add_subdirectory(proto)
  add_subdirectory(clients)
  add_subdirectory(tests)
  add_subdirectory(bench)
  if(RSP_FUZZ)
    add_subdirectory(tests/fuzz)
  endif()
endif()

# The programs a user runs, together in build/bin: rsp-eval finds rsp-server beside itself.
if(NOT RSP_SESSION_ONLY)
  foreach(program rsp-server rsp-player-bridge rsp-player-sim rsp-watch rsp-eval rsp-web rsp-map
                  rsp-health)
    set_target_properties(${program} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
  endforeach()
endif()
