"""The core speaks in the domain's words; the command line names its own flags.

Every value or option a core error names (``robogonio.errors.ParameterError``) must be a flag
of the ``robogonio`` command, and no message of the core may write a flag itself.
"""

import ast
import re

import pytest

from robogonio.cli import build_parser, main
from robogonio.exits import flag
from test_layers import CORE, SRC, part

FLAG_IN_TEXT = re.compile(r"(?<![\w-])--[a-z][a-z-]+")


def core_files():
    for path in SRC.rglob("*.py"):
        mod = ".".join(path.relative_to(SRC.parent).with_suffix("").parts)
        if part(mod.removesuffix(".__init__")) in CORE:
            yield path


def named_keywords(tree) -> set[str]:
    """The ``parameter`` and ``option`` names an error is raised with, and ``option = ...``."""
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, "id", "") in {
            "ParameterError",
            "ConfigError",
            "naming",
        }:
            args = [a for a in node.args[1:3] if isinstance(a, ast.Constant)]
            args += [k.value for k in node.keywords if k.arg in ("parameter", "option")]
            names |= {a.value for a in args if isinstance(getattr(a, "value", None), str)}
        if isinstance(node, ast.Assign) and [getattr(t, "id", "") for t in node.targets] == [
            "option"
        ]:
            names.add(node.value.value)
    return names


def cli_flags() -> set[str]:
    """Every option string of the command and its subcommands."""
    flags, todo = set(), [build_parser()]
    while todo:
        p = todo.pop()
        for a in p._actions:
            flags |= set(a.option_strings)
            if isinstance(a.choices, dict):  # the subcommands' parsers
                todo += [v for v in a.choices.values() if hasattr(v, "_actions")]
    return flags


def test_every_name_a_core_error_gives_is_a_flag():
    named = set().union(*(named_keywords(ast.parse(p.read_text())) for p in core_files()))
    assert {"step_deg", "board", "captures", "drop_outliers", "overwrite"} <= named
    missing = sorted(n for n in named if flag(n) not in cli_flags())
    assert not missing, f"core errors name values the command line has no flag for: {missing}"


def test_no_core_message_writes_a_flag():
    found = []
    for path in core_files():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Raise) and node.exc is not None:
                for c in ast.walk(node.exc):
                    if isinstance(c, ast.Constant) and isinstance(c.value, str):
                        found += [f"{path.name}: {m}" for m in FLAG_IN_TEXT.findall(c.value)]
    assert not found, f"core error messages name command-line flags: {found}"


@pytest.mark.parametrize(
    ("argv", "line"),
    [
        (["plan", "--step-deg", "0", "--no-plot"], "--step-deg: the grid step must be in (0, 90]"),
        (["calibrate", "intrinsics", "--images", "x", "--board", "24-17"], "--board: a board is"),
    ],
)
def test_the_command_line_adds_the_flag(argv, line, tmp_path, capsys):
    assert main([*argv, "--out", str(tmp_path / "o")]) == 2
    assert line in capsys.readouterr().err
