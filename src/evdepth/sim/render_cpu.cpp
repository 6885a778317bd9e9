// Compiled renderer of the synthetic world (sim/compiled_render.py): the numpy Renderer.render's whole
// per-sample chain, one grid row at a time in the cache.
//
// For every sample of the ray grid: the camera ray (X, Y, 1) turned into the world, the exit from the room
// (seen from inside), the nearest yawed box and pole (poles end at their top), the surface id, the texture
// coordinates on that surface (poles: the mirrored angle around the axis), |cos| of the incidence, the
// footprint and mip level, the trilinear sample of the mip atlas, the intensity and, per pixel (the mean of
// its s x s samples in linear intensity), the log intensity.
//
// Agreement with numpy. The arithmetic follows the numpy code operation by operation, in the same precision
// (float32, and float64 where numpy promotes: the per-obstacle constants and the pole's angle mapping), with
// numpy's NaN rules of minimum / maximum and the same tie rules (the first of equal room exits, the earlier
// obstacle at equal depth); the build disables floating-point contraction. Ray casting therefore gives the
// same depth and surface ids bit for bit. The bilinear taps reproduce OpenCV's remap of float images
// (INTER_LINEAR: two lerps along x, one along y, each a fused multiply-add, as OpenCV 5 computes them).
// Only exp, log and log2 differ: numpy's own SIMD routines and the polynomials below (Cephes' expf and
// logf, within about 1 ulp) round differently, by at most 4.2e-7 in log intensity in the tests.
//
// Speed. A grid row is cast in branch-free loops the compiler vectorises (AVX-512 or AVX2 under
// -march=native): the room, then each obstacle over the columns of its screen rectangle (the conservative
// rectangles of scene.py's _screen_rectangles), then the shading: surface attributes broadcast over each run
// of one surface along the row, the atlas taps gathered (two adjacent texels per 64-bit load). The few pole
// samples get their float64 angle mapping in a scalar pass. Rows are shared out
// dynamically among at::parallel_for tasks (torch's intra-op threads); every sample is computed alone, so
// the results do not depend on the thread count.
#include <torch/extension.h>

#include <ATen/Parallel.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <vector>

