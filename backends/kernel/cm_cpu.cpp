// C++ CPU driver of the CM warp-and-splat op; the per-event arithmetic is in cm_event.h.
//
// The forward first sorts the events that start inside the image by (bin, band of image rows), a stable
// counting sort in O(N) whose placement also writes the compact per-event arrays, and returns the sort (the
// `order` output, SortState: the sorted event indices, the bin offsets, the compact arrays and the mask) for
// the backward, which neither sorts nor gathers again. In that order the events taking part in a warp step,
// a reference or a flow map form one contiguous range per bin (and per strip of image rows within a bin), so
// every loop below is branch-free over a range, reads compact per-event arrays (x, y, z, plane = batch * 2 +
// polarity: 16 bytes an event) and is vectorised: the warp and adjoint loops by the compiler (gathers for the
// flow and gradient samples), or by hand with row loads in AVX2 builds (cm_cpu_simd.h: GCC's generic tuning
// emulates the gathers), the splat and scatter by hand with AVX-512 or AVX2 where the build targets it
// (cm_cpu_simd.h; the compiler leaves their read-modify-writes scalar). cm_event.h clamps the bilinear cell so
// that masked events read valid memory; their results are discarded. The flows are read in their public
// layout.
//
// Saved positions: the (T+1, N, 2) `positions` output holds, for every reference r, a row of the x and then a
// row of the y of the sorted events (element r * 2N + m and r * 2N + N + m for sorted event m; zero for the
// unused slots m >= M). A masked event keeps whatever its warp computed (its results are discarded: every
// consumer selects by the mask instead of multiplying, so even a non-finite position contributes nothing).
// It is the op's own state for its backward, not a table by event.
//
// Work is split so that every output element is accumulated by exactly one task, in sorted event order:
//   forward  1. warp    — parallel over sorted event ranges; a range is stepped strip by strip of image rows
//                         (kStripRows), and within a strip map by map (all its events through map j before
//                         map j + 1), writing the position rows and the mask;
//            2. splat   — parallel over references r; each task splats every contributing live event into
//                         the planes of reference r of the images, interleaved [b][c][r][y][x][iwe, iwt] (a
//                         cell row is one 16-byte read-modify-write); iwe and iwt are the two halves;
//   backward 1. adjoint — parallel over sorted event ranges; a range is reversed strip by strip, and within
//                         a strip reference by reference, writing each event's flow gradient per warp step,
//                         G[j][m] (2 scalars); it reads
//                         d loss / d iwe and d loss / d iwt planar or interleaved per pixel (AdjointInputs);
//            2. scatter — parallel over flow maps j; each task spreads G[j][m] of every live event over the
//                         four cells of an interleaved [y][x][u, v] map, then copies it to the public layout.
// No per-thread images and no reduction are needed, and the results are bit-identical across runs and
// thread counts by construction: the thread count only decides which task runs where, and every per-event
// loop computes each event alone (the build disables floating-point contraction, so a vectorised loop body
// and its scalar remainder round identically wherever the range boundaries fall). Scratch memory comes from
// a pool kept across calls (no page faults on every call).
#include <torch/extension.h>

#include <ATen/Parallel.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <memory>
#include <mutex>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "cm_cpu_simd.h"
#include "cm_event.h"
#include "cm_loss_cpu.h"

namespace {

using evdepth::Dims;

// Scratch memory reused across calls. A fresh multi-megabyte allocation is returned to the system when freed
// and page-faulted again on first touch at the next call (figures: NOTES.md, step 9); freed blocks are
// therefore kept here (at most kMaxBlocks, the largest) and handed out again. Thread-safe.
class ScratchPool {
 public:
  static ScratchPool& instance() {
    static ScratchPool pool;
    return pool;
  }

  // A block of at least `bytes` bytes; its capacity is returned in `capacity`.
  unsigned char* take(size_t bytes, size_t& capacity) {
    {
      const std::lock_guard<std::mutex> lock(mutex_);
      size_t best = blocks_.size();
      for (size_t k = 0; k < blocks_.size(); ++k) {
        if (blocks_[k].second >= bytes && (best == blocks_.size() || blocks_[k].second < blocks_[best].second)) best = k;
      }
      if (best < blocks_.size()) {
        unsigned char* block = blocks_[best].first.release();
        capacity = blocks_[best].second;
        blocks_.erase(blocks_.begin() + static_cast<std::ptrdiff_t>(best));
        return block;
      }
    }
    capacity = bytes;
    return new unsigned char[bytes];
  }

  void give(unsigned char* block, size_t capacity) {
    const std::lock_guard<std::mutex> lock(mutex_);
    blocks_.emplace_back(std::unique_ptr<unsigned char[]>(block), capacity);
    if (blocks_.size() > kMaxBlocks) {
      auto smallest = std::min_element(blocks_.begin(), blocks_.end(),
                                       [](const auto& a, const auto& b) { return a.second < b.second; });
      blocks_.erase(smallest);
    }
  }

 private:
  static constexpr size_t kMaxBlocks = 16;
  std::mutex mutex_;
  std::vector<std::pair<std::unique_ptr<unsigned char[]>, size_t>> blocks_;
};

// An uninitialised array of n elements from the scratch pool (the phases below write every element they
// later read); returned to the pool when destroyed.
template <typename T>
class Buffer {
 public:
  Buffer() = default;
  explicit Buffer(int64_t n) {
    raw_ = ScratchPool::instance().take(sizeof(T) * static_cast<size_t>(std::max<int64_t>(n, 1)), capacity_);
  }
  Buffer(Buffer&& other) noexcept : raw_(other.raw_), capacity_(other.capacity_) { other.raw_ = nullptr; }
  Buffer& operator=(Buffer&& other) noexcept {
    std::swap(raw_, other.raw_);
    std::swap(capacity_, other.capacity_);
    return *this;
  }
  Buffer(const Buffer&) = delete;
  Buffer& operator=(const Buffer&) = delete;
  ~Buffer() {
    if (raw_ != nullptr) ScratchPool::instance().give(raw_, capacity_);
  }
  T* get() const { return reinterpret_cast<T*>(raw_); }
  T& operator[](int64_t k) const { return get()[k]; }

