// Building the edge grid (rangeloc.hazmat.grid), bound as a class that the
// kernels take whole.
#include "grid.hpp"

namespace rangeloc {

EdgeGrid::EdgeGrid(Points a, Points b) : n_edges(a.n) {
    const int64_t m = a.n;
    // Extent of all edges; the cell is the side of a square of the area per edge.
    double lox = INF, loy = INF, hix = -INF, hiy = -INF;
    for (int64_t e = 0; e < m; ++e) {
        lox = std::min(lox, std::min(a.x(e), b.x(e)));
        loy = std::min(loy, std::min(a.y(e), b.y(e)));
        hix = std::max(hix, std::max(a.x(e), b.x(e)));
        hiy = std::max(hiy, std::max(a.y(e), b.y(e)));
    }
    if (m == 0) lox = loy = hix = hiy = 0.0;
    double w = std::max(hix - lox, 1e-12), h = std::max(hiy - loy, 1e-12);
    double size = std::sqrt(w * h / std::max(1.0, CELLS_PER_EDGE * static_cast<double>(m)));
    size = std::max(size, 1e-9 * std::max(w, h));
    nx = std::max<int64_t>(1, std::min<int64_t>(MAX_CELLS, static_cast<int64_t>(std::ceil(w / size))));
    ny = std::max<int64_t>(1, std::min<int64_t>(MAX_CELLS, static_cast<int64_t>(std::ceil(h / size))));
    size = std::max(w / static_cast<double>(nx), h / static_cast<double>(ny));
    inv = 1.0 / size;
    x0 = lox;
    y0 = loy;

    // Cells of each edge's bounding box: count, prefix sums, fill.
    const int64_t n_cells = nx * ny;
    auto box_cells = [&](int64_t e, double& ex0, double& ex1, double& ey0, double& ey1, int64_t& ix0, int64_t& ix1, int64_t& iy0,
                         int64_t& iy1) {
        ex0 = std::min(a.x(e), b.x(e));
        ex1 = std::max(a.x(e), b.x(e));
        ey0 = std::min(a.y(e), b.y(e));
        ey1 = std::max(a.y(e), b.y(e));
        ix0 = col(ex0);
        ix1 = col(ex1);
        iy0 = row(ey0);
        iy1 = row(ey1);
    };
    start.assign(static_cast<size_t>(n_cells + 1), 0);
    double ex0, ex1, ey0, ey1;
    int64_t ix0, ix1, iy0, iy1;
    for (int64_t e = 0; e < m; ++e) {
        box_cells(e, ex0, ex1, ey0, ey1, ix0, ix1, iy0, iy1);
        for (int64_t iy = iy0; iy <= iy1; ++iy)
            for (int64_t ix = ix0; ix <= ix1; ++ix) start[iy * nx + ix + 1] += 1;
    }
    for (int64_t c = 0; c < n_cells; ++c) start[c + 1] += start[c];
    std::vector<int64_t> fill(start.begin(), start.end() - 1);
    items.resize(static_cast<size_t>(start[n_cells]));
    cell_boxes.resize(static_cast<size_t>(4 * n_cells));
    for (int64_t c = 0; c < n_cells; ++c) {
        cell_boxes[4 * c + 0] = INF;
        cell_boxes[4 * c + 1] = -INF;
        cell_boxes[4 * c + 2] = INF;
        cell_boxes[4 * c + 3] = -INF;
    }
    for (int64_t e = 0; e < m; ++e) {
        box_cells(e, ex0, ex1, ey0, ey1, ix0, ix1, iy0, iy1);
        for (int64_t iy = iy0; iy <= iy1; ++iy) {
            for (int64_t ix = ix0; ix <= ix1; ++ix) {
                int64_t c = iy * nx + ix;
                items[fill[c]++] = e;
                double* q = &cell_boxes[4 * c];
                q[0] = std::min(q[0], ex0);
                q[1] = std::max(q[1], ex1);
                q[2] = std::min(q[2], ey0);
                q[3] = std::max(q[3], ey1);
            }
        }
    }

    // The same boxes per block of BLOCK x BLOCK cells.
    blocks_x = (nx + BLOCK - 1) / BLOCK;
    blocks_y = (ny + BLOCK - 1) / BLOCK;
    block_boxes.resize(static_cast<size_t>(4 * blocks_x * blocks_y));
    for (int64_t by = 0; by < blocks_y; ++by) {
        for (int64_t bx = 0; bx < blocks_x; ++bx) {
            double* q = &block_boxes[4 * (by * blocks_x + bx)];
            q[0] = INF;
            q[1] = -INF;
            q[2] = INF;
            q[3] = -INF;
            for (int64_t iy = by * BLOCK; iy < std::min(ny, by * BLOCK + BLOCK); ++iy) {
                for (int64_t ix = bx * BLOCK; ix < std::min(nx, bx * BLOCK + BLOCK); ++ix) {
                    const double* c = &cell_boxes[4 * (iy * nx + ix)];
                    q[0] = std::min(q[0], c[0]);
                    q[1] = std::max(q[1], c[1]);
                    q[2] = std::min(q[2], c[2]);
                    q[3] = std::max(q[3], c[3]);
                }
            }
        }
    }
}

namespace {
// A read-only numpy view of a grid's array, kept alive by the grid.
template <typename T>
nb::ndarray<nb::numpy, const T> view(const std::vector<T>& v, std::initializer_list<size_t> shape, nb::handle owner) {
    return nb::ndarray<nb::numpy, const T>(v.data(), shape, owner);
}
}  // namespace

void bind_grid(nb::module_& m) {
    using namespace nb::literals;
    nb::class_<EdgeGrid>(m, "EdgeGrid",
                         "A uniform grid over the edges' bounding boxes (about one cell per edge), the index every "
                         "kernel looks edges up in.")
        .def(
            "__init__",
            [](EdgeGrid* self, Mat2 a, Mat2 b) {
                require(rows(a) == rows(b), "EdgeGrid: a and b must have the same number of rows");
                Points pa(a), pb(b);
                nb::gil_scoped_release unlocked;
                new (self) EdgeGrid(pa, pb);
            },
            "a"_a, "b"_a, "The grid of the edges [a[e], b[e]] ((m, 2) arrays, metres).")
        .def_ro_static("CELLS_PER_EDGE", &EdgeGrid::CELLS_PER_EDGE)
        .def_ro_static("BLOCK", &EdgeGrid::BLOCK)
        .def_ro("x0", &EdgeGrid::x0, "x of the grid's lower-left corner (m).")
        .def_ro("y0", &EdgeGrid::y0, "y of the grid's lower-left corner (m).")
        .def_ro("inv", &EdgeGrid::inv, "1 / cell size (1/m).")
        .def_ro("nx", &EdgeGrid::nx, "Cells per row.")
        .def_ro("ny", &EdgeGrid::ny, "Rows of cells.")
        .def_ro("n_edges", &EdgeGrid::n_edges, "Edges indexed.")
        .def_ro("blocks_x", &EdgeGrid::blocks_x, "Blocks of BLOCK x BLOCK cells per row.")
        .def_prop_ro(
            "start", [](nb::handle h) { auto& g = nb::cast<EdgeGrid&>(h); return view(g.start, {g.start.size()}, h); },
            "Cell c lists items[start[c]:start[c + 1]], c = iy * nx + ix.")
        .def_prop_ro(
            "items", [](nb::handle h) { auto& g = nb::cast<EdgeGrid&>(h); return view(g.items, {g.items.size()}, h); },
            "Edge indices, cell after cell.")
        .def_prop_ro(
            "cell_boxes",
            [](nb::handle h) {
                auto& g = nb::cast<EdgeGrid&>(h);
                return view(g.cell_boxes, {g.cell_boxes.size() / 4, 4}, h);
            },
            "Per cell, the bounding box of its edges, (nx * ny, 4): x min, x max, y min, y max (inf, -inf if empty).")
        .def_prop_ro(
            "block_boxes",
            [](nb::handle h) {
                auto& g = nb::cast<EdgeGrid&>(h);
                return view(g.block_boxes, {g.block_boxes.size() / 4, 4}, h);
            },
            "The same per block of BLOCK x BLOCK cells, (blocks, 4); blocks_x blocks per row.");
}

}  // namespace rangeloc
