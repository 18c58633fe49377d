cmake_minimum_required(VERSION 3.20)
project(higher LANGUAGES C CXX)

# C++17, optimised by default: the physics and replay loops are the product.
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
add_compile_options(-Wall -Wextra)
# Position-independent code throughout: the Python module (python/) links the same libraries.
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

# HIGHER_SANITIZE: an AddressSanitizer + UndefinedBehaviorSanitizer build of the modules without
# torch (envs, tokenizer, data) and their tests, for scripts/sanitize.sh. libtorch is not built
# with the sanitizers, so the torch modules stay out of this build.
option(HIGHER_SANITIZE "ASan + UBSan build of envs, tokenizer, data and their tests only" OFF)
# HIGHER_FUZZ (clang): the same modules instrumented for libFuzzer, and the harnesses of tests/fuzz.
option(HIGHER_FUZZ "libFuzzer harnesses over envs and data (clang; implies HIGHER_SANITIZE)" OFF)
if(HIGHER_FUZZ)
  set(HIGHER_SANITIZE ON)
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()
if(HIGHER_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

# Every dependency is a Debian package (scripts/install-deps.sh); nothing is vendored.
find_package(mujoco REQUIRED)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(nlohmann_json REQUIRED)
find_package(CLI11 REQUIRED)
find_package(PNG REQUIRED)
find_package(GIF REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C)  # data/minari.cc: Minari's dataset layout
find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(OSMESA REQUIRED IMPORTED_TARGET osmesa)
pkg_check_modules(SENTENCEPIECE REQUIRED IMPORTED_TARGET sentencepiece)
if(NOT HIGHER_SANITIZE)
  find_package(Torch REQUIRED)  # imported at the top so every directory sees its targets
  find_package(BLAS REQUIRED)   # cblas for agent/blocks_kernel.cc: the same OpenBLAS torch runs on
endif()

# Modules, each using only those before it.
add_subdirectory(base)
add_subdirectory(envs)
add_subdirectory(tokenizer)
add_subdirectory(data)
if(NOT HIGHER_SANITIZE)
  add_subdirectory(agent)
  add_subdirectory(instruction_gen)
  add_subdirectory(cli)
  add_subdirectory(python)
  add_subdirectory(bench)
endif()

if(HIGHER_FUZZ)
  add_subdirectory(tests/fuzz)
  return()
endif()

option(HIGHER_BUILD_TESTS "Build the GoogleTest suite" ON)
if(HIGHER_BUILD_TESTS)
  find_package(GTest REQUIRED)
  enable_testing()
  add_subdirectory(tests)
endif()
