#include "dama/model/cuda/anchor_cuda.h"

#include <cuda_runtime.h>

#include <stdexcept>
#include <string>

#include "dama/render/cuda/launch.h"

namespace dama::model::cuda {
namespace {

constexpr int kThreads = 256;

template <typename S>
__global__ void forward_kernel(kernels::AnchorInputs<S> in, kernels::AnchorOutputs<S> out) {
  const int64_t i = blockIdx.x * static_cast<int64_t>(blockDim.x) + threadIdx.x;
  if (i < in.count) kernels::anchor_forward(in, i, out);
}

template <typename S>
__global__ void backward_kernel(kernels::AnchorInputs<S> in, kernels::AnchorGradients<S> grads) {
  const int64_t i = blockIdx.x * static_cast<int64_t>(blockDim.x) + threadIdx.x;
  if (i < in.count) kernels::anchor_backward(in, i, grads);
}

void check_launch(const char* what) {
  const cudaError_t e = cudaGetLastError();
  if (e != cudaSuccess) throw std::runtime_error(std::string(what) + ": " + cudaGetErrorString(e));
}

unsigned blocks(int64_t count) {
  return static_cast<unsigned>((count + kThreads - 1) / kThreads);
}

}  // namespace

template <typename S>
void anchor_forward(const kernels::AnchorInputs<S>& in, const kernels::AnchorOutputs<S>& out,
                    void* stream) {
  if (in.count == 0) return;
  launch_kernel(forward_kernel<S>, blocks(in.count), kThreads, static_cast<cudaStream_t>(stream),
                in, out);
  check_launch("anchor_forward");
}

template <typename S>
void anchor_backward(const kernels::AnchorInputs<S>& in, const kernels::AnchorGradients<S>& grads,
                     void* stream) {
  if (in.count == 0) return;
  launch_kernel(backward_kernel<S>, blocks(in.count), kThreads, static_cast<cudaStream_t>(stream),
                in, grads);
  check_launch("anchor_backward");
}

template void anchor_forward<float>(const kernels::AnchorInputs<float>&,
                                    const kernels::AnchorOutputs<float>&, void*);
template void anchor_forward<double>(const kernels::AnchorInputs<double>&,
                                     const kernels::AnchorOutputs<double>&, void*);
template void anchor_backward<float>(const kernels::AnchorInputs<float>&,
                                     const kernels::AnchorGradients<float>&, void*);
template void anchor_backward<double>(const kernels::AnchorInputs<double>&,
                                      const kernels::AnchorGradients<double>&, void*);

}  // namespace dama::model::cuda
