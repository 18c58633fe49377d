#include "agent/polyak_average.h"

#include "agent/kernel_parts.h"

namespace higher {

HIGHER_KERNEL_ENTRY void PolyakAverage(size_t n, const float* __restrict online, double tau, float* __restrict target) {
  // The two factors as floats, as torch's kernels use them.
  const float keep = static_cast<float>(1 - tau), share = static_cast<float>(tau);
  for (size_t i = 0; i < n; ++i) target[i] = target[i] * keep + share * online[i];
}

}  // namespace higher
