// The witness of each bounded-noise region (rangeloc.hazmat.witnesses): a
// pose inside one of the region's cells whose ray-cast readings lie within
// the bounds and whose beam origins lie in free space.
#include <thread>

#include "raycast.hpp"

namespace rangeloc {

namespace {

struct Beams {
    int K;
    const double* s;    // (K, 2) body-frame origins, metres
    const double* phi;  // (K,) directions relative to the heading, rad
    const double* lo;   // (K,) true-distance bounds, metres
    const double* hi;
    bool shared[MAX_NOISE_BEAMS];  // beam k's origin is an earlier beam's (tested once)
};

struct Cells {
    const double* lo;  // (n,) heading slices, rad
    const double* hi;
    const int64_t* start;  // (n + 1,) vertex runs of the polygons
    const double* xy;      // (nv, 2)
    const int64_t* edges;  // (n, K) the wall of each beam
};

struct Walls {
    Points a, b, normals;
    const double* offsets;  // a point x is on wall e's line when normals[e] . x == offsets[e]
    GridView g;
    double pad, ray_param;
};

class Searcher {
public:
    Searcher(const Beams& B, const Cells& C, const Walls& W) : B(B), C(C), W(W), seen(static_cast<size_t>(W.a.n), -1) {}

    // Whether pose (x, y, th) reads within the bounds from free space; its readings into out.
    bool accept(double x, double y, double th, double* out) {
        double c = std::cos(th), s = std::sin(th);
        double ox[MAX_NOISE_BEAMS], oy[MAX_NOISE_BEAMS];
        for (int k = 0; k < B.K; ++k) {
            double sx = B.s[2 * k], sy = B.s[2 * k + 1];
            ox[k] = x + c * sx - s * sy;
            oy[k] = y + s * sx + c * sy;
            double t = th + B.phi[k];
            double reach = B.hi[k] * (1 + 1e-9) + 1e-9;
            Hit h = first_hit(ox[k], oy[k], std::cos(t), std::sin(t), reach, W.pad, W.ray_param, W.a, W.b, W.g, seen.data(), ++stamp);
            if (!(h.t >= B.lo[k] && h.t <= B.hi[k])) return false;
            out[k] = h.t;
        }
        // (After the readings: most candidates fail those, and this test walks a row of the grid.)
        for (int k = 0; k < B.K; ++k) {
            if (B.shared[k]) continue;
            if (!in_free_space(ox[k], oy[k], W.a, W.b, W.g, seen.data(), ++stamp)) return false;
        }
        return true;
    }

    // The pose at cell q's mid-slice heading whose first two beams end on the lines of
    // the cell's walls at the distances level0, level1 (false: the system is singular).
    bool on_lines(int64_t q, double level0, double level1, double& x, double& y) const {
        double th = 0.5 * (C.lo[q] + C.hi[q]);
        double c = std::cos(th), s = std::sin(th);
        int64_t e0 = C.edges[q * B.K], e1 = C.edges[q * B.K + 1];
        double rhs[2] = {W.offsets[e0], W.offsets[e1]};
        const double level[2] = {level0, level1};
        int64_t e[2] = {e0, e1};
        for (int k = 0; k < 2; ++k) {
            double sx = B.s[2 * k], sy = B.s[2 * k + 1];
            double offx = c * sx - s * sy, offy = s * sx + c * sy;
            double ux = std::cos(th + B.phi[k]), uy = std::sin(th + B.phi[k]);
            rhs[k] -= W.normals.x(e[k]) * (offx + level[k] * ux) + W.normals.y(e[k]) * (offy + level[k] * uy);
        }
        double n0x = W.normals.x(e0), n0y = W.normals.y(e0), n1x = W.normals.x(e1), n1y = W.normals.y(e1);
        double det = n0x * n1y - n0y * n1x;
        if (!(std::fabs(det) > 1e-9)) return false;
        x = (rhs[0] * n1y - rhs[1] * n0y) / det;
        y = (n0x * rhs[1] - n1x * rhs[0]) / det;
        return true;
    }

