"""Specimens, boundary conditions and loading protocols of the paper's studies."""
