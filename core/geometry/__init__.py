"""Geometry: SE(3) transforms, mesh loading and repair, convex decomposition, prepared objects, similarity."""
