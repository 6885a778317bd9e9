// Vector versions of the CPU op's two accumulation loops (the splat and the flow-gradient scatter), float32
// only, chosen at compile time by the build's target ISA: AVX-512 (16 events at a time) where the build
// targets it (`-march=native` on such a CPU), else AVX2 (8 at a time; `-march=native` on an AVX2 CPU, or
// EVDEPTH_KERNEL_CFLAGS="-mavx2 -mfma"), else none: cm_cpu.cpp then runs its scalar loops alone (the portable
// reference). EVDEPTH_SIMD_ISA names the variant compiled ("avx512", "avx2" or "scalar"; the op reports it as `isa()`),
// EVDEPTH_SIMD_LOOPS is 1 where splat_events / scatter_events exist, EVDEPTH_SIMD_SAMPLE_LOOPS where the
// AVX2 warp_events / adjoint_events exist (the sampling loops, below).
//
// Why: both loops add two cell rows of four interleaved scalars per event into L1/L2-resident planes. GCC
// leaves them scalar; here the cell and the eight values are computed for a vector of events in registers and
// transposed in registers (4 x 4 inside each 128-bit chunk), so that each event costs two 16-byte
// read-modify-writes and a few shuffles (figures: NOTES.md, steps 19 and 27).
//
// Bit-identical to the scalar loops, by construction: every lane runs exactly the IEEE operations of
// evdepth::cell_of / time_weight in the same order (no contraction: the build disables it, and there are no
// FMA intrinsics here), and the events of a vector are added in their order, so every plane element receives
// the same additions in the same sequence. The scalar loops finish each range's last events (fewer than a
// vector). min/max return their second operand on NaN, so a NaN coordinate clamps to 0 as in cell_of's
// `x > 0 ? x : 0`; a masked lane's values are zeroed bitwise (+0), as the scalar loop's `keep ? w : 0`.
#pragma once

#if defined(__AVX512F__)
#define EVDEPTH_SIMD_ISA "avx512"
#define EVDEPTH_SIMD_LOOPS 1
#define EVDEPTH_SIMD_SAMPLE_LOOPS 0
#elif defined(__AVX2__)
#define EVDEPTH_SIMD_ISA "avx2"
#define EVDEPTH_SIMD_LOOPS 1
#define EVDEPTH_SIMD_SAMPLE_LOOPS 1
#else
#define EVDEPTH_SIMD_ISA "scalar"
#define EVDEPTH_SIMD_LOOPS 0
#define EVDEPTH_SIMD_SAMPLE_LOOPS 0
#endif

#if EVDEPTH_SIMD_LOOPS

#include <immintrin.h>

#include <cstdint>
#include <utility>

#include "cm_event.h"

// Forced inlining: a call would pass the vector arguments through memory.
#define EVDEPTH_SIMD_INLINE __attribute__((always_inline)) inline

