"""Driving tests/native_host/fmi_host.c, the project's small C master: the script for
one run of a scenario, running it, reading its rows."""
from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description

from rijke_cosim.orchestration.run import prepare_system

EMPTY_ENVIRONMENT = {"PATH": "/usr/bin:/bin"}


def host_script(scenario, fmu_dir: Path, unzip_root: Path, steps: int,
                fmus: dict[str, Path] | None = None) -> tuple[str, list[str]]:
    """The C host's script for one run of ``scenario``: the values, connections and
    stepping order the project's master uses, by value reference; ``fmus`` puts other
    FMUs of the same models in (a standalone build: its own GUID, the same variables).
    Returns the script and the recorded columns."""
    system = prepare_system(scenario, fmu_dir=fmu_dir)
    models = system.models
    lines, columns = [], []
    for name in system.structure.initialization_order:
        fmu = (fmus or {}).get(name, system.fmus[name])
        md = read_model_description(str(fmu))
        folder = extract(str(fmu), str(unzip_root / name))
        lines.append(f"fmu {name} {folder} {md.coSimulation.modelIdentifier} {md.guid}")
    for name, vals in system.values.items():
        for var, value in vals.items():
            v = models[name].variable(var)
            kind = "string" if v.type == "String" else "real"
            lines.append(f"{kind} {name} {v.value_reference} {float(value) if kind == 'real' else value}")
    for c in system.connections:
        lines.append(f"connect {c.source} {models[c.source].variable(c.output).value_reference} "
                     f"{c.target} {models[c.target].variable(c.input).value_reference}")
    lines.append("step " + " ".join(system.structure.order))
    for name, model in models.items():
        for var in model.real_outputs:
            lines.append(f"output {name} {model.variable(var).value_reference}")
            columns.append(f"{name}.{var}")
    lines.append(f"run {steps} {scenario.experiment.step!r}")
    return "\n".join(lines) + "\n", columns


def run_host(host: Path, script: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(host)], input=script, env=EMPTY_ENVIRONMENT, capture_output=True, text=True,
                          timeout=300)


def rows_of(proc: subprocess.CompletedProcess) -> np.ndarray:
    return np.array([[float(x) for x in line.split(",")] for line in proc.stdout.splitlines()])
