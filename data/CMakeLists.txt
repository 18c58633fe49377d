# Dataset records (JSONL), their readers and the dataset tools' logic. No torch here.
add_library(data records.cc generate.cc stats.cc)
target_include_directories(data PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(data PUBLIC envs)
