"""The RijkePlant FMU: validation, ModelStructure, agreement with the library, FMU
state, bad input, and a standalone run with fmpy's command line."""
import subprocess
import sys

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu
from helpers.fmu_helpers import LoadedFMU

from rijke_cosim.plant import DuctSimulation, default_initial_eta, duct_parameters

ERROR = "status 3 (error)"


# other sizes are other builds: seconds each
@pytest.mark.parametrize("modes, actuators, sensors", [(2, 2, 4), *(pytest.param(*sizes, marks=pytest.mark.slow)
                                                                  for sizes in [(1, 1, 1), (3, 3, 4), (10, 10, 12)])])
def test_fmu_validates(build, modes, actuators, sensors):
    fmu = build("RijkePlant", modes, actuators, sensors)
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    names = {v.name for v in md.modelVariables}
    assert {f"eta[{modes}]", f"pressure[{sensors}]", f"actuator[{actuators}]", f"disturbance[{modes}]"} <= names
    assert f"eta[{modes + 1}]" not in names


def test_every_variable_is_described_and_ports_are_complete(plant_fmu):
    md = read_model_description(str(plant_fmu))
    assert all(v.description for v in md.modelVariables)
    by_causality = {}
    for v in md.modelVariables:
        by_causality.setdefault(v.causality, set()).add(v.name.split("[")[0])
    assert by_causality["input"] == {"actuator", "disturbance"}
    assert by_causality["output"] == {"pressure", "velocity", "eta", "eta_dot", "acoustic_energy"}
    expected_parameters = {
        "rho0", "c_v", "L0", "c0", "T0", "d_w", "p0", "thermal_conductivity", "gamma", "L_w", "u0", "T_w",
        "duct_area", "x_f", "tau", "zeta", "x_actuator", "alpha_actuator", "x_sensor", "eta_start",
        "eta_dot_start", "heat_release", "noise_std", "noise_seed", "max_internal_step",
    }
    assert expected_parameters <= by_causality["parameter"]
    heat = next(v for v in md.modelVariables if v.name == "heat_release")
    assert heat.type == "String" and heat.start == "kings_law"


def test_model_structure_declares_no_direct_feedthrough(plant_fmu):
    md = read_model_description(str(plant_fmu))
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    assert [u.variable for u in md.outputs] == outputs
    assert all(u.dependencies == [] for u in md.outputs)  # sensors do not see u directly
    initial = {u.variable.name for u in md.initialUnknowns}
    assert initial == {v.name for v in outputs} | {"kings_constant"}
    # at initialisation too: parameters, never an input (else hosts see a loop that is not there)
    parameters = {v.name for v in md.modelVariables if v.causality == "parameter"}
    for unknown in md.initialUnknowns:
        assert unknown.dependencies is not None and {d.name for d in unknown.dependencies} == parameters


def drive_fmu(path, parameters, inputs, h=0.01):
    fmu = LoadedFMU(path)
    fmu.initialize(parameters)
    names = [f"eta[{j}]" for j in (1, 2)] + [f"eta_dot[{j}]" for j in (1, 2)] + [f"pressure[{i}]" for i in range(1, 5)]
    rows = [fmu.real(*names)]
    for n, (u, d) in enumerate(inputs):
        fmu.set({"actuator[1]": u[0], "actuator[2]": u[1], "disturbance[1]": d[0], "disturbance[2]": d[1]})
        fmu.fmu.doStep(n * h, h)
        rows.append(fmu.real(*names))
    fmu.free()
    return np.array(rows)


@pytest.mark.parametrize("variant", ["expanded", "linear_delay", "kings_law"])
def test_fmu_trajectory_equals_library(plant_fmu, variant):
    rng = np.random.default_rng(3)
    inputs = [(rng.standard_normal(2) * 5, rng.standard_normal(2) * 0.5) for _ in range(300)]
    got = drive_fmu(plant_fmu, {"heat_release": variant}, inputs)

    sim = DuctSimulation(duct_parameters(2, heat_release=variant), default_initial_eta(2))
    rows = [np.r_[sim.eta, sim.eta_dot, sim.pressures()]]
    for u, d in inputs:
        sim.step(0.01, u, d)
        rows.append(np.r_[sim.eta, sim.eta_dot, sim.pressures()])
    np.testing.assert_array_equal(got, np.array(rows))


