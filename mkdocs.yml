# The docs site: `make docs` builds it into site/ (mkdocs build --strict: a broken link or a
# missing page fails the build; .ci/run runs it). The CLI reference is generated from the Typer
# app at build time (docs/hooks/cli_reference.py), the artifact pages, the zoo and the results
# page from the code and the repository (docs/hooks/repo_pages.py), the API reference by
# mkdocstrings.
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
  - docs/hooks/repo_pages.py
markdown_extensions:
  - admonition
  - attr_list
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
      - Your own object: tutorials/own-object.md
      - Reproduce Table V: tutorials/reproduce-table-v.md
      - Use a Glasgow retina file: tutorials/glasgow-retina.md
      - Scale out with Ray: tutorials/ray.md
      - Long runs on a small machine: tutorials/long-runs.md
      - Track a moving object: tutorials/tracking.md
      - Datasets for LeRobot and Minari: tutorials/export-dataset.md
  - Concepts:
      - The retina: concepts/retina.md
      - Objects, tables and randomisation: concepts/scenes.md
      - Locators and agents: concepts/models.md
      - Artifacts:
          - concepts/artifacts/index.md
          - images: concepts/artifacts/images.md
          - cortical: concepts/artifacts/cortical.md
          - retina: concepts/artifacts/retina.md
          - vision_model: concepts/artifacts/vision_model.md
          - agent: concepts/artifacts/agent.md
          - evaluation: concepts/artifacts/evaluation.md
      - The zoo: concepts/zoo.md
      - Experiments: concepts/experiments.md
      - The object's centre: concepts/object-centre.md
      - Why a retina: concepts/why-retina.md
      - Design: design.md
  - Results: results.md
  - Reference:
      - CLI: reference/cli.md
      - API: reference/api.md
