"""The finite-element core: meshes, elements, numba kernels, assembly, constraints,
the model and its integrators."""
