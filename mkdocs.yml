# The docs site: `make docs` builds it into site/ (mkdocs build --strict: a broken link or a
# missing page fails the build; .ci/run runs it). The CLI reference is generated from the Typer
# app at build time (docs/hooks/cli_reference.py), the API reference by mkdocstrings.
site_name: retinakit
site_description: Software-retina hand-eye coordination - datasets, retina, ResNets, DDPG agents
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            show_source: false
            show_root_heading: true
            heading_level: 2
            members_order: source
hooks:
  - docs/hooks/cli_reference.py
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
exclude_docs: |
  /hooks/
not_in_nav: |
  /results/**
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials:
      - Datasets for LeRobot and Minari: tutorials/export-dataset.md
  - Concepts:
      - Design: design.md
      - Artifacts: concepts/artifacts.md
  - Reference:
      - CLI: reference/cli.md
      - API: reference/api.md