 private:
  unsigned char* raw_ = nullptr;
  size_t capacity_ = 0;
};

template <typename T>
Buffer<T> buffer(int64_t n) {
  return Buffer<T>(n);
}

void check_inputs(const at::Tensor& xy, const at::Tensor& z, const at::Tensor& bin, const at::Tensor& p,
                  const at::Tensor& batch, const at::Tensor& flows, int64_t base) {
  TORCH_CHECK(flows.dim() == 5 && flows.size(2) == 2, "evdepth::warp_splat: flows must be (B, T, 2, H, W)");
  TORCH_CHECK(flows.scalar_type() == at::kFloat || flows.scalar_type() == at::kDouble,
              "evdepth::warp_splat: flows must be float32 or float64");
  const int64_t n = xy.size(0);
  TORCH_CHECK(xy.dim() == 2 && xy.size(1) == 2, "evdepth::warp_splat: xy must be (N, 2)");
  for (const at::Tensor* t : {&z, &p}) {
    TORCH_CHECK(t->dim() == 1 && t->size(0) == n, "evdepth::warp_splat: z and p must be (N,)");
    TORCH_CHECK(t->scalar_type() == flows.scalar_type(), "evdepth::warp_splat: z, p must match flows' dtype");
  }
  TORCH_CHECK(xy.scalar_type() == flows.scalar_type(), "evdepth::warp_splat: xy must match flows' dtype");
  for (const at::Tensor* t : {&bin, &batch}) {
    TORCH_CHECK(t->dim() == 1 && t->size(0) == n && t->scalar_type() == at::kLong,
                "evdepth::warp_splat: bin and batch must be int64 (N,)");
  }
  TORCH_CHECK(base >= 1, "evdepth::warp_splat: base must be >= 1");
  for (const at::Tensor* t : {&xy, &z, &bin, &p, &batch, &flows}) {
    TORCH_CHECK(t->device().is_cpu() && t->is_contiguous(),
                "evdepth::warp_splat (CPU): inputs must be contiguous CPU tensors");
  }
  // The loops index flows and the interleaved images (two values per pixel) with 32-bit offsets.
  const int64_t images = flows.size(0) * 2 * (flows.size(1) + 1) * flows.size(3) * flows.size(4) * 2;
  TORCH_CHECK(flows.numel() < std::numeric_limits<int32_t>::max() && images < std::numeric_limits<int32_t>::max() &&
                  n < std::numeric_limits<int32_t>::max(),
              "evdepth::warp_splat (CPU): flows, the interleaved images (B, 2, T+1, H, W, 2) and N must each have "
              "fewer than 2^31 elements");
}

// The selected events of one call sorted by bin (stable: original order within a bin), as compact arrays
// that live in the op's `order` output (SortState).
template <typename S>
struct SortedEvents {
  int64_t count = 0;           // M, the selected events
  int64_t pos_stride = 0;      // distance between the position rows of consecutive references
  std::vector<int64_t> begin;  // T + 1 offsets: bin i holds the sorted events begin[i] .. begin[i + 1] - 1
  int32_t* order = nullptr;    // N: original index of sorted event m; from M on, the unselected ones
  S* x = nullptr;              // M (of N slots)
  S* y = nullptr;
  S* z = nullptr;
  int32_t* plane = nullptr;    // M: batch * 2 + c (c = 0 for p < 0, 1 for p > 0)
  uint8_t* alive = nullptr;    // M: 1 while the event is inside at every reference it reaches (the mask)
  // Strips of image rows (kStripRows each, by the row an event starts in): within bin i, the events of strip k
  // are strip_begin[i * (strips + 1) + k] .. strip_begin[i * (strips + 1) + k + 1] - 1 (find_strips).
  int64_t strips = 0;
  std::vector<int64_t> strip_begin;

  int64_t first_of_bins(int64_t lo) const { return begin[static_cast<size_t>(lo)]; }
  int64_t end_of_bins(int64_t hi) const { return begin[static_cast<size_t>(hi + 1)]; }
  int64_t first_of_strip(int64_t i, int64_t k) const { return strip_begin[static_cast<size_t>(i * (strips + 1) + k)]; }
};

// The layout of the op's `order` output, int32 words, whose size depends on N, T and the scalar type only (so
// that the fake kernel in ops.py can give it; keep the two in step): the N sorted event indices (unselected
// events last), the T + 1 bin offsets, then the sorted events' compact arrays x, y, z (N scalars each), plane
// (N int32) and the mask (N bytes), each starting on a 64-byte boundary; the first M slots of each are used
// (the rest are zero). The forward writes it, and the backward reads it back instead of sorting or gathering.
template <typename S>
struct SortState {
  int64_t n, T;
  static int64_t padded(int64_t words) { return (words + 15) / 16 * 16; }
  int64_t scalar_words() const { return padded(n * static_cast<int64_t>(sizeof(S) / sizeof(int32_t))); }
  int64_t x() const { return padded(n + T + 1); }
  int64_t y() const { return x() + scalar_words(); }
  int64_t z() const { return y() + scalar_words(); }
  int64_t plane() const { return z() + scalar_words(); }
  int64_t alive() const { return plane() + padded(n); }
  int64_t words() const { return alive() + padded((n + 3) / 4); }

  // Points s's arrays into `state` (words() int32 words, 64-byte aligned).
  void attach(SortedEvents<S>& s, int32_t* state) const {
    s.order = state;
    s.x = reinterpret_cast<S*>(state + x());
    s.y = reinterpret_cast<S*>(state + y());
    s.z = reinterpret_cast<S*>(state + z());
    s.plane = state + plane();
    s.alive = reinterpret_cast<uint8_t*>(state + alive());
  }
  // Zeros in the unused slots (from M on) and the padding of every part (a deterministic output).
  void clear_unused(const SortedEvents<S>& s) const {
    int32_t* state = s.order;
    const auto zero = [](void* from, int32_t* to) {
      std::memset(from, 0, static_cast<size_t>(reinterpret_cast<char*>(to) - static_cast<char*>(from)));
    };
    zero(state + n + T + 1, state + x());
    zero(s.x + s.count, state + y());
    zero(s.y + s.count, state + z());
    zero(s.z + s.count, state + plane());
    zero(s.plane + s.count, state + alive());
    zero(s.alive + s.count, state + words());
  }
};

// Rows per band of the secondary sort key: within a bin, events are ordered by the band of image rows they
// start in (then in their input order), so that consecutive events sample nearby flow and gradient pixels
// (flows move events by a few pixels per bin, so the bands stay roughly coherent at every reference).
// This speeds up the warp and the adjoint against time order (figures: NOTES.md, step 12).
constexpr int64_t kSortBandRows = 4;

// Most chunks of the parallel counting sort (each has a histogram of T * bands counters).
constexpr int64_t kMaxSortChunks = 64;

// Rows per strip (a multiple of kSortBandRows) of the warp's and the adjoint's strip-major order: a task runs
// all its passes (maps, references) over the events that start in one strip of image rows before the next
// strip, bin by bin within a pass. A pass then touches one band of rows of its image (a few tens of KB, not a
// whole plane once per bin), and the strip's per-event arrays stay in cache from one pass to the next (16 rows
// of 128 columns at 10k events per bin: about 6k events and 250 KB a task per pass; NOTES.md, step 38). Every
// event is still computed alone, so the order changes no value.
constexpr int64_t kStripRows = 4 * kSortBandRows;

// The row band of an event at (x, y): its bilinear cell's top row / kSortBandRows (the sort's secondary key).
template <typename S>
int64_t band_of(S x, S y, const Dims& d) {
  return evdepth::cell_of(x, y, d).y0 / kSortBandRows;
}

// Sets s.strips and s.strip_begin from the sorted events (bins set; within a bin, sorted by band): a binary
// search per (bin, strip) boundary.
template <typename S>
void find_strips(SortedEvents<S>& s, const Dims& d) {
  const int64_t bands = (d.H - 2) / kSortBandRows + 1, bands_per_strip = kStripRows / kSortBandRows;
  s.strips = (bands + bands_per_strip - 1) / bands_per_strip;
  s.strip_begin.resize(static_cast<size_t>(d.T * (s.strips + 1)));
  const S* x = s.x;
  const S* y = s.y;
  for (int64_t i = 0; i < d.T; ++i) {
    int64_t* first = s.strip_begin.data() + i * (s.strips + 1);
    int64_t lo = s.first_of_bins(i);
    const int64_t hi = s.end_of_bins(i);
    for (int64_t k = 0; k < s.strips; ++k) {
      // The first event of the bin at or after lo whose strip is >= k.
      int64_t a = lo, b = hi;
      while (a < b) {
        const int64_t mid = a + (b - a) / 2;
        if (band_of(x[mid], y[mid], d) >= k * bands_per_strip) {
          b = mid;
        } else {
          a = mid + 1;
        }
      }
      first[k] = lo = a;
    }
    first[s.strips] = hi;
  }
}

// Compact per-event arrays (x, y, z, plane) of the sorted events, written where the events are placed.
template <typename S>
struct EventWriter {
  const S* xy;
  const S* z;
  const S* p;
  const int64_t* batch;
  S* __restrict x;
  S* __restrict y;
  S* __restrict zs;
  int32_t* __restrict plane;

