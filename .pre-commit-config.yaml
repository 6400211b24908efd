# The same checks .ci/run runs: ruff (lint + format check) and mypy on src/.
# Install once: python -m pip install pre-commit && pre-commit install
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: ruff check src tests benchmarks
        language: system
        pass_filenames: false
        types: [python]
      - id: ruff-format
        name: ruff format --check
        entry: ruff format --check src tests benchmarks
        language: system
        pass_filenames: false
        types: [python]
      - id: mypy
        name: mypy src
        entry: mypy
        language: system
        pass_filenames: false
        types: [python]
