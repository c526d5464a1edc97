"""Export one run of a scenario as a single FMI 2.0 co-simulation FMU: the closed loop,
wired and parameterised, in one file that any FMI tool runs with no options.

fmu-manipulation-toolbox's container (``fmucontainer``) embeds the FMUs and steps them.
In its sequential mode each embedded FMU takes its linked inputs from the newest
outputs and steps in the listed order: this project's Gauss-Seidel master, listed in
the master's stepping order. Every value from t = h on equals ``rijke-cosim run``
(within 1e-12 in the tests, in fmpy and libcosim; in fmpy to the last bit).

One difference remains, at t = 0: the container initialises the FMUs in the listed
order and does not read ModelStructure, so the controller leaves initialisation before
the plant, with its feedback inputs at 0 (start values given to linked inputs are
overwritten by the links). Its outputs at t = 0 (the command ``actuator``) are then the
command for zero feedback, not the master's preview from the plant's initial outputs.
The command applied over [0, h) is the same in both: the controller's first sample, at
t = 0, already sees the plant's initial outputs.

The container's outputs are what ``rijke-cosim run`` records, under its column names
(``plant.eta[1]``, ...); the scenario's free inputs (``plant.disturbance[1]``, ...) are
its inputs; its DefaultExperiment is the scenario's start, stop and step.

Refused, with the reason: timed events (a container has none), several runs unless one
is named, the Jacobi algorithm (the container's sequential mode is Gauss-Seidel) and a
String value with a space (the container reads start values as space-separated tokens).
"""
from __future__ import annotations

import re
import shutil
import tempfile
import zipfile
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

from fmu_manipulation_toolbox.assembly import AssemblyNode

from .config.scenario import Experiment, Scenario, ScenarioError
from .config.system import System, require_fmi2
from .cosim.variables import value_text
from .files import atomic_write
from .logs import errors_only
from .run import prepare_system


def export_fmu(scenario: Scenario, path: Path, run: str | None = None, fmu_dir: Path | None = None) -> Path:
    """Write one run of ``scenario`` (``run``: its name, needed when it has several) as one
    co-simulation FMU at ``path``; return the path. The component FMUs are built into
    ``fmu_dir`` (default: build.default_fmu_dir()) when missing or stale."""
    _check_expressible(scenario)
    path = Path(path)
    if path.is_dir():
        raise ScenarioError(f"{path} is a folder; give the .fmu file to write")
    system = prepare_system(scenario, scenario.one_run(run), fmu_dir)
    require_fmi2(system, "export-fmu", "the FMU container (fmu-manipulation-toolbox) holds FMI 2.0 FMUs only")
    order = system.structure.order
    with tempfile.TemporaryDirectory(prefix="rijke_container_") as tmp:
        node = _assembly(system, order, Path(tmp), _model_identifier(path))
        # the toolbox reports its progress at INFO and what it infers at WARNING (inputs it
        # leaves unconnected, the loop it initialises without values); here every input is
        # either linked, given a start value or exposed, so only its errors are shown
        with errors_only("fmu_manipulation_toolbox"):
            node.make_fmu(Path(tmp))
        e = system.scenario.experiment
        atomic_write(path, lambda target: _with_default_experiment(Path(tmp) / node.name, target, e))
    return path


def _with_default_experiment(container: Path, target: Path, e: Experiment) -> None:
    """Copy the container to ``target`` with the scenario's DefaultExperiment (the
    toolbox copies the embedded FMUs' own, which is not the scenario's)."""
    with zipfile.ZipFile(container) as source, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as out:
        for item in source.infolist():
            data = source.read(item)
            if item.filename == "modelDescription.xml":
                root = ET.fromstring(data)
                experiment = root.find("DefaultExperiment")
                if experiment is None:  # its place in the schema: just before ModelVariables
                    experiment = ET.Element("DefaultExperiment")
                    variables = root.find("ModelVariables")
                    root.insert(len(root) if variables is None else list(root).index(variables), experiment)
                experiment.attrib.update(
                    startTime=repr(e.start_time), stopTime=repr(e.stop_time), stepSize=repr(e.step)
                )
                data = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
            out.writestr(item, data)


def _check_expressible(scenario: Scenario) -> None:
    if scenario.events:
        raise ScenarioError(f"scenario {scenario.name} has timed events, which an FMU container cannot express")
    if scenario.experiment.algorithm != "gauss-seidel":
        raise ScenarioError(f"scenario {scenario.name} uses the {scenario.experiment.algorithm} algorithm; "
                            "the FMU container steps its FMUs Gauss-Seidel only")


def _assembly(system: System, order: list[str], folder: Path, identifier: str) -> AssemblyNode:
    """The container's description, with the component FMUs copied into ``folder``."""
    e = system.scenario.experiment
    # embedded as <component>.<model>.fmu: the container names its internal links
    # <file stem>.<port>, which must not clash with the outputs' names <component>.<port>
    files = {name: f"{name}.{system.models[name].model_description.coSimulation.modelIdentifier}.fmu"
             for name in order}
    node = AssemblyNode(f"{identifier}.fmu", step_size=e.step, sequential=True,
                        auto_link=False, auto_input=False, auto_output=False)
    for name in order:
        shutil.copyfile(system.fmus[name], folder / files[name])
        node.add_fmu(files[name])
    for c in system.connections:
        node.add_link(files[c.source], c.output, files[c.target], c.input)
    for name, values in system.values.items():
        for variable, value in values.items():
            kind = system.models[name].variables[variable].type
            node.add_start_value(files[name], variable, _literal(f"{name}.{variable}", kind, value))
    for name, spec in system.scenario.components.items():
        for prefix in spec.free_inputs:
            for variable in system.models[name].expand(prefix):
                node.add_input(f"{name}.{variable}", files[name], variable)
    for column, name, variable in system.recorded:
        node.add_output(files[name], variable, column)
    return node


def _literal(label: str, kind: str, value: Any) -> str:
    """A start value as the container reads it: space-separated tokens, so a String may
    hold no space (and may not be empty)."""
    text = value_text(kind, value)
    if kind == "String" and (" " in text or not text):
        raise ScenarioError(f"{label} = {value!r}: the FMU container cannot hold an empty String "
                            "or one with a space")
    return text


def _model_identifier(path: Path) -> str:
    """A C identifier from the file name (the container's binary is named after it)."""
    identifier = re.sub(r"\W", "_", path.stem) or "closed_loop"
    return identifier if not identifier[0].isdigit() else f"_{identifier}"