    // Whether (x, y) lies in cell q's convex polygon, boundary included (either orientation,
    // a hair of slack for rounding).
    bool in_cell(int64_t q, double x, double y) const {
        int64_t v0 = C.start[q], v1 = C.start[q + 1];
        if (v1 <= v0) return false;
        double lo = INF, hi = -INF;
        for (int64_t v = v0; v < v1; ++v) {
            int64_t w = v + 1 < v1 ? v + 1 : v0;
            double px = C.xy[2 * v], py = C.xy[2 * v + 1], qx = C.xy[2 * w], qy = C.xy[2 * w + 1];
            double cr = (qx - px) * (y - py) - (qy - py) * (x - px);
            double scale = (std::fabs(qx - px) + std::fabs(qy - py)) * (std::fabs(x - px) + std::fabs(y - py) + 1.0);
            double rel = cr / std::max(scale, 1e-300);
            lo = std::min(lo, rel);
            hi = std::max(hi, rel);
        }
        return lo >= -1e-12 || hi <= 1e-12;
    }

    // The vertex centroid of cell q's polygon (inside: the polygons are convex).
    void centroid(int64_t q, double& x, double& y) const {
        double sx = 0.0, sy = 0.0;
        for (int64_t v = C.start[q]; v < C.start[q + 1]; ++v) {
            sx += C.xy[2 * v];
            sy += C.xy[2 * v + 1];
        }
        double n = static_cast<double>(C.start[q + 1] - C.start[q]);
        x = sx / n;
        y = sy / n;
    }

private:
    const Beams& B;
    const Cells& C;
    const Walls& W;
    std::vector<int64_t> seen;
    int64_t stamp = 0;
};

// Cell of rank `rank` among the `tries` spread over a region of cells [first, first + size):
// ranks 0, 1, 2, ... go to offsets 0, +1, -1, +2, ... from the middle in units of size / m
// (far from the region's trimmed ends first), rounded half to even.
int64_t spread(int64_t first, int64_t size, int64_t m, int64_t rank) {
    double offset = static_cast<double>(rank % 2 == 1 ? (rank + 1) / 2 : -(rank / 2)) *
                    (static_cast<double>(size) / static_cast<double>(std::max<int64_t>(m, 1)));
    double pick = std::nearbyint(0.5 * static_cast<double>(size - 1) + offset);
    pick = std::min(std::max(pick, 0.0), static_cast<double>(size - 1));
    return first + static_cast<int64_t>(pick);
}

void search(const Beams& B, const Cells& C, const Walls& W, const int64_t* bounds, int64_t r0, int64_t r1, int64_t tries,
            bool on_lines, double* witness, double* readings) {
    Searcher S(B, C, W);
    std::vector<double> out(static_cast<size_t>(B.K));
    auto keep = [&](int64_t g, double x, double y, double th) {
        witness[3 * g] = x;
        witness[3 * g + 1] = y;
        witness[3 * g + 2] = th;
        for (int k = 0; k < B.K; ++k) readings[g * B.K + k] = out[k];
    };
    for (int64_t g = r0; g < r1; ++g) {
        int64_t first = bounds[g], size = bounds[g + 1] - bounds[g];
        int64_t m = std::min(size, tries);
        bool found = false;
        for (int64_t rank = 0; rank < m && !found; ++rank) {
            int64_t q = spread(first, size, m, rank);
            double x, y, th = pmod(0.5 * (C.lo[q] + C.hi[q]), TWO_PI);
            S.centroid(q, x, y);
            if (S.accept(x, y, th, out.data())) {
                keep(g, x, y, th);
                found = true;
            }
        }
        if (!on_lines) continue;
        // A thin region's centroids may all miss it: then the poses whose first two beams
        // end on the cell's walls at the middle of their bounds, where they fall in the cell.
        double level0 = 0.5 * (B.lo[0] + B.hi[0]), level1 = 0.5 * (B.lo[1] + B.hi[1]);
        for (int64_t rank = 0; rank < m && !found; ++rank) {
            int64_t q = spread(first, size, m, rank);
            double x, y, th = pmod(0.5 * (C.lo[q] + C.hi[q]), TWO_PI);
            if (!S.on_lines(q, level0, level1, x, y) || !S.in_cell(q, x, y)) continue;
            if (S.accept(x, y, th, out.data())) {
                keep(g, x, y, th);
                found = true;
            }
        }
    }
}

}  // namespace

void bind_witnesses(nb::module_& m) {
    using namespace nb::literals;
    m.def(
        "region_witnesses",
        [](IVec bounds, Vec cell_lo, Vec cell_hi, IVec start, Mat2 xy, IMat edges, Mat2 s_body, Vec phi, Vec lo, Vec hi, Mat2 a, Mat2 b,
           Mat2 normals, Vec offsets, const EdgeGrid& grid, double pad, double ray_param, int64_t tries, bool on_lines, int threads) {
            int64_t K = len(phi), n = len(cell_lo), r = len(bounds) - 1;
            require(K >= 2 && K <= MAX_NOISE_BEAMS, "region_witnesses: between 2 and 16 beams");
            require(rows(s_body) == K && len(lo) == K && len(hi) == K, "region_witnesses: s_body, lo and hi need one row per beam");
            require(r >= 0 && len(cell_hi) == n && len(start) == n + 1 && static_cast<int64_t>(edges.shape(0)) == n &&
                        static_cast<int64_t>(edges.shape(1)) == K,
                    "region_witnesses: inconsistent cell arrays");
            require(rows(b) == rows(a) && rows(normals) == rows(a) && len(offsets) == rows(a) && grid.n_edges == rows(a),
                    "region_witnesses: a, b, normals, offsets and the grid need one row per edge");
            const int64_t* bd = bounds.data();
            for (int64_t g = 0; g < r; ++g) require(bd[g] >= 0 && bd[g] <= bd[g + 1] && bd[g + 1] <= n, "region_witnesses: bounds out of order");
            const int64_t* st = start.data();
            for (int64_t q = 0; q < n; ++q) require(st[q] >= 0 && st[q] <= st[q + 1], "region_witnesses: start out of order");
            require(n == 0 || st[n] <= rows(xy), "region_witnesses: start beyond xy");
            if (on_lines) require(indices_in(edges.data(), n * K, 0, rows(a)), "region_witnesses: edges out of range");
            Beams B{static_cast<int>(K), s_body.data(), phi.data(), lo.data(), hi.data(), {}};
            for (int64_t k = 0; k < K; ++k) {
                B.shared[k] = false;
                for (int64_t j = 0; j < k; ++j)
                    if (B.s[2 * j] == B.s[2 * k] && B.s[2 * j + 1] == B.s[2 * k + 1]) B.shared[k] = true;
            }
            Cells C{cell_lo.data(), cell_hi.data(), st, xy.data(), edges.data()};
            Walls W{Points(a), Points(b), Points(normals), offsets.data(), grid.view(), pad, ray_param};
            std::vector<double> witness(static_cast<size_t>(3 * r), NaN), readings(static_cast<size_t>(K * r), NaN);
            {
                nb::gil_scoped_release unlocked;
                int t = static_cast<int>(std::max<int64_t>(1, std::min<int64_t>(threads, r / 256)));
                if (t == 1) {
                    search(B, C, W, bd, 0, r, tries, on_lines, witness.data(), readings.data());
                } else {
                    // Interleaved blocks of regions: sizes vary along the answer.
                    std::vector<std::thread> pool;
                    const int64_t block = 64;
                    for (int w = 0; w < t; ++w)
                        pool.emplace_back([&, w] {
                            for (int64_t g0 = w * block; g0 < r; g0 += t * block)
                                search(B, C, W, bd, g0, std::min(r, g0 + block), tries, on_lines, witness.data(), readings.data());
                        });
                    for (auto& th : pool) th.join();
                }
            }
            return nb::make_tuple(to_numpy(std::move(witness), {static_cast<size_t>(r), 3}),
                                  to_numpy(std::move(readings), {static_cast<size_t>(r), static_cast<size_t>(K)}));
        },
        "bounds"_a, "cell_lo"_a, "cell_hi"_a, "start"_a, "xy"_a, "edges"_a, "s_body"_a, "phi"_a, "lo"_a, "hi"_a, "a"_a, "b"_a,
        "normals"_a, "offsets"_a, "grid"_a, "pad"_a, "ray_param"_a, "tries"_a, "on_lines"_a, "threads"_a = 1,
        "Per region (cells [bounds[g], bounds[g + 1])), a pose reading within [lo, hi] from free space, and its readings: "
        "see rangeloc.hazmat.witnesses.");
    m.def(
        "in_free_space",
        [](Mat2 p, Mat2 a, Mat2 b, const EdgeGrid& grid) {
            require(rows(b) == rows(a) && grid.n_edges == rows(a), "in_free_space: a, b and the grid need one row per edge");
            int64_t n = rows(p);
            std::vector<uint8_t> out(static_cast<size_t>(n));
            {
                nb::gil_scoped_release unlocked;
                std::vector<int64_t> seen(static_cast<size_t>(rows(a)), -1);
                Points P(p);
                for (int64_t q = 0; q < n; ++q) out[q] = in_free_space(P.x(q), P.y(q), Points(a), Points(b), grid.view(), seen.data(), q);
            }
            return to_numpy(std::move(out));
        },
        "p"_a, "a"_a, "b"_a, "grid"_a, "Whether each point lies inside the rings of the edges (a crossing count on the grid).");
}

}  // namespace rangeloc