namespace evdepth {
namespace simd {

#if defined(__AVX512F__)

constexpr int kLanes = 16;

// The bilinear cells of 16 positions (x, y): evdepth::cell_of lane by lane.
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
inline int64_t splat_events(float* __restrict planes, const float* qx, const float* qy, const float* z,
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
    add_cell_rows(planes, corner_offsets(c, po, d), rs, w00, _mm512_mul_ps(w00, tw), w10, _mm512_mul_ps(w10, tw), w01,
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

#else  // AVX2: the same loops, 8 events at a time

constexpr int kLanes = 8;

// The bilinear cells of 8 positions (x, y): evdepth::cell_of lane by lane.
struct Cells8 {
  __m256i x0, y0;
  __m256 fx, fy;
  __m256 w00, w10, w01, w11;
};

inline Cells8 cells_of(__m256 x, __m256 y, const Dims& d) {
  const __m256 zero = _mm256_setzero_ps(), one = _mm256_set1_ps(1.0f);
  const __m256 cx = _mm256_min_ps(_mm256_max_ps(x, zero), _mm256_set1_ps(static_cast<float>(d.W - 2)));
  const __m256 cy = _mm256_min_ps(_mm256_max_ps(y, zero), _mm256_set1_ps(static_cast<float>(d.H - 2)));
  Cells8 c;
  c.x0 = _mm256_cvttps_epi32(cx);
  c.y0 = _mm256_cvttps_epi32(cy);
  c.fx = _mm256_sub_ps(x, _mm256_cvtepi32_ps(c.x0));
  c.fy = _mm256_sub_ps(y, _mm256_cvtepi32_ps(c.y0));
  const __m256 gx = _mm256_sub_ps(one, c.fx), gy = _mm256_sub_ps(one, c.fy);
  c.w00 = _mm256_mul_ps(gx, gy);
  c.w10 = _mm256_mul_ps(c.fx, gy);
  c.w01 = _mm256_mul_ps(gx, c.fy);
  c.w11 = _mm256_mul_ps(c.fx, c.fy);
  return c;
}

// Offset of each cell's top-left corner in planes of row length W with two interleaved scalars per pixel,
// plus `plane_offset` (per lane).
inline __m256i corner_offsets(const Cells8& c, __m256i plane_offset, const Dims& d) {
  const __m256i pixel = _mm256_add_epi32(_mm256_mullo_epi32(c.y0, _mm256_set1_epi32(static_cast<int32_t>(d.W))), c.x0);
  return _mm256_add_epi32(plane_offset, _mm256_slli_epi32(pixel, 1));
}

// Lane k of the 4-value rows (a, b, c, e) as one 128-bit vector is chunk k / 4 of rows[k % 4].
struct Rows8 {
  __m256 rows[4];
};

// 4 x 4 transposes inside each 128-bit chunk: rows[j] chunk q holds (a, b, c, e) of lane 4q + j.
EVDEPTH_SIMD_INLINE Rows8 transpose(__m256 a, __m256 b, __m256 c, __m256 e) {
  const __m256d ab_lo = _mm256_castps_pd(_mm256_unpacklo_ps(a, b)), ab_hi = _mm256_castps_pd(_mm256_unpackhi_ps(a, b));
  const __m256d ce_lo = _mm256_castps_pd(_mm256_unpacklo_ps(c, e)), ce_hi = _mm256_castps_pd(_mm256_unpackhi_ps(c, e));
  Rows8 t;
  t.rows[0] = _mm256_castpd_ps(_mm256_unpacklo_pd(ab_lo, ce_lo));
  t.rows[1] = _mm256_castpd_ps(_mm256_unpackhi_pd(ab_lo, ce_lo));
  t.rows[2] = _mm256_castpd_ps(_mm256_unpacklo_pd(ab_hi, ce_hi));
  t.rows[3] = _mm256_castpd_ps(_mm256_unpackhi_pd(ab_hi, ce_hi));
  return t;
}

template <int K>
EVDEPTH_SIMD_INLINE void add_lane(float* __restrict base, const int32_t* offsets, int32_t row_stride, const Rows8& top,
                                  const Rows8& bottom) {
  float* q = base + offsets[K];
  const __m128 t = _mm256_extractf128_ps(top.rows[K % 4], K / 4);
  const __m128 b = _mm256_extractf128_ps(bottom.rows[K % 4], K / 4);
  _mm_storeu_ps(q, _mm_add_ps(_mm_loadu_ps(q), t));
  _mm_storeu_ps(q + row_stride, _mm_add_ps(_mm_loadu_ps(q + row_stride), b));
}

template <int... K>
EVDEPTH_SIMD_INLINE void add_lanes(float* __restrict base, const int32_t* offsets, int32_t row_stride,
                                   const Rows8& top, const Rows8& bottom, std::integer_sequence<int, K...>) {
  (add_lane<K>(base, offsets, row_stride, top, bottom), ...);  // lanes in order 0 .. 7
}

// For each lane k in order: adds (t0, t1, t2, t3)[k] to the four scalars at base + offset[k] and
// (b0, b1, b2, b3)[k] to those one row (row_stride scalars) below.
EVDEPTH_SIMD_INLINE void add_cell_rows(float* __restrict base, __m256i offset, int32_t row_stride, __m256 t0,
                                       __m256 t1, __m256 t2, __m256 t3, __m256 b0, __m256 b1, __m256 b2, __m256 b3) {
  alignas(32) int32_t offsets[kLanes];
  _mm256_store_si256(reinterpret_cast<__m256i*>(offsets), offset);
  add_lanes(base, offsets, row_stride, transpose(t0, t1, t2, t3), transpose(b0, b1, b2, b3),
            std::make_integer_sequence<int, kLanes>{});
}

// All-ones lanes where the byte in `flags` (8 bytes) is nonzero, zero lanes elsewhere.
inline __m256 nonzero_bytes(const uint8_t* flags) {
  const __m256i v = _mm256_cvtepu8_epi32(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(flags)));
  const __m256i is_zero = _mm256_cmpeq_epi32(v, _mm256_setzero_si256());
  return _mm256_castsi256_ps(_mm256_xor_si256(is_zero, _mm256_set1_epi32(-1)));
}

// `value` in the lanes of `keep`, +0 elsewhere (AVX-512's maskz_mov).
EVDEPTH_SIMD_INLINE __m256 select(__m256 keep, __m256 value) { return _mm256_and_ps(keep, value); }

// The splat of the sorted events [m, end) at reference r, 8 at a time (see splat_reference in cm_cpu.cpp);
// returns the first event not done (end minus fewer than 8).
inline int64_t splat_events(float* __restrict planes, const float* qx, const float* qy, const float* z,
                            const int32_t* plane, const uint8_t* alive, const Dims& d, int64_t r, float inv_base,
                            int32_t plane_stride, int64_t m, int64_t end) {
  const __m256 one = _mm256_set1_ps(1.0f), ref = _mm256_set1_ps(static_cast<float>(r));
  const __m256 ib = _mm256_set1_ps(inv_base);
  const __m256 magnitude = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fffffff));
  const __m256i ps = _mm256_set1_epi32(plane_stride);
  const int32_t rs = static_cast<int32_t>(2 * d.W);
  for (; m + kLanes <= end; m += kLanes) {
    const Cells8 c = cells_of(_mm256_loadu_ps(qx + m), _mm256_loadu_ps(qy + m), d);
    const __m256 keep = nonzero_bytes(alive + m);
    // time_weight: 1 - |r - z| / base (|.| clears the sign bit: |-0| is +0, the same 1 - 0).
    const __m256 dt = _mm256_and_ps(_mm256_sub_ps(ref, _mm256_loadu_ps(z + m)), magnitude);
    const __m256 tw = _mm256_sub_ps(one, _mm256_mul_ps(dt, ib));
    const __m256 w00 = select(keep, c.w00), w10 = select(keep, c.w10);
    const __m256 w01 = select(keep, c.w01), w11 = select(keep, c.w11);
    const __m256i po = _mm256_mullo_epi32(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(plane + m)), ps);
    add_cell_rows(planes, corner_offsets(c, po, d), rs, w00, _mm256_mul_ps(w00, tw), w10, _mm256_mul_ps(w10, tw), w01,
                  _mm256_mul_ps(w01, tw), w11, _mm256_mul_ps(w11, tw));
  }
  return m;
}

