"""The tolerance policy of rangeloc, in one place.

Every comparison against a tolerance in the library goes through the constants
below, so that the policy can be read (and changed) here alone.

Principles
----------
* Interval end points (where a locus starts or stops) are computed as roots of
  trigonometric or linear polynomials, never by sampling.  Degree-1 roots are
  in closed form (``TANGENT_RATIO`` decides a rounding-level tangency);
  degree-2 roots come from a proven isolation on the half-angle quartic
  (exact Taylor bounds for exclusion and monotonicity, safeguarded Newton
  steps to rounding accuracy, ``ROUNDING``), see
  :mod:`rangeloc.hazmat.roots`.  A
  root finder may return *extra* candidate roots (near-tangencies, intervals
  still undecided at ``MIN_PIECE``): they are harmless, because the status of
  every open sub-interval between consecutive candidates is decided by
  evaluating the exact predicates at its midpoint.  Missing a root would be
  harmful, so every sign change is returned.
* Predicates evaluated at midpoints are far from their zero set, so they use
  tiny *relative* slacks only to absorb rounding (``RAY_PARAM``,
  ``COLLINEAR``).
* Candidate filters (which edges can block a piece, which edge pairs can carry
  a locus) only ever drop what provably cannot matter; their boxes are grown
  by ``BOX_MARGIN`` so that rounding never drops a candidate.
* Lengths are in metres, angles in radians.  Map-dependent scales are
  derived from the workspace's size (``Workspace.scale``).
"""

from __future__ import annotations

#: Two edge normals whose cross product (sine of the angle between the
#: supporting lines) is below this, plus both edges' direction uncertainty
#: (``DIRECTION_ULPS`` ulps of their coordinates over their length: a 0.3 m
#: edge at 1e4 m from the origin has a direction known only to ~1e-11), are
#: treated as parallel: the locus is then a set of straight segments instead
#: of an ellipse (whose centre would sit absurdly far away).
PARALLEL_SIN = 1e-12
DIRECTION_ULPS = 64

#: (Companion-matrix root finding, kept as an independent cross-check of the
#: root isolation in the tests.)  A complex root z of the half-angle
#: polynomial is accepted as a real angle when | |z| - 1 | is below this; it
#: is then polished on the real form.  Near-double roots split off the unit
#: circle by about sqrt(machine eps).
ROOT_ACCEPT = 1e-5

#: (Same cross-check.)  Newton polishing steps applied to every accepted root.
ROOT_POLISH_STEPS = 3

#: Sub-intervals shorter than this (radians, or metres along a segment locus,
#: relative to the workspace scale) carry no midpoint test; they are merged
#: into their neighbours' status.
MIN_PIECE = 1e-13

#: A blocker intersecting a ray at parameter u (0 at the origin, 1 at the hit
#: point) blocks it when RAY_PARAM < u < 1 - RAY_PARAM; its intersection with
#: the blocker's segment is inclusive within RAY_PARAM at both end points (a
#: ray touching a vertex stops there).  A blocker passing within rounding of
#: the hit point never blocks: RAY_PARAM of the ray's length or
#: ``DIRECTION_ULPS`` ulps of the largest term the end points are computed from
#: (an ellipse of nearly parallel walls has its centre and axes millions of
#: metres long for poses a few metres from the origin).
RAY_PARAM = 1e-10

#: A degree-1 equation ``a cos + b sin + c = 0`` with |c| / hypot(a, b) up to
#: 1 + TANGENT_RATIO is a rounding-level tangency: it gets a double root.
TANGENT_RATIO = 1e-12

#: A blocker is collinear with a ray (and blocks it when it overlaps the ray's
#: interior) when both the sine of their angle and the blocker's distance from
#: the ray's line are below this, relative to the lengths involved.
COLLINEAR = 1e-12

#: Relative size of double-precision rounding noise.  A trigonometric
#: polynomial whose value is within 2 * ROUNDING * (sum of |coefficients|) of
#: zero is at a root (nothing more to gain); Newton iteration stops at steps
#: below ROUNDING * (1 + |theta|).
ROUNDING = 4e-16

