// rangeloc.hazmat._core: the compiled kernels, one module.  Each step of the
// solver binds its kernels in its own source file (bind_* below), beside the
// Python module of rangeloc.hazmat that documents it:
//
//   grid.cpp      the uniform grid over the edges         (hazmat/grid.py)
//   pairs.cpp     step 1, candidate edge pairs            (hazmat/pairs.py)
//   curves.cpp    steps 2-3, curves and their arcs         (hazmat/curves.py)
//   roots.hpp/cpp degree-1 and degree-2 root isolation    (hazmat/roots.py)
//   blocking.cpp  step 4, blocking                        (hazmat/blocking.py)
//   raycast.cpp   ray casting, hit paths (>= 3 readings)  (hazmat/raycast.py)
//   areas.cpp     single readings: the region of positions (hazmat/areas.py)
//   cells.cpp     bounded noise: cells of poses            (hazmat/cells.py)
//   witnesses.cpp bounded noise: a witness per region      (hazmat/witnesses.py)
//   records.cpp   loci as objects, dicts and JSON text     (rangeloc.loci)
//
// This file holds the module and the tolerance policy the kernels share.
#include "common.hpp"

namespace rangeloc {
Tolerances TOL;
void bind_grid(nb::module_& m);
void bind_pairs(nb::module_& m);
void bind_curves(nb::module_& m);
void bind_roots(nb::module_& m);
void bind_blocking(nb::module_& m);
void bind_areas(nb::module_& m);
void bind_raycast(nb::module_& m);
void bind_records(nb::module_& m);
void bind_cells(nb::module_& m);
void bind_witnesses(nb::module_& m);
}  // namespace rangeloc

using namespace rangeloc;
using namespace nb::literals;

NB_MODULE(_core, m) {
    m.doc() = "Compiled kernels of rangeloc (see the Python modules of rangeloc.hazmat).";
    m.def(
        "configure",
        [](double min_piece, double ray_param, double tangent, double collinear, double rounding, double cover, double parallel,
           double direction_ulps) {
            TOL = Tolerances{min_piece, ray_param, tangent, collinear, rounding, cover, parallel, direction_ulps, direction_ulps * EPS};
        },
        "min_piece"_a, "ray_param"_a, "tangent"_a, "collinear"_a, "rounding"_a, "cover"_a, "parallel"_a, "direction_ulps"_a,
        "Set the tolerances the kernels use (from rangeloc.tolerance; called once at import, before any kernel runs).");
    m.def(
        "tolerances",
        []() {
            return nb::make_tuple(TOL.min_piece, TOL.ray_param, TOL.tangent, TOL.collinear, TOL.rounding, TOL.cover, TOL.parallel,
                                  TOL.direction_ulps, TOL.end_ulps);
        },
        "The tolerances in force: (min_piece, ray_param, tangent, collinear, rounding, cover, parallel, direction_ulps, end_ulps).");
    bind_grid(m);
    bind_pairs(m);
    bind_curves(m);
    bind_roots(m);
    bind_blocking(m);
    bind_areas(m);
    bind_raycast(m);
    bind_records(m);
    bind_cells(m);
    bind_witnesses(m);
}
