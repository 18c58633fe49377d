// torch::optim::Adam's step made by AdamStep (adam_step.h), one pass per parameter, on the
// optimizer's own parameters and state: the moments and step counts stay where torch's step
// keeps them, so its archive saves them as before and a loaded optimizer goes on from them.
#pragma once

#include <torch/torch.h>

#include <memory>
#include <string>

#include "agent/adam_step.h"

namespace higher {

// The key torch's optimizers file a parameter's state under.
inline std::string ParameterKey(const torch::Tensor& parameter) {
  return c10::guts::to_string(parameter.unsafeGetTensorImpl());
}

// One step of `optimizer` (no weight decay, no amsgrad) on every parameter with a gradient, each
// gradient multiplied by grad_scale first.
inline void StepAdamInOnePass(torch::optim::Adam& optimizer, float grad_scale = 1.0f) {
  for (torch::optim::OptimizerParamGroup& group : optimizer.param_groups()) {
    const auto& options = static_cast<const torch::optim::AdamOptions&>(group.options());
    if (options.weight_decay() != 0 || options.amsgrad()) {
      throw std::logic_error("StepAdamInOnePass: weight decay and amsgrad are not made");
    }
    AdamSettings settings;
    settings.learning_rate = options.lr();
    settings.beta1 = std::get<0>(options.betas());
    settings.beta2 = std::get<1>(options.betas());
    settings.eps = options.eps();
    for (const torch::Tensor& parameter : group.params()) {
      if (!parameter.grad().defined()) continue;
      std::unique_ptr<torch::optim::OptimizerParamState>& slot = optimizer.state()[ParameterKey(parameter)];
      if (!slot) {
        auto fresh = std::make_unique<torch::optim::AdamParamState>();
        fresh->exp_avg(torch::zeros_like(parameter));
        fresh->exp_avg_sq(torch::zeros_like(parameter));
        slot = std::move(fresh);
      }
      auto& state = static_cast<torch::optim::AdamParamState&>(*slot);
      state.step(state.step() + 1);
      AdamStep(settings, state.step(), static_cast<size_t>(parameter.numel()), parameter.grad().data_ptr<float>(),
               grad_scale, parameter.data_ptr<float>(), state.exp_avg().data_ptr<float>(),
               state.exp_avg_sq().data_ptr<float>());
    }
  }
}

}  // namespace higher
