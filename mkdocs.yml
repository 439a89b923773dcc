# The documentation site: `mkdocs build --strict` (tests/test_docs_site.py builds it in the suite).
site_name: rrcc-torch
site_description: Natural-gradient actor-critic with random rectangular coarse coding, for TorchRL
docs_dir: docs
exclude_docs: |
  /hooks.py
validation:  # with --strict each of these fails the build
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
theme:
  name: material
hooks:
  - docs/hooks.py
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
nav:
  - Home: index.md
  - Algorithm: algorithm.md
  - Environments: envs.md
  - Training: training.md
  - Learners: learners.md
  - Results: results.md
  - Benchmarks: benchmarks.md
  - Notebooks:
      - notebooks/quickstart.ipynb
      - notebooks/reproduce_figure.ipynb
      - notebooks/pretrained.ipynb
  - API reference:
      - rrcc_torch: api/core.md
      - rrcc_torch.envs: api/envs.md
      - rrcc_torch.trainers: api/trainers.md
plugins:
  - search
  - mkdocs-jupyter:
      include: ["*.ipynb"]
      execute: true
      allow_errors: false  # a failing cell fails the build
      cache: false  # the cache is keyed on the notebook alone, not on the code it runs
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            extensions:
              - docs/hooks.py:PackageDirs
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            members_order: source
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            heading_level: 2
