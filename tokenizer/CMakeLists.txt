# SentencePiece behind a small interface. No torch here.
# SentencePiece itself lives in libhigher_spm.so, loaded at run time with RTLD_DEEPBIND so that
# its bundled protobuf never meets libtorch's (spm_bridge.h).
add_library(higher_spm SHARED spm_bridge.cc)
target_include_directories(higher_spm PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(higher_spm PRIVATE PkgConfig::SENTENCEPIECE)
set_target_properties(higher_spm PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})

add_library(tokenizer tokenizer.cc)
target_include_directories(tokenizer PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tokenizer PUBLIC base ${CMAKE_DL_LIBS})
target_compile_definitions(tokenizer PRIVATE HIGHER_SPM_BUILD_PATH="$<TARGET_FILE:higher_spm>")
# Anything that uses the tokenizer needs the bridge built beside it.
add_dependencies(tokenizer higher_spm)
