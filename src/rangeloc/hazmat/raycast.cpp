// Ray casting on the edge grid (rangeloc.hazmat.raycast) and the edges near
// the hit paths of the three-or-more-readings search.
#include "forms.hpp"
#include "grid.hpp"
#include "raycast.hpp"

namespace rangeloc {

// Nearest wall along each ray (o[r], unit d[r]) up to reach[r]: (distance,
// edge), (inf, -1) if none (see first_hit in raycast.hpp).
static void ray_first_hits(Points o, Points d, const double* reach, double pad, double ray_param, Points a, Points b, GridView g,
                           double* dist, int64_t* first) {
    std::vector<int64_t> seen(static_cast<size_t>(a.n), -1);
    for (int64_t r = 0; r < o.n; ++r) {
        Hit h = first_hit(o.x(r), o.y(r), d.x(r), d.y(r), reach[r], pad, ray_param, a, b, g, seen.data(), r);
        dist[r] = h.t;
        first[r] = h.edge;
    }
}

// (piece, edge) pairs whose bounding boxes meet: the hit path's (grown by margin) and the edge's.
//
// The hit path of a beam (body-frame hit point (gx, gy)) over each piece; its
// axis-aligned box is exact (ends and the angles where a coordinate is
// extreme, as in rangeloc.hazmat.trig.form_extent).  Boxes meet inclusively,
// as in an STR-tree query.  Sorted by piece, then edge.
static void hit_path_edges(bool periodic, const double* geo, const double* lo, const double* hi, int64_t m, double gx, double gy,
                           double margin, Points a, Points b, GridView g, std::vector<int64_t>& o_p, std::vector<int64_t>& o_e) {
    std::vector<int64_t> seen_v(static_cast<size_t>(a.n), -1);
    int64_t* seen = seen_v.data();
    double ts[6];
    Form O, H;
    for (int64_t p = 0; p < m; ++p) {
        beam_forms(periodic, geo + 6 * p, 0.0, 0.0, gx, gy, O, H);
        double plo = lo[p], phi_ = hi[p];
        double x0, x1, y0, y1;
        if (periodic) {
            ts[0] = plo;
            ts[1] = phi_;
            int q = 2;
            for (int axis = 0; axis < 2; ++axis) {
                double ang = std::atan2(H[4 + axis], H[2 + axis]);
                for (double shift : {0.0, PI}) {
                    double t = plo + pmod(ang + shift - plo, TWO_PI);
                    ts[q++] = t <= phi_ ? t : plo;
                }
            }
            x0 = y0 = INF;
            x1 = y1 = -INF;
            for (q = 0; q < 6; ++q) {
                double c = std::cos(ts[q]), sn = std::sin(ts[q]);
                double x = H[0] + c * H[2] + sn * H[4];
                double y = H[1] + c * H[3] + sn * H[5];
                x0 = std::min(x0, x);
                x1 = std::max(x1, x);
                y0 = std::min(y0, y);
                y1 = std::max(y1, y);
            }
        } else {
            double xa = H[0] + H[2] * plo, ya = H[1] + H[3] * plo;
            double xb = H[0] + H[2] * phi_, yb = H[1] + H[3] * phi_;
            x0 = std::min(xa, xb);
            x1 = std::max(xa, xb);
            y0 = std::min(ya, yb);
            y1 = std::max(ya, yb);
        }
        x0 -= margin;
        x1 += margin;
        y0 -= margin;
        y1 += margin;
        size_t first = o_e.size();
        int64_t iy1 = g.row(y1), ix1 = g.col(x1);
        for (int64_t iy = g.row(y0); iy <= iy1; ++iy) {
            for (int64_t ix = g.col(x0); ix <= ix1; ++ix) {
                int64_t c = iy * g.nx + ix;
                for (int64_t s = g.start[c], s_end = g.start[c + 1]; s < s_end; ++s) {
                    int64_t e = g.items[s];
                    if (seen[e] == p) continue;
                    seen[e] = p;
                    if (std::max(a.x(e), b.x(e)) < x0 || std::min(a.x(e), b.x(e)) > x1 || std::max(a.y(e), b.y(e)) < y0 ||
                        std::min(a.y(e), b.y(e)) > y1)
                        continue;
                    o_p.push_back(p);
                    o_e.push_back(e);
                }
            }
        }
        std::sort(o_e.begin() + static_cast<std::ptrdiff_t>(first), o_e.end());
    }
}

void bind_raycast(nb::module_& m) {
    using namespace nb::literals;
    m.def(
        "ray_first_hits",
        [](Mat2 o, Mat2 d, Vec reach, double pad, double ray_param, Mat2 a, Mat2 b, const EdgeGrid& grid) {
            require(rows(d) == rows(o) && len(reach) == rows(o) && rows(b) == rows(a), "ray_first_hits: inconsistent array lengths");
            require(grid.n_edges == rows(a), "ray_first_hits: the grid indexes another set of edges");
            size_t n = o.shape(0);
            std::vector<double> dist(n);
            std::vector<int64_t> first(n);
            {
                nb::gil_scoped_release unlocked;
                ray_first_hits(Points(o), Points(d), reach.data(), pad, ray_param, Points(a), Points(b), grid.view(), dist.data(), first.data());
            }
            return nb::make_tuple(to_numpy(std::move(dist)), to_numpy(std::move(first)));
        },
        "o"_a, "d"_a, "reach"_a, "pad"_a, "ray_param"_a, "a"_a, "b"_a, "grid"_a,
        "Nearest wall along each ray up to its reach: (distance, edge), (inf, -1) if none.");
    m.def(
        "hit_path_edges",
        [](bool periodic, Mat geo, Vec lo, Vec hi, double gx, double gy, double margin, Mat2 a, Mat2 b, const EdgeGrid& grid) {
            int64_t m_ = len(lo);
            require(geo.shape(0) == static_cast<size_t>(m_) && geo.shape(1) == 6 && len(hi) == m_, "hit_path_edges: geo (m, 6), lo and hi (m,)");
            require(rows(b) == rows(a) && grid.n_edges == rows(a), "hit_path_edges: a, b and the grid need one row per edge");
            std::vector<int64_t> o_p, o_e;
            {
                nb::gil_scoped_release unlocked;
                o_p.reserve(static_cast<size_t>(4 * m_ + 16));
                o_e.reserve(static_cast<size_t>(4 * m_ + 16));
                hit_path_edges(periodic, geo.data(), lo.data(), hi.data(), m_, gx, gy, margin, Points(a), Points(b), grid.view(), o_p, o_e);
            }
            return nb::make_tuple(to_numpy(std::move(o_p)), to_numpy(std::move(o_e)));
        },
        "periodic"_a, "geo"_a, "lo"_a, "hi"_a, "gx"_a, "gy"_a, "margin"_a, "a"_a, "b"_a, "grid"_a,
        "(piece, edge) pairs whose boxes meet: each piece's hit path (grown by margin) and the edge, sorted by piece then edge.");
}

}  // namespace rangeloc
