"""Modeling from scratch (RigMesh, Borosán et al. 2012; Teddy, Igarashi et al. 1999): a closed 2D
stroke becomes a smooth inflated part with its skeleton and skin weights at once.

- :mod:`systems.modeling.stroke`: the stroke is checked, closed, oriented and resampled;
- :mod:`systems.modeling.axis`: the constrained Delaunay triangulation, its chordal axis and
  Teddy's pruning of insignificant branches;
- :mod:`systems.modeling.inflate`: the watertight mesh, round cross-sections whose radius is the
  distance to the outline;
- :mod:`systems.modeling.rig`: the skeleton along the pruned axis and the skin weights;
- :mod:`systems.modeling.skin_weights`: automatic smooth skin weights from the distance of each
  vertex to the bones (the sketched parts' and the squid's);
- :mod:`systems.modeling.part`: all of it from a stroke and a view (:func:`sketch_part`);
- :mod:`systems.modeling.solve`: the sparse SPD solves (an LDLᵀ kernel), and
  :mod:`systems.modeling.reference` the float64 twins of the modeling kernels;

The edit operations ``sketch``, ``mirror`` and ``transform`` that use them are in
:mod:`systems.editing.part_ops`, with the other edit operations (modeling never imports editing).
"""
