site_name: lbkan-fmu
site_description: Lyapunov-based KAN adaptive control in fixed-step co-simulation with built-in and FMU plants
docs_dir: docs
validation:
  anchors: warn        # a link to a heading that is gone fails --strict
# Build with: pip install ".[docs]" && mkdocs build --strict (tests/test_docs.py does the same).
exclude_docs: |
  _hooks/
hooks:
  - docs/_hooks/generate.py
theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
    - search.highlight
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.details
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_signature_annotations: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            heading_level: 1
# One page per subject: a new page is a file under docs/ and one line here. The key reference and
# the API pages are written by docs/_hooks/generate.py (the API list fills itself from the packages).
nav:
  - Home: index.md
  - User guide:
      - guide/index.md
      - Runs and results: guide/running.md
      - Metrics: guide/metrics.md
      - Scenario files: guide/scenarios.md
      - Every scenario key: guide/scenario-keys.md
      - Test signals: guide/signals.md
      - FMU plants: guide/fmu-plants.md
      - Bringing your own FMU: guide/own-fmu.md
      - SSP systems of FMUs: guide/ssp.md
      - The exported controller: guide/export.md
      - Sweeps: guide/sweeps.md
      - Monte Carlo and Table I: guide/monte-carlo.md
      - Plots and explain: guide/plots.md
      - The linear rivals: guide/rivals.md
      - H∞ and MRAC: guide/adaptive-rivals.md
      - Mechanical plants (order 2): guide/second-order.md
      - The two-link arm: guide/arm.md
  - Method: method.md
  - Results:
      - results/index.md
      - The paper comparison: results/paper.md
      - The Γ study: results/gamma.md
      - Rivals × scenarios: results/rivals.md
      - The two-link arm: results/arm.md
  - Design:
      - design/index.md
      - Architecture and layering: design/architecture.md
      - The loops: design/loops.md
      - "The search: screen, then decide exactly": design/search-screening.md
      - Adding a controller or a plant: design/extending.md
      - Choices where the spec is silent: design/choices.md
  - Speed:
      - speed/index.md
      - The sittings' log: speed-log.md
  - API reference: []