// The flow-gradient scatter of the sorted events [m, end) of one step (see scatter_map in cm_cpu.cpp), 8 at a
// time; masked events add exact zeros (as in the AVX-512 version). Returns the first event not done.
inline int64_t scatter_events(float* __restrict scratch, const float* sx, const float* sy, const float* gu,
                              const float* gv, const int32_t* plane, const uint8_t* alive, const Dims& d,
                              int32_t map_stride, int64_t m, int64_t end) {
  const __m256i ms = _mm256_set1_epi32(map_stride);
  const int32_t rs = static_cast<int32_t>(2 * d.W);
  for (; m + kLanes <= end; m += kLanes) {
    const Cells8 c = cells_of(_mm256_loadu_ps(sx + m), _mm256_loadu_ps(sy + m), d);
    const __m256 live = nonzero_bytes(alive + m);
    const __m256 fu = select(live, _mm256_loadu_ps(gu + m));
    const __m256 fv = select(live, _mm256_loadu_ps(gv + m));
    const __m256 w00 = select(live, c.w00), w10 = select(live, c.w10);
    const __m256 w01 = select(live, c.w01), w11 = select(live, c.w11);
    const __m256i planes = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(plane + m));
    const __m256i mo = _mm256_mullo_epi32(_mm256_srai_epi32(planes, 1), ms);
    add_cell_rows(scratch, corner_offsets(c, mo, d), rs, _mm256_mul_ps(w00, fu), _mm256_mul_ps(w00, fv),
                  _mm256_mul_ps(w10, fu), _mm256_mul_ps(w10, fv), _mm256_mul_ps(w01, fu), _mm256_mul_ps(w01, fv),
                  _mm256_mul_ps(w11, fu), _mm256_mul_ps(w11, fv));
  }
  return m;
}

