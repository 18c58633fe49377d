// A C interface to SentencePiece, built as its own shared library (libhigher_spm.so) and
// loaded with dlopen(RTLD_LOCAL | RTLD_DEEPBIND). libsentencepiece carries its own copy of
// protobuf, and libtorch loads the shared libprotobuf: in one symbol scope whichever loads
// second is broken by the other's symbols (a crash at start-up, or a tokenizer that cannot
// load its model). Loaded this way, SentencePiece binds to its own copy and stays out of the
// global scope. Only tokenizer.cc uses this header.
#pragma once

#include <cstddef>

extern "C" {

// Every function that can fail returns 0 on success and sets *error to a malloc'd message.
// Buffers returned through out-parameters are malloc'd; release them with hspm_free_buffer.
int hspm_train(const char* const* sentences, int sentence_count, const char* const* option_keys,
               const char* const* option_values, int option_count, char** model, size_t* model_size,
               char** error);
int hspm_load(const char* model, size_t model_size, void** processor, char** error);
void hspm_free(void* processor);
void hspm_free_buffer(char* buffer);

int hspm_piece_size(const void* processor);
int hspm_pad_id(const void* processor);
int hspm_unk_id(const void* processor);
int hspm_bos_id(const void* processor);
int hspm_eos_id(const void* processor);
int hspm_is_unknown(const void* processor, int id);
// The piece of an id, NUL-terminated, owned by the processor.
const char* hspm_id_to_piece(const void* processor, int id);
// Ids of text into ids[capacity]; returns how many there are (possibly more than capacity).
int hspm_encode(const void* processor, const char* text, int* ids, int capacity);
// Text of ids into a malloc'd buffer.
int hspm_decode(const void* processor, const int* ids, int count, char** text, char** error);
}
