"""OpenModelica's OMSimulator, a Modelica user's co-simulation tool, runs the SSP that
`rijke-cosim export-ssp` writes as it is: from its command line with an empty
environment (exit 0 every time, no error and no algebraic loop in its log, the plant's
modes equal to this project's Jacobi master to its CSV's precision: OMSimulator's
fixed-step master exchanges after the steps, as Jacobi does) and through its Python API
(the same to 1e-12)."""
import json
import subprocess
import sys

import numpy as np
import pytest
from helpers.omsimulator import first_row_per_step

from rijke_cosim.orchestration.config.choices import CONTROLLER_MODELS
from rijke_cosim.orchestration.config.scenario import load_scenario
from rijke_cosim.orchestration.run import run
from rijke_cosim.orchestration.ssp import export_ssp

EMPTY_ENVIRONMENT = {"PATH": "/usr/bin:/bin"}
H, STOP = 0.01, 50.0


@pytest.mark.parametrize("controller", CONTROLLER_MODELS)
def test_omsimulator_runs_the_exported_ssp_as_it_is(omsimulator, tmp_path, fmu_dir, controller):
    case1 = load_scenario("case1").with_overrides(controller_model=controller)
    ssp = export_ssp(case1, tmp_path / "case1.ssp")
    ours = run(case1.with_overrides(algorithm="jacobi"), fmu_dir=fmu_dir)[0]
    for attempt in range(5):
        out = tmp_path / f"run{attempt}.csv"
        proc = subprocess.run([str(omsimulator), str(ssp), f"--stopTime={STOP}", f"--stepSize={H}",
                               f"--resultFile={out}"], env=EMPTY_ENVIRONMENT, capture_output=True, text=True,
                              timeout=600, cwd=tmp_path)
        log = proc.stdout + proc.stderr
        assert proc.returncode == 0, f"run {attempt}: exit {proc.returncode}\n{log[-3000:]}"
        assert "info:    0 errors" in log and "error:" not in log, log[-3000:]
        assert "Alg. loop" not in log and "algebraic loop" not in log.lower(), log[-3000:]
        assert "Unknown ParameterBinding-type" not in log  # String values travel as the FMUs' start values
        theirs = first_row_per_step(out, H, STOP)
        for j in (1, 2):
            np.testing.assert_allclose(theirs[f"case1.case1.plant.eta[{j}]"], ours.rows[f"plant.eta[{j}]"],
                                       rtol=0, atol=1e-9, err_msg=f"run {attempt}: eta[{j}]")


API_SCRIPT = """
import json, sys
from OMSimulator import SSP, CRef
model = SSP(sys.argv[1]).instantiate()
model.setResultFile("")
model.setStopTime(50.0)
model.setFixedStepSize(0.01)
model.initialize()
eta, t = [], 0.0
for n in range(5000):
    t += 0.01  # the time as OMSimulator advances it: a target it has already passed costs a tiny step
    model.stepUntil(t)
    eta.append([model.getValue(CRef("case1", "plant", f"eta[{j}]")) for j in (1, 2)])
model.terminate()
model.delete()  # before the interpreter exits: OMSimulator's own teardown crashes otherwise
print(json.dumps(eta))
"""


def test_omsimulators_python_api_runs_the_exported_ssp(omsimulator, tmp_path, fmu_dir):
    """Through its Python API (values read from the model after each step): the plant's
    modes equal to this project's Jacobi master within 1e-12 (measured 2e-15)."""
    ssp = export_ssp(load_scenario("case1"), tmp_path / "case1.ssp")
    ours = run(load_scenario("case1").with_overrides(algorithm="jacobi"), fmu_dir=fmu_dir)[0]
    api = omsimulator.parent.parent / "lib" / "x86_64-linux-gnu"
    proc = subprocess.run([sys.executable, "-c", API_SCRIPT, str(ssp)], capture_output=True, text=True, timeout=600,
                          cwd=tmp_path, env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(api)})
    assert proc.returncode == 0, proc.stderr[-3000:]
    [line] = [line for line in proc.stdout.splitlines() if line.startswith("[")]
    eta = np.array(json.loads(line))
    for j in (1, 2):
        np.testing.assert_allclose(eta[:, j - 1], ours.rows[f"plant.eta[{j}]"][1:], rtol=0, atol=1e-12)
