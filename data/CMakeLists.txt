# Dataset records (JSONL), their readers and the dataset tools' logic. No torch here.
# minari.cc writes and reads Minari's HDF5 layout (HDF5's C library, found at the top).
add_library(data records.cc generate.cc stats.cc minari.cc)
target_include_directories(data PUBLIC ${PROJECT_SOURCE_DIR})
target_include_directories(data PRIVATE ${HDF5_INCLUDE_DIRS})
target_link_libraries(data PUBLIC envs PRIVATE ${HDF5_C_LIBRARIES})