// ---------------------------------------------------------------------------------------------------
// The sampling loops (warp and adjoint), AVX2 only. GCC vectorises cm_cpu.cpp's warp_steps / adjoint_steps, but
// under its generic tuning (what `-mavx2 -mfma` gets) it emulates every gather with per-lane extracts, scalar
// loads and inserts, 8 of them per corner value and image: 2 x 4 for a flow sample, 4 x 4 for the adjoint's
// splat gradient and flow Jacobian. Here each cell row of each image is one 8-byte load (its two corners are
// adjacent in the planar layouts) and the corners of 8 events are transposed in registers (figures: NOTES.md,
// steps 31-33); the splat gradients as the compiled CM loss writes them, interleaved per pixel, cost one 16-byte
// load per cell row for both images (`paired_corners`, step 35). The AVX-512 build keeps the compiler's loops:
// its tuning uses hardware gathers, and row loads did not pay there (step 22). Same IEEE operations in the same
// order as cm_event.h, lane by lane.

// Corner values (a00, a10, a01, a11) of the bilinear cells of 8 events, in the order of evdepth::Cell.
struct Corners8 {
  __m256 a00, a10, a01, a11;
};

// The four corners of one cell at q (row length row_stride) as (a00, a10, a01, a11): two 8-byte loads.
EVDEPTH_SIMD_INLINE __m128 cell_corners(const float* q, int32_t row_stride) {
  const __m128 top = _mm_castsi128_ps(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(q)));
  return _mm_loadh_pi(top, reinterpret_cast<const __m64*>(q + row_stride));
}

// The corners of lane k's cell at image + offsets[k]: lanes k and 4 + k share a vector (128-bit chunks 0 and 1),
// and the 4 x 4 transposes of `transpose` turn the four per-lane vectors into one vector per corner.
EVDEPTH_SIMD_INLINE Corners8 corners(const float* __restrict image, const int32_t* offsets, int32_t row_stride) {
  __m256 lanes[4];
  for (int k = 0; k < 4; ++k) {
    lanes[k] = _mm256_set_m128(cell_corners(image + offsets[4 + k], row_stride),
                               cell_corners(image + offsets[k], row_stride));
  }
  const Rows8 t = transpose(lanes[0], lanes[1], lanes[2], lanes[3]);
  return {t.rows[0], t.rows[1], t.rows[2], t.rows[3]};
}

