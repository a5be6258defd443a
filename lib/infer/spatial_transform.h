// The custom ONNX op bipm::SpatialTransform of the IST generator, and its
// registration with OpenCV DNN. Semantics (docs/generator.md), identical to
// scripts/ist_gan/model.py:spatial_transform:
//   inputs  x (N, C, H, W) float, pert (N, 9) float (M_locpert, row-major)
//   attrs   ref (9 floats, M_locref row-major), out_h, out_w
//   output  (N, C, out_h, out_w)
//   M = ref * pert; for output pixel (i, j):
//     x_o = (2j + 1) / out_w - 1, y_o = (2i + 1) / out_h - 1,
//     p = M (x_o, y_o, 1); if p2 <= 1e-6 the output is 0, else the input is
//     sampled bilinearly at normalised (p0 / p2, p1 / p2) with zero padding
//     and align_corners = false (torch.nn.functional.grid_sample).
#pragma once

#include <array>

namespace bipm {

// Registers the project's custom DNN layers ("bipm.SpatialTransform" and the
// undecorated "SpatialTransform"). Safe to call many times, from any thread.
void RegisterDnnLayers();

// The op itself on raw float buffers (used by the layer and by tests):
// x is N*C*H*W, pert is N*9, out is N*C*out_h*out_w. Parallel over rows.
void SpatialTransformForward(const float* x, int n, int c, int h, int w, const float* pert,
                             const std::array<float, 9>& ref, int out_h, int out_w, float* out);

}  // namespace bipm
