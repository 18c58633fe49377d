// The language-conditioned Q-network (torch): token embeddings and an encoder (flat, bag or GRU)
// encode the instruction, a state network encodes the observation (with the instruction code
// beside it), FiLM (as in BabyAI) lets the instruction scale and shift each state layer, and a
// dueling head gives one Q-value per discrete push. The state network is an MLP over the whole
// observation, or ("blocks") one network shared by the block slots, each slot's code scoring
// that slot's pushes.
#pragma once

#include <torch/torch.h>

#include "agent/blocks_kernel.h"
#include "agent/config.h"

namespace higher {

struct QNetworkShape {
  int observation_size;
  int num_actions;
  int vocab_size;
  int token_length;  // ids per instruction, padded (the flat encoder reads all of them)
  std::vector<int32_t> colour_tokens;  // the colour words' ids, in Color order (colour_free_code)
};

// An encoded instruction: the code FiLM reads, and (blocks network with `slot_attention`) the
// tokens' keys and values that block slots attend over, with the padding mask.
struct InstructionCode {
  torch::Tensor code;    // [B, gru_hidden]
  torch::Tensor keys;    // [B, L, attention width], or undefined
  torch::Tensor values;  // [B, L, attention width]
  torch::Tensor padding; // [B, L], true at padding
  InstructionCode Detached() const;
};

// A batch's instruction rows [n, token_length] (padded with 0) as the network reads them:
// int64 ids trimmed to the batch's longest instruction, and (into *length_tensor) the lengths.
torch::Tensor InstructionTokens(const int32_t* tokens, const int32_t* lengths, int n, int token_length,
                                torch::Tensor* length_tensor);

class QNetworkImpl : public torch::nn::Module {
 public:
  QNetworkImpl(const AgentConfig& config, const QNetworkShape& shape);

  // tokens [B, L] (padded with 0), lengths [B] -> the instruction's code.
  InstructionCode EncodeInstruction(const torch::Tensor& tokens, const torch::Tensor& lengths);
  // observations [B, D], the instruction's code -> Q [B, A].
  torch::Tensor Head(const torch::Tensor& observations, const InstructionCode& instruction);
  torch::Tensor forward(const torch::Tensor& observations, const torch::Tensor& tokens,
                        const torch::Tensor& lengths) {
    return Head(observations, EncodeInstruction(tokens, lengths));
  }
  // Floating-point operations of the matrix products in one forward (2 per multiply-add), for
  // `rows` observations with instructions of `tokens` tokens: the arithmetic the speed figures
  // are measured against (the element-wise work is left out: it is a few percent).
  double ForwardMatmulFlops(int64_t rows, int64_t tokens) const;
  // This network as blocks_kernel.h computes it, with each parameter's offset in the order of
  // parameters() (the learner's flat vector); false when the kernel does not cover its shape
  // (it covers the blocks network with slot attention, flat or bag encoder, FiLM and dueling head).
  bool KernelLayout(BlocksLayout* layout) const;

 private:
  // The state network's two variants; both give Q [B, A].
  torch::Tensor MlpHead(const torch::Tensor& observations, const torch::Tensor& codes);
  torch::Tensor BlocksHead(const torch::Tensor& observations, const InstructionCode& instruction);

  bool dueling_;
  bool film_;
  bool flat_;
  bool bag_;  // encoder "bag": nothing the network reads depends on a word's position
  bool blocks_;
  bool slot_attention_;
  int num_blocks_;  // with blocks_: slots in the observation (envs/goal.h layout) it was made for
  float position_scale_;  // AgentConfig::position_scale, for the scale of another block count
  int token_length_;  // ids per instruction, padded
  torch::Tensor observation_scale_;  // [D], see AgentConfig::position_scale
  torch::nn::Linear flat_layer_{nullptr};
  torch::nn::Embedding embedding_{nullptr};
  torch::nn::GRU gru_{nullptr};
  // blocks_: messages between slots, a receiver and a sender part (see BlocksHead)
  torch::nn::Linear pair_receiver_{nullptr}, pair_sender_{nullptr}, film_pair_{nullptr};
  // slot_attention_: each slot's colour queries the instruction's tokens (with positions)
  torch::Tensor token_positions_;  // [L, embedding_dim]
  torch::Tensor token_context_;    // bag_: [2 * vocabulary, embedding_dim], see EncodeInstruction
  torch::nn::Linear query_{nullptr}, key_{nullptr}, value_token_{nullptr};
  // colour_free_code: token id -> id with every colour word mapped to <unk>, for the code
  torch::Tensor code_token_map_;
  torch::nn::Linear layer1_{nullptr}, layer2_{nullptr};
  torch::nn::Linear film1_{nullptr}, film2_{nullptr};  // each gives (gamma, beta) for a layer
  torch::nn::Linear value_{nullptr}, advantage_{nullptr};
};
TORCH_MODULE(QNetwork);

}  // namespace higher
