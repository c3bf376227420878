# The docs site: `mkdocs build --strict` (run in .ci/run) builds docs/ into build/site/ (ignored by git).
# Preview: `mkdocs serve`, or `python -m http.server -d build/site`.
site_name: mjfrontal
site_description: MuJoCo simulator, agents and benchmark for frontal-view person shooting with drones
docs_dir: docs
site_dir: build/site
exclude_docs: |
  hooks/
use_directory_urls: false  # plain .html files: the built site also reads from disk, without a server

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes  # a section's index.md is the section's own page
    - navigation.top
    - navigation.footer
    - toc.follow
    - content.code.copy
    - search.suggest
  palette:
    - scheme: default
      primary: indigo
      toggle: {icon: material/weather-night, name: Dark mode}
    - scheme: slate
      primary: indigo
      toggle: {icon: material/weather-sunny, name: Light mode}

extra_css:
  - stylesheets/extra.css

markdown_extensions:
  - admonition
  - footnotes
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.snippets:   # CHANGELOG.md and CONTRIBUTING.md live at the top of the checkout, included here
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: ["."]
          options:
            extensions:
              - docs/hooks/sphinx_roles.py:SphinxRoles  # the docstrings' :mod:/:class: roles as code spans
            docstring_style: google
            docstring_options:  # the docstrings write "Args:" loosely ("faces / hpid / dataset: ..."): no warning for that
              warn_unknown_params: false
              warn_missing_types: false
            show_if_no_docstring: true  # every public name, documented or not
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            heading_level: 2
            members_order: source
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            filters: ["!^_"]

validation:  # every one of these a warning, so --strict fails on it
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Guide:
      - Simulator: simulator.md
      - Environments:
          - envs/index.md
          - FrontalShot-v0: envs/frontal-shot.md
          - FrontalShotContinuous-v0: envs/frontal-shot-continuous.md
      - Procedural heads: procedural-heads.md
      - Data (HPID): data.md
      - Training: training.md
      - Sweeps on a cluster: cluster.md
      - Evaluation: evaluation.md
      - Face detector: detector.md
      - Reproducing the paper: reproducing.md
  - Results:
      - Results: results.md
      - Beyond the paper: beyond.md
      - Sim-to-real:
          - The recipe: sim2real-recipe.md
          - Lab notes: sim2real.md
      - Benchmarks: benchmarks.md
  - Reference:
      - API reference:
          - api/index.md
          - mjfrontal.envs: api/envs.md
          - mjfrontal.data: api/data.md
          - mjfrontal.sim: api/sim.md
          - mjfrontal.accel: api/accel.md
          - mjfrontal.agents: api/agents.md
          - mjfrontal.training: api/training.md
          - mjfrontal.evaluation: api/evaluation.md
          - mjfrontal.deploy: api/deploy.md
      - Reliability: reliability.md
      - Citing: citing.md
  - Development:
      - Layout: layout.md
      - Extending: extending.md
      - Contributing: contributing.md
      - Changelog: changelog.md