namespace {

// numpy's minimum / maximum: NaN propagates from either argument.
// (Written with isunordered, which GCC 12 vectorises also when nested; isnan and a != a are not.)
inline float np_min(float a, float b) { return std::isunordered(a, b) ? a + b : (a < b ? a : b); }
inline float np_max(float a, float b) { return std::isunordered(a, b) ? a + b : (a > b ? a : b); }

// numpy's float64 remainder (np.mod): the result has the sign of the divisor.
inline double np_mod(double a, double b) {
  double mod = std::fmod(a, b);
  if (mod != 0.0) {
    if ((b < 0) != (mod < 0)) mod += b;
  } else {
    mod = std::copysign(0.0, b);
  }
  return mod;
}

inline float bits_to_float(int32_t i) {
  float f;
  std::memcpy(&f, &i, sizeof f);
  return f;
}
inline int32_t float_to_bits(float f) {
  int32_t i;
  std::memcpy(&i, &f, sizeof i);
  return i;
}

// The float in the low / high 32 bits of a 64-bit word (two adjacent floats loaded as one, little-endian).
inline float low_float(uint64_t pair) { return bits_to_float(static_cast<int32_t>(static_cast<uint32_t>(pair))); }
inline float high_float(uint64_t pair) { return bits_to_float(static_cast<int32_t>(static_cast<uint32_t>(pair >> 32))); }

// 2^n for integer n in [-126, 127].
inline float exp2_int(int32_t n) { return bits_to_float((n + 127) << 23); }

// exp(x) for x < 87 (Cephes expf): x = n ln2 + r, |r| <= ln2 / 2, a degree-6 polynomial in r. Below -87
// it returns exp(-87) (about 1.6e-38; numpy: smaller or 0), so that 2^n stays a normal number.
inline float exp_poly(float x) {
  x = std::max(x, -87.0f);
  const float n = std::floor(x * 1.44269504088896341f + 0.5f);
  float r = x - n * 0.693359375f;
  r = r - n * -2.12194440e-4f;
  const float z = r * r;
  float p = 1.9875691500e-4f;
  p = p * r + 1.3981999507e-3f;
  p = p * r + 8.3334519073e-3f;
  p = p * r + 4.1665795894e-2f;
  p = p * r + 1.6666665459e-1f;
  p = p * r + 5.0000001201e-1f;
  p = p * z + r + 1.0f;
  return p * exp2_int(static_cast<int32_t>(n));
}

// For a positive normal x: x = 2^e (1 + m) with m in [sqrt(1/2) - 1, sqrt(2) - 1); returns log(1 + m)
// (Cephes logf's polynomial) and sets e.
inline float log1p_mantissa(float x, float& e) {
  const int32_t bits = float_to_bits(x);
  int32_t exponent = ((bits >> 23) & 0xff) - 126;
  float m = bits_to_float((bits & 0x007fffff) | 0x3f000000);  // in [0.5, 1)
  const int32_t small = int32_t(m < 0.707106781186547524f);
  exponent -= small;
  m = small ? (m + m) - 1.0f : m - 1.0f;
  const float z = m * m;
  float y = 7.0376836292e-2f;
  y = y * m - 1.1514610310e-1f;
  y = y * m + 1.1676998740e-1f;
  y = y * m - 1.2420140846e-1f;
  y = y * m + 1.4249322787e-1f;
  y = y * m - 1.6668057665e-1f;
  y = y * m + 2.0000714765e-1f;
  y = y * m - 2.4999993993e-1f;
  y = y * m + 3.3333331174e-1f;
  y = y * m * z - 0.5f * z;
  e = static_cast<float>(exponent);
  return m + y;
}

// Natural logarithm of a positive normal x (Cephes logf).
inline float log_poly(float x) {
  float e;
  const float l = log1p_mantissa(x, e);
  return (l + e * -2.12194440e-4f) + e * 0.693359375f;
}

// Base-2 logarithm of a positive normal x.
inline float log2_poly(float x) {
  float e;
  const float l = log1p_mantissa(x, e);
  return l * 1.44269504088896341f + e;
}

// Camera-plane clip of the screen rectangles [m] (scene.py's _NEAR).
constexpr double kNear = 1e-3;
constexpr int kSurfaceColumns = 13;

struct Rect {
  int r0 = 0, r1 = 0, c0 = 0, c1 = 0;  // grid rows [r0, r1) and columns [c0, c1); empty if not seen
};

// Per-pose constants of one box, in its own (yawed) frame.
struct BoxPose {
  float cf, sf;        // float32 cos and sin of the yaw
  float lo[3], hi[3];  // -h - o and h - o per box axis (float64 rounded to float32, as numpy)
  int32_t first_face;  // surface id of its face 0
  Rect rect;
};

// Per-pose constants of one pole.
struct PolePose {
  float ox, oy, cc;  // camera xy relative to the axis, |o|^2 - r^2
  bool capped;       // top below the room's ceiling
  float top;         // z of the top [m]
  int32_t id;
  Rect rect;
};

// Scratch rows of one task (one grid row of samples each).
struct RowBuffers {
  explicit RowBuffers(size_t n)
      : dx(n), dy(n), dz(n), depth(n), s(n), t(n), cos(n), albedo(n), gain(n), intensity(n), sum(n), sid(n) {}
  std::vector<float> dx, dy, dz, depth, s, t, cos, albedo, gain, intensity, sum;
  std::vector<int32_t> sid;
};

class CompiledScene {
 public:
  CompiledScene(torch::Tensor X, torch::Tensor Y, torch::Tensor room, torch::Tensor box_centre,
                torch::Tensor box_half, torch::Tensor box_cos_sin, torch::Tensor pole_centre,
                torch::Tensor pole_radius, torch::Tensor pole_top, torch::Tensor pole_map,
                torch::Tensor corners, torch::Tensor surface_table, torch::Tensor atlas,
                torch::Tensor level_columns, int64_t texture_size, int64_t height, int64_t width,
                int64_t supersample, double footprint_scale, double log_contrast, double log_eps,
                double lod_bias, double min_cos, double texel)
      : X_(to_vector<float>(X)),
        Y_(to_vector<float>(Y)),
        room_(to_vector<double>(room)),
        box_centre_(to_vector<double>(box_centre)),
        box_half_(to_vector<double>(box_half)),
        box_cos_sin_(to_vector<double>(box_cos_sin)),
        pole_centre_(to_vector<double>(pole_centre)),
        pole_radius_(to_vector<double>(pole_radius)),
        pole_top_(to_vector<double>(pole_top)),
        pole_map_(to_vector<double>(pole_map)),
        corners_(to_vector<double>(corners)),
        table_(to_vector<float>(surface_table)),
        atlas_(to_vector<float>(atlas)),
        atlas_rows_(static_cast<int32_t>(atlas.size(0))),
        atlas_cols_(static_cast<int32_t>(atlas.size(1))),
        texture_size_(static_cast<float>(texture_size)),
        inv_size_(static_cast<float>(1.0 / static_cast<double>(texture_size))),
        n_levels_(static_cast<int32_t>(level_columns.size(0))),
        height_(height),
        width_(width),
        k_(supersample),
        n_boxes_(box_centre.size(0)),
        n_poles_(pole_centre.size(0)),
        first_pole_(static_cast<int32_t>(6 + 6 * box_centre.size(0))),
        footprint_scale_(static_cast<float>(footprint_scale)),
        log_contrast_(static_cast<float>(log_contrast)),
        log_eps_(static_cast<float>(log_eps)),
        lod_bias_(static_cast<float>(lod_bias)),
        min_cos_(static_cast<float>(min_cos)),
        texel_(static_cast<float>(texel)) {
    TORCH_CHECK(static_cast<int64_t>(X_.size()) == width * supersample, "X must hold s W samples");
    TORCH_CHECK(static_cast<int64_t>(Y_.size()) == height * supersample, "Y must hold s H samples");
    TORCH_CHECK(surface_table.dim() == 2 && surface_table.size(1) == kSurfaceColumns,
                "surface_table must be (n_surfaces, 13)");
    TORCH_CHECK(surface_table.size(0) == first_pole_ + n_poles_, "surface_table: one row per surface");
    TORCH_CHECK(n_levels_ >= 2, "the mip pyramid needs at least two levels");
    TORCH_CHECK(corners.size(0) == n_boxes_ + n_poles_, "corners: one bounding box per obstacle");
    TORCH_CHECK(atlas.numel() < std::numeric_limits<int32_t>::max(), "atlas too large for int32 indices");
    for (float x : to_vector<float>(level_columns)) offset_half_.push_back(x - 0.5f);
    for (int a = 0; a < 3; ++a) half_[a] = static_cast<float>(room_[a] / 2);
  }

