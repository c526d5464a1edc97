"""The FMUs in FMI tools the project did not write: libcosim (libcosimpy), fmpy's SSP
runner, the SSP 1.0 schema; rollback through a master; load cycles; two builds side by side."""
import gc
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from fmpy.ssp.simulation import simulate_ssp
from fmpy.ssp.ssd import Parameter, ParameterSet, read_ssd
from lxml import etree

from rijke_cosim.orchestration.config.choices import CONTROLLER_MODELS, MODEL_NAMES
from rijke_cosim.orchestration.config.scenario import load_scenario
from rijke_cosim.orchestration.cosim.fmu import open_component
from rijke_cosim.orchestration.cosim.master import Master
from rijke_cosim.orchestration.cosim.structure import SystemStructure, connect_by_name
from rijke_cosim.orchestration.run import run
from rijke_cosim.orchestration.ssp import export_ssp

NS_PER_UNIT = 1_000_000_000  # libcosim counts time in integer nanoseconds; one time unit = 1 "s"
H, STOP = 0.01, 50.0
N_STEPS = round(STOP / H)
WATCH = ("plant.eta[1]", "plant.eta[2]", "plant.pressure[1]", "controller.actuator[1]", "controller.k1")


def libcosim_rows(cosim, execution, watch=WATCH):
    """Step a libcosim execution N_STEPS times, reading the watched variables after each."""
    observer = cosim.CosimObserver.create_last_value()
    execution.add_observer(observer)
    index = {s.name.decode(): s.index for s in execution.slave_infos()}
    refs = {name: {v.name.decode(): v.reference for v in execution.slave_variables(i)} for name, i in index.items()}
    rows = []
    for _ in range(N_STEPS):
        execution.step(1)
        row = []
        for q in watch:
            comp, var = q.split(".", 1)
            row += observer.last_real_values(index[comp], [refs[comp][var]])
        rows.append(row)
    return np.array(rows)


def our_rows(result, watch=WATCH):
    return np.column_stack([result.rows[q] for q in watch])[1:]


@pytest.fixture(scope="module")
def jacobi_case1(fmu_dir):
    return run(load_scenario("case1").with_overrides(algorithm="jacobi"), fmu_dir=fmu_dir)[0]


def libcosim_case1(cosim, plant_fmu, controller_fmu, watch):
    """case1's loop in libcosim (its fixed-step Jacobi algorithm), the watched rows."""
    execution = cosim.CosimExecution.from_step_size(round(H * NS_PER_UNIT))
    plant = execution.add_local_slave(cosim.CosimLocalSlave(str(plant_fmu), "plant"))
    controller = execution.add_local_slave(cosim.CosimLocalSlave(str(controller_fmu), "controller"))
    pv = {v.name.decode(): v.reference for v in execution.slave_variables(plant)}
    cv = {v.name.decode(): v.reference for v in execution.slave_variables(controller)}
    execution.string_initial_value(plant, pv["heat_release"], "expanded")
    for name in pv:  # connect by equal names, as our master's by_name does
        if name in cv and name.split("[")[0] in ("pressure", "velocity", "eta", "eta_dot"):
            execution.connect_real_variables(plant, pv[name], controller, cv[name])
        if name.startswith("actuator["):
            execution.connect_real_variables(controller, cv[name], plant, pv[name])
    return libcosim_rows(cosim, execution, watch)


@pytest.mark.parametrize("model", CONTROLLER_MODELS)
def test_libcosim_with_our_fmus_matches_our_jacobi_master(cosim, plant_fmu, build, fmu_dir, jacobi_case1, model):
    if model != "LearningController":
        jacobi_case1 = run(load_scenario("case1").with_overrides(algorithm="jacobi", controller_model=model),
                           fmu_dir=fmu_dir)[0]
    watch = [name for name in WATCH if name in jacobi_case1.rows.dtype.names]  # the LQR learns no k1
    theirs = libcosim_case1(cosim, plant_fmu, build(model), watch)
    difference = np.max(np.abs(theirs - our_rows(jacobi_case1, watch)))
    print(f"libcosim vs our Jacobi master, case1 with {model}, h = {H}: max |difference| = {difference:.3g}")
    assert difference < 1e-9


