"""Export of results for other tools (GIS viewers, web maps, notebooks).

:func:`result_to_geojson` turns a :class:`~rangeloc.loci.Result` into a
GeoJSON FeatureCollection in the workspace's frame (metres; GeoJSON viewers
that assume longitude/latitude will show it at "null island", which is fine
for inspection tools that take planar coordinates):

* an :class:`~rangeloc.loci.EllipticArc` becomes a LineString of sensor
  positions, sampled finely enough that the polyline stays within
  ``max_error`` (default 1 mm) of the exact curve;
* a :class:`~rangeloc.loci.Segment` becomes a two-point LineString (exact);
* an :class:`~rangeloc.loci.IsolatedPose` becomes a Point;
* an :class:`~rangeloc.areas.Area` (one reading) becomes a Polygon (its
  exterior and holes, within the area's ``tolerance`` of the exact boundary),
  with ``area`` (m^2) and ``tolerance`` (m) among its properties and its
  witness heading as ``theta``;
* a bounded-noise :class:`~rangeloc.regions.Region` becomes the Polygon (or
  MultiPolygon) of its cells' union, with its ``area`` (m^2) and, for three
  or more readings, its least-squares ``pose``.

The heading is not a coordinate: each feature's properties give ``kind``,
``edges`` (workspace edge indices, beam by beam), ``theta`` (the heading
range ``[lo, hi]`` in radians, ``lo == hi`` for fixed headings),
``theta_deg`` (the same in degrees), ``length`` (metres) and ``index`` (the
locus's position in ``result.loci``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..loci import EllipticArc, IsolatedPose, Locus, Result, Segment

#: Largest distance between an exported polyline and the exact curve, metres.
MAX_ERROR = 1e-3


def arc_samples(arc: EllipticArc, max_error: float = MAX_ERROR) -> np.ndarray:
    """Headings at which to sample an arc so the chords stay within ``max_error`` metres.

    The position is ``p(t) = c + cos t u + sin t v``, so ``|p''(t)| = |p(t) - c|
    <= a``, the semi-major axis (largest singular value of ``[u v]``).  A chord
    over a heading step h is within ``a h^2 / 8`` of the curve (the error bound
    of linear interpolation, the sagitta for a circle), so
    ``h = sqrt(8 max_error / a)`` suffices, whatever the curvature; it also
    holds for a flat ellipse (a segment traced back and forth).

    Returns
    -------
    numpy.ndarray
        Increasing headings (radians) from ``theta_lo`` to ``theta_hi``, both included.
    """
    if not max_error > 0:
        raise ValueError(f"max_error must be positive, got {max_error!r}")
    span = float(arc.theta_hi - arc.theta_lo)
    a = float(np.linalg.svd(np.asarray(arc.basis, float), compute_uv=False).max())
    if span <= 0 or a == 0:
        return np.array([arc.theta_lo, arc.theta_hi], dtype=float)
    h = math.sqrt(8.0 * max_error / a)
    n = max(1, math.ceil(span / h))
    return np.linspace(arc.theta_lo, arc.theta_hi, n + 1)


def _coords(xy) -> list:
    return [float(v) for v in xy]


def locus_to_feature(locus: Locus, index: int | None = None, max_error: float = MAX_ERROR) -> dict:
    """One locus as a GeoJSON Feature (see the module doc for the properties)."""
    props: dict = {"kind": locus.kind, "edges": [int(e) for e in locus.edges]}
    if index is not None:
        props["index"] = index
    if isinstance(locus, EllipticArc):
        theta = np.asarray(arc_samples(locus, max_error))
        pts = locus.position(theta)
        geometry = {"type": "LineString", "coordinates": [_coords(p) for p in pts]}
        lo, hi = float(locus.theta_lo), float(locus.theta_hi)
        length = float(locus.length)
    elif isinstance(locus, Segment):
        geometry = {"type": "LineString", "coordinates": [_coords(locus.start), _coords(locus.end)]}
        lo = hi = float(locus.theta)
        length = float(locus.length)
    elif isinstance(locus, IsolatedPose):
        geometry = {"type": "Point", "coordinates": _coords(locus.position)}
        lo = hi = float(locus.theta)
        length = 0.0
    elif locus.kind == "area":
        geometry = {"type": "Polygon", "coordinates": [np.asarray(r, dtype=float).tolist() for r in locus.rings]}
        lo = hi = float(locus.pose()[2])
        length = float(locus.length)
        props["area"] = float(locus.area)
        props["tolerance"] = float(locus.tolerance)
    elif locus.kind == "region":
        import shapely.geometry

        geometry = shapely.geometry.mapping(locus.union())
        geometry = json.loads(json.dumps(geometry))  # tuples to lists: plain JSON
        lo, hi = (float(v) for v in locus.theta)
        length = 0.0
        props["area"] = float(locus.area)
        if locus.pose_fit is not None:
            props["pose"] = [float(v) for v in locus.pose_fit]
    else:
        # A locus kind this exporter does not know: its own samples, as drawn elsewhere.
        poses = np.asarray(locus.sample())
        if len(poses) == 1:
            geometry = {"type": "Point", "coordinates": _coords(poses[0, :2])}
        else:
            geometry = {"type": "LineString", "coordinates": [_coords(p[:2]) for p in poses]}
        lo, hi = float(poses[0, 2]), float(poses[-1, 2])
        length = float(getattr(locus, "length", 0.0))
    props["theta"] = [lo, hi]
    props["theta_deg"] = [math.degrees(lo), math.degrees(hi)]
    props["length"] = length
    return {"type": "Feature", "geometry": geometry, "properties": props}


def result_to_geojson(result: Result, max_error: float = MAX_ERROR) -> dict:
    """A result as a GeoJSON FeatureCollection, one feature per locus.

    Parameters
    ----------
    result : Result
    max_error : float
        Largest distance, metres, between an arc's polyline and the exact arc.

    Returns
    -------
    dict
        ``{"type": "FeatureCollection", "features": [...], "rangeloc": {...}}``;
        the foreign member ``rangeloc`` carries the format name and the query
        (rig and readings).  JSON-serialisable.
    """
    features = [locus_to_feature(l, k, max_error) for k, l in enumerate(result.loci)]
    return {
        "type": "FeatureCollection",
        "features": features,
        "rangeloc": {"format": Result.FORMAT, "query": result.query.to_json(), "max_error": max_error},
    }


def write_geojson(result: Result, path: str | Path, max_error: float = MAX_ERROR) -> None:
    """Write :func:`result_to_geojson` to ``path`` (UTF-8 JSON)."""
    Path(path).write_text(json.dumps(result_to_geojson(result, max_error)) + "\n", encoding="utf-8")