  EventWriter(const SortedEvents<S>& s, const at::Tensor& xy_, const at::Tensor& z_, const at::Tensor& p_,
              const at::Tensor& batch_)
      : xy(xy_.data_ptr<S>()),
        z(z_.data_ptr<S>()),
        p(p_.data_ptr<S>()),
        batch(batch_.data_ptr<int64_t>()),
        x(s.x),
        y(s.y),
        zs(s.z),
        plane(s.plane) {}
  // Sorted event m is input event e.
  void store(int64_t m, int64_t e) const {
    x[m] = xy[2 * e];
    y[m] = xy[2 * e + 1];
    zs[m] = z[e];
    plane[m] = static_cast<int32_t>(batch[e] * 2 + (p[e] > S(0) ? 1 : 0));
  }
};

// Sorts the events that start inside the image (the others contribute nothing) by (bin, row band), stably,
// into `state` (SortState: the sorted indices, the bin offsets begin[0..T] and the compact arrays; the mask
// is left to the warp). Also the memory-safety check of the raw indexing below (the Python layer gives the
// user-facing messages); it rides on the key pass.
template <typename S>
SortedEvents<S> sort_by_bin(const at::Tensor& xy, const at::Tensor& z, const at::Tensor& p, const at::Tensor& bin,
                            const at::Tensor& batch, const Dims& d, int64_t B, int64_t grain, int32_t* state) {
  const int64_t n = xy.size(0), T = d.T;
  const S* xy_p = xy.data_ptr<S>();
  const int64_t* bin_p = bin.data_ptr<int64_t>();
  const int64_t* batch_p = batch.data_ptr<int64_t>();
  const int64_t bands = (d.H - 2) / kSortBandRows + 1, buckets = T * bands;  // bucket `buckets`: unselected
  // A parallel stable counting sort over chunks of at least `grain` events, at most kMaxSortChunks of them (the
  // result does not depend on the chunking): 1. keys (a branch-free loop, vectorised) and per-chunk
  // histograms, 2. each (bucket, chunk) pair's first slot, 3. placement.
  grain = std::max(grain, (n + kMaxSortChunks - 1) / kMaxSortChunks);
  const int64_t chunks = std::max<int64_t>(1, (n + grain - 1) / grain), K = buckets + 1;
  auto key_buffer = buffer<int32_t>(n);
  int32_t* __restrict key = key_buffer.get();
  std::vector<int64_t> slot(static_cast<size_t>(chunks * K), 0);  // [chunk][bucket]
  std::vector<uint8_t> chunk_ok(static_cast<size_t>(2 * chunks), 1);
  const int32_t bands32 = static_cast<int32_t>(bands), unselected = static_cast<int32_t>(buckets);
  at::parallel_for(0, chunks, 1, [&](int64_t c0, int64_t c1) {
    for (int64_t c = c0; c < c1; ++c) {
      const int64_t e0 = c * grain, e1 = std::min(n, (c + 1) * grain);
      int bad_bin = 0, bad_batch = 0;
#pragma omp simd reduction(| : bad_bin, bad_batch)
      for (int64_t e = e0; e < e1; ++e) {
        const int64_t i = bin_p[e], b = batch_p[e];
        const S x = xy_p[2 * e], y = xy_p[2 * e + 1];
        const bool bin_ok = (i >= 0) & (i < T);
        bad_bin |= !bin_ok;
        bad_batch |= !((b >= 0) & (b < B));
        const int32_t band = static_cast<int32_t>(band_of(x, y, d));
        key[e] = (bin_ok & evdepth::inside(x, y, d)) ? static_cast<int32_t>(i) * bands32 + band : unselected;
      }
      int64_t* hist = slot.data() + c * K;
      for (int64_t e = e0; e < e1; ++e) hist[key[e]] += 1;
      chunk_ok[static_cast<size_t>(2 * c)] = !bad_bin;
      chunk_ok[static_cast<size_t>(2 * c + 1)] = !bad_batch;
    }
  });
  for (int64_t c = 0; c < chunks; ++c) {
    TORCH_CHECK(chunk_ok[static_cast<size_t>(2 * c)], "evdepth::warp_splat: bin index outside [0, ", T, ")");
  }
  for (int64_t c = 0; c < chunks; ++c) {
    TORCH_CHECK(chunk_ok[static_cast<size_t>(2 * c + 1)], "evdepth::warp_splat: batch index outside [0, ", B, ")");
  }
  SortedEvents<S> s;
  s.begin.resize(static_cast<size_t>(T + 1));
  int64_t running = 0;
  for (int64_t k = 0; k < K; ++k) {
    if (k % bands == 0 && k / bands <= T) s.begin[static_cast<size_t>(k / bands)] = running;
    for (int64_t c = 0; c < chunks; ++c) {
      const int64_t count = slot[static_cast<size_t>(c * K + k)];
      slot[static_cast<size_t>(c * K + k)] = running;
      running += count;
    }
  }
  s.count = s.begin[static_cast<size_t>(T)];
  SortState<S>{n, T}.attach(s, state);
  int32_t* order = s.order;
  for (int64_t i = 0; i <= T; ++i) order[n + i] = static_cast<int32_t>(s.begin[static_cast<size_t>(i)]);
  // Placement, which also writes the selected events' compact arrays (sequential reads, scattered writes).
  at::parallel_for(0, chunks, 1, [&](int64_t c0, int64_t c1) {
    const EventWriter<S> events(s, xy, z, p, batch);  // a task's own copy: its pointers stay in registers
    int32_t* __restrict sorted = order;
    for (int64_t c = c0; c < c1; ++c) {
      int64_t* next = slot.data() + c * K;
      for (int64_t e = c * grain; e < std::min(n, (c + 1) * grain); ++e) {
        const int32_t k = key[e];
        const int64_t m = next[k]++;
        sorted[m] = static_cast<int32_t>(e);
        if (k < unselected) events.store(m, e);
      }
    }
  });
  find_strips(s, d);
  return s;
}

// The forward's sorted events from its `order` output (SortState). Memory safety: the bin offsets and the
// planes (which index the images and gradients) are checked; positions are clamped into the image anyway.
template <typename S>
SortedEvents<S> saved_sort(const at::Tensor& order, int64_t n, const Dims& d, int64_t B, int64_t grain) {
  const int64_t T = d.T;
  const SortState<S> layout{n, T};
  TORCH_CHECK(order.dim() == 1 && order.size(0) == layout.words() && order.scalar_type() == at::kInt &&
                  order.is_contiguous() && order.device().is_cpu() &&
                  reinterpret_cast<uintptr_t>(order.data_ptr()) % 64 == 0,
              "evdepth::warp_splat_backward: order must be the forward's contiguous, 64-byte aligned int32 (",
              layout.words(), ",) output");
  SortedEvents<S> s;
  layout.attach(s, order.data_ptr<int32_t>());
  s.begin.resize(static_cast<size_t>(T + 1));
  for (int64_t i = 0; i <= T; ++i) {
    const int64_t b = s.order[n + i];
    TORCH_CHECK(b >= (i == 0 ? 0 : s.begin[static_cast<size_t>(i - 1)]) && b <= n && (i > 0 || b == 0),
                "evdepth::warp_splat_backward: `order` is not the forward's sort of these events (bin offsets)");
    s.begin[static_cast<size_t>(i)] = b;
  }
  s.count = s.begin[static_cast<size_t>(T)];
  std::atomic<bool> ok{true};
  at::parallel_for(0, s.count, grain, [&](int64_t m0, int64_t m1) {
    bool range_ok = true;
    for (int64_t m = m0; m < m1; ++m) range_ok &= s.plane[m] >= 0 && s.plane[m] < 2 * B;
    if (!range_ok) ok = false;
  });
  TORCH_CHECK(ok, "evdepth::warp_splat_backward: `order` is not the forward's sort of these events");
  find_strips(s, d);
  return s;
}

// Calls f(i, a, b) for every bin i in [lo, hi] (clipped to [0, T - 1]) with its sorted events [a, b) that lie
// in [m0, m1), skipping empty ones: all of the bin's events, or with strip >= 0 only those of that strip of
// image rows (kStripRows).
template <typename S, typename F>
void for_bins(const SortedEvents<S>& ev, int64_t T, int64_t lo, int64_t hi, int64_t m0, int64_t m1, const F& f,
              int64_t strip = -1) {
  lo = std::max<int64_t>(lo, 0);
  hi = std::min<int64_t>(hi, T - 1);
  for (int64_t i = lo; i <= hi; ++i) {
    const int64_t first = strip < 0 ? ev.first_of_bins(i) : ev.first_of_strip(i, strip);
    const int64_t end = strip < 0 ? ev.end_of_bins(i) : ev.first_of_strip(i, strip + 1);
    const int64_t a = std::max(m0, first), b = std::min(m1, end);
    if (a < b) f(i, a, b);
  }
}

// 32-bit offsets of the four corners of a bilinear cell in a plane of row length W with `width` scalars per
// pixel, relative to the plane's start.
template <typename S>
inline int32_t corner_offset(const evdepth::Cell<S>& c, int32_t W, int32_t width) {
  return (c.y0 * W + c.x0) * width;
}

// Warp steps of the sorted events [a, b) through one flow map: p <- p + s F(p) from the source rows (sx, sy)
// to the output rows (ox, oy), with step length s = len - z[m] if START (the event's first, fractional
// step; the source rows are then the events themselves), else s = len; alive[m] is cleared when an event
// leaves the image. flow points at map j of batch element 0; an event's own map is plane[m] / 2 * batch_stride
// further. Dims is taken by value: a local the loop's stores cannot alias, so the loop vectorises.
template <bool START, typename S>
void warp_steps(const S* __restrict flow, int32_t batch_stride, const int32_t* __restrict plane, const Dims d,
                const S* __restrict sx, const S* __restrict sy, const S* __restrict z, S len, S* __restrict ox,
                S* __restrict oy, uint8_t* __restrict alive, int64_t a, int64_t b) {
  const int32_t W = static_cast<int32_t>(d.W);
  const S* __restrict flow_v = flow + evdepth::plane_elems(d);
#if EVDEPTH_SIMD_SAMPLE_LOOPS
  if constexpr (std::is_same_v<S, float>) {
    a = evdepth::simd::warp_events<START>(flow, batch_stride, plane, d, sx, sy, z, len, ox, oy, alive, a, b);
  }
#endif
#pragma omp simd
  for (int64_t m = a; m < b; ++m) {
    const S x = sx[m], y = sy[m];
    const evdepth::Cell<S> c = evdepth::cell_of(x, y, d);
    const int32_t o = (plane[m] >> 1) * batch_stride + corner_offset(c, W, 1);
    const S u = evdepth::bilinear(c, flow[o], flow[o + 1], flow[o + W], flow[o + W + 1]);
    const S v = evdepth::bilinear(c, flow_v[o], flow_v[o + 1], flow_v[o + W], flow_v[o + W + 1]);
    const S s = START ? len - z[m] : len;
    const S nx = x + s * u, ny = y + s * v;
    ox[m] = nx;
    oy[m] = ny;
    alive[m] = static_cast<uint8_t>(alive[m] & static_cast<uint8_t>(evdepth::inside(nx, ny, d)));
  }
}

// Positions of the sorted events [m0, m1) at every reference, rows px[r * M + m], py[r * M + m]; alive[m].
template <typename S>
void warp_range(const SortedEvents<S>& ev, const S* flow, const Dims& d, bool linear, int64_t m0, int64_t m1,
                S* px, S* py, uint8_t* alive) {
  const int64_t T = d.T, me = evdepth::map_elems(d), PS = ev.pos_stride;
  const int32_t bs = static_cast<int32_t>(T * me);
  const S* z = ev.z;
  std::fill(alive + m0, alive + m1, uint8_t(1));  // sorted events start inside
  if (linear) {
    // p_r = p + (r - z) F_i(p): the sample is a "step" of length 0 from the event; then one row per reference.
    for_bins(ev, T, 0, T - 1, m0, m1, [&](int64_t i, int64_t a, int64_t b) {
      std::vector<S> fu(static_cast<size_t>(b - a)), fv(static_cast<size_t>(b - a));
      S* fu_p = fu.data() - a;
      S* fv_p = fv.data() - a;
      const S* map = flow + i * me;
      const S* map_v = map + evdepth::plane_elems(d);
      const int32_t W = static_cast<int32_t>(d.W);
      const int32_t* plane = ev.plane;
      const S* x = ev.x;
      const S* y = ev.y;
#pragma omp simd
      for (int64_t m = a; m < b; ++m) {
        const evdepth::Cell<S> c = evdepth::cell_of(x[m], y[m], d);
        const int32_t o = (plane[m] >> 1) * bs + corner_offset(c, W, 1);
        fu_p[m] = evdepth::bilinear(c, map[o], map[o + 1], map[o + W], map[o + W + 1]);
        fv_p[m] = evdepth::bilinear(c, map_v[o], map_v[o + 1], map_v[o + W], map_v[o + W + 1]);
      }
      for (int64_t r = 0; r <= T; ++r) {
        S* __restrict qx = px + r * PS;
        S* __restrict qy = py + r * PS;
#pragma omp simd
        for (int64_t m = a; m < b; ++m) {
          const S dz = S(r) - z[m];
          const S nx = x[m] + dz * fu_p[m], ny = y[m] + dz * fv_p[m];
          qx[m] = nx;
          qy[m] = ny;
          alive[m] = static_cast<uint8_t>(alive[m] & static_cast<uint8_t>(evdepth::inside(nx, ny, d)));
        }
      }
    });
    return;
  }
  const S* x = ev.x;
  const S* y = ev.y;
  const int32_t* plane = ev.plane;
  for (int64_t k = 0; k < ev.strips; ++k) {  // strip by strip (kStripRows)
    for (int64_t j = 0; j < T; ++j) {  // forward chain: step j takes reference j (or the event) to j + 1
      const S* map = flow + j * me;
      S* ox = px + (j + 1) * PS;
      S* oy = py + (j + 1) * PS;
      for_bins(ev, T, 0, j, m0, m1, [&](int64_t i, int64_t a, int64_t b) {
        if (i == j) {  // events of bin j start: fractional step from the event
          warp_steps<true>(map, bs, plane, d, x, y, z, S(j + 1), ox, oy, alive, a, b);
        } else {  // events of earlier bins continue from reference j
          warp_steps<false>(map, bs, plane, d, px + j * PS, py + j * PS, z, S(1), ox, oy, alive, a, b);
        }
      }, k);
    }
    for (int64_t j = T - 1; j >= 0; --j) {  // backward chain: step j takes reference j + 1 (or the event) to j
      const S* map = flow + j * me;
      S* ox = px + j * PS;
      S* oy = py + j * PS;
      for_bins(ev, T, j, T - 1, m0, m1, [&](int64_t i, int64_t a, int64_t b) {
        if (i == j) {
          warp_steps<true>(map, bs, plane, d, x, y, z, S(j), ox, oy, alive, a, b);
        } else {  // events of later bins continue from reference j + 1
          warp_steps<false>(map, bs, plane, d, px + (j + 1) * PS, py + (j + 1) * PS, z, S(-1), ox, oy, alive, a, b);
        }
      }, k);
    }
  }
}

// Splats every live sorted event that contributes to reference r into the iwe and iwt planes (b, c, r) of
// every batch element b and polarity c, in the op's images: one (B, 2, R, H, W, 2) tensor [b][c][r][y][x][iwe,
// iwt] (the public iwe and iwt are its two halves). Interleaved, the two corners of a cell row are four
// adjacent scalars: one vector read-modify-write instead of four scalar ones in two planes. The planes of
// reference r are zeroed here.
template <typename S>
void splat_reference(const SortedEvents<S>& ev, const Dims& d, int64_t num_batch, int64_t r, const S* px,
                     const S* py, const uint8_t* alive, S* images) {
  const int64_t pe = evdepth::plane_elems(d), R = d.T + 1, PS = ev.pos_stride;
  // Plane (b, c) of reference r starts at images + (bc * R + r) * 2 pe: base r * 2 pe, stride R * 2 pe.
  S* __restrict planes = images + r * 2 * pe;
  const int32_t ps = static_cast<int32_t>(R * 2 * pe);
  for (int64_t bc = 0; bc < 2 * num_batch; ++bc) std::fill_n(planes + bc * ps, 2 * pe, S(0));
  const S inv_base = S(1) / S(d.base);
  const S* qx = px + r * PS;
  const S* qy = py + r * PS;
  const S* z = ev.z;
  const int32_t* plane = ev.plane;
  const int32_t W = static_cast<int32_t>(d.W), rs = 2 * W;
  // Bins i with i - base + 1 <= r <= i + base.
  const int64_t a = ev.first_of_bins(std::max<int64_t>(0, r - d.base));
  const int64_t b = ev.end_of_bins(std::min<int64_t>(d.T - 1, r + d.base - 1));
  // Branch-free over masked events: their (clamped) cells are read and +0 is added (x + 0 == x for these sums,
  // which start at +0); their weights are selected away, so any position of theirs, even a non-finite one,
  // contributes nothing.
  int64_t m = a;
#if EVDEPTH_SIMD_LOOPS
  if constexpr (std::is_same_v<S, float>) {
    m = evdepth::simd::splat_events(planes, qx, qy, z, plane, alive, d, r, inv_base, ps, m, b);
  }
#endif
  for (; m < b; ++m) {
    const evdepth::Cell<S> c = evdepth::cell_of(qx[m], qy[m], d);
    const bool keep = alive[m] != 0;
    const S tw = evdepth::time_weight(r, z[m], inv_base);
    const S w00 = keep ? c.w00 : S(0), w10 = keep ? c.w10 : S(0), w01 = keep ? c.w01 : S(0), w11 = keep ? c.w11 : S(0);
    S* __restrict q = planes + plane[m] * ps + corner_offset(c, W, 2);
    q[0] += w00;
    q[1] += w00 * tw;
    q[2] += w10;
    q[3] += w10 * tw;
    q[rs] += w01;
    q[rs + 1] += w01 * tw;
    q[rs + 2] += w11;
    q[rs + 3] += w11 * tw;
  }
}

// The read-only state of the adjoint loops. The splat gradients are read in one of two layouts, the adjoint
// loops' template parameter GS (elements per pixel): planar (GS = 1, the public layout of each) or interleaved
// per pixel (GS = 2, [b][c][r][y][x][iwe, iwt] as the compiled CM loss's backward writes them: giwt = giwe + 1),
// pixel o of the (b, c, r) planes at giwe[GS * o] and giwt[GS * o]. The values read and the arithmetic on them
// are the same in both, so are the results, bit for bit.
template <typename S>
struct AdjointInputs {
  const SortedEvents<S>& ev;
  const S* flow;   // [b][j][k][y][x], the public layout (k = 0: u, 1: v)
  const S* giwe;   // d loss / d iwe
  const S* giwt;   // d loss / d iwt
  const S* px;     // positions rows [r][m]
  const S* py;
  Dims d;
};

// d loss / d (position at reference r) of one sorted event at (qx, qy) with time z in plane `plane`: the
// bilinear-splat gradient of d/d iwe + w_r(z) d/d iwt over its cell (docs/design.md §3.5). Shared by both adjoint
// loops; inlined there, so they still vectorise. ps: elements per (b, c) plane stack, ro: offset of reference r
// (both in pixels); GS: the gradients' layout (AdjointInputs).
template <int GS, typename S>
inline void splat_position_gradient(const S* __restrict giwe, const S* __restrict giwt, const Dims& d, S qx, S qy,
                                    S z, int32_t plane, int64_t r, int32_t ps, int32_t ro, S inv_base, S& dx, S& dy) {
  const int32_t W = static_cast<int32_t>(d.W);
  const evdepth::Cell<S> c = evdepth::cell_of(qx, qy, d);
  const int32_t o = GS * (plane * ps + ro + corner_offset(c, W, 1)), x1 = GS, y1 = GS * W;
  const S tw = evdepth::time_weight(r, z, inv_base);
  evdepth::bilinear_gradient(c, giwe[o] + tw * giwt[o], giwe[o + x1] + tw * giwt[o + x1],
                             giwe[o + y1] + tw * giwt[o + y1], giwe[o + y1 + x1] + tw * giwt[o + y1 + x1], dx, dy);
}

// One reversed reference of the adjoint for the sorted events [a, b) (ax, ay indexed by m): the splat
// gradient at reference r is added to the adjoint, then warp step j is undone, whose flow gradient is stored
// in (gu, gv) (added to it if accumulate). START: step j is the event's first (its sample is at the event, its
// length len - z[m], the chain ends: no propagation); otherwise the step has length len and its sample is at
// the source rows (sx, sy). GS: the gradients' layout (AdjointInputs).
template <bool START, bool ACCUMULATE, int GS, typename S>
void adjoint_steps(const AdjointInputs<S>& in, int64_t r, int64_t j, const S* __restrict sx, const S* __restrict sy,
                   S len, S* __restrict ax, S* __restrict ay, S* __restrict gu, S* __restrict gv, int64_t a,
                   int64_t b) {
  const Dims& d = in.d;
  const int64_t PS = in.ev.pos_stride, pe = evdepth::plane_elems(d), R = d.T + 1;
  const S inv_base = S(1) / S(d.base);
  const int32_t W = static_cast<int32_t>(d.W), ps = static_cast<int32_t>(R * pe);
  const int32_t ro = static_cast<int32_t>(r * pe), bs = static_cast<int32_t>(d.T * evdepth::map_elems(d));
  const S* __restrict qx = in.px + r * PS;
  const S* __restrict qy = in.py + r * PS;
  const S* __restrict giwe = in.giwe;
  const S* __restrict giwt = in.giwt;
  const S* __restrict map = in.flow + j * evdepth::map_elems(d);
  const S* __restrict map_v = map + pe;
  const S* __restrict z = in.ev.z;
  const int32_t* __restrict plane = in.ev.plane;
#if EVDEPTH_SIMD_SAMPLE_LOOPS
  if constexpr (std::is_same_v<S, float>) {
    a = evdepth::simd::adjoint_events<START, ACCUMULATE, GS>(giwe, giwt, d, ps, ro, r, inv_base, qx, qy, z, plane, map,
                                                              bs, sx, sy, len, ax, ay, gu, gv, a, b);
  }
#endif
#pragma omp simd
  for (int64_t m = a; m < b; ++m) {
    S dx, dy;
    splat_position_gradient<GS>(giwe, giwt, d, qx[m], qy[m], z[m], plane[m], r, ps, ro, inv_base, dx, dy);
    S x = ax[m] + dx, y = ay[m] + dy;
    const S s = START ? len - z[m] : len;
    const S u = s * x, v = s * y;
    if (ACCUMULATE) {
      gu[m] += u;
      gv[m] += v;
    } else {
      gu[m] = u;
      gv[m] = v;
    }
    if (!START) {
      const evdepth::Cell<S> f = evdepth::cell_of(sx[m], sy[m], d);
      const int32_t q = (plane[m] >> 1) * bs + corner_offset(f, W, 1);
      S dudx, dudy, dvdx, dvdy;
      evdepth::bilinear_gradient(f, map[q], map[q + 1], map[q + W], map[q + W + 1], dudx, dudy);
      evdepth::bilinear_gradient(f, map_v[q], map_v[q + 1], map_v[q + W], map_v[q + W + 1], dvdx, dvdy);
      evdepth::propagate_adjoint(s, dudx, dudy, dvdx, dvdy, x, y);
    }
    ax[m] = x;
    ay[m] = y;
  }
}

// Linear model: adds (r - z) times the splat gradient at reference r to (ax, ay) for the sorted events [a, b).
template <int GS, typename S>
void linear_adjoint(const AdjointInputs<S>& in, int64_t r, S* __restrict ax, S* __restrict ay, int64_t a, int64_t b) {
  const Dims& d = in.d;
  const int64_t PS = in.ev.pos_stride, pe = evdepth::plane_elems(d), R = d.T + 1;
  const S inv_base = S(1) / S(d.base);
  const int32_t ps = static_cast<int32_t>(R * pe), ro = static_cast<int32_t>(r * pe);
  const S* __restrict qx = in.px + r * PS;
  const S* __restrict qy = in.py + r * PS;
  const S* __restrict giwe = in.giwe;
  const S* __restrict giwt = in.giwt;
  const S* __restrict z = in.ev.z;
  const int32_t* __restrict plane = in.ev.plane;
#pragma omp simd
  for (int64_t m = a; m < b; ++m) {
    S dx, dy;
    splat_position_gradient<GS>(giwe, giwt, d, qx[m], qy[m], z[m], plane[m], r, ps, ro, inv_base, dx, dy);
    const S dz = S(r) - z[m];
    ax[m] += dz * dx;
    ay[m] += dz * dy;
  }
}

// Flow gradients G (rows gu[j * M + m], gv[j * M + m]) of every active warp step of the sorted live events
// [m0, m1); this is the loop order of evdepth::event_flow_grads with events innermost. GS: the gradients' layout.
template <int GS, typename S>
void adjoint_range(const AdjointInputs<S>& in, bool linear, int64_t m0, int64_t m1, S* gu, S* gv) {
  const Dims& d = in.d;
  const SortedEvents<S>& ev = in.ev;
  const int64_t M = ev.count, T = d.T, PS = ev.pos_stride;
  std::vector<S> adjoint(static_cast<size_t>(2 * (m1 - m0)), S(0));
  S* ax = adjoint.data() - m0;  // d loss / d (x, y) of sorted event m at the current reference
  S* ay = adjoint.data() + (m1 - m0) - m0;
  if (linear) {
    for (int64_t r = 0; r <= T; ++r) {
      for_bins(ev, T, r - d.base, r + d.base - 1, m0, m1,
               [&](int64_t, int64_t a, int64_t b) { linear_adjoint<GS>(in, r, ax, ay, a, b); });
    }
    for_bins(ev, T, 0, T - 1, m0, m1, [&](int64_t i, int64_t a, int64_t b) {
      std::copy(ax + a, ax + b, gu + i * M + a);
      std::copy(ay + a, ay + b, gv + i * M + a);
    });
    return;
  }
  const auto zero_adjoint = [&](int64_t k) {
    for_bins(ev, T, 0, T - 1, m0, m1, [&](int64_t, int64_t a, int64_t b) {
      std::fill(ax + a, ax + b, S(0));
      std::fill(ay + a, ay + b, S(0));
    }, k);
  };
  for (int64_t k = 0; k < ev.strips; ++k) {  // strip by strip (kStripRows)
    // Forward chain, reversed: reference r (bins i with i < r <= i + base) receives its splat gradient, then
    // step j = r - 1 is undone.
    for (int64_t r = T; r >= 1; --r) {
      const int64_t j = r - 1;
      S* g_u = gu + j * M;
      S* g_v = gv + j * M;
      for_bins(ev, T, r - d.base, j, m0, m1, [&](int64_t i, int64_t a, int64_t b) {
        if (i == j) {
          adjoint_steps<true, false, GS>(in, r, j, ev.x, ev.y, S(j + 1), ax, ay, g_u, g_v, a, b);
        } else {
          adjoint_steps<false, false, GS>(in, r, j, in.px + j * PS, in.py + j * PS, S(1), ax, ay, g_u, g_v, a, b);
        }
      }, k);
    }
    zero_adjoint(k);
    // Backward chain, reversed: reference r (bins i with r <= i < r + base) receives its splat gradient, then
    // step r is undone; step i adds to the forward chain's share in G.
    for (int64_t r = 0; r < T; ++r) {
      S* g_u = gu + r * M;
      S* g_v = gv + r * M;
      for_bins(ev, T, r, r + d.base - 1, m0, m1, [&](int64_t i, int64_t a, int64_t b) {
        if (i == r) {
          adjoint_steps<true, true, GS>(in, r, r, ev.x, ev.y, S(r), ax, ay, g_u, g_v, a, b);
        } else {
          adjoint_steps<false, false, GS>(in, r, r, in.px + (r + 1) * PS, in.py + (r + 1) * PS, S(-1), ax, ay, g_u,
                                          g_v, a, b);
        }
      }, k);
    }
  }
}

// Spreads G[j][m] of every sorted live event with an active step j over the four cells of the flow gradient
// planes (b, j, u) and (b, j, v) of every batch element b. Accumulates into `scratch`, B interleaved maps
// [b][y][x][u, v] (zeroed here; the layout of the flows, so a cell row is one vector read-modify-write), then
// copies them out to the public layout.
template <typename S>
void scatter_map(const SortedEvents<S>& ev, const Dims& d, int64_t num_batch, bool linear, int64_t j, const S* px,
                 const S* py, const uint8_t* alive, const S* gu, const S* gv, S* scratch, S* grad) {
  const int64_t pe = evdepth::plane_elems(d), M = ev.count, T = d.T, PS = ev.pos_stride;
  std::fill_n(scratch, num_batch * 2 * pe, S(0));
  const int32_t W = static_cast<int32_t>(d.W), ms = static_cast<int32_t>(2 * pe), rs = 2 * W;
  const S* g_u = gu + j * M;
  const S* g_v = gv + j * M;
  const int32_t* plane = ev.plane;
  // Active steps: j == i under the linear model; i - base + 1 <= j <= i + base - 1 under the iterative one.
  const int64_t lo = linear ? j : j - d.base + 1, hi = linear ? j : j + d.base - 1;
  for_bins(ev, T, lo, hi, 0, M, [&](int64_t i, int64_t a, int64_t b) {
    // The step's sample point: the event (j == i), reference j (forward chain) or j + 1 (backward chain).
    const S* sx = i == j ? ev.x : px + (j > i ? j : j + 1) * PS;
    const S* sy = i == j ? ev.y : py + (j > i ? j : j + 1) * PS;
    int64_t m = a;
#if EVDEPTH_SIMD_LOOPS
    if constexpr (std::is_same_v<S, float>) {
      m = evdepth::simd::scatter_events(scratch, sx, sy, g_u, g_v, plane, alive, d, ms, m, b);
    }
#endif
    for (; m < b; ++m) {
      if (!alive[m]) continue;
      const evdepth::Cell<S> c = evdepth::cell_of(sx[m], sy[m], d);
      S* __restrict q = scratch + (plane[m] >> 1) * ms + corner_offset(c, W, 2);
      const S fu = g_u[m], fv = g_v[m];
      q[0] += c.w00 * fu;
      q[1] += c.w00 * fv;
      q[2] += c.w10 * fu;
      q[3] += c.w10 * fv;
      q[rs] += c.w01 * fu;
      q[rs + 1] += c.w01 * fv;
      q[rs + 2] += c.w11 * fu;
      q[rs + 3] += c.w11 * fv;
    }
  });
  for (int64_t b = 0; b < num_batch; ++b) {
    const S* __restrict q = scratch + b * ms;
    S* __restrict u = grad + (b * T + j) * 2 * pe;
    S* __restrict v = u + pe;
    for (int64_t k = 0; k < pe; ++k) {
      u[k] = q[2 * k];
      v[k] = q[2 * k + 1];
    }
  }
}

// Forward: returns (iwe, iwt, positions, valid, order) — iwe, iwt (B, 2, T+1, H, W), the two halves of one
// (B, 2, T+1, H, W, 2) tensor (splat_reference: the splat's own layout, so no copy); positions (T+1, N, 2),
// the rows of the file comment; valid (N,) bool (false: masked, or outside at the start); order (int32,
// SortState), the sort (sort_by_bin) with the compact arrays and the mask, for the backward.
std::vector<at::Tensor> warp_splat_forward(const at::Tensor& xy, const at::Tensor& z, const at::Tensor& bin,
                                           const at::Tensor& p, const at::Tensor& batch, const at::Tensor& flows,
                                           int64_t base, int64_t grain, bool linear) {
  check_inputs(xy, z, bin, p, batch, flows, base);
  TORCH_CHECK(grain >= 1, "evdepth::warp_splat: grain must be >= 1");
  const int64_t B = flows.size(0), T = flows.size(1), H = flows.size(3), W = flows.size(4), R = T + 1;
  const int64_t n = xy.size(0);
  const Dims d{T, H, W, base};
  auto positions = at::empty({R, n, 2}, flows.options());
  auto valid = at::empty({n}, flows.options().dtype(at::kBool));
  auto images = at::empty({B, 2, R, H, W, 2}, flows.options());  // [..., 0]: iwe, [..., 1]: iwt
  at::Tensor order;
  AT_DISPATCH_FLOATING_TYPES(flows.scalar_type(), "evdepth_warp_splat_forward_cpu", [&] {
    using S = scalar_t;
    const SortState<S> layout{n, T};
    order = at::empty({layout.words()}, flows.options().dtype(at::kInt));  // the allocator aligns to 64 bytes
    SortedEvents<S> ev = sort_by_bin<S>(xy, z, p, bin, batch, d, B, grain, order.data_ptr<int32_t>());
    const int64_t M = ev.count;
    ev.pos_stride = 2 * n;
    S* px = positions.data_ptr<S>();  // position rows (file comment)
    S* py = px + n;
    uint8_t* alive = ev.alive;
    const S* flow_p = flows.data_ptr<S>();
    bool* valid_p = valid.data_ptr<bool>();
    at::parallel_for(0, M, grain, [&](int64_t m0, int64_t m1) {
      warp_range(ev, flow_p, d, linear, m0, m1, px, py, alive);
    });
    S* images_p = images.data_ptr<S>();
    // One task per reference r, and task R: the mask in the public event order and zeros in the unused
    // slots m >= M of the positions and of the sort's arrays (a deterministic output). With the tasks split
    // evenly over the threads, task R goes to the last thread, which has fewer references when R does not
    // divide evenly (T + 1 = 11 on two threads: 6 and 5 + task R), instead of running on its own, partly
    // serial, before the splat. Small calls stay on the calling thread: waking the pool would cost more than
    // the work.
    at::parallel_for(0, R + 1, n >= grain ? 1 : R + 1, [&](int64_t r0, int64_t r1) {
      for (int64_t r = r0; r < r1; ++r) {
        if (r < R) {
          splat_reference(ev, d, B, r, px, py, alive, images_p);
          continue;
        }
        for (int64_t m = 0; m < n; ++m) valid_p[ev.order[m]] = m < M && alive[m];
        for (int64_t q = 0; q < R; ++q) {
          std::fill(px + q * 2 * n + M, px + q * 2 * n + n, S(0));
          std::fill(py + q * 2 * n + M, py + q * 2 * n + n, S(0));
        }
        layout.clear_unused(ev);
      }
    });
  });
  return {images.select(-1, 0), images.select(-1, 1), positions, valid, order};
}

// The backward's checks of every input but the splat gradients (the two entries below check those).
void check_backward_inputs(const at::Tensor& xy, const at::Tensor& z, const at::Tensor& bin, const at::Tensor& p,
                           const at::Tensor& batch, const at::Tensor& flows, const at::Tensor& positions,
                           const at::Tensor& valid, int64_t base, int64_t grain) {
  check_inputs(xy, z, bin, p, batch, flows, base);
  TORCH_CHECK(grain >= 1, "evdepth::warp_splat_backward: grain must be >= 1");
  const int64_t R = flows.size(1) + 1, n = xy.size(0);
  TORCH_CHECK(positions.sizes() == at::IntArrayRef({R, n, 2}) && positions.is_contiguous() &&
                  positions.scalar_type() == flows.scalar_type() && valid.sizes() == at::IntArrayRef({n}) &&
                  valid.scalar_type() == at::kBool && valid.is_contiguous(),
              "evdepth::warp_splat_backward: positions (T+1, N, 2) of flows' dtype and valid (N,) bool expected");
}

// d loss / d flows from the splat gradients `grad_iwe`, `grad_iwt` of layout GS (AdjointInputs), the inputs
// checked; n events. The events themselves are read from the forward's sort (`order`), not from the inputs.
template <int GS>
at::Tensor flow_gradient(const at::Tensor& grad_iwe, const at::Tensor& grad_iwt, int64_t n, const at::Tensor& flows,
                         const at::Tensor& positions, const at::Tensor& order, int64_t base, int64_t grain,
                         bool linear) {
  const int64_t B = flows.size(0), T = flows.size(1), H = flows.size(3), W = flows.size(4);
  const Dims d{T, H, W, base};
  auto grad_flows = at::empty({B, T, 2, H, W}, flows.options());
  AT_DISPATCH_FLOATING_TYPES(flows.scalar_type(), "evdepth_warp_splat_backward_cpu", [&] {
    using S = scalar_t;
    // The forward's sort (with its compact arrays and mask) and its position rows.
    SortedEvents<S> ev = saved_sort<S>(order, n, d, B, grain);
    const int64_t M = ev.count;
    ev.pos_stride = 2 * n;
    const S* px = positions.data_ptr<S>();
    const S* py = px + n;
    // Per-step flow gradients G[j][m] of sorted live event m; only the active steps are written and read.
    auto gu = buffer<S>(T * M);
    auto gv = buffer<S>(T * M);
    const S* giwe = grad_iwe.data_ptr<S>();  // interleaved (GS = 2): giwt is giwe + 1
    const S* giwt = grad_iwt.data_ptr<S>();
    const AdjointInputs<S> in{ev, flows.data_ptr<S>(), giwe, giwt, px, py, d};
    at::parallel_for(0, M, grain,
                     [&](int64_t m0, int64_t m1) { adjoint_range<GS>(in, linear, m0, m1, gu.get(), gv.get()); });
    S* g_p = grad_flows.data_ptr<S>();
    at::parallel_for(0, T, M >= grain ? 1 : T, [&](int64_t j0, int64_t j1) {
      auto scratch = buffer<S>(B * 2 * H * W);
      for (int64_t j = j0; j < j1; ++j) {
        scatter_map(ev, d, B, linear, j, px, py, ev.alive, gu.get(), gv.get(), scratch.get(), g_p);
      }
    });
  });
  return grad_flows;
}

// Backward: d loss / d flows (B, T, 2, H, W) from d loss / d iwe and d loss / d iwt (B, 2, T+1, H, W), both
// contiguous or the two halves of one (B, 2, T+1, H, W, 2) tensor, as the compiled CM loss's backward returns
// them (evdepth_loss::image_layout): the same result in either layout, bit for bit. The events' inputs are
// checked for shape (the CUDA op's interface) but read from the forward's sort, and `valid` from its mask.
at::Tensor warp_splat_backward(const at::Tensor& grad_iwe, const at::Tensor& grad_iwt, const at::Tensor& xy,
                               const at::Tensor& z, const at::Tensor& bin, const at::Tensor& p,
                               const at::Tensor& batch, const at::Tensor& flows, const at::Tensor& positions,
                               const at::Tensor& valid, const at::Tensor& order, int64_t base, int64_t grain,
                               bool linear) {
  check_backward_inputs(xy, z, bin, p, batch, flows, positions, valid, base, grain);
  const int64_t B = flows.size(0), R = flows.size(1) + 1, H = flows.size(3), W = flows.size(4);
  TORCH_CHECK(grad_iwe.sizes() == at::IntArrayRef({B, 2, R, H, W}) && grad_iwe.scalar_type() == flows.scalar_type(),
              "evdepth::warp_splat_backward: gradients must be (B, 2, T+1, H, W) of flows' dtype");
  const int64_t n = xy.size(0);
  if (evdepth_loss::image_layout(grad_iwe, grad_iwt, "evdepth::warp_splat_backward") == 2) {
    return flow_gradient<2>(grad_iwe, grad_iwt, n, flows, positions, order, base, grain, linear);
  }
  return flow_gradient<1>(grad_iwe, grad_iwt, n, flows, positions, order, base, grain, linear);
}

// Whether the events [e0, e1) pass the conditions of evdepth.backends.inputs.validate_cm_inputs: batch in
// [0, B), bin in [0, T), bin <= z <= bin + 1, xy finite, p finite and nonzero.
template <typename S>
bool events_range_valid(const S* xy, const S* z, const S* p, const int64_t* bin, const int64_t* batch,
                        int64_t num_batch, int64_t num_bins, int64_t e0, int64_t e1) {
  int good = 1;
#pragma omp simd reduction(& : good)
  for (int64_t e = e0; e < e1; ++e) {
    const int64_t i = bin[e], b = batch[e];
    // The bin bounds as floats via int32: the same values as S(i), S(i + 1) wherever the bin passes its range
    // check (T < 2^31 for any flows that fit in memory), and the event fails that check otherwise. int64 ->
    // float has no AVX2 instruction (AVX-512DQ has one), so converting the int64 left this loop scalar in AVX2
    // builds (NOTES.md, step 30).
    const S lo = S(static_cast<int32_t>(i)), hi = S(static_cast<int32_t>(i + 1));
    const S x = xy[2 * e], y = xy[2 * e + 1], t = z[e], q = p[e];
    good &= static_cast<int>((b >= 0) & (b < num_batch) & (i >= 0) & (i < num_bins) & (t >= lo) & (t <= hi) &
                             std::isfinite(x) & std::isfinite(y) & std::isfinite(q) & (q != S(0)));
  }
  return good != 0;
}

// One pass over the per-event values (parallel over blocks of `grain` events): true if every event passes
// events_range_valid (the caller reruns the shared validation, which names the first bad value, only if not).
bool events_valid(const at::Tensor& xy, const at::Tensor& z, const at::Tensor& bin, const at::Tensor& p,
                  const at::Tensor& batch, int64_t num_batch, int64_t num_bins, int64_t grain) {
  const int64_t n = xy.size(0);
  TORCH_CHECK(grain >= 1, "evdepth::events_valid: grain must be >= 1");
  TORCH_CHECK(xy.dim() == 2 && xy.size(1) == 2 && z.dim() == 1 && z.size(0) == n && p.dim() == 1 &&
                  p.size(0) == n && bin.dim() == 1 && bin.size(0) == n && batch.dim() == 1 && batch.size(0) == n,
              "evdepth::events_valid: xy (N, 2), z, p, bin, batch (N,) expected");
  TORCH_CHECK(z.scalar_type() == xy.scalar_type() && p.scalar_type() == xy.scalar_type() &&
                  bin.scalar_type() == at::kLong && batch.scalar_type() == at::kLong,
              "evdepth::events_valid: xy, z, p of one floating dtype and int64 bin, batch expected");
  for (const at::Tensor* t : {&xy, &z, &bin, &p, &batch}) {
    TORCH_CHECK(t->device().is_cpu() && t->is_contiguous(), "evdepth::events_valid: contiguous CPU tensors expected");
  }
  const int64_t chunks = std::max<int64_t>(1, (n + grain - 1) / grain);
  std::vector<uint8_t> chunk_ok(static_cast<size_t>(chunks), 1);
  AT_DISPATCH_FLOATING_TYPES(xy.scalar_type(), "evdepth_events_valid_cpu", [&] {
    using S = scalar_t;
    at::parallel_for(0, chunks, 1, [&](int64_t c0, int64_t c1) {
      for (int64_t c = c0; c < c1; ++c) {
        chunk_ok[static_cast<size_t>(c)] = static_cast<uint8_t>(
            events_range_valid(xy.data_ptr<S>(), z.data_ptr<S>(), p.data_ptr<S>(), bin.data_ptr<int64_t>(),
                               batch.data_ptr<int64_t>(), num_batch, num_bins, c * grain, std::min(n, (c + 1) * grain)));
      }
    });
  });
  return std::all_of(chunk_ok.begin(), chunk_ok.end(), [](uint8_t g) { return g != 0; });
}

}  // namespace

PYBIND11_MODULE(TORCH_EXTENSION_NAME, m) {
  m.doc() = "evdepth CM warp-and-splat, C++ CPU op (docs/design.md §3)";
  m.def("forward", &warp_splat_forward, "warp and splat: (iwe, iwt, positions, valid, order)");
  m.def("backward", &warp_splat_backward,
        "d loss / d flows from d loss / d iwe and d loss / d iwt (planar, or interleaved per pixel)");
  m.def("events_valid", &events_valid, "whether every event's values pass the checks of validate_cm_inputs");
  m.def("cm_loss_forward", &evdepth_loss::cm_loss_forward,
        "CM loss: (loss per reference (B, T+1), or its mean if `mean`, count + eps)");
  m.def("cm_loss_backward", &evdepth_loss::cm_loss_backward,
        "d loss / d iwe and d loss / d iwt interleaved per pixel (B, 2, T+1, H, W, 2)");
  m.def("isa", [] { return std::string(EVDEPTH_SIMD_ISA); },
        "the vector variant of the splat and scatter compiled in: avx512, avx2 or scalar (cm_cpu_simd.h)");
}
