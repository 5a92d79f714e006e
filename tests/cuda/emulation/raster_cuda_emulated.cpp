// The kernels of src/dama/render/cuda/raster_cuda.cu, compiled as C++ against the host emulation of
// the CUDA runtime (cuda_runtime.h here).
#include "dama/render/cuda/raster_cuda.cu"
