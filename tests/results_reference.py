"""The former Python paths of the columnar results, kept as references.

The bulk paths of rangeloc.loci (locus objects made by
``_core.instances``, JSON dicts by ``_core.Records.build``, JSON text by
``_core.dumps``) must give exactly what these plain constructions give:
the locus objects as the blocks made them by iterating their arrays (tuples
of edges, float headings, array rows as views), the JSON objects from the
arrays' ``tolist()``, the documents through ``json.dumps``.
"""

from __future__ import annotations

import numpy as np

from rangeloc.loci import ArcBlock, PointBlock, SegmentBlock, conics


def locus_fields(block) -> list[dict]:
    """The fields of each locus of an arc, segment or point block, as the former ``loci()`` made them."""
    edges = [tuple(e) for e in block.edges.tolist()]
    if isinstance(block, ArcBlock):
        return [{"edges": e, "theta_lo": lo, "theta_hi": hi, "center": c, "basis": b, "query": block.query}
                for e, lo, hi, c, b in zip(edges, block.theta[:, 0].tolist(), block.theta[:, 1].tolist(), block.center, block.basis)]
    if isinstance(block, SegmentBlock):
        return [{"edges": e, "theta": t, "start": s, "end": f, "query": block.query}
                for e, t, s, f in zip(edges, block.theta.tolist(), block.start, block.end)]
    assert isinstance(block, PointBlock)
    return [{"edges": e, "theta": t, "position": p, "query": block.query}
            for e, t, p in zip(edges, block.pose[:, 2].tolist(), block.pose[:, :2])]


def _witnesses(query, poses: np.ndarray) -> list[dict]:
    origins, hits = query.witness_points(poses)
    out = []
    for k in range(len(poses)):
        w = {"theta": float(poses[k, 2]), "position": poses[k, :2].tolist(), "hits": hits[k].tolist()}
        if np.any(query.rig.origins != 0.0):
            w["origins"] = origins[k].tolist()
        out.append(w)
    return out


def block_json(block) -> list[dict]:
    """The JSON objects of an arc, segment or point block, one dict at a time from ``tolist()``."""
    edges = block.edges.tolist()
    if isinstance(block, ArcBlock):
        conic = conics(block.center, block.basis)
        wit = _witnesses(block.query, block.witness_poses())
        return [{"kind": "arc", "edges": edges[k], "theta": block.theta[k].tolist(), "center": block.center[k].tolist(),
                 "basis": block.basis[k].tolist(), "conic": conic[k].tolist(), "witness": wit[k]} for k in range(len(block))]
    if isinstance(block, SegmentBlock):
        wit = _witnesses(block.query, block.witness_poses())
        return [{"kind": "segment", "edges": edges[k], "theta": float(block.theta[k]), "start": block.start[k].tolist(),
                 "end": block.end[k].tolist(), "witness": wit[k]} for k in range(len(block))]
    assert isinstance(block, PointBlock)
    wit = _witnesses(block.query, block.pose)
    return [{"kind": "point", "edges": edges[k], "theta": float(block.pose[k, 2]), "position": block.pose[k, :2].tolist(),
             "witness": wit[k]} for k in range(len(block))]


def document(result) -> dict:
    """The ``rangeloc-loci/1`` document of a result whose blocks are arc, segment and point blocks."""
    loci = []
    for b in result.loci.blocks:
        loci.extend(block_json(b))
    return {"format": result.FORMAT, "query": result.query.to_json(), "loci": loci, "stats": dict(result.stats)}
