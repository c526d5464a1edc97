# pre-commit install   (then ruff and mypy run on each commit, as .ci/run runs them)
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff (lint)
        entry: python tools/check.py ruff
        language: system
        types: [python]
        pass_filenames: false
      - id: mypy
        name: mypy (types, over the package)
        entry: python tools/check.py mypy
        language: system
        types: [python]
        pass_filenames: false
