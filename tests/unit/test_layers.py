"""The layers, read from the imports (ast): the generic co-simulation core imports nothing
above it and names no variable of this project's models; configuration, the Rijke layer,
the application and the command line import only downward; the FMU glue imports no
physics; physics imports no FMI; and no two modules import each other, directly or
round a longer cycle."""
import ast
import importlib
import re
from graphlib import CycleError, TopologicalSorter
from pathlib import Path

import pytest
from helpers import paths

ROOT = paths.ROOT
PACKAGES = ("plant", "controller", "fmi_adapter", "orchestration")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules() -> dict[str, Path]:
    found = {module_name(p): p for package in PACKAGES for p in (ROOT / package).rglob("*.py")}
    assert len(found) > 40, "the tree was not found"
    return found


def imported(name: str, path: Path, known: dict[str, Path]) -> set[str]:
    """The project modules ``name`` imports, anywhere in the file (function bodies too)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    result = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = (node.module or "").removeprefix("rijke_cosim.")
            submodules = {f"{target}.{a.name}" for a in node.names} & set(known)  # "from . import x"
            result |= submodules
            if target in known and len(submodules) < len(node.names):
                result.add(target)
        elif isinstance(node, ast.Import):
            result.update(a.name.removeprefix("rijke_cosim.") for a in node.names
                          if a.name.removeprefix("rijke_cosim.") in known)
    return result - {name}


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    known = modules()
    return {name: imported(name, path, known) for name, path in known.items()}


def layer(module: str) -> str:
    """The layer a module belongs to (see the README's Design section)."""
    parts = module.split(".")
    if parts[0] in ("plant", "controller"):
        return "adapter" if parts[-1] == "fmu" else "physics"
    if parts[0] == "fmi_adapter":
        return "fmu glue"
    if len(parts) > 1 and parts[1] in ("cosim", "config", "rijke", "cli"):
        return parts[1]
    return "application"  # orchestration's own modules: run, results, build, exports, sweeps


ALLOWED = {  # layer -> the layers it may import (its own included)
    "physics": {"physics"},
    "fmu glue": {"fmu glue"},
    "adapter": {"physics", "fmu glue", "adapter"},
    "cosim": {"cosim", "fmu glue"},
    "config": {"config", "cosim", "physics"},
    "rijke": {"rijke", "config", "cosim", "physics", "fmu glue"},
    "application": {"application", "rijke", "config", "cosim", "physics", "fmu glue"},
    "cli": {"cli", "application", "rijke", "config", "cosim", "fmu glue"},
}


def test_every_import_runs_downward(graph):
    wrong = [f"{m} ({layer(m)}) imports {t} ({layer(t)})" for m, targets in graph.items() for t in sorted(targets)
             if layer(t) not in ALLOWED[layer(m)]]
    assert not wrong, "\n".join(wrong)


def test_the_core_imports_only_fmi_names_from_the_fmu_glue(graph):
    # the core's one dependency on the project: the array element names x[i]
    used = {t for m, targets in graph.items() if layer(m) == "cosim" for t in targets if layer(t) == "fmu glue"}
    assert used == {"fmi_adapter.names"}


RIJKE_NAMES = re.compile(r"\b(eta|eta_dot|heat_release|actuator|disturbance|d_hat|k1|k2|kings_law|plant|controller|"
                         r"Rijke\w*|LearningController|pressure|velocity)\b")


def test_the_core_names_no_variable_of_this_projects_models():
    core = [p for name, p in modules().items() if layer(name) == "cosim"]
    assert len(core) >= 10
    found = [f"{p.relative_to(ROOT)}:{i}: {m.group(0)}" for p in core
             for i, line in enumerate(p.read_text().splitlines(), start=1) for m in RIJKE_NAMES.finditer(line)]
    assert not found, "\n".join(found)


def test_no_module_imports_another_modules_private_names():
    # a name with a leading underscore is its module's own; code generated for an FMU's
    # entry script (build.py's templates, strings) is not an import of this tree
    found = []
    for path in modules().values():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module != "__future__":
                found += [f"{path.relative_to(ROOT)}:{node.lineno}: {a.name}" for a in node.names
                          if a.name.startswith("_") and not a.name.startswith("__")]
    assert not found, "\n".join(found)


def test_no_import_cycle(graph):
    try:
        tuple(TopologicalSorter(graph).static_order())
    except CycleError as exc:
        pytest.fail(f"import cycle: {' -> '.join(exc.args[1])}")


def test_the_allowed_choices_are_listed_once():
    # build.RECIPES builds the models config/choices.py lists; the CLI offers the plant's variants
    from rijke_cosim.orchestration.build import RECIPES
    from rijke_cosim.orchestration.cli.common import scenario_options
    from rijke_cosim.orchestration.config.choices import ADAPTIVE, ALGORITHM_NAMES, MODEL_NAMES, PLANT_VARIANTS
    from rijke_cosim.orchestration.cosim.algorithms import ALGORITHMS
    from rijke_cosim.plant import HEAT_RELEASE_VARIANTS

    assert tuple(RECIPES) == MODEL_NAMES
    assert ALGORITHM_NAMES == (*ALGORITHMS, ADAPTIVE) == ("gauss-seidel", "jacobi", "adaptive")
    assert PLANT_VARIANTS == tuple(HEAT_RELEASE_VARIANTS)
    assert scenario_options()["plant-variant"]["choices"] == list(PLANT_VARIANTS)


def test_the_rule_sees_a_violation(tmp_path):
    # the checks above are not vacuous: an upward import in a copy of the core is caught
    source = (ROOT / "orchestration" / "cosim" / "execution.py").read_text()
    assert "from ..rijke" not in source
    path = tmp_path / "orchestration" / "cosim" / "execution.py"
    path.parent.mkdir(parents=True)
    path.write_text(source + "\nfrom ..rijke.roles import state_norm\n")
    known = {**modules(), "orchestration.rijke.roles": ROOT / "orchestration" / "rijke" / "roles.py"}
    got = imported("orchestration.cosim.execution", path, known)
    assert "orchestration.rijke.roles" in got and layer("orchestration.rijke.roles") not in ALLOWED["cosim"]


def test_functions_and_classes_are_short_enough_to_read_at_once():
    # outside tests and benchmarks: no function over 60 lines, no class over 250
    long = []
    for path in modules().values():
        for node in ast.walk(ast.parse(path.read_text())):
            limit = 60 if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) else (
                250 if isinstance(node, ast.ClassDef) else None)
            if limit and node.end_lineno - node.lineno + 1 > limit:
                long.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name}: "
                            f"{node.end_lineno - node.lineno + 1} lines (at most {limit})")
    assert not long, "\n".join(long)


def test_the_design_page_shows_every_module_and_no_other():
    # docs/design.md renders each module's docstring (mkdocstrings): a new module must
    # be added there, a removed one taken out (mkdocs build --strict fails on the latter)
    shown = set(re.findall(r"^::: rijke_cosim\.?(\S*)$", (ROOT / "docs" / "design.md").read_text(), re.M))
    assert shown == set(modules()) | {""}



def test_the_python_api_is_importable_from_the_package_and_is_the_modules_own():
    import rijke_cosim

    assert sorted(rijke_cosim.API) == sorted(set(rijke_cosim.__all__) - {"__version__"})
    for name, module in rijke_cosim.API.items():
        assert getattr(rijke_cosim, name) is getattr(importlib.import_module(f"rijke_cosim.{module}"), name)
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        _ = rijke_cosim.nope
