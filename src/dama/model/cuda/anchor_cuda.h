#pragma once
// CUDA backend of the anchored-to-world map (model/kernels/anchor_math.h): one thread per
// Gaussian, over raw device pointers. No libtorch here, no CUDA header for the caller (streams
// are passed as void*, 0 = the default stream). Throws std::runtime_error on a CUDA error.
#include "dama/model/kernels/anchor_math.h"

namespace dama::model::cuda {

// Every pointer of `in` and `out` on the device.
template <typename S>
void anchor_forward(const kernels::AnchorInputs<S>& in, const kernels::AnchorOutputs<S>& out,
                    void* stream = nullptr);

template <typename S>
void anchor_backward(const kernels::AnchorInputs<S>& in, const kernels::AnchorGradients<S>& grads,
                     void* stream = nullptr);

}  // namespace dama::model::cuda
