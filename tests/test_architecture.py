"""The package's structure: its import graph has no cycle, each kind of work lives in its layer,
one override path, the CLI starts without the numerical stack, and failures are matched by
class. The import graph is read from the source (ast), so these checks run in milliseconds."""

from __future__ import annotations

import ast
import graphlib
import json
import subprocess
import sys
from pathlib import Path

import pytest

import torsim

PACKAGE_DIR = Path(torsim.__file__).parent
BENCHMARKS_DIR = PACKAGE_DIR.parent / "benchmarks"  # a package of its own, beside torsim


def _module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imported(node: ast.Import | ast.ImportFrom, module: str, is_package: bool) -> list[str]:
    """The dotted names an import statement asks for (a ``from m import x`` gives m.x, which
    is resolved to a module or to m by :func:`_resolve`)."""
    if isinstance(node, ast.Import):
        return [alias.name for alias in node.names]
    if node.level:  # relative: from the importer's package, one level up per extra dot
        base = module.split(".") if is_package else module.split(".")[:-1]
        base = base[: len(base) - node.level + 1]
        prefix = ".".join(base + ([node.module] if node.module else []))
    else:
        prefix = node.module or ""
    return [f"{prefix}.{alias.name}" for alias in node.names] + [prefix]


def _resolve(name: str, modules: set[str]) -> str | None:
    """The longest prefix of ``name`` that is a module of the package (None: not ours)."""
    parts = name.split(".")
    for n in range(len(parts), 0, -1):
        candidate = ".".join(parts[:n])
        if candidate in modules:
            return candidate
    return None


def _ancestors(module: str) -> list[str]:
    parts = module.split(".")
    return [".".join(parts[:n]) for n in range(1, len(parts))]


