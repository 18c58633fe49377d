// The target network's Polyak average over the flat parameters in one pass: torch's mul_ and
// add_ are two passes, each with its own dispatch.
#pragma once

#include <cstddef>

namespace higher {

// target = (1 - tau) target + tau online, elementwise over n floats.
void PolyakAverage(size_t n, const float* online, double tau, float* target);

}  // namespace higher
