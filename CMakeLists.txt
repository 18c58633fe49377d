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

# Every dependency is a Debian package (scripts/install-deps.sh); nothing is vendored.
find_package(mujoco REQUIRED)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(nlohmann_json REQUIRED)
find_package(CLI11 REQUIRED)
find_package(PNG REQUIRED)
find_package(GIF REQUIRED)
find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(OSMESA REQUIRED IMPORTED_TARGET osmesa)
pkg_check_modules(SENTENCEPIECE REQUIRED IMPORTED_TARGET sentencepiece)
find_package(Torch REQUIRED)  # imported at the top so every directory sees its targets

# Modules, each using only those before it.
add_subdirectory(envs)
add_subdirectory(tokenizer)
add_subdirectory(data)
add_subdirectory(agent)
add_subdirectory(instruction_gen)
add_subdirectory(cli)
add_subdirectory(bench)

option(HIGHER_BUILD_TESTS "Build the GoogleTest suite" ON)
if(HIGHER_BUILD_TESTS)
  find_package(GTest REQUIRED)
  enable_testing()
  add_subdirectory(tests)
endif()
