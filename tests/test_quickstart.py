"""The README's Python quick start runs as written and solves its task."""

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parent.parent / "README.md"


def quick_start() -> str:
    """The first ```python block of the README."""
    block = re.search(r"```python\n(.*?)```", README.read_text(), re.S)
    assert block, "README.md has no python code block"
    return block.group(1)


def test_the_readme_has_a_short_quick_start():
    code = quick_start()
    assert "mjx_tamp.solve(" in code and len(code.splitlines()) <= 12


@pytest.mark.slow
def test_the_quick_start_solves_and_writes_its_files(tmp_path, capsys):
    code = quick_start().replace('"out/quickstart"', repr(str(tmp_path)))
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)  # noqa: S102
    assert scope["solution"].solved
    assert capsys.readouterr().out.startswith("True ")
    for name in ("plan.json", "plan.gif", "plan.png"):
        assert (tmp_path / name).stat().st_size > 1000
