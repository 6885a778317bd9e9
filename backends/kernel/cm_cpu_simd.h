// AVX-512 versions of the CPU op's two accumulation loops (the splat and the flow-gradient scatter), 16
// events at a time; float32 only. Compiled when the build targets AVX-512 (`-march=native` on such a CPU),
// otherwise cm_cpu.cpp runs its scalar loops alone.
//
// Why: both loops add two cell rows of four interleaved scalars per event into L1/L2-resident planes. GCC
// leaves them scalar; here the cell and the eight values are computed for 16 events in vector registers and
// transposed in registers, so that each event costs two 16-byte read-modify-writes and a few shuffles
// (figures: NOTES.md, step 19).
//
// Bit-identical to the scalar loops, by construction: every lane runs exactly the IEEE operations of
// evdepth::cell_of / time_weight in the same order (no contraction: the build disables it, and there are no
// FMA intrinsics here), and the 16 events are added in their order, so every plane element receives the
// same additions in the same sequence. The scalar loops finish each range's last < 16 events.
#pragma once

#if defined(__AVX512F__)

#include <immintrin.h>

#include <cstdint>
#include <utility>

#include "cm_event.h"

// Forced inlining: a call would pass the sixteen vector arguments through memory.
#define EVDEPTH_SIMD_INLINE __attribute__((always_inline)) inline

namespace evdepth {
namespace simd {

constexpr int kLanes = 16;

// The bilinear cells of 16 positions (x, y): evdepth::cell_of lane by lane. max/min return their second
// operand on NaN, so a NaN coordinate clamps to 0 as in cell_of's `x > 0 ? x : 0`.
struct Cells16 {
  __m512i x0, y0;
  __m512 w00, w10, w01, w11;
};

inline Cells16 cells_of(__m512 x, __m512 y, const Dims& d) {
  const __m512 zero = _mm512_setzero_ps(), one = _mm512_set1_ps(1.0f);
  const __m512 cx = _mm512_min_ps(_mm512_max_ps(x, zero), _mm512_set1_ps(static_cast<float>(d.W - 2)));
  const __m512 cy = _mm512_min_ps(_mm512_max_ps(y, zero), _mm512_set1_ps(static_cast<float>(d.H - 2)));
  Cells16 c;
  c.x0 = _mm512_cvttps_epi32(cx);
  c.y0 = _mm512_cvttps_epi32(cy);
  const __m512 fx = _mm512_sub_ps(x, _mm512_cvtepi32_ps(c.x0));
  const __m512 fy = _mm512_sub_ps(y, _mm512_cvtepi32_ps(c.y0));
  const __m512 gx = _mm512_sub_ps(one, fx), gy = _mm512_sub_ps(one, fy);
  c.w00 = _mm512_mul_ps(gx, gy);
  c.w10 = _mm512_mul_ps(fx, gy);
  c.w01 = _mm512_mul_ps(gx, fy);
  c.w11 = _mm512_mul_ps(fx, fy);
  return c;
}

// Offset of each cell's top-left corner in planes of row length W with two interleaved scalars per pixel,
// plus `plane_offset` (per lane).
inline __m512i corner_offsets(const Cells16& c, __m512i plane_offset, const Dims& d) {
  const __m512i pixel = _mm512_add_epi32(_mm512_mullo_epi32(c.y0, _mm512_set1_epi32(static_cast<int32_t>(d.W))), c.x0);
  return _mm512_add_epi32(plane_offset, _mm512_slli_epi32(pixel, 1));
}

// Lane k of the 4-value rows (a, b, c, e) as one 128-bit vector is chunk k / 4 of rows[k % 4].
struct Rows16 {
  __m512 rows[4];
};

// 4 x 4 transposes inside each 128-bit chunk: rows[j] chunk q holds (a, b, c, e) of lane 4q + j.
EVDEPTH_SIMD_INLINE Rows16 transpose(__m512 a, __m512 b, __m512 c, __m512 e) {
  const __m512d ab_lo = _mm512_castps_pd(_mm512_unpacklo_ps(a, b)), ab_hi = _mm512_castps_pd(_mm512_unpackhi_ps(a, b));
  const __m512d ce_lo = _mm512_castps_pd(_mm512_unpacklo_ps(c, e)), ce_hi = _mm512_castps_pd(_mm512_unpackhi_ps(c, e));
  Rows16 t;
  t.rows[0] = _mm512_castpd_ps(_mm512_unpacklo_pd(ab_lo, ce_lo));
  t.rows[1] = _mm512_castpd_ps(_mm512_unpackhi_pd(ab_lo, ce_lo));
  t.rows[2] = _mm512_castpd_ps(_mm512_unpacklo_pd(ab_hi, ce_hi));
  t.rows[3] = _mm512_castpd_ps(_mm512_unpackhi_pd(ab_hi, ce_hi));
  return t;
}

template <int K>
EVDEPTH_SIMD_INLINE void add_lane(float* __restrict base, const int32_t* offsets, int32_t row_stride,
                                  const Rows16& top, const Rows16& bottom) {
  float* q = base + offsets[K];
  const __m128 t = _mm512_extractf32x4_ps(top.rows[K % 4], K / 4);
  const __m128 b = _mm512_extractf32x4_ps(bottom.rows[K % 4], K / 4);
  _mm_storeu_ps(q, _mm_add_ps(_mm_loadu_ps(q), t));
  _mm_storeu_ps(q + row_stride, _mm_add_ps(_mm_loadu_ps(q + row_stride), b));
}

template <int... K>
EVDEPTH_SIMD_INLINE void add_lanes(float* __restrict base, const int32_t* offsets, int32_t row_stride,
                                   const Rows16& top, const Rows16& bottom, std::integer_sequence<int, K...>) {
  (add_lane<K>(base, offsets, row_stride, top, bottom), ...);  // lanes in order 0 .. 15
}

// For each lane k in order: adds (t0, t1, t2, t3)[k] to the four scalars at base + offset[k] and
// (b0, b1, b2, b3)[k] to those one row (row_stride scalars) below: one bilinear cell of two interleaved
// values per pixel.
EVDEPTH_SIMD_INLINE void add_cell_rows(float* __restrict base, __m512i offset, int32_t row_stride, __m512 t0,
                                       __m512 t1, __m512 t2, __m512 t3, __m512 b0, __m512 b1, __m512 b2, __m512 b3) {
  alignas(64) int32_t offsets[kLanes];
  _mm512_store_si512(offsets, offset);
  add_lanes(base, offsets, row_stride, transpose(t0, t1, t2, t3), transpose(b0, b1, b2, b3),
            std::make_integer_sequence<int, kLanes>{});
}

// Lanes whose byte in `flags` (16 bytes) is nonzero.
inline __mmask16 nonzero_bytes(const uint8_t* flags) {
  const __m512i v = _mm512_cvtepu8_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(flags)));
  return _mm512_test_epi32_mask(v, v);
}

