"""The scenes: the specimens of the demos (mesh, boundaries, conditions, response, load control).  What each is
compared with, and its plot, is in :mod:`coupling.comparisons`."""
