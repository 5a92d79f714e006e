#pragma once
// A deliberately simple dense implementation of render::rasterize for tests: every pixel against
// every splat in plain libtorch ops (float32 or float64, the dtype of the splats), gradients by
// libtorch autograd. Same semantics as rasterize() (docs/rasterizer.md), no tiles, no kernels.
// Memory grows with H·W·N while autograd records; keep test scenes small.
#include "dama/render/rasterize.h"

namespace dama::render {

RenderResult reference_rasterize(const Splats& splats, const geometry::Camera& camera,
                                 const RasterSettings& settings = {});

}  // namespace dama::render