def test_libcosim_with_standalone_fmus_matches_our_jacobi_master(cosim, build, jacobi_case1):
    """libcosimpy is a Python host: the standalone FMUs run their runtime beside it."""
    theirs = libcosim_case1(cosim, build("RijkePlant", standalone=True), build("LearningController", standalone=True),
                            WATCH)
    assert np.max(np.abs(theirs - our_rows(jacobi_case1))) < 1e-9


@pytest.fixture(scope="module")
def case1_ssp(tmp_path_factory):
    return export_ssp(load_scenario("case1"), tmp_path_factory.mktemp("ssp") / "case1.ssp")


def test_exported_ssd_is_valid_ssp_1_0(case1_ssp):
    import fmpy.ssp

    schema_dir = Path(fmpy.ssp.__file__).parent / "schema"
    schema = etree.XMLSchema(etree.parse(str(schema_dir / "SystemStructureDescription.xsd")))
    with zipfile.ZipFile(case1_ssp) as z:
        document = etree.fromstring(z.read("SystemStructure.ssd"))
        assert sorted(z.namelist()) == ["SystemStructure.ssd", "resources/controller.fmu", "resources/plant.fmu"]
    assert schema.validate(document), schema.error_log
    ssd = read_ssd(str(case1_ssp))  # fmpy's reader validates too
    assert [c.name for c in ssd.system.elements] == ["plant", "controller"]
    assert len(ssd.system.connections) == 4 + 4 + 2 + 2 + 2  # p, v, eta, eta_dot -> controller; u -> plant


def test_libcosim_runs_the_exported_ssp(cosim, case1_ssp, jacobi_case1):
    execution = cosim.CosimExecution.from_ssp_file(str(case1_ssp), step_size=round(H * NS_PER_UNIT))
    difference = np.max(np.abs(libcosim_rows(cosim, execution) - our_rows(jacobi_case1)))
    print(f"libcosim on the .ssp vs our Jacobi master: max |difference| = {difference:.3g}")
    assert difference < 1e-9


def test_fmpy_runs_the_exported_ssp(tmp_path, fmu_dir):
    """fmpy's runner starts every connector at 0 and exchanges only after a step, so it
    matches our Jacobi master with initial_exchange off (the one remaining difference).
    Case 3's first run (s = 1.25) carries a numeric parameter in its bindings."""
    case3 = load_scenario("case3")
    ssp = export_ssp(case3, tmp_path / "case3.ssp", run="case3_s1.25")
    ssd = read_ssd(str(ssp))
    # fmpy applies no SSD bindings itself and cannot set Strings (those are baked into the
    # exported FMUs as start values): pass the numeric ones with their component paths
    numeric = ParameterSet(parameters=[
        Parameter(name=f"{component.name}.{p.name}", type=p.type, value=p.value)
        for component in ssd.system.elements
        for binding in component.parameterBindings
        for parameter_set in binding.parameterValues
        for p in parameter_set.parameters
        if p.type != "String"
    ])
    assert [(p.name, float(p.value)) for p in numeric.parameters] == [("controller.mass_scale", 1.25)]
    theirs = simulate_ssp(str(ssp), stop_time=STOP, step_size=H, parameter_set=numeric)
    scenario = case3.with_overrides(algorithm="jacobi")
    scenario = replace(scenario, experiment=replace(scenario.experiment, initial_exchange=False))
    ours = run(scenario, fmu_dir=fmu_dir)[0]
    assert ours.name == "case3_s1.25"
    # fmpy labels the values after the step from t with t: its row n is our row n + 1
    connected = WATCH[:4]  # fmpy records connectors only (k1 is not connected)
    fmpy_cols = np.column_stack([theirs[q] for q in connected])[:N_STEPS]
    difference = np.max(np.abs(fmpy_cols - our_rows(ours, connected)))
    print(f"fmpy simulate_ssp vs our Jacobi master (no initial exchange): max |difference| = {difference:.3g}")
    assert difference < 1e-9
    norm = np.hypot(theirs["plant.eta[1]"], theirs["plant.eta[2]"])
    assert norm[N_STEPS - 1] < 1e-3 * np.hypot(1.0, 0.8)


