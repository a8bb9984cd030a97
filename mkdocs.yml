site_name: quavmj
site_description: A MuJoCo-physics testbed for quadrotor formation control
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  font: false  # no request to Google Fonts: the site works offline and tells no third party who reads it
  features:
    - navigation.sections
    - navigation.top
    - search.suggest
    - search.highlight
    - content.code.copy
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          # controllers/ installs as quavmj.controllers (pyproject's package-dir): read from its folder
          paths: [., controllers]
          options:
            show_source: false
            show_root_heading: true
            heading_level: 2
            docstring_style: google
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Architecture: architecture.md
  - Reference:
      - CLI: cli.md
      - Scenario keys: scenario.md
      - Run directory: run-directory.md
      - Python API: api.md
  - Controllers:
      - Your own controller: controllers/index.md
      - Realizable controllers: controllers/realizable.md
  - Airframes: airframes.md
  - Sensing and network: sensing-network.md
  - Studies:
      - Reproducing the paper: studies/reproduction.md
      - Sweeps: studies/sweeps.md
      - Robustness atlas: studies/robustness.md
  - Recordings:
      - Rerun: recordings/rerun.md
      - MCAP: recordings/mcap.md
  - Environments and video: environments.md
  - Performance: performance.md
  - Development:
      - Tests and the mutation run: development.md
      - Writing these pages: writing-docs.md
