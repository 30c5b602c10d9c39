"""Outputs: HDF5 run files (``hdf5``), particle frames (``frames``), USD (``usd``), checkpoints."""

import os


def ensure_parent(path) -> str:
    """Create the folder that will hold ``path`` (and its parents) if missing; returns the path."""
    path = os.fspath(path)
    parent = os.path.dirname(os.path.abspath(path))
    os.makedirs(parent, exist_ok=True)
    return path
