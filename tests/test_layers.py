"""The layering of the package, read from its imports (docs/architecture.md).

The numerical core (frames, config, sensor, targets, plan/, calib/, brdf/) imports nothing
from the rig, the acquisition, the renderings, the CLI or the workflows; no two parts import
each other in a cycle. An edge allowed for a while would be listed in ``PENDING`` with what
removes it; one that is gone must leave the list.
"""

import ast
from pathlib import Path

import robogonio

SRC = Path(robogonio.__file__).parent
CORE = {
    "frames",
    "camera",
    "channels",
    "errors",
    "registry",
    "config",
    "sensor",
    "targets",
    "plan",
    "calib",
    "brdf",
}
#: What the core may not import.
ABOVE_CORE = {"rig", "acquire", "render", "cli", "workflows", "__main__"}
PENDING: dict = {}


def part(module: str) -> str:
    """The part of the package a module belongs to: its subpackage or top-level module."""
    bits = module.split(".")
    return bits[1] if len(bits) > 1 else "robogonio"


def edges() -> dict:
    out = {}
    for path in SRC.rglob("*.py"):
        rel = path.relative_to(SRC.parent).with_suffix("")
        mod = ".".join(rel.parts).removesuffix(".__init__")
        src = part(mod) if mod != "robogonio" else "robogonio"
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            for name in names:
                if name == "robogonio" or name.startswith("robogonio."):
                    dst = part(name) if name != "robogonio" else "robogonio"
                    if dst != src:
                        out.setdefault((src, dst), set()).add(mod)
    return out


def test_the_core_imports_nothing_above_it():
    bad = {
        e: sorted(m)
        for e, m in edges().items()
        if e[0] in CORE and (e[1] in ABOVE_CORE or e[1] == "robogonio") and e not in PENDING
    }
    assert not bad, f"the numerical core imports from above it: {bad}"


def test_no_two_parts_import_each_other():
    graph = {}
    for a, b in edges():
        if (a, b) not in PENDING:
            graph.setdefault(a, set()).add(b)

    def reaches(a, b, seen=()):
        return any(
            n == b or (n not in seen and reaches(n, b, (*seen, n))) for n in graph.get(a, ())
        )

    cycles = sorted({tuple(sorted((a, b))) for a in graph for b in graph[a] if reaches(b, a)})
    assert not cycles, f"parts that import each other (directly or through others): {cycles}"


def test_pending_edges_still_exist():
    stale = sorted(set(PENDING) - set(edges()))
    assert not stale, f"remove from PENDING, these imports are gone: {stale}"


#: The size limits: no function over 80 lines or with more
#: than 8 parameters, each module of the CLI under 400 lines. A function allowed over them
#: would be listed (name: size now), could only shrink, and would leave the list once within.
MAX_LINES, MAX_PARAMS, CLI_LINES = 80, 8, 400
OVER_LINES: dict = {}
OVER_PARAMS: dict = {}


def sizes():
    lines, params = {}, {}
    for path in SRC.rglob("*.py"):
        mod = ".".join(path.relative_to(SRC).with_suffix("").parts).removesuffix(".__init__")
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                name = f"{mod}.{node.name}"
                a = node.args
                n = len(a.posonlyargs) + len(a.args) + len(a.kwonlyargs)
                n -= bool(a.args) and a.args[0].arg in ("self", "cls")
                lines[name] = max(lines.get(name, 0), node.end_lineno - node.lineno + 1)
                params[name] = max(params.get(name, 0), n)
    return lines, params


def test_functions_stay_small():
    lines, params = sizes()
    for measured, allowed, limit, what in (
        (lines, OVER_LINES, MAX_LINES, "lines"),
        (params, OVER_PARAMS, MAX_PARAMS, "parameters"),
    ):
        over = {k: v for k, v in measured.items() if v > limit}
        grown = {k: v for k, v in over.items() if v > allowed.get(k, limit)}
        assert not grown, f"functions over {limit} {what} (or grown): {grown}"
        done = sorted(set(allowed) - set(over))
        assert not done, f"these meet the goal now, take them off the list: {done}"
    for path in sorted((SRC / "cli").glob("*.py")):
        n = len(path.read_text().splitlines())
        assert n < CLI_LINES, f"cli/{path.name} has {n} lines, the limit is {CLI_LINES}"
