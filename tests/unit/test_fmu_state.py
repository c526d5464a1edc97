"""FMU state, read back whole: right after setFMUstate (and after a serialised state is
restored into a fresh instance) every output is what it was when the state was saved and
the whole internal state is the saved one, bit for bit; both FMUs, every plant variant,
sensor noise on and off, the controller in both feedback and bad-input modes. The slaves
run in this process (pythonfmu's Python side)."""
import json
import signal

import numpy as np
import pytest

from rijke_cosim.controller.fmu import LearningController as ControllerModel
from rijke_cosim.fmi_adapter.fmi2 import fmi2_slave
from rijke_cosim.plant.fmu import RijkePlant as PlantModel

RijkePlant, LearningController = fmi2_slave(PlantModel), fmi2_slave(ControllerModel)


@pytest.fixture
def make(tmp_path):
    """make(cls, **start values) -> a slave in initialisation mode, N = K = 2, S = 4."""
    (tmp_path / "rijke_build.json").write_text(json.dumps({"modes": 2, "actuators": 2, "sensors": 4}))
    handler = signal.getsignal(signal.SIGINT)  # a slave wraps the host's Ctrl-C handler

    def make(cls, **values):
        slave = cls(instance_name=cls.__name__, resources=str(tmp_path))
        slave.setup_experiment(0.0)
        slave.enter_initialization_mode()
        for name, value in values.items():
            vr = [slave._by_name[name].value_reference]
            (slave.set_string if isinstance(value, str) else slave.set_real)(vr, [value])
        slave.exit_initialization_mode()
        assert slave._initialized, f"{cls.__name__} did not initialise with {values}"
        return slave

    yield make
    signal.signal(signal.SIGINT, handler)


def outputs(slave) -> list:
    """Every output, by type, as FMI reads them."""
    by_type = {"Real": slave.get_real, "Integer": slave.get_integer, "Boolean": slave.get_boolean}
    values = []
    for kind, get in by_type.items():
        vrs = [vr for vr, v in slave.vars.items() if v.causality.name == "output" and type(v).__name__ == kind]
        values += get(vrs) if vrs else []
    return values


def assert_same_state(a: dict, b: dict) -> None:
    assert sorted(a) == sorted(b)
    for key in a:
        x, y = np.asarray(a[key]), np.asarray(b[key])
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), key


def drive(slave, inputs, t0: float, steps: int, h: float = 0.01) -> float:
    """Step ``slave`` with ``inputs(n)`` (value reference -> value) set before step n."""
    t = t0
    for n in range(steps):
        values = inputs(n)
        slave.set_real(list(values), list(values.values()))
        assert slave.do_step(t, h), slave.log_queue[-1:] if hasattr(slave, "log_queue") else ""
        t += h
    return t


def plant_inputs(slave, seed: int):
    rng = np.random.default_rng(seed)
    vrs = [slave._by_name[f"actuator[{k}]"].value_reference for k in (1, 2)]
    return lambda n: dict(zip(vrs, rng.normal(size=2).tolist(), strict=True))


def controller_inputs(slave, seed: int, bad_at: int | None = None):
    rng = np.random.default_rng(seed)
    names = [f"{q}[{i}]" for q in ("pressure", "velocity") for i in range(1, 5)] + [
        f"{q}[{j}]" for q in ("eta", "eta_dot") for j in (1, 2)]
    vrs = [slave._by_name[n].value_reference for n in names]

    def inputs(n):
        values = (0.1 * rng.normal(size=len(vrs))).tolist()
        if n == bad_at:
            values[0] = float("nan")  # held (on_bad_input = "hold") and counted
        return dict(zip(vrs, values, strict=True))
    return inputs


def check_round_trip(make, cls, values, inputs_of):
    slave = make(cls, **values)
    t = drive(slave, inputs_of(slave, 1), 0.0, 40)
    saved, seen = slave._get_fmu_state(), outputs(slave)
    drive(slave, inputs_of(slave, 2), t, 25)
    assert outputs(slave) != seen  # the later steps changed something to restore
    slave._set_fmu_state(saved)
    assert outputs(slave) == seen  # at once, before any step
    assert_same_state(slave._snapshot(), saved)
    # serialised, restored into a fresh instance: the same state, and the same future
    fresh = make(cls, **values)
    fresh._set_fmu_state(fresh._fmu_state_from_bytes(slave._fmu_state_to_bytes(saved)))
    assert outputs(fresh) == seen
    assert_same_state(fresh._snapshot(), saved)
    drive(slave, inputs_of(slave, 3), t, 30)
    drive(fresh, inputs_of(fresh, 3), t, 30)
    assert outputs(fresh) == outputs(slave)
    return slave


@pytest.mark.parametrize("variant", ["expanded", "linear_delay", "kings_law"])
@pytest.mark.parametrize("noise", [0.0, 0.01])
def test_plant_state_round_trips_whole(make, variant, noise):
    check_round_trip(make, RijkePlant, {"heat_release": variant, "noise_std": noise}, plant_inputs)


@pytest.mark.parametrize("feedback", ["sensors", "modal"])
@pytest.mark.parametrize("on_bad_input", ["error", "hold"])
def test_controller_state_round_trips_whole(make, feedback, on_bad_input):
    bad_at = 10 if on_bad_input == "hold" else None
    slave = check_round_trip(make, LearningController, {"feedback": feedback, "on_bad_input": on_bad_input},
                             lambda s, seed: controller_inputs(s, seed, bad_at))
    # one held command before the state was saved, one after (undone), one after the restore
    held = slave.get_integer([slave._by_name["held_commands"].value_reference])[0]
    assert held == (2 if on_bad_input == "hold" and feedback == "sensors" else 0)
