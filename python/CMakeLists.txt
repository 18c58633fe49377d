# The Python module `higher`: a thin layer beside cli/ over the same libraries (and cli's config
# reader). The package, higher/__init__.py beside the extension _higher, is assembled in
# build/python, so PYTHONPATH=build/python makes `import higher` work after the build.
# Debian's interpreter, the one a newcomer's machine has (not a python3 earlier on the PATH).
if(EXISTS /usr/bin/python3 AND NOT Python3_EXECUTABLE)
  set(Python3_EXECUTABLE /usr/bin/python3)
  set(PYTHON_EXECUTABLE /usr/bin/python3)
endif()
find_package(Python3 REQUIRED COMPONENTS Interpreter Development)
find_package(pybind11 REQUIRED CONFIG)
pybind11_add_module(higher_python module.cc ${PROJECT_SOURCE_DIR}/cli/config_file.cc)
set(HIGHER_PYTHON_PACKAGE ${CMAKE_BINARY_DIR}/python/higher)
set_target_properties(higher_python PROPERTIES OUTPUT_NAME _higher LIBRARY_OUTPUT_DIRECTORY ${HIGHER_PYTHON_PACKAGE})
target_include_directories(higher_python PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(higher_python PRIVATE envs tokenizer data agent_train instruction_gen)
add_custom_command(OUTPUT ${HIGHER_PYTHON_PACKAGE}/__init__.py
  COMMAND ${CMAKE_COMMAND} -E copy ${CMAKE_CURRENT_SOURCE_DIR}/higher/__init__.py ${HIGHER_PYTHON_PACKAGE}/__init__.py
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/higher/__init__.py)
add_custom_target(higher_python_package ALL DEPENDS ${HIGHER_PYTHON_PACKAGE}/__init__.py)
add_dependencies(higher_python higher_python_package)
# Where the checkout is, for higher.default_model().
file(GENERATE OUTPUT ${HIGHER_PYTHON_PACKAGE}/_paths.py CONTENT "SOURCE_DIR = \"${PROJECT_SOURCE_DIR}\"\n")
