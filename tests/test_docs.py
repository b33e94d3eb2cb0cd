"""The documentation's examples run: each page of ``docs/api`` as doctests, the README's
script; and every public part of the package has its page.
"""

import doctest
from pathlib import Path

import pytest

import robogonio

ROOT = Path(__file__).parents[1]
PAGES = sorted((ROOT / "docs" / "api").glob("*.md"))
FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE
#: The package's parts that are not a public API of their own.
NOT_API = {"cli", "data", "exits", "progress", "errors", "__main__"}


@pytest.mark.parametrize("page", [p for p in PAGES if p.name != "README.md"], ids=lambda p: p.stem)
def test_the_examples_of_a_page_run(page):
    r = doctest.testfile(str(page), module_relative=False, optionflags=FLAGS)
    assert r.attempted >= 2 and r.failed == 0, f"{page.name}: {r.failed} of {r.attempted} failed"


def test_every_public_part_has_its_page():
    src = Path(robogonio.__file__).parent
    parts = {p.stem for p in src.iterdir() if p.suffix == ".py" or (p / "__init__.py").exists()}
    parts -= {"__init__"} | NOT_API
    assert parts == {p.stem for p in PAGES} - {"README"}
    index = (ROOT / "docs" / "api" / "README.md").read_text()
    assert all(f"({p}.md)" in index for p in parts)


def test_the_readme_script_runs(tmp_path, monkeypatch):
    text = (ROOT / "README.md").read_text()
    code = text.split("```python\n", 1)[1].split("```", 1)[0]
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "README.md", "exec"), {})
    assert (tmp_path / "brdf.binary").stat().st_size > 0
