// Shared pieces of the compiled kernels: constants, the tolerance policy as the
// kernels see it, scalar helpers, read-only views of numpy arrays and the
// hand-over of results to numpy.
//
// Kernels are plain C++ on raw pointers and std::vector (no Python object is
// touched while they run, so the bindings release the GIL around them); the
// bindings check the arrays' shapes, turn them into views and hand the
// kernels' std::vector results to numpy without a copy.
//
// Numerics: every kernel is a port, operation for operation, of the numba
// kernels it replaced (same formulas, same order of operations, same special
// cases), built with -ffp-contract=off and without -ffast-math, so that the
// rounding is that of the numpy references in tests/kernel_reference.py.
// std::min / std::max of two doubles are Python's min / max exactly (the
// first argument unless the second is strictly smaller / larger, NaN
// included), and their initializer-list forms fold left like Python's.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <tuple>
#include <utility>
#include <vector>

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

// Small helpers called once per item of a hot loop are inlined whatever the
// compiler's size heuristics say (as numba's inline="always" did): a call
// passing ten doubles spills two of them to the stack.
#if defined(__GNUC__)
#define RL_INLINE inline __attribute__((always_inline))
#else
#define RL_INLINE inline
#endif

namespace rangeloc {

namespace nb = nanobind;

constexpr double PI = 3.14159265358979323846;
constexpr double TWO_PI = 2.0 * PI;
constexpr double INF = std::numeric_limits<double>::infinity();
constexpr double NaN = std::numeric_limits<double>::quiet_NaN();
constexpr double EPS = std::numeric_limits<double>::epsilon();
// Beams of a bounded-noise rig, at most (solver.py refuses more): the cell and witness kernels' fixed arrays.
constexpr int MAX_NOISE_BEAMS = 16;

// The tolerances of rangeloc.tolerance, copied once at import
// (rangeloc.hazmat.__init__ calls _core.configure): that module stays the one
// place where the policy is written down.  Read-only while kernels run.
struct Tolerances {
    double min_piece = 1e-13;
    double ray_param = 1e-10;
    double tangent = 1e-12;
    double collinear = 1e-12;
    double rounding = 4e-16;
    double cover = 1e-12;
    double parallel = 1e-12;
    double direction_ulps = 64;
    // Rounding of a ray's end points in segment_blocks, relative to their
    // coordinates: direction_ulps ulps (set with the others).
    double end_ulps = 64 * EPS;
};
extern Tolerances TOL;

// numpy's np.mod for floats: the result lies in [0, p) for p > 0 (it may round to p); NaN stays NaN.
inline double pmod(double x, double p) {
    // |x| < p (atan2's angles, differences of angles in [0, p)): fmod would return x itself,
    // so the result is known without its division loop.
    if (p > 0.0 && x > -p && x < p) return x > 0.0 ? x : (x < 0.0 ? x + p : 0.0);
    double m = std::fmod(x, p);
    if (m != 0.0) {
        if ((m < 0.0) != (p < 0.0)) m += p;
    } else {
        m = 0.0;
    }
    return m;
}

RL_INLINE double cross(double px, double py, double qx, double qy) { return px * qy - py * qx; }

inline double sq(double x) { return x * x; }  // numba's x ** 2: one multiplication

// Squared distance from p to the segment [a, b] (squares: no libm hypot in hot loops).
RL_INLINE double point_segment_dist2(double px, double py, double ax, double ay, double bx, double by) {
    double ex = bx - ax, ey = by - ay;
    double ee = std::max(ex * ex + ey * ey, 1e-300);
    double t = std::min(std::max(((px - ax) * ex + (py - ay) * ey) / ee, 0.0), 1.0);
    double qx = px - (ax + t * ex);
    double qy = py - (ay + t * ey);
    return qx * qx + qy * qy;
}

// Insertion sort of x[0 .. n) in place (a dozen entries; stable, so equal
// values keep their order, as in the numba kernels).
inline void insertion_sort(double* x, int64_t n) {
    for (int64_t s = 1; s < n; ++s) {
        double v = x[s];
        int64_t t = s - 1;
        while (t >= 0 && x[t] > v) {
            x[t + 1] = x[t];
            --t;
        }
        x[t + 1] = v;
    }
}

// ----------------------------------------------------------------------
// numpy arrays in and out
using Vec = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using Mat = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using Mat2 = nb::ndarray<const double, nb::shape<-1, 2>, nb::c_contig, nb::device::cpu>;
using IVec = nb::ndarray<const int64_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using IMat = nb::ndarray<const int64_t, nb::ndim<2>, nb::c_contig, nb::device::cpu>;

// Row r of an (n, 2) array.
struct Points {
    const double* p = nullptr;
    int64_t n = 0;
    Points() = default;
    explicit Points(const Mat2& m) : p(m.data()), n(static_cast<int64_t>(m.shape(0))) {}
    double x(int64_t r) const { return p[2 * r]; }
    double y(int64_t r) const { return p[2 * r + 1]; }
};

inline int64_t rows(const Mat2& m) { return static_cast<int64_t>(m.shape(0)); }
inline int64_t len(const Vec& v) { return static_cast<int64_t>(v.shape(0)); }
inline int64_t len(const IVec& v) { return static_cast<int64_t>(v.shape(0)); }

// A kernel's arguments must agree before it runs on raw pointers: a wrong
// length would read out of bounds, not raise.
inline void require(bool ok, const char* what) {
    if (!ok) throw nb::value_error(what);
}

// Every index in idx[0 .. n) lies in [lo, hi).
inline bool indices_in(const int64_t* idx, int64_t n, int64_t lo, int64_t hi) {
    for (int64_t s = 0; s < n; ++s)
        if (idx[s] < lo || idx[s] >= hi) return false;
    return true;
}

// A std::vector handed to numpy without a copy (numpy owns it from then on).
// Call with the GIL held.
template <typename T>
nb::ndarray<nb::numpy, T> to_numpy(std::vector<T>&& v, std::initializer_list<size_t> shape) {
    auto* owned = new std::vector<T>(std::move(v));
    nb::capsule owner(owned, [](void* p) noexcept { delete static_cast<std::vector<T>*>(p); });
    return nb::ndarray<nb::numpy, T>(owned->data(), shape, owner);
}

template <typename T>
nb::ndarray<nb::numpy, T> to_numpy(std::vector<T>&& v) {
    size_t n = v.size();
    return to_numpy(std::move(v), {n});
}

// Flags (0 or 1 bytes) handed to numpy as a bool array.
inline nb::ndarray<nb::numpy, bool> to_numpy_bool(std::vector<uint8_t>&& v) {
    static_assert(sizeof(bool) == 1, "numpy's bool is one byte");
    auto* owned = new std::vector<uint8_t>(std::move(v));
    nb::capsule owner(owned, [](void* p) noexcept { delete static_cast<std::vector<uint8_t>*>(p); });
    return nb::ndarray<nb::numpy, bool>(reinterpret_cast<bool*>(owned->data()), {owned->size()}, owner);
}

}  // namespace rangeloc