  // Render at camera-to-world `pose` (4, 4) float64: (log_intensity (H, W) float64, depth (sH, sW) float32,
  // surface (sH, sW) int64, world ray directions dx, dy, dz (sH, sW) float32).
  std::vector<torch::Tensor> render(torch::Tensor pose) const {
    TORCH_CHECK(pose.dtype() == torch::kFloat64 && pose.dim() == 2 && pose.size(0) == 4 && pose.size(1) == 4,
                "pose must be a (4, 4) float64 tensor");
    auto P = pose.contiguous();
    const double* p = P.data_ptr<double>();
    Camera cam;
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) {
        cam.rot[i][j] = p[i * 4 + j];
        cam.R[i][j] = static_cast<float>(cam.rot[i][j]);
      }
      cam.org[i] = p[i * 4 + 3];
      cam.o[i] = static_cast<float>(cam.org[i]);
      cam.gap[i] = half_[i] - cam.o[i];
    }
    std::vector<BoxPose> boxes(n_boxes_);
    std::vector<PolePose> poles(n_poles_);
    for (int64_t b = 0; b < n_boxes_; ++b) boxes[b] = box_pose(b, cam, screen_rect(b, cam));
    for (int64_t q = 0; q < n_poles_; ++q) poles[q] = pole_pose(q, cam, screen_rect(n_boxes_ + q, cam));

