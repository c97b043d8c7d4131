# `make docs`: the HTML site in site/ (mkdocs-material; the API reference from the docstrings by
# mkdocstrings; the notebooks by mkdocs-jupyter, executed by `make docs`, not by the tests' build).
site_name: wither-jax
site_description: A differentiable simulator of fruit withering, in JAX, made for fitting.
docs_dir: docs
site_dir: site
strict: true
exclude_docs: hooks.py
hooks: [docs/hooks.py]
theme:
  name: material
  features: [navigation.sections, content.code.copy]
nav:
  - Home: index.md
  - Guides:
      - The model: model.md
      - Fitting: fitting.md
      - From photos: photos.md
      - Batch sweeps: batch.md
      - Rendering: rendering.md
      - Skin shell: skin_shell.md
      - Turgor and softening: turgor.md
      - Fruit presets: fruit_presets.md
      - Validation: validation.md
  - Notebooks:
      - Quick start: notebooks/01_quickstart.ipynb
      - Fitting a volume curve: notebooks/02_fit_volume_curve.ipynb
      - Fitting silhouettes: notebooks/03_fit_silhouettes.ipynb
      - Skin and rendering: notebooks/04_skin_and_rendering.ipynb
      - A batch sweep: notebooks/05_batch_sweep.ipynb
      - From photos: notebooks/06_photos.ipynb
  - API reference:
      - wither_jax: api/wither_jax.md
      - fitting: api/fitting.md
plugins:
  - search
  - mkdocs-jupyter:
      execute: !ENV [WITHER_DOCS_EXECUTE, false]
      include_source: true
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            # Arguments are documented by name, often several at once ("rtol, atol"), their types in the
            # signatures where they have one.
            docstring_options: {warn_unknown_params: false, warn_missing_types: false}
            show_source: false
            show_if_no_docstring: true
            show_root_heading: true
            show_submodules: false
            members_order: source
            filters: ["!^_"]
            show_signature_annotations: false
            merge_init_into_class: true
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
