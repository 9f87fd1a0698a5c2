# The same checks as .ci/run, with the tools the test extra installs (pip install -e ".[dev]"
# adds pre-commit itself; then `pre-commit install`). Local hooks, so that a commit is
# checked by exactly the ruff and mypy versions CI uses, and no hook environment is fetched.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: ruff check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: ruff-format
        name: ruff format
        entry: ruff format --force-exclude
        language: system
        types_or: [python, pyi]
      - id: mypy
        name: mypy (every package, .ci/mypy)
        entry: python .ci/mypy
        language: system
        types_or: [python, pyi]
        pass_filenames: false
