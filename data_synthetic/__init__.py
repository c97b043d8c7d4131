"""Synthetic data for the tests, benchmarks and notebooks (not part of the library's API).

Installed with the project (``pip install -e .``) so that tests, benchmarks and
notebooks import it by name instead of editing ``sys.path``; it sits above
``wither_jax`` and ``fitting`` and nothing in them imports it.

* ``make_fruits``, ``make_targets``, ``make_silhouette_targets``, ``make_test_meshes``:
  the fruit assets, curve and silhouette targets, committed test meshes (also scripts);
* ``meshes``: small sphere meshes (committed or cached);
* ``pyrender_masks``: pyrender's own masks and colours of a mesh, the renderer nobody here wrote;
* ``board_photos``: photos of a fruit on a ChArUco board (the photo pipeline's test data);
* ``peers``: independent implementations of the step (NumPy reference, fast NumPy, Warp).
"""