// The corners of lane k's cell in both splat gradients, read interleaved per pixel ([y][x][iwe, iwt], row length
// row_stride = 2W) at pairs + offsets[k]: each cell row of both is one 16-byte load, (e00, t00, e10, t10) and a row
// below (e01, t01, e11, t11); lanes k and 4 + k share a vector and `transpose` sorts the values by corner (half
// the loads and inserts of two `corners` calls).
EVDEPTH_SIMD_INLINE void paired_corners(const float* __restrict pairs, const int32_t* offsets, int32_t row_stride,
                                        Corners8& e, Corners8& t) {
  __m256 top[4], bottom[4];
  for (int k = 0; k < 4; ++k) {
    const float* lo = pairs + offsets[k];
    const float* hi = pairs + offsets[4 + k];
    top[k] = _mm256_loadu2_m128(hi, lo);
    bottom[k] = _mm256_loadu2_m128(hi + row_stride, lo + row_stride);
  }
  const Rows8 a = transpose(top[0], top[1], top[2], top[3]);
  const Rows8 b = transpose(bottom[0], bottom[1], bottom[2], bottom[3]);
  e = {a.rows[0], a.rows[2], b.rows[0], b.rows[2]};
  t = {a.rows[1], a.rows[3], b.rows[1], b.rows[3]};
}

// Offset of each cell's top-left corner in planar [y][x] images of row length W, plus `plane_offset`.
EVDEPTH_SIMD_INLINE __m256i pixel_offsets(const Cells8& c, __m256i plane_offset, const Dims& d) {
  const __m256i row = _mm256_mullo_epi32(c.y0, _mm256_set1_epi32(static_cast<int32_t>(d.W)));
  return _mm256_add_epi32(plane_offset, _mm256_add_epi32(row, c.x0));
}

// evdepth::bilinear lane by lane: ((w00 a00 + w10 a10) + w01 a01) + w11 a11.
EVDEPTH_SIMD_INLINE __m256 bilinear(const Cells8& c, const Corners8& a) {
  __m256 v = _mm256_add_ps(_mm256_mul_ps(c.w00, a.a00), _mm256_mul_ps(c.w10, a.a10));
  v = _mm256_add_ps(v, _mm256_mul_ps(c.w01, a.a01));
  return _mm256_add_ps(v, _mm256_mul_ps(c.w11, a.a11));
}

// evdepth::bilinear_gradient lane by lane.
EVDEPTH_SIMD_INLINE void bilinear_gradient(const Cells8& c, const Corners8& a, __m256& ddx, __m256& ddy) {
  const __m256 one = _mm256_set1_ps(1.0f);
  ddx = _mm256_add_ps(_mm256_mul_ps(_mm256_sub_ps(one, c.fy), _mm256_sub_ps(a.a10, a.a00)),
                      _mm256_mul_ps(c.fy, _mm256_sub_ps(a.a11, a.a01)));
  ddy = _mm256_add_ps(_mm256_mul_ps(_mm256_sub_ps(one, c.fx), _mm256_sub_ps(a.a01, a.a00)),
                      _mm256_mul_ps(c.fx, _mm256_sub_ps(a.a11, a.a10)));
}

// evdepth::inside lane by lane, as all-ones lanes.
EVDEPTH_SIMD_INLINE __m256 inside(__m256 x, __m256 y, const Dims& d) {
  const __m256 zero = _mm256_setzero_ps();
  const __m256 in_x = _mm256_and_ps(_mm256_cmp_ps(x, zero, _CMP_GE_OQ),
                                    _mm256_cmp_ps(x, _mm256_set1_ps(static_cast<float>(d.W - 1)), _CMP_LT_OQ));
  const __m256 in_y = _mm256_and_ps(_mm256_cmp_ps(y, zero, _CMP_GE_OQ),
                                    _mm256_cmp_ps(y, _mm256_set1_ps(static_cast<float>(d.H - 1)), _CMP_LT_OQ));
  return _mm256_and_ps(in_x, in_y);
}