// The splat of the sorted events [m, end) at reference r, 16 at a time (see splat_reference in cm_cpu.cpp,
// whose scalar loop it replaces lane by lane); returns the first event not done (end minus fewer than 16).
inline int64_t splat_events(float* __restrict scratch, const float* qx, const float* qy, const float* z,
                            const int32_t* plane, const uint8_t* alive, const Dims& d, int64_t r, float inv_base,
                            int32_t plane_stride, int64_t m, int64_t end) {
  const __m512 one = _mm512_set1_ps(1.0f), ref = _mm512_set1_ps(static_cast<float>(r));
  const __m512 ib = _mm512_set1_ps(inv_base);
  const __m512i ps = _mm512_set1_epi32(plane_stride);
  const int32_t rs = static_cast<int32_t>(2 * d.W);
  for (; m + kLanes <= end; m += kLanes) {
    const Cells16 c = cells_of(_mm512_loadu_ps(qx + m), _mm512_loadu_ps(qy + m), d);
    const __mmask16 keep = nonzero_bytes(alive + m);
    // time_weight: 1 - |r - z| / base (|.| of -0 is +0: the same 1 - 0).
    const __m512 tw = _mm512_sub_ps(one, _mm512_mul_ps(_mm512_abs_ps(_mm512_sub_ps(ref, _mm512_loadu_ps(z + m))), ib));
    const __m512 w00 = _mm512_maskz_mov_ps(keep, c.w00), w10 = _mm512_maskz_mov_ps(keep, c.w10);
    const __m512 w01 = _mm512_maskz_mov_ps(keep, c.w01), w11 = _mm512_maskz_mov_ps(keep, c.w11);
    const __m512i po = _mm512_mullo_epi32(_mm512_loadu_si512(plane + m), ps);
    add_cell_rows(scratch, corner_offsets(c, po, d), rs, w00, _mm512_mul_ps(w00, tw), w10, _mm512_mul_ps(w10, tw), w01,
                  _mm512_mul_ps(w01, tw), w11, _mm512_mul_ps(w11, tw));
  }
  return m;
}

// The flow-gradient scatter of the sorted events [m, end) of one step (see scatter_map in cm_cpu.cpp), 16 at
// a time: sample points (sx, sy), gradients (gu, gv); masked events add exact zeros, their weights and
// gradients both selected away (the scalar loop skips them; adding +0 to a sum that started at +0 changes no
// bit). Returns the first event not done.
inline int64_t scatter_events(float* __restrict scratch, const float* sx, const float* sy, const float* gu,
                              const float* gv, const int32_t* plane, const uint8_t* alive, const Dims& d,
                              int32_t map_stride, int64_t m, int64_t end) {
  const __m512i ms = _mm512_set1_epi32(map_stride);
  const int32_t rs = static_cast<int32_t>(2 * d.W);
  for (; m + kLanes <= end; m += kLanes) {
    const Cells16 c = cells_of(_mm512_loadu_ps(sx + m), _mm512_loadu_ps(sy + m), d);
    const __mmask16 live = nonzero_bytes(alive + m);
    const __m512 fu = _mm512_maskz_mov_ps(live, _mm512_loadu_ps(gu + m));
    const __m512 fv = _mm512_maskz_mov_ps(live, _mm512_loadu_ps(gv + m));
    const __m512 w00 = _mm512_maskz_mov_ps(live, c.w00), w10 = _mm512_maskz_mov_ps(live, c.w10);
    const __m512 w01 = _mm512_maskz_mov_ps(live, c.w01), w11 = _mm512_maskz_mov_ps(live, c.w11);
    const __m512i mo = _mm512_mullo_epi32(_mm512_srai_epi32(_mm512_loadu_si512(plane + m), 1), ms);
    add_cell_rows(scratch, corner_offsets(c, mo, d), rs, _mm512_mul_ps(w00, fu), _mm512_mul_ps(w00, fv),
                  _mm512_mul_ps(w10, fu), _mm512_mul_ps(w10, fv), _mm512_mul_ps(w01, fu), _mm512_mul_ps(w01, fv),
                  _mm512_mul_ps(w11, fu), _mm512_mul_ps(w11, fv));
  }
  return m;
}

}  // namespace simd
}  // namespace evdepth

#endif  // __AVX512F__
