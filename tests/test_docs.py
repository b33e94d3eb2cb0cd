"""The documentation's examples run: ``docs/api.md`` as doctests, the README's script."""

import doctest
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE


@pytest.mark.parametrize("page", ["docs/api.md"])
def test_the_examples_of_a_page_run(page):
    r = doctest.testfile(str(ROOT / page), module_relative=False, optionflags=FLAGS)
    assert r.attempted > 10 and r.failed == 0, f"{page}: {r.failed} of {r.attempted} failed"


def test_the_readme_script_runs(tmp_path, monkeypatch):
    text = (ROOT / "README.md").read_text()
    code = text.split("```python\n", 1)[1].split("```", 1)[0]
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "README.md", "exec"), {})
    assert (tmp_path / "brdf.binary").stat().st_size > 0
