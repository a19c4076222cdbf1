# pre-commit hooks (https://pre-commit.com): `pip install pre-commit && pre-commit install`, then
# they run on the staged files at every commit; `pre-commit run --all-files` runs them on the tree.
# Keep the ruff rev within the minor release the dev extra pins (pyproject.toml), so the hook and
# CI format alike. The lint and format settings are in pyproject.toml ([tool.ruff]).
# the shipped policies (model, statistics, reference rollout) are written by the training code: left as written
exclude: ^agents/pretrained/
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.7
    hooks:
      # lint fixes first: they can leave code the formatter then tidies
      - id: ruff-check
        args: [--fix]
      - id: ruff-format
  - repo: https://github.com/pre-commit/pre-commit-hooks
    rev: v6.0.0
    hooks:
      - id: end-of-file-fixer
      - id: trailing-whitespace
      - id: check-toml
      - id: check-yaml
      # the shipped policies and route tables are small; keep it that way
      - id: check-added-large-files
        args: [--maxkb=1024]
