"""The scenes: the specimens of the demos (mesh, boundaries, conditions, response, load control), each with its
comparison against pure DEM or a closed form and its plot."""
