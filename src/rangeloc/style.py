"""One colour scheme for every picture rangeloc draws (figures and viewer).

Plain data, so that the core, the plotting layer and the web viewer share it
without importing each other.
"""

COLORS = {
    "free": "#e6e6e6",  # free space, light grey
    "wall": "#1f4fbf",  # walls, blue
    "vertex": "#1f4fbf",
    "locus": "#ff7f0e",  # loci, orange
    "point": "#d62728",  # isolated poses of three-reading answers
    "witness": "#2ca02c",  # sensor-to-hit segments, green
    "truth": "#6a3d9a",  # the true pose of a simulation, purple
    "mirror": "#ff7f0e",  # the wrong-rotation-sense ellipse in the local view (dashed)
}