def test_export_refuses_what_ssp_cannot_say(tmp_path):
    with pytest.raises(ValueError, match="timed events"):
        export_ssp(load_scenario("case2"), tmp_path / "case2.ssp")


@pytest.mark.parametrize("serialize", [False, True])
def test_master_rollback_is_bit_identical_for_both_fmus(plant_fmu, build, serialize):
    """Through the master, with sensor noise (a function of the sample count) and the
    controller holding commands on bad feedback (a count it outputs): restoring a saved
    state gives every output back at once, and the same future, to the bit."""
    comps = {"plant": open_component("plant", plant_fmu),
             "controller": open_component("controller", build("LearningController"))}
    master = Master(comps, SystemStructure(comps, connect_by_name("plant", "controller", comps)))
    master.initialize(0.0, 10.0, {"plant": {"heat_release": "kings_law", "noise_std": 0.01, "noise_seed": 7},
                                  "controller": {"on_bad_input": "hold"}})
    readers = {name: [comp.reader([v for v in comp.names("output") if comp.variable(v).type == kind])
                      for kind in ("Real", "Integer", "Boolean")] for name, comp in comps.items()}

    def outputs():
        return [x for name in comps for read in readers[name] for x in read().tolist()]

    for n in range(300):
        master.step(n * H, H)
    state, saved = master.get_state(), outputs()
    if serialize:
        state = {k: comps[k].deserialize_state(comps[k].serialize_state(s)) for k, s in state.items()}

    def advance():
        rows = []
        for n in range(300, 400):
            master.step(n * H, H)
            rows.append(outputs())
        return rows

    first = advance()
    master.set_state(state)
    assert outputs() == saved  # at once, before any step
    second = advance()
    master.free()
    assert first == second
    assert len({tuple(r) for r in first}) == len(first)


def rss_kib() -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise RuntimeError("no VmRSS")


@pytest.mark.parametrize("model", MODEL_NAMES)
def test_two_hundred_load_cycles_leak_no_memory(build, model):
    path = build(model)

    def cycle():
        comp = open_component("x", path)
        comp.setup(0.0, 1.0)
        comp.enter_initialization()
        comp.exit_initialization()
        comp.do_step(0.0, 0.01)
        comp.free()

    for _ in range(50):  # warm up: imports, caches, allocator pools
        cycle()
    growth = []
    for _window in range(3):  # a leak grows every window; the allocator's moods do not
        gc.collect()
        before = rss_kib()
        for _ in range(200):
            cycle()
        gc.collect()
        growth.append(rss_kib() - before)
    print(f"{model}: RSS growth over three windows of 200 load cycles: {growth} KiB")
    # pythonfmu 0.7 keeps ~1 KiB per instance it creates (see orchestration/build.py;
    # ~30 KiB before the entry script was cut down): 200 cycles stay under 2 MiB
    assert sorted(growth)[1] < 2 * 1024, growth


def test_plants_of_two_sizes_run_side_by_side(build):
    from rijke_cosim.plant import DuctSimulation, default_initial_eta, duct_parameters

    small = open_component("small", build("RijkePlant", 2))
    large = open_component("large", build("RijkePlant", 3))
    for comp in (small, large):
        comp.setup(0.0, 1.0)
        comp.enter_initialization()
        comp.set_value("heat_release", "linear_delay")
        comp.exit_initialization()
    for n in range(50):
        small.do_step(n * H, H)
        large.do_step(n * H, H)
    for comp, n in ((small, 2), (large, 3)):
        sim = DuctSimulation(duct_parameters(n, heat_release="linear_delay"), default_initial_eta(n))
        for _ in range(50):
            sim.step(H, np.zeros(n))
        got = [comp.get_value(f"eta[{j}]") for j in range(1, n + 1)]
        np.testing.assert_array_equal(got, sim.eta)
        comp.free()