DISTINCT = {  # N = 2 modes, K = 3 actuators, S = 5 sensors: no two sizes alike either
    "x_f": 0.27, "tau": 0.09, "zeta": (0.031, 0.077), "x_actuator": (0.15, 0.52, 0.83),
    "alpha_actuator": (0.009, 0.011, 0.014), "x_sensor": (0.1, 0.3, 0.45, 0.7, 0.9),
}
"""Every array parameter with values of its own per element, every scalar off its default
(the defaults give all actuators one area, and N = K): a mix-up of names, elements or
sizes between the FMU and the library would pass with the defaults."""


@pytest.mark.slow  # a build of other sizes
@pytest.mark.parametrize("variant", ["linear_delay", "kings_law"])
def test_every_parameter_reaches_the_plant_under_its_own_name(build, variant):
    path = build("RijkePlant", 2, 3, 5)
    eta_start, eta_dot_start = (0.3, -0.2), (0.05, 0.11)
    parameters = {"heat_release": variant, **{f"{name}[{i}]": value for name, values in
                                              [*((n, v) for n, v in DISTINCT.items() if isinstance(v, tuple)),
                                               ("eta_start", eta_start), ("eta_dot_start", eta_dot_start)]
                                              for i, value in enumerate(values, start=1)},
                  **{n: v for n, v in DISTINCT.items() if not isinstance(v, tuple)}}
    rng = np.random.default_rng(4)
    inputs = [(rng.standard_normal(3) * 5, rng.standard_normal(2) * 0.5) for _ in range(200)]
    names = ([f"eta[{j}]" for j in (1, 2)] + [f"eta_dot[{j}]" for j in (1, 2)]
             + [f"pressure[{i}]" for i in range(1, 6)] + [f"velocity[{i}]" for i in range(1, 6)])
    fmu = LoadedFMU(path)
    fmu.initialize(parameters)
    rows = [fmu.real(*names)]
    for n, (u, d) in enumerate(inputs):
        fmu.set({**{f"actuator[{k}]": u[k - 1] for k in (1, 2, 3)}, "disturbance[1]": d[0], "disturbance[2]": d[1]})
        fmu.fmu.doStep(n * 0.01, 0.01)
        rows.append(fmu.real(*names))
    fmu.free()

    sim = DuctSimulation(duct_parameters(2, 3, 5, heat_release=variant, **DISTINCT), np.array(eta_start),
                         np.array(eta_dot_start))
    expected = [np.r_[sim.eta, sim.eta_dot, sim.measure()[0], sim.measure()[1]]]
    for u, d in inputs:
        sim.step(0.01, u, d)
        expected.append(np.r_[sim.eta, sim.eta_dot, sim.measure()[0], sim.measure()[1]])
    np.testing.assert_array_equal(np.array(rows), np.array(expected))


@pytest.mark.parametrize("serialize", [False, True])
def test_rollback_repeats_a_step_bit_for_bit(plant_fmu, serialize):
    fmu = LoadedFMU(plant_fmu)
    fmu.initialize({"heat_release": "kings_law", "noise_std": 0.01, "noise_seed": 7})
    outputs = ["eta[1]", "eta_dot[2]", "pressure[3]", "velocity[1]", "acoustic_energy"]
    t, h = 0.0, 0.01
    for _ in range(50):
        fmu.set({"actuator[1]": 1.0})
        fmu.fmu.doStep(t, h)
        t += h
    state = fmu.fmu.getFMUstate()
    if serialize:
        state = fmu.fmu.deSerializeFMUstate(fmu.fmu.serializeFMUstate(state))

    def run_from(t0):
        rows, t = [], t0
        for _ in range(40):
            fmu.set({"actuator[1]": -2.0})
            fmu.fmu.doStep(t, h)
            t += h
            rows.append(fmu.real(*outputs))
        return rows

    first = run_from(t)
    fmu.fmu.setFMUstate(state)
    second = run_from(t)
    assert first == second
    assert first[0] != first[1]
    fmu.free()