#: Two conditions of a piece (hit within its edge) that hold on heading
#: ranges touching end to end -- a beam aimed exactly at a vertex, or running
#: along a wall's line into its end -- leave a single pose, not a piece.  It
#: is a candidate when every condition holds there within this fraction of
#: its scale; such single poses are kept only if ray casting reproduces the
#: readings from them (like slivers, ``SLIVER``), so the slack admits
#: candidates and never answers.
TOUCHING = 1e-12

#: Candidate poses of three or more readings (roots of the next beam's
#: line condition along a two-beam piece) are kept when they fall this far
#: outside the piece (radians, or metres relative to the workspace scale):
#: a beam aimed exactly at a vertex ends one piece and starts the next at
#: the same heading, and rounding can put the root just past both ends.
#: Harmless: every candidate is verified by ray casting.
PIECE_END_SLACK = 1e-12

#: Kept pieces shorter than this (radians, or metres relative to the
#: workspace scale) are verified like isolated poses (origins in free space,
#: readings reproduced by ray casting, at mid-piece): rounding can leave a
#: sliver that is not a locus -- a ray entering exactly through the vertex it
#: hits (a single invalid pose, widened to ~1e-10), or an ill-conditioned
#: ellipse over 1e-13 rad far from the origin.  Longer pieces need no check:
#: unblocked rays that reach their walls from the free side start in free
#: space and read what they should.
SLIVER = 1e-7

#: A piece is dead when a single blocker's exactly computed blocked run covers
#: it up to this fraction of its length at either end.
COVER_REL = 1e-12

#: Candidate boxes (the region a piece's rays sweep, the paths of their end
#: points) are grown by this, relative to the workspace scale, so that
#: rounding never drops a candidate edge.
BOX_MARGIN = 1e-9

#: A reading is reproduced by a pose when the ray-cast distance equals it
#: within this relative tolerance, plus ``DIRECTION_ULPS`` ulps of the
#: coordinates divided by the sine of the ray's incidence on its wall (used
#: when *verifying* isolated poses).
READING_REL = 1e-7

#: A trigonometric equation whose coefficients are all below this (relative
#: to their natural scale) is treated as identically zero: the constraint holds
#: for every angle (continuum answers, degenerate rigs).
IDENTICALLY_ZERO = 1e-10

#: Isolated poses (three or more readings) whose hits lie farther than this
#: many ulps of the map's largest coordinate from the lines of the walls their
#: rays hit are polished by Gauss-Newton steps on those lines; nearer ones are
#: exact to rounding already and are left as found.
POSE_EXACT_ULPS = 64

#: Newton polishing of isolated three-reading poses stops at this step size.
POSE_POLISH = 1e-15

#: A study's true pose counts as *found* when a returned locus passes within
#: this of it: radians of heading, and metres of position (relative to the
#: workspace scale) at that heading.  Loci are exact to rounding; a locus the
#: solver missed is off by far more.  (Kept as loose as the tests' "on a
#: locus" checks: end points at rounding-level tangencies are accurate to
#: about sqrt(machine eps) only.)
TRUE_POSE = 1e-7

#: Study positions (and offset beam origins) nearer than this to a wall,
#: relative to the workspace scale, are left out of a study: rounding can
#: call such a point free while ray casting from it reads ~1e-15 m, and no
#: robot stands a few micrometres from a wall.
STUDY_CLEARANCE = 1e-6

#: Largest coordinate magnitude (metres, |x| and |y| of every vertex and beam
#: origin) for which the tolerances above hold.  Measured, not assumed
#: (``python bench/coordinates.py``): random maps of the property tests
#: (5 cm to 150 m) moved to growing distances from (0, 0), three true poses
#: each, the true pose required on a returned locus within 1e-7 of the map's
#: size and every locus to reproduce the readings.  All 960 checks pass at
#: 5e5 m (worst miss 1.2e-8 of the map's size), all 576 at 1e5 m; at 1e6 m
#: the first failure appears (1 in 192: a 5 cm map whose true pose lies
#: 3.8 mm from every locus), and at 2e6 m and 4e6 m a few in 192 fail.
#: Smaller maps reach less far: with maps of 1 mm, 2 of 192 checks fail at
#: 1e4 m (true poses 0.08 and 0.24 mm from every locus) and none of 288 at
#: 5e3 m; with maps of 0.1 mm none of 192 at 1e3 m; with maps of 5 cm none
#: of 288 at 2.5e5 m.  Hence the second bound,
#: MAX_COORDINATE_RATIO times the map's size (see :func:`max_coordinate`).
#: Maps farther out are refused, naming the vertex, rather than answered
#: wrongly: shift them to a local origin.
MAX_COORDINATE = 5.0e5
MAX_COORDINATE_RATIO = 5.0e6


