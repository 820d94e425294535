# The checks CI runs (.ci/run), before each commit: ruff's lint and format, and mypy.
#   .venv/bin/pip install -e ".[dev]" && .venv/bin/pre-commit install
# Every hook runs the tool of the project's own environment (.venv, as README.md sets it up): the same versions
# as CI, mypy with the project's dependencies to type against, and no hook repository to fetch.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: .venv/bin/ruff check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: ruff-format
        name: ruff format
        entry: .venv/bin/ruff format --force-exclude
        language: system
        types_or: [python, pyi]
      # mypy checks cgda/ and robots/ whole (the files pyproject.toml names), whichever files changed: a change
      # in one module can break a caller in another.
      - id: mypy
        name: mypy
        entry: .venv/bin/mypy
        language: system
        types_or: [python, pyi]
        pass_filenames: false
