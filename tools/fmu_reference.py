"""Write (or check) the FMUs' compatibility information in fmus/, as the FMI project asks
a tool to publish it (fmi-standard.org, "compatibility information"; the layout of
Reference-FMUs): per model a folder with

    <Model>_in.csv     the inputs at every communication point (time first, quoted names)
    <Model>_ref.csv    the outputs fmpy computes from them (fmpy's CSV)
    <Model>_ref.opt    StartTime, StopTime, StepSize, RelTol of that run

for the FMI 2.0 FMUs of the default sizes (N = K = 2, S = 4), with their default
parameters. The plant is driven by a chirp on each actuator and a disturbance pulse; the
controller by the plant's reference outputs (each of the three controllers the same).

    python tools/fmu_reference.py           # write fmus/<Model>/*
    python tools/fmu_reference.py --check   # a fresh run against the files; exit 1 if they differ

The files record what the FMUs compute, for other tools to compare against: a change of
the model that changes them is a change users see, and the check says so. The suite runs
the same comparison (tests/fmu/test_reference_files.py) and fmusim on the same inputs.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np
from fmpy import simulate_fmu
from fmpy.util import read_csv, write_csv

from rijke_cosim.orchestration.build import BuildOptions, ensure_fmu, fmu_file_name
from rijke_cosim.orchestration.config.choices import CONTROLLER_MODELS, MODEL_NAMES
from rijke_cosim.orchestration.results import numeric

ROOT = Path(__file__).resolve().parents[1]
FOLDER = ROOT / "fmus"
START, STOP, STEP, RELTOL = 0.0, 10.0, 0.01, 1e-12
"""The reference run; RelTol is the tools' setting (these co-simulation FMUs integrate on
their own fixed internal steps, so it changes nothing)."""
MODELS = MODEL_NAMES


def times() -> np.ndarray:
    return START + STEP * np.arange(round((STOP - START) / STEP) + 1)


def plant_inputs() -> np.ndarray:
    """A chirp on each actuator (the two out of phase) and a pulse of 10 on mode 1's
    disturbance for t in [2, 3)."""
    t = times()
    rows = np.zeros(len(t), dtype=[("time", float)] + [(n, float) for n in (
        "actuator[1]", "actuator[2]", "disturbance[1]", "disturbance[2]")])
    rows["time"] = t
    rows["actuator[1]"] = 20.0 * np.sin(2.0 * t + 0.2 * t**2)
    rows["actuator[2]"] = -15.0 * np.cos(3.0 * t + 0.1 * t**2)
    rows["disturbance[1]"] = np.where((t >= 2.0) & (t < 3.0), 10.0, 0.0)
    return rows


def controller_inputs(plant_reference: np.ndarray) -> np.ndarray:
    """The plant's reference outputs at the controller's inputs of the same names."""
    names = [f"pressure[{i}]" for i in range(1, 5)] + [f"velocity[{i}]" for i in range(1, 5)] + \
            [f"eta[{j}]" for j in (1, 2)] + [f"eta_dot[{j}]" for j in (1, 2)]
    rows = np.zeros(len(plant_reference), dtype=[("time", float)] + [(n, float) for n in names])
    for name in ("time", *names):
        rows[name] = plant_reference[name]
    return rows


def simulate(fmu: Path, inputs: np.ndarray) -> np.ndarray:
    """fmpy's result, its Booleans as 0/1 (what most CSV readers, fmpy's own, read back)."""
    return numeric(simulate_fmu(str(fmu), start_time=START, stop_time=STOP, output_interval=STEP, input=inputs))


def options_text() -> str:
    return (f"StartTime,    {START!r}\nStopTime,     {STOP!r}\nStepSize,     {STEP!r}\n"
            f"RelTol,       {RELTOL!r}\n")


def fresh_files(fmu_dir: Path) -> dict[str, dict[str, object]]:
    """Model -> {"in": inputs, "ref": outputs, "opt": text}, run now."""
    fmus = {m: ensure_fmu(m, BuildOptions(), fmu_dir / fmu_file_name(m, BuildOptions())) for m in MODELS}
    plant_in = plant_inputs()
    plant_ref = simulate(fmus["RijkePlant"], plant_in)
    controller_in = controller_inputs(plant_ref)
    return {"RijkePlant": {"in": plant_in, "ref": plant_ref, "opt": options_text()},
            **{model: {"in": controller_in, "ref": simulate(fmus[model], controller_in), "opt": options_text()}
               for model in CONTROLLER_MODELS}}


def paths(model: str) -> dict[str, Path]:
    folder = FOLDER / model
    return {"in": folder / f"{model}_in.csv", "ref": folder / f"{model}_ref.csv", "opt": folder / f"{model}_ref.opt"}


def largest_difference(a: np.ndarray, b: np.ndarray) -> float:
    """The largest difference of two results over every column, relative to the column's
    range (1 where the columns or their lengths differ)."""
    if a.dtype.names != b.dtype.names or len(a) != len(b):
        return 1.0
    worst = 0.0
    for name in a.dtype.names:
        x, y = np.asarray(a[name], float), np.asarray(b[name], float)
        scale = max(float(np.ptp(x)), float(np.max(np.abs(x))), 1e-300)
        worst = max(worst, float(np.max(np.abs(x - y))) / scale)
    return worst


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="compare a fresh run with the files in fmus/")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="rijke_reference_") as tmp:
        fresh = fresh_files(Path(tmp))
    if args.check:
        worst = max(largest_difference(read_csv(str(paths(m)["ref"])), files["ref"]) for m, files in fresh.items())
        print(f"largest difference from fmus/*_ref.csv: {worst:.3g} of a column's range")
        return 0 if worst <= 1e-12 else 1
    for model, files in fresh.items():
        where = paths(model)
        where["ref"].parent.mkdir(parents=True, exist_ok=True)
        write_csv(str(where["in"]), files["in"])
        write_csv(str(where["ref"]), files["ref"])
        where["opt"].write_text(str(files["opt"]))
        print(f"wrote {', '.join(str(p.relative_to(ROOT)) for p in where.values())}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
