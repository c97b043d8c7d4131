"""Independent implementations of the step: the NumPy reference (``reference_numpy``), a fast
NumPy peer (``numpy_step``) and a Warp peer (``warp_step``, needs warp-lang)."""
