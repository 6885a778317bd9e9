// The CM loss per reference (docs/design.md §4) on the op's images, forward and backward in one pass each
// (CPU). The Python loss (evdepth.loss.cm) makes about ten passes over the images, a sizeable share of the
// kernel backend's forward + loss + backward at 10k events per bin (NOTES.md, step 34).
//
//   avg_c = iwt_c / (iwe_c + eps),  n = #pixels with iwe_0 + iwe_1 > 0,  L[b, r] = Σ_c Σ_px avg_c² / (n + eps)
//   dL/d iwt_c = 2 avg_c / (iwe_c + eps) · g / (n + eps),  dL/d iwe_c = −avg_c · dL/d iwt_c
//
// The sum runs over a fixed arrangement of kLossLanes partial sums (pixel i into lane i mod kLossLanes), each
// accumulated in double, then combined in lane order: the compiler vectorises the lanes without reordering
// any addition, so the result is the same in every ISA build (and for any thread count: one task per (b, r)).
//
// The backward writes both gradients interleaved per pixel, one (B, 2, R, H, W, 2) tensor [..][iwe, iwt]: the
// op's adjoint reads a cell row of both with one 16-byte load (NOTES.md, step 35), and writing them so costs
// the loss nothing (the same stores), where a copy into that layout cost the op its gain (step 32).
#pragma once

#include <torch/extension.h>

#include <ATen/Parallel.h>

#include <cstdint>
#include <vector>

namespace evdepth_loss {

constexpr int64_t kLossLanes = 16;

// L[b, r] and n[b, r] + eps for images (B, 2, R, H, W) of P = H·W pixels per plane.
template <typename S>
void loss_forward(const S* iwe, const S* iwt, int64_t B, int64_t R, int64_t P, S eps, S* loss, S* count) {
  at::parallel_for(0, B * R, 1, [&](int64_t q0, int64_t q1) {
    for (int64_t q = q0; q < q1; ++q) {
      const int64_t b = q / R, r = q % R;
      const int64_t plane0 = (b * 2 * R + r) * P, plane1 = ((b * 2 + 1) * R + r) * P;
      const S *e0 = iwe + plane0, *e1 = iwe + plane1, *t0 = iwt + plane0, *t1 = iwt + plane1;
      double sum[kLossLanes] = {};
      int64_t active[kLossLanes] = {};
      int64_t i = 0;
      for (; i + kLossLanes <= P; i += kLossLanes) {
#pragma omp simd
        for (int64_t k = 0; k < kLossLanes; ++k) {
          const S a0 = t0[i + k] / (e0[i + k] + eps), a1 = t1[i + k] / (e1[i + k] + eps);
          sum[k] += double(a0 * a0) + double(a1 * a1);
          active[k] += static_cast<int64_t>(e0[i + k] + e1[i + k] > S(0));
        }
      }
      for (int64_t k = 0; i < P; ++i, ++k) {
        const S a0 = t0[i] / (e0[i] + eps), a1 = t1[i] / (e1[i] + eps);
        sum[k] += double(a0 * a0) + double(a1 * a1);
        active[k] += static_cast<int64_t>(e0[i] + e1[i] > S(0));
      }
      double total = 0;
      int64_t n = 0;
      for (int64_t k = 0; k < kLossLanes; ++k) {
        total += sum[k];
        n += active[k];
      }
      count[q] = S(n) + eps;
      loss[q] = S(total) / count[q];
    }
  });
}

// dL/d iwe and dL/d iwt, interleaved per pixel as `pairs` (B, 2, R, H, W, 2), from the upstream gradient g (B, R)
// and count = n + eps (B, R).
template <typename S>
void loss_backward(const S* grad, const S* iwe, const S* iwt, const S* count, int64_t B, int64_t R, int64_t P,
                   S eps, S* pairs) {
  at::parallel_for(0, B * 2 * R, 1, [&](int64_t q0, int64_t q1) {
    for (int64_t q = q0; q < q1; ++q) {
      const int64_t b = q / (2 * R), r = q % R;
      const S scale = S(2) * grad[b * R + r] / count[b * R + r];
      const S *e = iwe + q * P, *t = iwt + q * P;
      S* g = pairs + q * 2 * P;
#pragma omp simd
      for (int64_t i = 0; i < P; ++i) {
        const S denominator = e[i] + eps;
        const S average = t[i] / denominator;
        const S g_t = average / denominator * scale;
        g[2 * i] = -(g_t * average);
        g[2 * i + 1] = g_t;
      }
    }
  });
}

inline void check_images(const at::Tensor& iwe, const at::Tensor& iwt, const char* op) {
  TORCH_CHECK(iwe.dim() == 5 && iwe.size(1) == 2 && iwt.sizes() == iwe.sizes() &&
                  iwt.scalar_type() == iwe.scalar_type() && iwe.is_contiguous() && iwt.is_contiguous() &&
                  iwe.device().is_cpu() && iwt.device().is_cpu(),
              op, ": iwe, iwt must be contiguous CPU tensors (B, 2, T+1, H, W) of one dtype");
}

// (loss (B, R), count (B, R)): the loss per reference and its active-pixel count + eps (saved for the backward).
inline std::vector<at::Tensor> cm_loss_forward(const at::Tensor& iwe, const at::Tensor& iwt, double eps) {
  check_images(iwe, iwt, "evdepth::cm_loss");
  const int64_t B = iwe.size(0), R = iwe.size(2), P = iwe.size(3) * iwe.size(4);
  auto loss = at::empty({B, R}, iwe.options());
  auto count = at::empty({B, R}, iwe.options());
  AT_DISPATCH_FLOATING_TYPES(iwe.scalar_type(), "evdepth_cm_loss_forward_cpu", [&] {
    loss_forward<scalar_t>(iwe.data_ptr<scalar_t>(), iwt.data_ptr<scalar_t>(), B, R, P, scalar_t(eps),
                           loss.data_ptr<scalar_t>(), count.data_ptr<scalar_t>());
  });
  return {loss, count};
}

// dL/d iwe and dL/d iwt for the upstream gradient (B, R), interleaved: (B, 2, T+1, H, W, 2), [..., 0] = dL/d iwe.
inline at::Tensor cm_loss_backward(const at::Tensor& grad, const at::Tensor& iwe, const at::Tensor& iwt,
                                   const at::Tensor& count, double eps) {
  check_images(iwe, iwt, "evdepth::cm_loss_backward");
  const int64_t B = iwe.size(0), R = iwe.size(2), P = iwe.size(3) * iwe.size(4);
  for (const at::Tensor* t : {&grad, &count}) {
    TORCH_CHECK(t->sizes() == at::IntArrayRef({B, R}) && t->scalar_type() == iwe.scalar_type() &&
                    t->is_contiguous() && t->device().is_cpu(),
                "evdepth::cm_loss_backward: grad and count must be contiguous CPU (B, T+1) of the images' dtype");
  }
  auto pairs = at::empty({B, 2, R, iwe.size(3), iwe.size(4), 2}, iwe.options());
  AT_DISPATCH_FLOATING_TYPES(iwe.scalar_type(), "evdepth_cm_loss_backward_cpu", [&] {
    loss_backward<scalar_t>(grad.data_ptr<scalar_t>(), iwe.data_ptr<scalar_t>(), iwt.data_ptr<scalar_t>(),
                            count.data_ptr<scalar_t>(), B, R, P, scalar_t(eps), pairs.data_ptr<scalar_t>());
  });
  return pairs;
}

}  // namespace evdepth_loss
