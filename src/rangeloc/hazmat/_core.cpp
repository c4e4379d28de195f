// rangeloc.hazmat._core: the compiled kernels, one module.  Each stage of the
// solver binds its kernels in its own source file (bind_* below); this file
// holds the module and the tolerance policy the kernels share.
#include "common.hpp"

namespace rangeloc {
Tolerances TOL;
void bind_raycast(nb::module_& m);
void bind_records(nb::module_& m);
void bind_cells(nb::module_& m);
}  // namespace rangeloc

using namespace rangeloc;
using namespace nb::literals;

NB_MODULE(_core, m) {
    m.doc() = "Compiled kernels of rangeloc (see the Python modules of rangeloc.hazmat).";
    m.def(
        "configure",
        [](double min_piece, double ray_param, double tangent, double collinear, double rounding, double cover, double parallel,
           double direction_ulps) {
            TOL = Tolerances{min_piece, ray_param, tangent, collinear, rounding, cover, parallel, direction_ulps};
        },
        "min_piece"_a, "ray_param"_a, "tangent"_a, "collinear"_a, "rounding"_a, "cover"_a, "parallel"_a, "direction_ulps"_a,
        "Set the tolerances the kernels use (from rangeloc.tolerance; called once at import).");
    bind_raycast(m);
    bind_records(m);
    bind_cells(m);
}
