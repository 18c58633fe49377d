# What every module builds on and that is no part of the world: atomic files and run locks,
# JSON field readers with positions in their errors, text helpers, 95% intervals, byte packing. No torch,
# no MuJoCo.
add_library(base file_util.cc json_fields.cc stats.cc text_util.cc)
target_include_directories(base PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(base PUBLIC nlohmann_json::nlohmann_json)
