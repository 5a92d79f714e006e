#pragma once
// Every kernel of dama is launched through launch_kernel(), the one place of the triple-chevron
// syntax: the kernel check's host emulation (tests/cuda/emulation/) then runs these same sources
// as C++, with a launch_kernel() of its own.
#include <cuda_runtime.h>

#include <utility>

#if !defined(DAMA_CUDA_EMULATION)
namespace dama {

// kernel<<<grid, block, 0, stream>>>(args...); the caller checks cudaGetLastError().
template <typename... Params, typename... Args>
void launch_kernel(void (*kernel)(Params...), dim3 grid, dim3 block, cudaStream_t stream,
                   Args&&... args) {
  kernel<<<grid, block, 0, stream>>>(std::forward<Args>(args)...);
}

}  // namespace dama
#endif
