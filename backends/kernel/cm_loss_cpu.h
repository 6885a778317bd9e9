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
// The images come from the op interleaved per pixel, the two halves of one (B, 2, R, H, W, 2) tensor [..][iwe,
// iwt] (planar ones are read too: image_layout). The backward writes both gradients in that layout: the op's
// adjoint reads a cell row of both with one 16-byte load (NOTES.md, step 35), and writing them so costs the
// loss nothing (the same stores), where a copy into that layout cost the op its gain (step 32).
#pragma once

#include <torch/extension.h>

#include <ATen/Parallel.h>

#include <cstdint>
#include <vector>

namespace evdepth_loss {

constexpr int64_t kLossLanes = 16;

// The two layouts of a pair of images (iwe, iwt) or of their gradients (B, 2, R, H, W) that the CPU loops read:
// 1, planar (each contiguous), or 2, interleaved per pixel (the two halves [..., 0], [..., 1] of one contiguous
// (B, 2, R, H, W, 2) tensor: the op's images and this loss's gradients come so). Pixel o of the pair is then at
// a[GS * o] and b[GS * o] (interleaved: b is a + 1). Anything else is an error (the Python layer makes such
// tensors contiguous first).
inline int image_layout(const at::Tensor& a, const at::Tensor& b, const char* op) {
  TORCH_CHECK(a.dim() == 5 && a.size(1) == 2 && b.sizes() == a.sizes() && b.scalar_type() == a.scalar_type() &&
                  a.device().is_cpu() && b.device().is_cpu(),
              op, ": two CPU tensors (B, 2, T+1, H, W) of one dtype expected");
  if (a.is_contiguous() && b.is_contiguous()) return 1;
  std::vector<int64_t> halves(5);  // the strides of [..., 0] of a contiguous (B, 2, R, H, W, 2) tensor
  int64_t stride = 2;
  for (int64_t k = 4; k >= 0; --k) {
    halves[k] = stride;
    stride *= a.size(k);
  }
  const bool pair = a.strides() == at::IntArrayRef(halves) && b.strides() == at::IntArrayRef(halves) &&
                    a.storage().is_alias_of(b.storage()) && b.storage_offset() == a.storage_offset() + 1;
  TORCH_CHECK(pair, op, ": the two tensors must be contiguous or the halves of one (B, 2, T+1, H, W, 2) tensor");
  return 2;
}

// L[b, r] and n[b, r] + eps for images (B, 2, R, H, W) of P = H·W pixels per plane in layout GS (image_layout).
template <int GS, typename S>
void loss_forward(const S* iwe, const S* iwt, int64_t B, int64_t R, int64_t P, S eps, S* loss, S* count) {
  at::parallel_for(0, B * R, 1, [&](int64_t q0, int64_t q1) {
    for (int64_t q = q0; q < q1; ++q) {
      const int64_t b = q / R, r = q % R;
      const int64_t plane0 = GS * (b * 2 * R + r) * P, plane1 = GS * ((b * 2 + 1) * R + r) * P;
      const S *e0 = iwe + plane0, *e1 = iwe + plane1, *t0 = iwt + plane0, *t1 = iwt + plane1;
      double sum[kLossLanes] = {};
      int64_t active[kLossLanes] = {};
      int64_t i = 0;
      for (; i + kLossLanes <= P; i += kLossLanes) {
#pragma omp simd
        for (int64_t k = 0; k < kLossLanes; ++k) {
          const int64_t o = GS * (i + k);
          const S a0 = t0[o] / (e0[o] + eps), a1 = t1[o] / (e1[o] + eps);
          sum[k] += double(a0 * a0) + double(a1 * a1);
          active[k] += static_cast<int64_t>(e0[o] + e1[o] > S(0));
        }
      }
      for (int64_t k = 0; i < P; ++i, ++k) {
        const int64_t o = GS * i;
        const S a0 = t0[o] / (e0[o] + eps), a1 = t1[o] / (e1[o] + eps);
        sum[k] += double(a0 * a0) + double(a1 * a1);
        active[k] += static_cast<int64_t>(e0[o] + e1[o] > S(0));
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
// and count = n + eps (B, R), for images in layout GS (image_layout).
template <int GS, typename S>
void loss_backward(const S* grad, const S* iwe, const S* iwt, const S* count, int64_t B, int64_t R, int64_t P,
                   S eps, S* pairs) {
  at::parallel_for(0, B * 2 * R, 1, [&](int64_t q0, int64_t q1) {
    for (int64_t q = q0; q < q1; ++q) {
      const int64_t b = q / (2 * R), r = q % R;
      const S scale = S(2) * grad[b * R + r] / count[b * R + r];
      const S *e = iwe + GS * q * P, *t = iwt + GS * q * P;
      S* g = pairs + q * 2 * P;
#pragma omp simd
      for (int64_t i = 0; i < P; ++i) {
        const S denominator = e[GS * i] + eps;
        const S average = t[GS * i] / denominator;
        const S g_t = average / denominator * scale;
        g[2 * i] = -(g_t * average);
        g[2 * i + 1] = g_t;
      }
    }
  });
}

// (loss, count (B, R)): the loss per reference (B, R), or with `mean` its mean over (b, r) (a 0-dim tensor: the
// per-reference values summed in double in (b, r) order, then divided by B R), and the active-pixel count + eps
// (saved for the backward).
inline std::vector<at::Tensor> cm_loss_forward(const at::Tensor& iwe, const at::Tensor& iwt, double eps, bool mean) {
  const int layout = image_layout(iwe, iwt, "evdepth::cm_loss");
  const int64_t B = iwe.size(0), R = iwe.size(2), P = iwe.size(3) * iwe.size(4);
  auto loss = at::empty({B, R}, iwe.options());
  auto count = at::empty({B, R}, iwe.options());
  AT_DISPATCH_FLOATING_TYPES(iwe.scalar_type(), "evdepth_cm_loss_forward_cpu", [&] {
    using S = scalar_t;
    const auto run = layout == 2 ? loss_forward<2, S> : loss_forward<1, S>;
    run(iwe.data_ptr<S>(), iwt.data_ptr<S>(), B, R, P, S(eps), loss.data_ptr<S>(), count.data_ptr<S>());
    if (mean) {
      double total = 0;
      for (int64_t q = 0; q < B * R; ++q) total += double(loss.data_ptr<S>()[q]);
      loss = at::full({}, S(total / double(B * R)), iwe.options());
    }
  });
  return {loss, count};
}

// dL/d iwe and dL/d iwt for the upstream gradient, interleaved: (B, 2, T+1, H, W, 2), [..., 0] = dL/d iwe. `grad`
// is (B, R), that of the loss per reference, or 0-dim, that of its mean (each reference's share: grad / (B R)).
inline at::Tensor cm_loss_backward(const at::Tensor& grad, const at::Tensor& iwe, const at::Tensor& iwt,
                                   const at::Tensor& count, double eps) {
  const int layout = image_layout(iwe, iwt, "evdepth::cm_loss_backward");
  const int64_t B = iwe.size(0), R = iwe.size(2), P = iwe.size(3) * iwe.size(4);
  TORCH_CHECK(count.sizes() == at::IntArrayRef({B, R}) && count.scalar_type() == iwe.scalar_type() &&
                  count.is_contiguous() && count.device().is_cpu(),
              "evdepth::cm_loss_backward: count must be a contiguous CPU (B, T+1) tensor of the images' dtype");
  TORCH_CHECK((grad.dim() == 0 || grad.sizes() == at::IntArrayRef({B, R})) && grad.scalar_type() == iwe.scalar_type() &&
                  grad.device().is_cpu(),
              "evdepth::cm_loss_backward: grad must be a CPU (B, T+1) or 0-dim tensor of the images' dtype");
  const at::Tensor g = grad.contiguous();
  auto pairs = at::empty({B, 2, R, iwe.size(3), iwe.size(4), 2}, iwe.options());
  AT_DISPATCH_FLOATING_TYPES(iwe.scalar_type(), "evdepth_cm_loss_backward_cpu", [&] {
    using S = scalar_t;
    // The mean's share per reference as autograd's mean backward computes it (grad / numel, in S), in a
    // buffer rather than three small tensor ops.
    std::vector<S> share;
    if (grad.dim() == 0) share.assign(static_cast<size_t>(B * R), g.data_ptr<S>()[0] / S(B * R));
    const S* per_reference = grad.dim() == 0 ? share.data() : g.data_ptr<S>();
    const auto run = layout == 2 ? loss_backward<2, S> : loss_backward<1, S>;
    run(per_reference, iwe.data_ptr<S>(), iwt.data_ptr<S>(), count.data_ptr<S>(), B, R, P, S(eps), pairs.data_ptr<S>());
  });
  return pairs;
}

}  // namespace evdepth_loss