// flags[k] &= lane k of `keep` (all-ones or zero lanes) for the 8 bytes at flags (0 or 1 each).
EVDEPTH_SIMD_INLINE void and_bytes(uint8_t* flags, __m256 keep) {
  const __m256i k = _mm256_castps_si256(keep);
  const __m128i words = _mm_packs_epi32(_mm256_castsi256_si128(k), _mm256_extracti128_si256(k, 1));
  const __m128i bytes = _mm_packs_epi16(words, words);  // lane k's 0 / -1 in byte k
  const __m128i old = _mm_loadl_epi64(reinterpret_cast<const __m128i*>(flags));
  _mm_storel_epi64(reinterpret_cast<__m128i*>(flags), _mm_and_si128(old, bytes));
}

// The warp steps of the sorted events [m, end) through one flow map, 8 at a time (see warp_steps in cm_cpu.cpp,
// whose loop it replaces lane by lane: START, len, the rows and the mask as there); returns the first event not
// done (end minus fewer than 8).
template <bool START>
inline int64_t warp_events(const float* __restrict flow, int32_t batch_stride, const int32_t* __restrict plane,
                           const Dims& d, const float* __restrict sx, const float* __restrict sy,
                           const float* __restrict z, float len, float* __restrict ox, float* __restrict oy,
                           uint8_t* __restrict alive, int64_t m, int64_t end) {
  const int32_t W = static_cast<int32_t>(d.W);
  const float* __restrict flow_v = flow + plane_elems(d);
  const __m256i bs = _mm256_set1_epi32(batch_stride);
  const __m256 step = _mm256_set1_ps(len);
  for (; m + kLanes <= end; m += kLanes) {
    const __m256 x = _mm256_loadu_ps(sx + m), y = _mm256_loadu_ps(sy + m);
    const Cells8 c = cells_of(x, y, d);
    const __m256i planes = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(plane + m));
    alignas(32) int32_t offsets[kLanes];
    _mm256_store_si256(reinterpret_cast<__m256i*>(offsets),
                       pixel_offsets(c, _mm256_mullo_epi32(_mm256_srai_epi32(planes, 1), bs), d));
    const __m256 u = bilinear(c, corners(flow, offsets, W));
    const __m256 v = bilinear(c, corners(flow_v, offsets, W));
    const __m256 s = START ? _mm256_sub_ps(step, _mm256_loadu_ps(z + m)) : step;
    const __m256 nx = _mm256_add_ps(x, _mm256_mul_ps(s, u)), ny = _mm256_add_ps(y, _mm256_mul_ps(s, v));
    _mm256_storeu_ps(ox + m, nx);
    _mm256_storeu_ps(oy + m, ny);
    and_bytes(alive + m, inside(nx, ny, d));
  }
  return m;
}

