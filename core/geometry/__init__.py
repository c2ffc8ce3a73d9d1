"""Object geometry (docs/design.md §4): mesh loading with units, repair, mass properties, convex decomposition
(CoACD, cached on disk) with the hull-to-mesh distance, the prepared object, and grasp similarity (§10).

Above `formats` (the decomposition cache is written through it) and the vocabulary; it knows no gripper,
simulation or protocol.
"""
