// The kernels of src/dama/model/cuda/anchor_cuda.cu, compiled as C++ against the host emulation of
// the CUDA runtime (cuda_runtime.h here).
#include "dama/model/cuda/anchor_cuda.cu"