// One reversed reference of the adjoint for the sorted events [m, end), 8 at a time (see adjoint_steps in
// cm_cpu.cpp, whose loop it replaces lane by lane; its arguments unpacked: giwe / giwt at the first (b, c) plane
// stack in layout GS (AdjointInputs in cm_cpu.cpp; GS = 2: giwe points at the interleaved pairs), ps pixels per
// stack, ro the offset of reference r, tw's r and inv_base, the position rows (qx, qy) at reference r, the flow
// map and batch_stride as in warp_events). Returns the first event not done.
template <bool START, bool ACCUMULATE, int GS>
inline int64_t adjoint_events(const float* __restrict giwe, const float* __restrict giwt, const Dims& d, int32_t ps,
                              int32_t ro, int64_t r, float inv_base, const float* __restrict qx,
                              const float* __restrict qy, const float* __restrict z,
                              const int32_t* __restrict plane, const float* __restrict map, int32_t batch_stride,
                              const float* __restrict sx, const float* __restrict sy, float len,
                              float* __restrict ax, float* __restrict ay, float* __restrict gu,
                              float* __restrict gv, int64_t m, int64_t end) {
  const int32_t W = static_cast<int32_t>(d.W);
  const float* __restrict map_v = map + plane_elems(d);
  const __m256 one = _mm256_set1_ps(1.0f), ref = _mm256_set1_ps(static_cast<float>(r));
  const __m256 ib = _mm256_set1_ps(inv_base), step = _mm256_set1_ps(len);
  const __m256 magnitude = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fffffff));
  const __m256i stack = _mm256_set1_epi32(ps), reference = _mm256_set1_epi32(ro), bs = _mm256_set1_epi32(batch_stride);
  for (; m + kLanes <= end; m += kLanes) {
    // Splat gradient at reference r (splat_position_gradient).
    const Cells8 c = cells_of(_mm256_loadu_ps(qx + m), _mm256_loadu_ps(qy + m), d);
    const __m256i planes = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(plane + m));
    alignas(32) int32_t offsets[kLanes];
    const __m256i pixel = pixel_offsets(c, _mm256_add_epi32(_mm256_mullo_epi32(planes, stack), reference), d);
    _mm256_store_si256(reinterpret_cast<__m256i*>(offsets), GS == 2 ? _mm256_slli_epi32(pixel, 1) : pixel);
    const __m256 zm = _mm256_loadu_ps(z + m);
    const __m256 tw = _mm256_sub_ps(one, _mm256_mul_ps(_mm256_and_ps(_mm256_sub_ps(ref, zm), magnitude), ib));
    Corners8 e, t;
    if constexpr (GS == 2) {
      paired_corners(giwe, offsets, 2 * W, e, t);
    } else {
      e = corners(giwe, offsets, W);
      t = corners(giwt, offsets, W);
    }
    const Corners8 g = {_mm256_add_ps(e.a00, _mm256_mul_ps(tw, t.a00)), _mm256_add_ps(e.a10, _mm256_mul_ps(tw, t.a10)),
                        _mm256_add_ps(e.a01, _mm256_mul_ps(tw, t.a01)), _mm256_add_ps(e.a11, _mm256_mul_ps(tw, t.a11))};
    __m256 dx, dy;
    bilinear_gradient(c, g, dx, dy);
    __m256 x = _mm256_add_ps(_mm256_loadu_ps(ax + m), dx), y = _mm256_add_ps(_mm256_loadu_ps(ay + m), dy);
    const __m256 s = START ? _mm256_sub_ps(step, zm) : step;
    const __m256 u = _mm256_mul_ps(s, x), v = _mm256_mul_ps(s, y);
    _mm256_storeu_ps(gu + m, ACCUMULATE ? _mm256_add_ps(_mm256_loadu_ps(gu + m), u) : u);
    _mm256_storeu_ps(gv + m, ACCUMULATE ? _mm256_add_ps(_mm256_loadu_ps(gv + m), v) : v);
    if (!START) {
      // Undo the step: the flow Jacobian at its sample point (propagate_adjoint).
      const Cells8 f = cells_of(_mm256_loadu_ps(sx + m), _mm256_loadu_ps(sy + m), d);
      _mm256_store_si256(reinterpret_cast<__m256i*>(offsets),
                         pixel_offsets(f, _mm256_mullo_epi32(_mm256_srai_epi32(planes, 1), bs), d));
      __m256 dudx, dudy, dvdx, dvdy;
      bilinear_gradient(f, corners(map, offsets, W), dudx, dudy);
      bilinear_gradient(f, corners(map_v, offsets, W), dvdx, dvdy);
      const __m256 jx = _mm256_add_ps(_mm256_mul_ps(x, dudx), _mm256_mul_ps(y, dvdx));
      const __m256 jy = _mm256_add_ps(_mm256_mul_ps(x, dudy), _mm256_mul_ps(y, dvdy));
      x = _mm256_add_ps(x, _mm256_mul_ps(s, jx));
      y = _mm256_add_ps(y, _mm256_mul_ps(s, jy));
    }
    _mm256_storeu_ps(ax + m, x);
    _mm256_storeu_ps(ay + m, y);
  }
  return m;
}

#endif  // AVX-512 / AVX2

}  // namespace simd
}  // namespace evdepth

#endif  // EVDEPTH_SIMD_LOOPS
