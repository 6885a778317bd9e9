// Per-event contrast-maximisation warp-and-splat (docs/design.md §3), shared by the C++ CPU op
// (cm_cpu.cpp) and the CUDA op (cm_cuda.cu). Every arithmetic step of the op is written once here and
// compiled for host and device; the drivers only decide the order in which events, steps and references
// are visited, and how additions are made (plain adds on the CPU, atomicAdd on the GPU).
//
// Layouts (row-major):
//   flow     [b][j][y][x][2]   (u, v) of map j, pixels per bin — the CUDA op's one internal copy of the
//                              flows, interleaved so that one bilinear sample reads two cache lines, not four
//                              (the CPU op reads the public [b][j][k][y][x] layout: no copy per call)
//   iwe, iwt [b][c][r][y][x]   the public output layout; a "plane" below is one [y][x] image
//   gflow    [b][j][k][y][x]   the public gradient layout (k = 0: u, k = 1: v)
//   pos      [r][n][2]         (CUDA) event n's (x, y) at reference r = 0..T, saved for the backward; the
//                              threads of a warp touch consecutive addresses. The CPU op keeps separate x and
//                              y rows per reference in its own event order instead (cm_cpu.cpp) and calls the
//                              value routines below (cell_of, bilinear, bilinear_gradient, propagate_adjoint,
//                              inside, time_weight) from its vectorised loops.
// See NOTES.md for the measurements behind these choices.
#pragma once

#include <cstdint>

#if defined(__CUDACC__)
#define EVDEPTH_HD __host__ __device__ __forceinline__
#else
#define EVDEPTH_HD inline
#endif

