// What the hand-written forwards and backwards (agent/blocks_kernel.cc,
// instruction_gen/goal_kernel.cc) share: linear layers' products and bias sums on row-major float
// buffers, each product one cblas_sgemm into the same OpenBLAS that torch uses, and scratch
// buffers kept from one call to the next.
#pragma once

#include <cblas.h>

#include <algorithm>
#include <cstddef>
#include <vector>

// Each kernel entry point is compiled twice, for x86-64-v3 (AVX2) and for the baseline, and the
// loader picks the one this CPU runs; flatten puts the helpers' loops into each copy. (OpenBLAS
// picks its own kernels.) FMA contraction is off for agent_kernel (agent/CMakeLists.txt), so
// both copies compute the same floats.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define HIGHER_KERNEL_ENTRY __attribute__((target_clones("arch=x86-64-v3", "default"), flatten))
#else
#define HIGHER_KERNEL_ENTRY
#endif

namespace higher {

// A buffer of at least n elements (contents unspecified).
template <typename T>
T* Sized(std::vector<T>& buffer, size_t n) {
  if (buffer.size() < n) buffer.resize(n);
  return buffer.data();
}
template <typename T>
T* Zeroed(std::vector<T>& buffer, size_t n) {
  T* data = Sized(buffer, n);
  std::fill_n(data, n, T{});
  return data;
}

// y[m, n] = x[m, k] w[n, k]^T + beta y: a linear layer's product, w a weight (or a range of a
// wider weight's columns, ldw its row stride).
inline void Product(int m, int n, int k, const float* x, int ldx, const float* w, int ldw, float* y, int ldy,
                    float beta) {
  cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasTrans, m, n, k, 1.0f, x, ldx, w, ldw, beta, y, ldy);
}
// y[m, n] = x[m, k] w[n, k]^T + bias[n]: a linear layer with its bias. The bias is written first
// and the product added to it, which saves a pass over y (and OpenBLAS's own, clearing it).
inline void Linear(int m, int n, int k, const float* x, int ldx, const float* w, int ldw, const float* bias, float* y,
                   int ldy) {
  for (int r = 0; r < m; ++r) std::copy_n(bias, n, y + static_cast<size_t>(r) * ldy);
  Product(m, n, k, x, ldx, w, ldw, y, ldy, 1.0f);
}
// dw[n, k] += dy[m, n]^T x[m, k]: a weight's gradient.
inline void WeightGradient(int m, int n, int k, const float* dy, int lddy, const float* x, int ldx, float* dw,
                           int lddw) {
  cblas_sgemm(CblasRowMajor, CblasTrans, CblasNoTrans, n, k, m, 1.0f, dy, lddy, x, ldx, 1.0f, dw, lddw);
}
// dx[m, k] = dy[m, n] w[n, k] + beta dx: the input's gradient.
inline void InputGradient(int m, int n, int k, const float* dy, int lddy, const float* w, int ldw, float* dx,
                          int lddx, float beta) {
  cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, m, k, n, 1.0f, dy, lddy, w, ldw, beta, dx, lddx);
}
// y[m, n] += bias[n] on every row.
inline void AddBias(int m, int n, const float* bias, float* y) {
  for (int r = 0; r < m; ++r) {
    for (int c = 0; c < n; ++c) y[r * n + c] += bias[c];
  }
}
// db[n] += the column sums of dy[m, n].
inline void BiasGradient(int m, int n, const float* dy, float* db) {
  for (int r = 0; r < m; ++r) {
    for (int c = 0; c < n; ++c) db[c] += dy[r * n + c];
  }
}

}  // namespace higher
