site_name: rijke-cosim
site_description: FMI co-simulation components for the active control of thermoacoustic oscillations
docs_dir: docs
strict: true
theme:
  name: readthedocs
nav:
  - Home: index.md
  - User guide:
      - Commands: guide/commands.md
      - Scenarios: guide/scenarios.md
      - Studies on Dask: guide/studies.md
      - Python: guide/python.md
  - The FMUs: fmus.md
  - Using the FMUs elsewhere: elsewhere.md
  - FMI 3.0: fmi3.md
  - Platforms: platforms.md
  - The model: model.md
  - Controllers: controllers.md
  - Accuracy and stability: accuracy.md
  - Design: design.md
  - Tests: testing.md
  - Benchmarks: benchmarks.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            show_source: false
            show_root_heading: true
            members: false
            docstring_style: sphinx
markdown_extensions:
  - tables
  - toc:
      permalink: true