namespace evdepth {

// Sizes of one call. R = T + 1 references.
struct Dims {
  int64_t T;
  int64_t H;
  int64_t W;
  int64_t base;
};

EVDEPTH_HD int64_t plane_elems(const Dims& d) { return d.H * d.W; }
EVDEPTH_HD int64_t map_elems(const Dims& d) { return d.H * d.W * 2; }  // one interleaved flow map

// Strict inside test: all four bilinear corners exist. NaN compares false, so it is outside. Bitwise `&`
// (no short-circuit): no branch, so that the CPU loops that call it vectorise.
template <typename S>
EVDEPTH_HD bool inside(S x, S y, const Dims& d) {
  return (x >= S(0)) & (x < S(d.W - 1)) & (y >= S(0)) & (y < S(d.H - 1));
}

// Bilinear cell of a position: top-left corner (x0, y0), fractional offsets and the corner weights, in the
// order (x0, y0), (x0+1, y0), (x0, y0+1), (x0+1, y0+1). The corner is clamped into [0, W-2] x [0, H-2]
// (NaN goes to 0), so that any position, even a masked one, reads valid memory: the CPU op runs its loops
// branch-free over masked events too (they are discarded afterwards). For an inside position the clamp
// changes nothing: the cell is exactly that of docs/design.md §3.
template <typename S>
struct Cell {
  int32_t x0;
  int32_t y0;
  S fx;
  S fy;
  S w00;
  S w10;
  S w01;
  S w11;
};

template <typename S>
EVDEPTH_HD Cell<S> cell_of(S x, S y, const Dims& d) {
  Cell<S> c;
  S cx = x > S(0) ? x : S(0);  // NaN > 0 is false
  S cy = y > S(0) ? y : S(0);
  cx = cx < S(d.W - 2) ? cx : S(d.W - 2);
  cy = cy < S(d.H - 2) ? cy : S(d.H - 2);
  // Truncation equals floor on the clamped, non-negative values.
  c.x0 = static_cast<int32_t>(cx);
  c.y0 = static_cast<int32_t>(cy);
  c.fx = x - S(c.x0);
  c.fy = y - S(c.y0);
  const S gx = S(1) - c.fx, gy = S(1) - c.fy;
  c.w00 = gx * gy;
  c.w10 = c.fx * gy;
  c.w01 = gx * c.fy;
  c.w11 = c.fx * c.fy;
  return c;
}

// Bilinear interpolation of the corner values a00, a10, a01, a11 (order of Cell).
template <typename S>
EVDEPTH_HD S bilinear(const Cell<S>& c, S a00, S a10, S a01, S a11) {
  return c.w00 * a00 + c.w10 * a10 + c.w01 * a01 + c.w11 * a11;
}

// Gradient (d/dx, d/dy) of the bilinear interpolant of the corner values inside the cell: d/dx mixes the
// x-neighbours, d/dy the y-neighbours.
template <typename S>
EVDEPTH_HD void bilinear_gradient(const Cell<S>& c, S a00, S a10, S a01, S a11, S& ddx, S& ddy) {
  ddx = (S(1) - c.fy) * (a10 - a00) + c.fy * (a11 - a01);
  ddy = (S(1) - c.fx) * (a01 - a00) + c.fx * (a11 - a10);
}

// Adjoint of a warp step's position update, a <- (I + sdz * J)^T a, with J = [[dudx, dudy], [dvdx, dvdy]].
template <typename S>
EVDEPTH_HD void propagate_adjoint(S sdz, S dudx, S dudy, S dvdx, S dvdy, S& ax, S& ay) {
  const S nx = ax + sdz * (ax * dudx + ay * dvdx);
  const S ny = ay + sdz * (ax * dudy + ay * dvdy);
  ax = nx;
  ay = ny;
}

// References an event of bin i contributes to: first_reference .. last_reference (inclusive, in [0, T]).
EVDEPTH_HD int64_t first_reference(int64_t i, const Dims& d) {
  const int64_t r = i - d.base + 1;
  return r < 0 ? 0 : r;
}

EVDEPTH_HD int64_t last_reference(int64_t i, const Dims& d) {
  const int64_t r = i + d.base;
  return r > d.T ? d.T : r;
}

// Timestamp weight of the iwt image at reference r: 1 - |r - z| / base, in [0, 1] inside the window.
template <typename S>
EVDEPTH_HD S time_weight(int64_t r, S z, S inv_base) {
  S dt = S(r) - z;
  if (dt < S(0)) dt = -dt;
  return S(1) - dt * inv_base;
}

// Signed step length of warp step j for an event (z, bin i) under the iterative model:
// forward chain (j > i, or the forward half of j == i) +dz, backward chain -dz.
template <typename S>
EVDEPTH_HD S forward_step_length(int64_t j, S z, int64_t i) { return j == i ? S(i + 1) - z : S(1); }

template <typename S>
EVDEPTH_HD S backward_step_length(int64_t j, S z, int64_t i) { return j == i ? S(i) - z : S(-1); }

// ---------------------------------------------------------------------------------------------------
// Single steps. `map` points at one interleaved flow map [y][x][2]; planes are [y][x].

// Bilinear flow sample (u, v) of one map at the position of cell c.
template <typename S>
EVDEPTH_HD void sample_flow(const S* map, const Dims& d, const Cell<S>& c, S& u, S& v) {
  const int64_t sy = 2 * d.W;
  const S* f = map + c.y0 * sy + c.x0 * 2;
  u = bilinear(c, f[0], f[2], f[sy], f[sy + 2]);
  v = bilinear(c, f[1], f[3], f[sy + 1], f[sy + 3]);
}

// One warp step p <- p + sdz * F(p) (sdz > 0 forward, < 0 backward). Returns whether p is still inside.
template <typename S>
EVDEPTH_HD bool warp_step(const S* map, const Dims& d, S sdz, S& x, S& y) {
  S u, v;
  sample_flow(map, d, cell_of(x, y, d), u, v);
  x += sdz * u;
  y += sdz * v;
  return inside(x, y, d);
}

// Bilinear splat of one event at an inside position into the iwe and iwt planes of its polarity and
// reference; tw is the timestamp weight; add(ptr, value) performs one addition.
template <typename S, typename Add>
EVDEPTH_HD void splat(S* iwe, S* iwt, const Dims& d, S x, S y, S tw, const Add& add) {
  const Cell<S> cl = cell_of(x, y, d);
  const int64_t o = cl.y0 * d.W + cl.x0, W = d.W;
  add(iwe + o, cl.w00);
  add(iwe + o + 1, cl.w10);
  add(iwe + o + W, cl.w01);
  add(iwe + o + W + 1, cl.w11);
  add(iwt + o, cl.w00 * tw);
  add(iwt + o + 1, cl.w10 * tw);
  add(iwt + o + W, cl.w01 * tw);
  add(iwt + o + W + 1, cl.w11 * tw);
}

// d loss / d position of one splat, from the planes of d loss / d iwe and d loss / d iwt; adds to (gx, gy).
template <typename S>
EVDEPTH_HD void splat_position_grad(const S* giwe, const S* giwt, const Dims& d, S x, S y, S tw, S& gx, S& gy) {
  const Cell<S> cl = cell_of(x, y, d);
  const int64_t o = cl.y0 * d.W + cl.x0, W = d.W;
  S dx, dy;
  bilinear_gradient(cl, giwe[o] + tw * giwt[o], giwe[o + 1] + tw * giwt[o + 1], giwe[o + W] + tw * giwt[o + W],
                    giwe[o + W + 1] + tw * giwt[o + W + 1], dx, dy);
  gx += dx;
  gy += dy;
}

// Adjoint of one warp step p_out = p_in + sdz * F(p_in), a = d loss / d p_out: adds the step's flow
// gradient sdz * a to (gu, gv) (it is spread over the cell's corners by scatter_flow_grad) and, if
// propagate, replaces a by d loss / d p_in = (I + sdz * J)^T a, J = d F / d p at p_in.
template <typename S>
EVDEPTH_HD void step_adjoint(const S* map, const Dims& d, S px, S py, S sdz, bool propagate, S& ax, S& ay, S& gu,
                             S& gv) {
  gu += sdz * ax;
  gv += sdz * ay;
  if (!propagate) return;
  const Cell<S> cl = cell_of(px, py, d);
  const int64_t sy = 2 * d.W;
  const S* f = map + cl.y0 * sy + cl.x0 * 2;
  S dudx, dudy, dvdx, dvdy;
  bilinear_gradient(cl, f[0], f[2], f[sy], f[sy + 2], dudx, dudy);
  bilinear_gradient(cl, f[1], f[3], f[sy + 1], f[sy + 3], dvdx, dvdy);
  propagate_adjoint(sdz, dudx, dudy, dvdx, dvdy, ax, ay);
}

// Spreads one step's flow gradient (gu, gv), sampled at p, over the four corners of the u and v planes
// of the flow gradient.
template <typename S, typename Add>
EVDEPTH_HD void scatter_flow_grad(S* gu_plane, S* gv_plane, const Dims& d, S px, S py, S gu, S gv, const Add& add) {
  const Cell<S> cl = cell_of(px, py, d);
  const int64_t o = cl.y0 * d.W + cl.x0, W = d.W;
  add(gu_plane + o, cl.w00 * gu);
  add(gu_plane + o + 1, cl.w10 * gu);
  add(gu_plane + o + W, cl.w01 * gu);
  add(gu_plane + o + W + 1, cl.w11 * gu);
  add(gv_plane + o, cl.w00 * gv);
  add(gv_plane + o + 1, cl.w10 * gv);
  add(gv_plane + o + W, cl.w01 * gv);
  add(gv_plane + o + W + 1, cl.w11 * gv);
}

// Position at which warp step j of an event of bin i samples its flow map (iterative model): the event
// itself for j == i, reference j on the forward chain (j > i), reference j + 1 on the backward chain.
template <typename S>
EVDEPTH_HD void step_source(const S* pos, int64_t pos_stride, int64_t j, int64_t i, S x, S y, S& px, S& py) {
  if (j == i) {
    px = x;
    py = y;
  } else {
    const int64_t r = j > i ? j : j + 1;
    px = pos[r * pos_stride];
    py = pos[r * pos_stride + 1];
  }
}

// ---------------------------------------------------------------------------------------------------
// Whole events. flow_b points at the event's batch element ([j][y][x][2]); pos at the event's reference-0
// position, successive references pos_stride apart.

// Warps one event (x, y, z) of bin i through both chains and writes its position at every reference.
// Returns false if it starts outside or leaves the image after any step: such an event is masked at all
// references (pos is then only partly written).
template <typename S>
EVDEPTH_HD bool warp_event(const S* flow_b, const Dims& d, S x, S y, S z, int64_t i, S* pos, int64_t pos_stride) {
  if (!inside(x, y, d)) return false;
  const int64_t me = map_elems(d);
  S cx = x, cy = y;
  for (int64_t j = i; j < d.T; ++j) {  // forward chain: the position after step j is reference j + 1
    const bool ok = warp_step(flow_b + j * me, d, forward_step_length(j, z, i), cx, cy);
    pos[(j + 1) * pos_stride] = cx;
    pos[(j + 1) * pos_stride + 1] = cy;
    if (!ok) return false;
  }
  cx = x;
  cy = y;
  for (int64_t j = i; j >= 0; --j) {  // backward chain: the position after step j is reference j
    const bool ok = warp_step(flow_b + j * me, d, backward_step_length(j, z, i), cx, cy);
    pos[j * pos_stride] = cx;
    pos[j * pos_stride + 1] = cy;
    if (!ok) return false;
  }
  return true;
}

// Linear motion model: the flow of the event's own bin i is sampled once at the event, and
// p_r = p + (r - z) * F_i(p) for every reference r = 0..T. Same masking and return value as warp_event.
template <typename S>
EVDEPTH_HD bool warp_event_linear(const S* flow_b, const Dims& d, S x, S y, S z, int64_t i, S* pos,
                                  int64_t pos_stride) {
  if (!inside(x, y, d)) return false;
  S u, v;
  sample_flow(flow_b + i * map_elems(d), d, cell_of(x, y, d), u, v);
  bool ok = true;
  for (int64_t r = 0; r <= d.T; ++r) {
    const S dz = S(r) - z;
    const S px = x + dz * u, py = y + dz * v;
    pos[r * pos_stride] = px;
    pos[r * pos_stride + 1] = py;
    ok = ok && inside(px, py, d);
  }
  return ok;
}

// Splats one unmasked event of bin i into every reference it contributes to; iwe_bc, iwt_bc point at the
// (b, c) block of the outputs ([r][y][x]).
template <typename S, typename Add>
EVDEPTH_HD void splat_event(S* iwe_bc, S* iwt_bc, const Dims& d, const S* pos, int64_t pos_stride, S z, int64_t i,
                            const Add& add) {
  const S inv_base = S(1) / S(d.base);
  const int64_t pe = plane_elems(d), r1 = last_reference(i, d);
  for (int64_t r = first_reference(i, d); r <= r1; ++r) {
    splat(iwe_bc + r * pe, iwt_bc + r * pe, d, pos[r * pos_stride], pos[r * pos_stride + 1],
          time_weight(r, z, inv_base), add);
  }
}

// Flow gradient of every warp step of one unmasked event: walks both chains in reverse from the farthest
// contributing reference and calls emit(j, gu, gv) once per step j = first_reference .. last_reference - 1
// with d loss / d F_j(p_j) (both halves summed at j == i). giwe_bc, giwt_bc point at the (b, c) block of the
// output gradients ([r][y][x]). Under the linear model only step i is emitted (sum_r (r - z) d loss / d p_r).
template <typename S, typename Emit>
EVDEPTH_HD void event_flow_grads(const S* giwe_bc, const S* giwt_bc, const S* flow_b, const Dims& d, bool linear,
                                 const S* pos, int64_t pos_stride, S x, S y, S z, int64_t i, const Emit& emit) {
  const S inv_base = S(1) / S(d.base);
  const int64_t me = map_elems(d), pe = plane_elems(d);
  const int64_t r0 = first_reference(i, d), r1 = last_reference(i, d);
  if (linear) {
    S gu = S(0), gv = S(0);
    for (int64_t r = r0; r <= r1; ++r) {
      S gx = S(0), gy = S(0);
      splat_position_grad(giwe_bc + r * pe, giwt_bc + r * pe, d, pos[r * pos_stride], pos[r * pos_stride + 1],
                          time_weight(r, z, inv_base), gx, gy);
      gu += (S(r) - z) * gx;
      gv += (S(r) - z) * gy;
    }
    emit(i, gu, gv);
    return;
  }
  S gu_i = S(0), gv_i = S(0);  // step i gets a share from each chain
  S ax = S(0), ay = S(0);
  for (int64_t r = r1; r > i; --r) {  // forward chain: p_r = p_{r-1} + dz F_{r-1}(p_{r-1})
    splat_position_grad(giwe_bc + r * pe, giwt_bc + r * pe, d, pos[r * pos_stride], pos[r * pos_stride + 1],
                        time_weight(r, z, inv_base), ax, ay);
    const int64_t j = r - 1;
    S px, py, gu = S(0), gv = S(0);
    step_source(pos, pos_stride, j, i, x, y, px, py);
    step_adjoint(flow_b + j * me, d, px, py, forward_step_length(j, z, i), j != i, ax, ay, gu, gv);
    if (j == i) {
      gu_i = gu;
      gv_i = gv;
    } else {
      emit(j, gu, gv);
    }
  }
  ax = S(0);
  ay = S(0);
  for (int64_t r = r0; r <= i; ++r) {  // backward chain: q_r = q_{r+1} - dz F_r(q_{r+1})
    splat_position_grad(giwe_bc + r * pe, giwt_bc + r * pe, d, pos[r * pos_stride], pos[r * pos_stride + 1],
                        time_weight(r, z, inv_base), ax, ay);
    S px, py, gu = S(0), gv = S(0);
    step_source(pos, pos_stride, r, i, x, y, px, py);
    step_adjoint(flow_b + r * me, d, px, py, backward_step_length(r, z, i), r != i, ax, ay, gu, gv);
    if (r == i) {
      emit(i, gu_i + gu, gv_i + gv);
    } else {
      emit(r, gu, gv);
    }
  }
}

}  // namespace evdepth