    const int64_t rows = height_ * k_, cols = width_ * k_;
    auto f32 = torch::TensorOptions().dtype(torch::kFloat32);
    auto log_intensity = torch::empty({height_, width_}, torch::TensorOptions().dtype(torch::kFloat64));
    auto depth = torch::empty({rows, cols}, f32);
    auto surface = torch::empty({rows, cols}, torch::TensorOptions().dtype(torch::kInt64));
    auto dx = torch::empty({rows, cols}, f32), dy = torch::empty({rows, cols}, f32),
         dz = torch::empty({rows, cols}, f32);
    const Out out{log_intensity.data_ptr<double>(), depth.data_ptr<float>(), surface.data_ptr<int64_t>(),
                  dx.data_ptr<float>(), dy.data_ptr<float>(), dz.data_ptr<float>()};
    // One task per thread; each takes the next output row until none is left, so that a thread slowed
    // down (sharing its core) does fewer rows.
    const int64_t tasks = std::max<int64_t>(1, std::min<int64_t>(at::get_num_threads(), height_));
    std::atomic<int64_t> next_row{0};
    at::parallel_for(0, tasks, 1, [&](int64_t begin, int64_t end) {
      RowBuffers buf(static_cast<size_t>(cols));
      for (int64_t task = begin; task < end; ++task)
        for (int64_t i = next_row++; i < height_; i = next_row++) render_row(i, cam, boxes, poles, buf, out);
    });
    return {log_intensity, depth, surface, dx, dy, dz};
  }

 private:
  struct Camera {
    double rot[3][3], org[3];  // float64 pose (screen rectangles)
    float R[3][3], o[3];       // float32 pose (ray casting, as numpy's astype(float32))
    float gap[3];              // room half extent minus origin, per axis
  };

  struct Out {
    double* log_intensity;
    float* depth;
    int64_t* surface;
    float *dx, *dy, *dz;
  };

  template <typename T>
  static std::vector<T> to_vector(const torch::Tensor& t) {
    auto c = t.contiguous();
    TORCH_CHECK(c.scalar_type() == c10::CppTypeToScalarType<T>::value, "unexpected dtype ", c.scalar_type());
    const T* p = c.data_ptr<T>();
    return std::vector<T>(p, p + c.numel());
  }

  // First grid index whose coordinate is >= v (numpy.searchsorted, side "left").
  static int search(const std::vector<float>& grid, double v) {
    return static_cast<int>(std::lower_bound(grid.begin(), grid.end(), v,
                                             [](float g, double x) { return static_cast<double>(g) < x; }) -
                            grid.begin());
  }

  // The grid rectangle obstacle n's bounding box can cover (scene.py's _screen_rectangles): the projections
  // of its corners in front of the plane z = kNear and of the points where its edges cross that plane, one
  // sample wider on every side.
  Rect screen_rect(int64_t n, const Camera& cam) const {
    double pts[8][3];
    for (int k = 0; k < 8; ++k) {
      const double* corner = &corners_[(n * 8 + k) * 3];
      for (int j = 0; j < 3; ++j) {
        double acc = 0.0;
        for (int i = 0; i < 3; ++i) acc += (corner[i] - cam.org[i]) * cam.rot[i][j];
        pts[k][j] = acc;
      }
    }
    double x_min = std::numeric_limits<double>::infinity(), x_max = -x_min, y_min = x_min, y_max = -x_min;
    bool seen = false;
    auto add = [&](double x, double y, double z) {
      x_min = std::min(x_min, x / z);
      x_max = std::max(x_max, x / z);
      y_min = std::min(y_min, y / z);
      y_max = std::max(y_max, y / z);
      seen = true;
    };
    for (int k = 0; k < 8; ++k)
      if (pts[k][2] > kNear) add(pts[k][0], pts[k][1], pts[k][2]);
    for (int a = 0; a < 8; ++a) {
      for (int bit = 1; bit <= 4; bit <<= 1) {
        if (a & bit) continue;
        const double* s = pts[a];
        const double* e = pts[a | bit];
        if ((s[2] > kNear) == (e[2] > kNear)) continue;
        const double u = (kNear - s[2]) / (e[2] - s[2]);
        add(s[0] + u * (e[0] - s[0]), s[1] + u * (e[1] - s[1]), s[2] + u * (e[2] - s[2]));
      }
    }
    Rect rect;
    if (!seen) return rect;
    const int rows = static_cast<int>(Y_.size()), cols = static_cast<int>(X_.size());
    rect.c0 = std::max(search(X_, x_min) - 1, 0);
    rect.c1 = std::min(search(X_, x_max) + 1, cols);
    rect.r0 = std::max(search(Y_, y_min) - 1, 0);
    rect.r1 = std::min(search(Y_, y_max) + 1, rows);
    if (rect.r1 <= rect.r0 || rect.c1 <= rect.c0) rect = Rect{};
    return rect;
  }

  BoxPose box_pose(int64_t b, const Camera& cam, Rect rect) const {
    BoxPose box;
    const double c = box_cos_sin_[b * 2], s = box_cos_sin_[b * 2 + 1];
    float rel[3];
    for (int a = 0; a < 3; ++a) rel[a] = cam.o[a] - static_cast<float>(box_centre_[b * 3 + a]);
    const double origin[3] = {c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1], static_cast<double>(rel[2])};
    for (int a = 0; a < 3; ++a) {
      const double h = box_half_[b * 3 + a];
      box.lo[a] = static_cast<float>(-h - origin[a]);
      box.hi[a] = static_cast<float>(h - origin[a]);
    }
    box.cf = static_cast<float>(c);
    box.sf = static_cast<float>(s);
    box.first_face = static_cast<int32_t>(6 + 6 * b);
    box.rect = rect;
    return box;
  }

  PolePose pole_pose(int64_t q, const Camera& cam, Rect rect) const {
    PolePose pole;
    const double r = pole_radius_[q];
    pole.ox = static_cast<float>(static_cast<double>(cam.o[0]) - pole_centre_[q * 2]);
    pole.oy = static_cast<float>(static_cast<double>(cam.o[1]) - pole_centre_[q * 2 + 1]);
    pole.cc = static_cast<float>(static_cast<double>(pole.ox * pole.ox + pole.oy * pole.oy) - r * r);
    pole.capped = pole_top_[q] < room_[2];
    pole.top = static_cast<float>(pole_top_[q]);
    pole.id = first_pole_ + static_cast<int32_t>(q);
    pole.rect = rect;
    return pole;
  }

  // One output row i: its s sample rows cast, shaded and averaged, then the log intensity.
  void render_row(int64_t i, const Camera& cam, const std::vector<BoxPose>& boxes,
                  const std::vector<PolePose>& poles, RowBuffers& buf, const Out& out) const {
    const int n = static_cast<int>(X_.size());
    for (int64_t a = 0; a < k_; ++a) {
      const int r = static_cast<int>(i * k_ + a);
      cast_row(r, cam, boxes, poles, buf);
      shade_row(r, cam, buf);
      const int64_t at = static_cast<int64_t>(r) * n;
      float* __restrict sum = buf.sum.data();
      const float* __restrict intensity = buf.intensity.data();
      // The mean of a pixel's s x s samples: summed here, divided by s^2 below (numpy's mean, whose
      // summation order may differ by an ulp).
      if (k_ == 1) {
        std::copy(intensity, intensity + width_, sum);
      } else {
        for (int j = 0; j < width_; ++j) {
          for (int64_t b = 0; b < k_; ++b) {
            const float v = intensity[j * k_ + b];
            sum[j] = (a == 0 && b == 0) ? v : sum[j] + v;
          }
        }
      }
      std::copy(buf.depth.begin(), buf.depth.end(), out.depth + at);
      std::copy(buf.dx.begin(), buf.dx.end(), out.dx + at);
      std::copy(buf.dy.begin(), buf.dy.end(), out.dy + at);
      std::copy(buf.dz.begin(), buf.dz.end(), out.dz + at);
      std::copy(buf.sid.begin(), buf.sid.end(), out.surface + at);
    }
    const float count = static_cast<float>(k_ * k_);
    double* __restrict log_intensity = out.log_intensity + i * width_;
    const float* __restrict sum = buf.sum.data();
#pragma omp simd
    for (int j = 0; j < width_; ++j) {
      const float mean = k_ > 1 ? sum[j] / count : sum[j];
      log_intensity[j] = static_cast<double>(log_poly(mean + log_eps_));
    }
  }

  // Grid row r: ray directions, the room's exit, then every obstacle over its rectangle's columns.
  void cast_row(int r, const Camera& cam, const std::vector<BoxPose>& boxes,
                const std::vector<PolePose>& poles, RowBuffers& buf) const {
    const int n = static_cast<int>(X_.size());
    const float Y = Y_[r];
    const float* __restrict Xs = X_.data();
    float* __restrict dx = buf.dx.data();
    float* __restrict dy = buf.dy.data();
    float* __restrict dz = buf.dz.data();
    float* __restrict depth = buf.depth.data();
    int32_t* __restrict sid = buf.sid.data();
    const float(&R)[3][3] = cam.R;
    const float h0 = half_[0], h1 = half_[1], h2 = half_[2];
    const float g0 = cam.gap[0], g1 = cam.gap[1], g2 = cam.gap[2];
#pragma omp simd
    for (int c = 0; c < n; ++c) {
      const float X = Xs[c];
      const float x = (R[0][0] * X + R[0][2]) + R[0][1] * Y;
      const float y = (R[1][0] * X + R[1][2]) + R[1][1] * Y;
      const float z = (R[2][0] * X + R[2][2]) + R[2][1] * Y;
      // Room seen from inside: the exit plane of each axis; copysign keeps a zero direction's +inf.
      const float tx = (std::copysign(h0, x) + g0) / x;
      const float ty = (std::copysign(h1, y) + g1) / y;
      const float tz = (std::copysign(h2, z) + g2) / z;
      const float t = np_min(np_min(tx, ty), tz);
      const int32_t is_x = int32_t(tx == t);
      const int32_t is_y = int32_t(ty == t) & (1 - is_x);
      const int32_t is_z = 1 - (is_x | is_y);
      const int32_t up = (is_x & int32_t(x > 0)) | (is_y & int32_t(y > 0)) | (is_z & int32_t(z > 0));
      dx[c] = x;
      dy[c] = y;
      dz[c] = z;
      depth[c] = t;
      sid[c] = 2 * is_y + 4 * is_z + up;
    }
    for (const BoxPose& box : boxes) {
      if (r < box.rect.r0 || r >= box.rect.r1) continue;
      const float cf = box.cf, sf = box.sf, nsf = -box.sf;
      const float lo0 = box.lo[0], lo1 = box.lo[1], lo2 = box.lo[2];
      const float hi0 = box.hi[0], hi1 = box.hi[1], hi2 = box.hi[2];
      const int32_t face0 = box.first_face;
#pragma omp simd
      for (int c = box.rect.c0; c < box.rect.c1; ++c) {
        const float lx = cf * dx[c] + sf * dy[c];
        const float ly = nsf * dx[c] + cf * dy[c];
        const float lz = dz[c];
        const float ix = 1.0f / lx, iy = 1.0f / ly, iz = 1.0f / lz;
        const float ax = lo0 * ix, bx = hi0 * ix, ay = lo1 * iy, by = hi1 * iy, az = lo2 * iz, bz = hi2 * iz;
        const float ex = np_min(ax, bx), ey = np_min(ay, by), ez = np_min(az, bz);
        const float t_in = np_max(np_max(ex, ey), ez);
        const float t_out = np_min(np_min(np_max(ax, bx), np_max(ay, by)), np_max(az, bz));
        const int32_t hit = int32_t(t_in <= t_out) & int32_t(t_in > 0) & int32_t(t_in < depth[c]);
        const int32_t on_x = int32_t(ex == t_in);
        const int32_t on_y = int32_t(ey == t_in) & (1 - on_x);
        const int32_t on_z = 1 - (on_x | on_y);
        // Entering through the face at -h when the ray runs up the axis, at +h (side 1) otherwise.
        const int32_t down = (on_x & int32_t(lx < 0)) | (on_y & int32_t(ly < 0)) | (on_z & int32_t(lz < 0));
        const int32_t face = face0 + 2 * on_y + 4 * on_z + down;
        depth[c] = hit ? t_in : depth[c];
        sid[c] = hit ? face : sid[c];
      }
    }
    const float oz = cam.o[2];
    for (const PolePose& pole : poles) {
      if (r < pole.rect.r0 || r >= pole.rect.r1) continue;
      const float ox = pole.ox, oy = pole.oy, cc = pole.cc, top = pole.top;
      const int32_t uncapped = pole.capped ? 0 : 1;
      const int32_t id = pole.id;
#pragma omp simd
      for (int c = pole.rect.c0; c < pole.rect.c1; ++c) {
        const float a = dx[c] * dx[c] + dy[c] * dy[c];
        const float half_b = ox * dx[c] + oy * dy[c];
        const float disc = half_b * half_b - a * cc;
        const float t = (-half_b - std::sqrt(np_max(disc, 0.0f))) / a;
        // Seen from below its top, a ray whose entry point lies above the top misses the pole.
        const int32_t below_top = uncapped | int32_t(oz + t * dz[c] <= top);
        const int32_t hit = int32_t(disc >= 0) & int32_t(t > 0) & int32_t(t < depth[c]) & below_top;
        depth[c] = hit ? t : depth[c];
        sid[c] = hit ? id : sid[c];
      }
    }
  }

  // Columns [begin, end) of the row, all on pole q: the mirrored angle around the axis and the height as
  // texture coordinates, |cos| against the radial normal (float64, as numpy).
  void pole_coordinates(int64_t q, int begin, int end, const float o[3], const float* depth, const float* dx,
                        const float* dy, const float* dz, float* s, float* tt, float* cos) const {
    const double cx = pole_centre_[q * 2], cy = pole_centre_[q * 2 + 1], radius = pole_radius_[q];
    const double* pm = &pole_map_[q * 4];
    for (int c = begin; c < end; ++c) {
      const float t = depth[c];
      const float px = o[0] + t * dx[c], py = o[1] + t * dy[c], pz = o[2] + t * dz[c];
      const double qx = static_cast<double>(px) - cx, qy = static_cast<double>(py) - cy;
      // Angle from a random origin, wrapped to [-pi, pi) and mirrored, so the texture has no seam.
      const double angle = std::abs(np_mod(std::atan2(qy, qx) - pm[0] + M_PI, 2 * M_PI) - M_PI);
      s[c] = static_cast<float>(angle * pm[1] + pm[2]);
      tt[c] = static_cast<float>(static_cast<double>(pz / texel_) + pm[3]);
      cos[c] = static_cast<float>(std::abs(qx * dx[c] + qy * dy[c]) / radius);
    }
  }

  // Grid row r after cast_row: texture coordinates, |cos| of the incidence, mip level, trilinear sample and
  // intensity (scene.py's surface_coordinates, textures.py's MipTexture.sample, render.py's intensity).
  void shade_row(int r, const Camera& cam, RowBuffers& buf) const {
    const int n = static_cast<int>(X_.size());
    const float* __restrict dx = buf.dx.data();
    const float* __restrict dy = buf.dy.data();
    const float* __restrict dz = buf.dz.data();
    const float* __restrict depth = buf.depth.data();
    const int32_t* __restrict sid = buf.sid.data();
    float* __restrict s = buf.s.data();
    float* __restrict tt = buf.t.data();
    float* __restrict cos = buf.cos.data();
    const float o0 = cam.o[0], o1 = cam.o[1], o2 = cam.o[2];
    float* __restrict albedo = buf.albedo.data();
    float* __restrict gain = buf.gain.data();
    // Runs of one surface along the row (a few per row): its attributes are broadcast, not gathered.
    for (int begin = 0; begin < n;) {
      const int32_t k = sid[begin];
      int end = begin + 1;
      while (end < n && sid[end] == k) ++end;
      const float* row = &table_[static_cast<size_t>(k) * kSurfaceColumns];
      std::fill(albedo + begin, albedo + end, row[11]);
      std::fill(gain + begin, gain + end, log_contrast_ * row[12]);
      if (k >= first_pole_) {
        pole_coordinates(k - first_pole_, begin, end, cam.o, depth, dx, dy, dz, s, tt, cos);
      } else {
        const float a0 = row[0], a1 = row[1], a2 = row[2], a3 = row[3];
        const float b0 = row[4], b1 = row[5], b2 = row[6], b3 = row[7];
        const float n0 = row[8], n1 = row[9], n2 = row[10];
#pragma omp simd
        for (int c = begin; c < end; ++c) {
          const float t = depth[c];
          const float px = o0 + t * dx[c], py = o1 + t * dy[c], pz = o2 + t * dz[c];
          s[c] = ((a0 * px + a1 * py) + a2 * pz) + a3;
          tt[c] = ((b0 * px + b1 * py) + b2 * pz) + b3;
          cos[c] = std::abs((n0 * dx[c] + n1 * dy[c]) + n2 * dz[c]);
        }
      }
      begin = end;
    }
    const float Y = Y_[r];
    const float* __restrict Xs = X_.data();
    const float* __restrict atlas = atlas_.data();
    const float* __restrict offset_half = offset_half_.data();
    float* __restrict intensity = buf.intensity.data();
    const float lod_max = static_cast<float>(n_levels_ - 1), level_max = static_cast<float>(n_levels_ - 2);
    const int32_t stride = atlas_cols_, col_max = atlas_cols_ - 2, row_max = atlas_rows_ - 2;
#pragma omp simd
    for (int c = 0; c < n; ++c) {
      const float norm = std::sqrt((Xs[c] * Xs[c] + Y * Y) + 1.0f);
      const float cosine = cos[c] / norm;
      // A pixel (1 / supersample of it per sample) subtends ray_norm / focal per unit of ray parameter; the
      // footprint on the surface in level-0 texels, along the major axis of the sample's ellipse.
      const float footprint = depth[c] * norm * footprint_scale_;
      float lod = log2_poly(footprint / np_max(cosine, min_cos_)) + lod_bias_;
      lod = std::min(std::max(lod, 0.0f), lod_max);
      const float level_f = std::min(std::floor(lod), level_max);
      const float frac = lod - level_f;
      const int32_t level = static_cast<int32_t>(level_f);
      const float sw = s[c] - std::floor(s[c] * inv_size_) * texture_size_;  // wrap into the tile [0, N)
      const float tw = tt[c] - std::floor(tt[c] * inv_size_) * texture_size_;
      float taps[2];
      for (int l = 0; l < 2; ++l) {
        // Level level + l: texel centres at (i + 0.5) 2^level in level-0 coordinates; the scale is exact.
        const float scale = exp2_int(-(level + l));
        const float sl = sw * scale + offset_half[level + l];
        const float tl = tw * scale + 0.5f;
        const float fx = std::floor(sl), fy = std::floor(tl);
        const float alpha = sl - fx, beta = tl - fy;
        // In range by construction (wrapped coordinates, padded levels); clamped so that a non-finite
        // coordinate (a camera outside the room) reads valid memory.
        const int32_t ix = std::min(std::max(static_cast<int32_t>(fx), 0), col_max);
        const int32_t iy = std::min(std::max(static_cast<int32_t>(fy), 0), row_max);
        const int32_t at = iy * stride + ix;
        // Each row's two taps in one 64-bit load (half the gathered elements).
        uint64_t upper_pair, lower_pair;
        std::memcpy(&upper_pair, atlas + at, sizeof upper_pair);
        std::memcpy(&lower_pair, atlas + at + stride, sizeof lower_pair);
        const float p00 = low_float(upper_pair), p01 = high_float(upper_pair);
        const float p10 = low_float(lower_pair), p11 = high_float(lower_pair);
        const float upper = std::fma(alpha, p01 - p00, p00);
        const float lower = std::fma(alpha, p11 - p10, p10);
        taps[l] = std::fma(beta, lower - upper, upper);
      }
      const float value = taps[0] + frac * (taps[1] - taps[0]);
      intensity[c] = albedo[c] * exp_poly(gain[c] * (value - 1.0f));
    }
  }

  std::vector<float> X_, Y_;
  std::vector<double> room_, box_centre_, box_half_, box_cos_sin_, pole_centre_, pole_radius_, pole_top_,
      pole_map_, corners_;
  std::vector<float> table_, atlas_, offset_half_;
  int32_t atlas_rows_, atlas_cols_;
  float texture_size_, inv_size_;
  int32_t n_levels_;
  int64_t height_, width_, k_, n_boxes_, n_poles_;
  int32_t first_pole_;
  float footprint_scale_, log_contrast_, log_eps_, lod_bias_, min_cos_, texel_;
  float half_[3];
};

}  // namespace

PYBIND11_MODULE(TORCH_EXTENSION_NAME, m) {
  m.doc() = "evdepth synthetic-world renderer, compiled (docs/design.md §9.3)";
  pybind11::class_<CompiledScene>(m, "CompiledScene")
      .def(pybind11::init<torch::Tensor, torch::Tensor, torch::Tensor, torch::Tensor, torch::Tensor,
                          torch::Tensor, torch::Tensor, torch::Tensor, torch::Tensor, torch::Tensor,
                          torch::Tensor, torch::Tensor, torch::Tensor, torch::Tensor, int64_t, int64_t,
                          int64_t, int64_t, double, double, double, double, double, double>())
      // Pure C++ (tensors in, tensors out): Python's GIL is released while it renders, so another Python
      // thread (evdepth-fly's asynchronous learning step) runs meanwhile.
      .def("render", &CompiledScene::render, pybind11::arg("pose"),
           pybind11::call_guard<pybind11::gil_scoped_release>(),
           "(log_intensity, depth, surface, dx, dy, dz) at camera-to-world pose (4, 4) float64");
}
