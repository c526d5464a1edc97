"""The FMI Compliance Checker (modelica-tools' fmuCheck, a third-party C tool) on both
FMUs, started with an empty environment as a C tool's user would: no warning, no error,
exit 0, and the outputs it writes are those fmpy computes."""
import subprocess

import fmpy
import numpy as np
import pytest
from fmpy.util import read_csv

from rijke_cosim.orchestration.config.choices import MODEL_NAMES

EMPTY_ENVIRONMENT = {"PATH": "/usr/bin:/bin"}


@pytest.mark.parametrize("model", MODEL_NAMES)
def test_the_compliance_checker_finds_nothing_and_computes_what_fmpy_does(fmucheck, build, model, tmp_path):
    fmu = build(model)
    out = tmp_path / "checker.csv"
    proc = subprocess.run([str(fmucheck), "-h", "0.01", "-s", "10", "-o", str(out), "-l", "4", str(fmu)],
                          env=EMPTY_ENVIRONMENT, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    report = proc.stdout + proc.stderr
    assert proc.returncode == 0, report[-3000:]
    assert "\t0 Warning(s)\n\t0 Error(s)" in report, report[-3000:]
    assert "[WARNING]" not in report and "[ERROR]" not in report and "[FATAL]" not in report
    theirs = read_csv(str(out))
    assert theirs["time"][-1] == pytest.approx(10.0) and len(theirs) > 100
    # the checker steps by h and writes every other point; its communication points are
    # running sums of h, fmpy's are n h, so the delayed plant sees times that differ in the
    # last bits (measured: 2e-12 at most over these 10 time units)
    ours = fmpy.simulate_fmu(str(fmu), stop_time=10.0, output_interval=0.01)
    at = np.rint(theirs["time"] / 0.01).astype(int)
    for name in theirs.dtype.names[1:]:
        np.testing.assert_allclose(theirs[name], ours[name][at].astype(float), rtol=0, atol=1e-10, err_msg=name)
