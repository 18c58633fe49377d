# SentencePiece behind a small interface. No torch here.
add_library(tokenizer tokenizer.cc)
target_include_directories(tokenizer PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tokenizer PUBLIC envs PRIVATE PkgConfig::SENTENCEPIECE)
