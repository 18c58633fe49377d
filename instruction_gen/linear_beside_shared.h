// One linear layer over each item's code beside a code its row shares, without repeating the
// shared code: the goal decoder's heads read every pair's or block's code beside the scene's.
#pragma once

#include <torch/torch.h>

namespace higher {

// layer(cat({items, shared repeated over dim 1}, 2)) for items [B, P, C] and shared [B, S], with
// layer a Linear of C + S inputs. The shared half's product is made once per row instead of once
// per item (with C = S and P items, (P + 1) / 2P of the products); equal to the concatenated
// form up to float rounding, in values and in gradients.
torch::Tensor LinearBesideShared(const torch::nn::Linear& layer, const torch::Tensor& items,
                                 const torch::Tensor& shared);

}  // namespace higher
