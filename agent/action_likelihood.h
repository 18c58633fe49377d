// The term behaviour cloning and conservative Q-learning share: the log-sum-exp of a row's
// Q-values (read as logits) minus the data action's, i.e. the cross-entropy of a softmax policy
// over Q against the action the data took. Plain C++: both the blocks kernel's update and
// torch's autograd path add its gradient to dLoss/dQ.
#pragma once

#include <cstdint>

namespace higher {

// For rows b with weight[b] > 0 (all rows when weights is null): adds
// scale * weight[b] * (softmax(q_b) - onehot(action_b)) to d_q[b, :], and returns
// sum_b weight[b] * (logsumexp(q_b) - q_b[action_b]) (unscaled). q and d_q are rows x actions.
double AddActionLikelihoodTerm(const float* q, int rows, int num_actions, const int64_t* actions,
                               const float* weights, double scale, float* d_q);

}  // namespace higher