@pytest.mark.parametrize(
    "name, value, needle",
    [
        ("x_f", 1.5, "x_f"),
        ("x_f", 0.0, "x_f"),
        ("x_actuator[1]", -0.2, "x_actuator[1]"),
        ("x_sensor[4]", 1.0, "x_sensor[4]"),
        ("zeta[2]", -0.1, "zeta[2]"),
        ("tau", -0.01, "tau"),
        ("x_actuator[2]", 0.25, "rank-deficient"),
        ("heat_release", "quadratic", "heat_release"),
        ("noise_std", -1.0, "noise_std"),
        ("max_internal_step", 0.0, "max_internal_step"),
        ("gamma", 0.9, "gamma"),
    ],
)
def test_bad_parameter_gives_fmi2error_with_message(plant_fmu, name, value, needle):
    fmu = LoadedFMU(plant_fmu)
    fmu.fmu.setupExperiment(startTime=0.0)
    fmu.fmu.enterInitializationMode()
    fmu.set({name: value})
    with pytest.raises(FMICallException, match=ERROR.replace("(", r"\(").replace(")", r"\)")):
        fmu.fmu.exitInitializationMode()
    assert any(needle in m for m in fmu.errors()), fmu.messages
    with pytest.raises(FMICallException, match="status 3"):  # no step after a refused init
        fmu.fmu.doStep(0.0, 0.01)
    fmu.fmu.freeInstance()


def test_fewer_sensors_than_modes_is_refused_at_build():
    from rijke_cosim.orchestration.build import BuildOptions

    with pytest.raises(ValueError, match="sensors"):
        BuildOptions(modes=3, actuators=3, sensors=2).validate()


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_non_finite_input_gives_fmi2error_and_changes_nothing(plant_fmu, bad):
    fmu = LoadedFMU(plant_fmu)
    fmu.initialize({"heat_release": "expanded"})
    fmu.fmu.doStep(0.0, 0.01)
    before = fmu.real("eta[1]", "eta[2]", "pressure[1]")
    fmu.set({"actuator[2]": bad})
    with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
        fmu.fmu.doStep(0.01, 0.01)
    assert any("actuator[2]" in m and "not finite" in m for m in fmu.errors())
    assert fmu.real("eta[1]", "eta[2]", "pressure[1]") == before
    fmu.set({"actuator[2]": 0.0})
    fmu.fmu.doStep(0.01, 0.01)  # the instance is still usable
    assert np.isfinite(fmu.real("eta[1]", "eta[2]", "pressure[1]")).all()
    fmu.free()


def test_diverging_state_gives_fmi2error_never_nan(plant_fmu):
    fmu = LoadedFMU(plant_fmu)
    fmu.initialize({"heat_release": "expanded"})
    fmu.set({"actuator[1]": 1e308})
    with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
        fmu.fmu.doStep(0.0, 0.01)
    assert any("diverged" in m and "= inf" in m for m in fmu.errors())
    assert np.isfinite(fmu.real("eta[1]", "eta[2]", "acoustic_energy")).all()
    fmu.free()


def test_fmpy_simulate_standalone(plant_fmu, tmp_path):
    """`fmpy simulate` runs the FMU on its own: the expanded plant grows, King's law saturates."""
    out = tmp_path / "grow.csv"
    cmd = [sys.executable, "-m", "fmpy", "simulate", str(plant_fmu), "--stop-time", "50", "--output-interval", "0.01"]
    proc = subprocess.run(cmd + ["--start-values", "heat_release", "expanded", "--output-file", str(out)],
                          capture_output=True, text=True)
    from fmpy.util import read_csv

    assert proc.returncode == 0, proc.stderr  # and no abort at exit (fmu_core.h, 2.: pythonfmu released once)
    grow = read_csv(str(out))
    assert grow["acoustic_energy"][-1] > 1e6 * grow["acoustic_energy"][0]

    result = simulate_fmu(str(plant_fmu), stop_time=50, output_interval=0.01)  # default kings_law
    energy = result["acoustic_energy"]
    assert np.isfinite(energy).all() and energy[-1000:].max() < 50 and energy[-1000:].mean() > 0.1


def test_a_diverging_step_prints_no_numpy_warning(plant_fmu):
    """The overflow of a diverging step is reported through the FMI logger only: no
    RuntimeWarning from numpy reaches the host's stderr (in a fresh process, where
    Python's default filters would print one)."""
    from helpers.fmi_probe import run_probe

    for variant in ("expanded", "kings_law"):
        result = run_probe(f"""
            probe.initialize({{"heat_release": "{variant}"}})
            probe.set({{"actuator[1]": 1e308, "actuator[2]": -1e308}})
            report(statuses=[probe.step(0.0, 0.01)])
        """, {"plant": plant_fmu})
        assert result["returncode"] == 0 and result["statuses"] == [3], result
        assert any("diverged" in m for m in result["messages"]), result["messages"]
        assert "Warning" not in result["stderr"], result["stderr"]
