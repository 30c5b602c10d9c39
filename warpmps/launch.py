"""The one place that calls ``wp.launch``: every launch of the library goes through :func:`launch`."""

from __future__ import annotations

import warp as wp


def launch(kernel, dim, inputs, outputs, device):
    """Launch kernel over dim threads on device, inputs first and outputs last, as kernels declare them."""
    wp.launch(kernel, dim=dim, inputs=inputs, outputs=outputs, device=device)
