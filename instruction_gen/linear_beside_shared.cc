#include "instruction_gen/linear_beside_shared.h"

namespace higher {

torch::Tensor LinearBesideShared(const torch::nn::Linear& layer, const torch::Tensor& items,
                                 const torch::Tensor& shared) {
  const int64_t item_width = items.size(2), shared_width = shared.size(1);
  const torch::Tensor& weight = layer->weight;  // [out, C + S]: the items' columns, then the shared ones
  // Each item's product with its columns, [B, P, out].
  const torch::Tensor per_item = torch::matmul(items, weight.narrow(1, 0, item_width).t());
  // Each row's shared product with the bias, once, [B, out].
  const torch::Tensor per_row = torch::addmm(layer->bias, shared, weight.narrow(1, item_width, shared_width).t());
  return per_item + per_row.unsqueeze(1);
}

}  // namespace higher
