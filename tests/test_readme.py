"""The README's Python examples run as written (an API change that breaks one fails here)."""

import inspect
import pathlib
import re

import pytest

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), re.S)


def test_readme_has_the_examples():
    # the dynamics example, the PettingZoo example and the Gymnasium registration example
    assert len(BLOCKS) >= 3


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_readme_python_block_runs(index, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    try:
        exec(compile(BLOCKS[index], f"README.md python block {index}", "exec"), namespace)
    finally:
        for value in namespace.values():
            if isinstance(value, type) or inspect.ismodule(value):
                continue  # close the example's env objects, not classes or modules
            close = getattr(value, "close", None)
            if callable(close) and hasattr(value, "step"):
                close()