def max_coordinate(size: float) -> float:
    """Largest coordinate magnitude (metres) the tolerances hold for in a map ``size`` metres across."""
    return min(MAX_COORDINATE, MAX_COORDINATE_RATIO * size)

#: A query is ill-conditioned when its conditioning estimate
#: (:mod:`rangeloc.conditioning`: first-order errors of its poses, relative to
#: the map's size, of its headings, and of the readings reproduced, relative
#: to the shortest one) exceeds this: the answer is then only as good as the
#: input allows, not as the tolerances above; ``rangeloc locate`` says so on
#: stderr.  Equal to ``READING_REL``, the accuracy isolated poses are held to.
CONDITIONING = READING_REL

#: Smallest map (diagonal of its bounding box, metres) the tolerances hold
#: for, measured like MAX_COORDINATE at the origin: every check passes for
#: maps of 1 cm down to 1e-6 m (192 of 192), while maps of 1e-9 m and 1e-12 m
#: give loci that do not reproduce their readings.  (Far from the origin the
#: coordinates' rounding matters relative to the map's size: see
#: MAX_COORDINATE, measured with maps of 5 cm and more.)
MIN_MAP_SIZE = 1.0e-6

#: An edge shorter than this fraction of its map's size is refused: its
#: direction is lost in the rounding of its end points (and dividing by its
#: length overflows for subnormal lengths).  Below MIN_PIECE's resolution.
SHORT_EDGE = 1.0e-12

#: Bounded-noise cells are grown by this, relative to the larger of the map's
#: scale and its largest coordinate, and an edge must clear a cell by as much
#: to prove that it blocks every pose of the cell: rounding of the cells'
#: construction never shrinks them.
NOISE_MARGIN = 1e-11

#: Where GEOS cannot union a region's cells (a TopologyException: cells of
#: different pairs whose sides cross a rounding apart), each cell is grown by
#: this, relative to 1 plus the cells' largest coordinate, and the grown cells
#: are united: an outward union, so it still holds every cell.
UNION_MARGIN = 1e-9

# ----------------------------------------------------------------------
# single readings: areas (rangeloc.areas)

#: Default Hausdorff distance (metres) between an area's polygons and the
#: exact boundary curves.  The curves are sampled with chords within half of
#: it; the other half is left for the repair of polygons whose chords cross
#: where two exact curves run closer together than the chords' error.
AREA_TOLERANCE = 1e-3

#: End points of boundary stretches within this distance (relative to 1 plus
#: the workspace scale) are one vertex of the arrangement; a curve ending
#: this close to another is split there (a T-junction).  Far below any
#: tolerance, far above the rounding of crossings refined on the exact curves.
AREA_SNAP = 1e-9

#: Newton refinement of a crossing of two curves stops when they are this
#: close (relative to 1 plus the workspace scale).
AREA_NEWTON = 1e-12

#: Stretches shorter than this (relative to 1 plus the workspace scale) are
#: dropped: their end points are one vertex.
AREA_MIN_STRETCH = 1e-10

#: Each face of the arrangement is decided by the exact membership predicate
#: at one probe point, offset from a boundary stretch by at most this fraction
#: of the tolerance (and far less than the gap tangent curves leave).
AREA_PROBE = 1e-2

#: Smallest probe offset, relative to the coordinates: above their rounding.
AREA_PROBE_FLOOR = 1e-11

#: Half-edges leaving a vertex within this angle (radians) of each other
#: leave along the same tangent (curves touching there, like a circle and the
#: parallel line it ends): they are ordered by curvature.
AREA_TANGENT_ANGLE = 1e-9
