"""jwnn: tracking deformable objects with weightless neural networks (WiSARD / DRASiW) in JAX."""

__version__ = "0.1.0"