def import_graph(
    root: Path = PACKAGE_DIR, typing: bool = False
) -> tuple[dict[str, set[str]], dict[str, set[str]]]:
    """(module-level imports, function-level imports) of the package at ``root``: module →
    the package's modules it imports. Module level is what runs when the module is imported:
    its top-level statements and class bodies, also under ``if``/``try``, except under
    ``if TYPE_CHECKING`` (with ``typing``: those counted as function-level). Importing
    ``a.b.c`` also runs the packages ``a.b`` and ``a`` — those that are not already
    ancestors of the importer (which are being imported anyway)."""
    files = {_module_name(p, root): p for p in sorted(root.rglob("*.py"))}
    modules = set(files)
    top: dict[str, set[str]] = {m: set() for m in modules}
    local: dict[str, set[str]] = {m: set() for m in modules}

    for module, path in files.items():
        is_package = path.name == "__init__.py"
        tree = ast.parse(path.read_text(), str(path))

        def visit(node, in_function: bool, module=module, is_package=is_package):
            if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
                if not typing:
                    return  # never runs
                in_function = True  # with typing: counted with the function-level ones
            if isinstance(node, ast.Import | ast.ImportFrom):
                for name in _imported(node, module, is_package):
                    target = _resolve(name, modules)
                    own = set(_ancestors(module))
                    if target is None or target == module or target in own:
                        continue
                    edges = {target, *(a for a in _ancestors(target) if a not in own)}
                    (local if in_function else top)[module].update(edges - {module})
            inner = in_function or isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
            for child in ast.iter_child_nodes(node):
                visit(child, inner)

        visit(tree, False)
    return top, local


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` (a list of modules, the first repeated at the end), or None."""
    try:
        graphlib.TopologicalSorter(graph).prepare()
    except graphlib.CycleError as exc:
        return exc.args[1]
    return None


def closure(graph: dict[str, set[str]], start: str) -> set[str]:
    """Every module reachable from ``start``."""
    seen, todo = set(), [start]
    while todo:
        m = todo.pop()
        if m not in seen:
            seen.add(m)
            todo.extend(graph.get(m, ()))
    return seen


# ------------------------------------------------------------------ the checker itself


def _package(tmp_path: Path, sources: dict[str, str]) -> Path:
    root = tmp_path / "pkg"
    for rel, text in sources.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root


def test_graph_finds_a_module_level_cycle_and_not_a_function_level_one(tmp_path):
    root = _package(
        tmp_path,
        {
            "__init__.py": "",
            "a.py": "from pkg.b import x\n",
            "b.py": "import pkg.c\nx = 1\n",
            "c.py": "from . import a\n",  # a → b → c → a
            "d.py": "def f():\n    from pkg import e\n",
            "e.py": "import pkg.d\n",  # d ⇢ e → d: only inside a function
            "sub/__init__.py": "from pkg.sub.m import y\n",
            "sub/m.py": "from pkg.sub import helpers\ny = 2\n",  # a package's own module
            "sub/helpers.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
            "    import pkg.a\n",
        },
    )
    top, local = import_graph(root)
    assert top["pkg.a"] == {"pkg.b"} and top["pkg.c"] == {"pkg.a"}
    assert local["pkg.d"] == {"pkg.e"} and top["pkg.e"] == {"pkg.d"}
    assert top["pkg.sub.m"] == {"pkg.sub.helpers"}  # pkg.sub is its own package: no edge
    assert top["pkg.sub.helpers"] == set()  # TYPE_CHECKING imports never run
    typed = import_graph(root, typing=True)[1]
    assert typed["pkg.sub.helpers"] == {"pkg.a"}  # ... but tie the modules for the checker
    cycle = find_cycle(top)
    assert cycle is not None and set(cycle) == {"pkg.a", "pkg.b", "pkg.c"}
    del top["pkg.c"]
    assert find_cycle(top) is None  # d ⇢ e → d is no cycle at import time


def test_graph_of_torsim_holds_its_known_edges():
    top, local = import_graph()
    assert "torsim.errors" in top["torsim.run.simulation"]
    assert "torsim.control.base" in top["torsim.control.slip"]
    assert {"torsim.control", "torsim.control.base"} <= top["torsim.run.simulation"]
    assert "torsim.campaigns.runner" in local["torsim.cli.campaign_cmd"]


# ------------------------------------------------------------------ the package


def test_no_circle_of_imports():
    """A module-level cycle makes the import order decide which names exist (the issue's
    control/base.py ↔ slip.py was one)."""
    top, _ = import_graph()
    assert find_cycle(top) is None, " → ".join(find_cycle(top))


@pytest.mark.parametrize("root", [PACKAGE_DIR, BENCHMARKS_DIR], ids=["torsim", "benchmarks"])
def test_no_circle_counting_imports_inside_functions(root):
    """Issue 31: an import inside a function is an import too — it runs on the first call and
    ties the two modules as much as one at the top (model/parameters ↔ laws ↔ plugins ↔
    control/base was a circle of them). Every import that runs, at the top or in a function —
    and those for the type checker only (sampler ↔ simulation was one). The benchmarks'
    modules as well (exhaustion ↔ reliability was one, through an import in a function)."""
    top, local = import_graph(root, typing=True)
    every = {m: top[m] | local[m] for m in top}
    cycle = find_cycle(every)
    assert cycle is None, " → ".join(cycle)


# the layers, lowest first (docs/internals.md): a module imports its own layer and those below
LAYERS = [
    {"torsim.errors", "torsim.files"},
    {"torsim.plugins"},
    {"torsim.config"},
    {"torsim.model"},
    {"torsim.control"},
    {"torsim.run"},
    {"torsim.analysis", "torsim.db"},
    {"torsim.campaigns", "torsim.rides"},
    {"torsim.studies"},
    {"torsim.cli"},
]


def layer(module: str) -> int:
    """The layer of ``module`` (the package torsim itself: above all, it names the API)."""
    if module == "torsim":
        return len(LAYERS)
    for i, names in enumerate(LAYERS):
        if any(module == n or module.startswith(n + ".") for n in names):
            return i
    raise AssertionError(f"{module} is in no layer: add it to LAYERS and docs/internals.md")


def test_the_top_level_holds_only_the_api_the_errors_and_the_files():
    top_level = sorted(p.name for p in PACKAGE_DIR.glob("*.py"))
    assert top_level == ["__init__.py", "errors.py", "files.py"]


def test_imports_point_down_the_layers():
    """Every import that runs — at the top of a module or inside a function — goes to the
    importer's layer or one below it; no layer reaches up."""
    assert layer("torsim.run.native.coupling") == layer("torsim.run") > layer("torsim.config")
    top, local = import_graph(typing=True)
    upward = sorted(f"{m} → {t}" for m in top for t in top[m] | local[m] if layer(t) > layer(m))
    assert upward == []


def python_json(code: str):
    """What ``code`` prints as JSON, run by a fresh interpreter (what this test process has
    imported says nothing about an import's order)."""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_importing_torsim_enters_no_module_half_initialised():
    """``import torsim`` and the modules of every public name import no module over a circle:
    no import statement reaches a torsim module that is still executing (Python would hand
    back the half-initialised module). A fresh interpreter; every import recorded."""
    code = (
        "import builtins, importlib.util, json, sys\n"
        "half, original = [], builtins.__import__\n"
        "def record(name, globals=None, locals=None, fromlist=(), level=0):\n"
        "    importer = (globals or {}).get('__name__', '')\n"
        "    package = (globals or {}).get('__package__') or ''\n"
        "    full = importlib.util.resolve_name('.' * level + name, package) if level else name\n"
        "    for target in [full] + [f'{full}.{x}' for x in fromlist or ()]:\n"
        "        mod = sys.modules.get(target)\n"
        "        busy = getattr(getattr(mod, '__spec__', None), '_initializing', False)\n"
        "        mine = importer == target or importer.startswith(target + '.')\n"
        "        if target.startswith('torsim') and busy and not mine:\n"
        "            half.append(f'{importer} → {target}')\n"
        "    return original(name, globals, locals, fromlist, level)\n"
        "builtins.__import__ = record\n"
        "import torsim\n"
        "for name in torsim.__all__:\n"
        "    getattr(torsim, name)\n"
        "print(json.dumps([half, sorted(m for m in sys.modules if m.startswith('torsim'))]))\n"
    )
    half, loaded = python_json(code)
    assert "torsim.run.simulation" in loaded  # the public names were imported
    assert half == []


def _long_functions(source: str, limit: int) -> list[tuple[str, int]]:
    """(name, lines) of every function in ``source`` longer than ``limit`` lines."""
    return [
        (node.name, node.end_lineno - node.lineno + 1)
        for node in ast.walk(ast.parse(source))
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
        and node.end_lineno - node.lineno + 1 > limit
    ]


def test_simulation_is_build_solve_collect_in_short_functions():
    """Issue 15: no function over ~80 lines in simulation.py; run() is the three stages."""
    assert _long_functions("def f():\n" + "    x = 1\n" * 90, 80) == [("f", 91)]  # the check bites
    source = (PACKAGE_DIR / "run" / "simulation.py").read_text()
    assert _long_functions(source, 80) == []
    run = next(
        n for n in ast.walk(ast.parse(source)) if isinstance(n, ast.FunctionDef) and n.name == "run"
    )
    calls = {
        c.func.attr
        for c in ast.walk(run)
        if isinstance(c, ast.Call) and isinstance(c.func, ast.Attribute)
    }
    assert {"_build", "_solve", "_collect"} <= calls


# Functions allowed over the limit, by name: none. (The coupling's per-step user functions are
# closures built by factories — run/coupling.py — so that their hot loops read closure cells,
# not attributes; the factories keep each closure's scope, not one long function.)
LONG_FUNCTIONS_ALLOWED: set[tuple[str, str]] = set()


def test_no_function_in_run_or_model_over_60_lines():
    """Issue 31: the physics and the run in functions a newcomer reads in one pass."""
    long = {}
    for folder in ("run", "model"):
        for path in sorted((PACKAGE_DIR / folder).rglob("*.py")):
            rel = path.relative_to(PACKAGE_DIR).as_posix()
            found = [
                (name, n)
                for name, n in _long_functions(path.read_text(), 60)
                if (rel, name) not in LONG_FUNCTIONS_ALLOWED
            ]
            if found:
                long[rel] = found
    assert long == {}


def test_analysis_and_plots_only_analyse_and_draw():
    """Layers: analysis works on results and never runs a simulation; plots draw what they
    are given (no event detection in a figure); studies run and collect."""
    top, local = import_graph()
    for module in ("torsim.analysis.events", "torsim.analysis.plots"):
        reach = closure({m: top[m] | local[m] for m in top}, module)
        assert "torsim.run.simulation" not in reach, module
    tree = ast.parse((PACKAGE_DIR / "analysis" / "plots.py").read_text())
    used = {getattr(n, "attr", None) or getattr(n, "id", None) for n in ast.walk(tree)}
    used |= {a.name for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) for a in n.names}
    assert "torsional_events" not in used  # events come from the caller


def _calls(name: str) -> list[str]:
    """``module.function`` of every call of a function named ``name`` in the package."""
    found = []
    for path in sorted(PACKAGE_DIR.rglob("*.py")):
        tree = ast.parse(path.read_text())
        for func in ast.walk(tree):
            if isinstance(func, ast.FunctionDef):
                for node in ast.walk(func):
                    if isinstance(node, ast.Call) and getattr(node.func, "id", None) == name:
                        found.append(f"{_module_name(path, PACKAGE_DIR)}.{func.name}")
    return found


def test_one_override_path():
    """dump → set dotted keys → validate is written once (parameters.with_overrides); every
    other override goes through it."""
    assert _calls("set_dotted") == ["torsim.config.parameters.with_overrides"]
    users = set(_calls("with_overrides"))
    assert {
        "torsim.config.parameters.load_vehicle",
        "torsim.config.scenario.load_scenario",
        "torsim.campaigns.spec.expand_cases",
    } <= users


def test_override_helper_validates_the_whole_tree_and_leaves_the_original(br120):
    from torsim.config.parameters import with_overrides
    from torsim.errors import TorsimInputError

    stiff = with_overrides(br120, [("drivetrain.springs.wheelset_axle.stiffness", 8e6)])
    assert stiff.drivetrain.springs["wheelset_axle"].stiffness == 8e6
    assert br120.drivetrain.springs["wheelset_axle"].stiffness != 8e6
    with pytest.raises(TorsimInputError, match="^br120 with overrides: .*stiffness"):
        with_overrides(br120, {"drivetrain.springs.wheelset_axle.stiffness": -1.0})
    with pytest.raises(TorsimInputError, match="^campaign: drivetrain.nope: no key 'nope'"):
        with_overrides(br120, {"drivetrain.nope": 1}, key_source="campaign")


# ------------------------------------------------------------------ failures matched by class


def test_simulation_failed_is_one_class_matched_by_class(monkeypatch):
    """A run that fails for physical reasons is stored with its message alone; any other
    exception — even one that happens to be called SimulationFailed — with its traceback."""
    import torsim.run.simulation
    from torsim.campaigns.runner import run_case
    from torsim.campaigns.spec import CampaignSpec, expand_cases
    from torsim.errors import SimulationFailed

    assert torsim.run.simulation.SimulationFailed is SimulationFailed  # the old import still works
    spec = CampaignSpec.model_validate(
        {"name": "x", "scenario": "adhesion_step", "cases": [{"scenario.duration": 0.01}]}
    )
    (case,) = expand_cases(spec, check_runnable=False)
    payload = {
        "case_index": 0,
        "param_hash": case.param_hash,
        "params": case.params,
        "vehicle": case.vehicle,
        "scenario": case.scenario,
        "metrics": ["summary"],
    }

    class RanAway(SimulationFailed):  # a subclass: a name match would miss it
        pass

    class Impostor(RuntimeError):
        pass

    Impostor.__name__ = "SimulationFailed"

    def failing(error):
        class Failing:
            end_time = 0.01

            def __init__(self, *args, **kwargs):
                pass

            def run(self):
                raise error

        return Failing

    monkeypatch.setattr(
        torsim.run.simulation, "Simulation", failing(RanAway("left wheel ran away"))
    )
    out = run_case(payload)
    assert out["status"] == "failed" and out["error"] == "RanAway: left wheel ran away"
    monkeypatch.setattr(torsim.run.simulation, "Simulation", failing(Impostor("a bug")))
    out = run_case(payload)
    assert out["status"] == "failed" and "Traceback" in out["error"]


# ------------------------------------------------------------------ a light command line

HEAVY = ("exudyn", "pandas", "matplotlib", "sqlalchemy", "scipy", "dask", "numpy", "pyarrow")
LIGHT = [["--help"], ["campaign", "list"], ["simulate", "--help"], ["campaign", "run", "--help"]]
BAD = [  # refused before the numerical stack is needed (the vehicle's models need numpy)
    ["modal", "--set", "drivetrain.nope=1"],
    ["simulate", "acceleration", "--set", "scenario.durration=5"],
    ["stability", "--speeds", "0"],
    ["campaign", "run", "no_such_campaign"],
]


def test_cli_starts_without_the_numerical_stack():
    """``torsim --help``, a command's ``--help`` and ``torsim campaign list`` import none of the
    heavy libraries (issue 18: ~1.4 s of imports before any work), and bad input is refused
    before Exudyn, SciPy, pandas or SQLAlchemy are imported; each command imports what it needs
    once its input is good. A fresh interpreter: what this test process has imported says
    nothing."""
    code = (
        "import json, sys\n"
        "from typer.testing import CliRunner\n"
        "from torsim.cli.main import app\n"
        "runner, out = CliRunner(), {}\n"
        f"for key, commands in (('light', {LIGHT!r}), ('bad', {BAD!r})):\n"
        "    codes = [runner.invoke(app, a).exit_code for a in commands]\n"
        "    top = sorted({m.split('.')[0] for m in sys.modules})\n"
        "    out[key] = {'codes': codes, 'modules': top}\n"
        "print(json.dumps(out))\n"
    )
    out = python_json(code)
    assert out["light"]["codes"] == [0] * len(LIGHT)
    loaded = set(out["light"]["modules"]) & set(HEAVY)
    assert not loaded, sorted(loaded)
    assert out["bad"]["codes"] == [2] * len(BAD)
    loaded = set(out["bad"]["modules"]) & set(HEAVY)
    assert loaded <= {"numpy"}, sorted(loaded)


# ------------------------------------------------------------------ the words right and left

# where a person reads or writes the words: the input files (config/), the result's column
# names, the database, measured rides' channel maps, the command line and report/figure text
SIDE_WORDS_ALLOWED = (
    "torsim/config/",
    "torsim/db/",
    "torsim/rides/",
    "torsim/cli/",
    "torsim/run/result.py",
    "torsim/analysis/plots.py",
    "torsim/analysis/stability_plots.py",
    "torsim/studies/report_html.py",
)


def side_words(source: str) -> int:
    """How many string literals of ``source`` are the word "right" or "left" — not counting
    docstrings, nor keyword values where the word means a direction of something else
    (``searchsorted(side="right")``, ``ha="right"``, ``merge(how="left")``)."""
    tree = ast.parse(source)
    skip = set()
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.Expr):
            skip.add(id(body[0].value))  # a docstring
        if isinstance(node, ast.keyword) and node.arg in {"side", "ha", "how", "loc"}:
            skip.add(id(node.value))
    return sum(
        isinstance(n, ast.Constant) and n.value in ("right", "left") and id(n) not in skip
        for n in ast.walk(tree)
    )


def _side_word_counts() -> dict[str, int]:
    root = PACKAGE_DIR.parent
    counts = {}
    for path in sorted(PACKAGE_DIR.rglob("*.py")):
        rel = path.relative_to(root).as_posix()
        n = side_words(path.read_text())
        if n:
            counts[rel] = n
    return counts


def test_side_words_counter_counts_literals_only():
    code = 'def f(w):\n    """right or left"""\n    x.searchsorted(1, side="right")\n'
    assert side_words(code + '    return 0 if w == "right" else "left"\n') == 2
    assert side_words(code) == 0


def test_right_and_left_only_where_a_person_reads_them():
    """Issue 31: contacts are indexed by (wheelset, side); the words right and left appear only
    in the input files, the result's column names, the database, ride channel maps, the
    command line and report text (the contact kernel's files included)."""
    elsewhere = {
        m: n for m, n in _side_word_counts().items() if not m.startswith(SIDE_WORDS_ALLOWED)
    }
    assert elsewhere == {}
