"""Output arrays a slave writes in place, in the block its FMU binary serves ports from
(fmi_adapter/variables.py: ``add_array(..., in_place=True)``, ``port_view``), checked against
the plant library stepped on its own."""
import json
import signal

import numpy as np
import pytest

from rijke_cosim.fmi_adapter.fmi2 import fmi2_slave
from rijke_cosim.fmi_adapter.port_block import port_positions
from rijke_cosim.plant import DuctSimulation, default_initial_eta, duct_parameters
from rijke_cosim.plant.fmu import RijkePlant as PlantModel

RijkePlant = fmi2_slave(PlantModel)


@pytest.fixture
def plant(tmp_path):
    """The plant slave in this process (pythonfmu's Python side, no binary), N=2, K=2, S=4."""
    (tmp_path / "rijke_build.json").write_text(json.dumps({"modes": 2, "actuators": 2, "sensors": 4}))
    handler = signal.getsignal(signal.SIGINT)  # a slave wraps the host's Ctrl-C handler
    try:
        slave = RijkePlant(instance_name="plant", resources=str(tmp_path))
        slave.setup_experiment(0.0)
        slave.enter_initialization_mode()
        slave.set_string([slave._by_name["heat_release"].value_reference], ["expanded"])
        yield slave
    finally:
        signal.signal(signal.SIGINT, handler)


def outputs(slave, *names):
    return slave.get_real([slave._by_name[n].value_reference for n in names])


SENSED = ("pressure[1]", "pressure[4]", "velocity[1]", "velocity[4]", "eta[1]", "eta_dot[2]")


@pytest.mark.parametrize("noise_std", [0.0, 0.01])
def test_outputs_written_in_place_follow_the_library_and_are_served_from_the_block(plant, noise_std):
    plant.set_real([plant._by_name["noise_std"].value_reference], [noise_std])
    plant.exit_initialization_mode()
    library = DuctSimulation(duct_parameters(2, heat_release="expanded"), default_initial_eta(2), noise_std=noise_std)
    for n in range(3):
        p, v = library.measure()
        expected = [p[0], p[3], v[0], v[3], library.eta[0], library.eta_dot[1]]
        assert outputs(plant, *SENSED) == expected
        # where the binary looks (its table comes from the same layout function)
        layout = port_positions(plant._port_layout())
        positions = [layout[plant._by_name[name].value_reference] for name in SENSED]
        assert plant._block[positions].tolist() == expected  # what the binary answers getReal with
        assert plant.do_step(n * 0.01, 0.01)
        library.step(0.01, np.zeros(2))
    assert np.shares_memory(plant.pressure, plant._block) and np.shares_memory(plant.eta_dot, plant._block)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # the overflow; a host never sees it (see guard.py)
def test_a_refused_step_puts_the_outputs_written_in_place_back(plant):
    plant.exit_initialization_mode()
    plant.do_step(0.0, 0.01)
    before = outputs(plant, *SENSED, "acoustic_energy")
    plant.actuator[:] = 1e308  # the state overflows: the output check refuses the step
    assert not plant.do_step(0.01, 0.01)
    assert outputs(plant, *SENSED, "acoustic_energy") == before


@pytest.mark.parametrize("step_size", [0.0, -0.01, float("nan"), float("inf")])
def test_a_step_size_the_binary_would_refuse_is_refused_in_python_too(plant, step_size):
    # the binary checks it before the slave's step; a slave called without the binary
    # (pythonfmu's Python side, as here) must not integrate it either
    plant.exit_initialization_mode()
    before = outputs(plant, *SENSED)
    assert not plant.do_step(0.0, step_size)
    assert "must be finite and > 0" in plant.log_queue[-1].msg
    assert outputs(plant, *SENSED) == before
    assert plant.do_step(0.0, 0.01)


@pytest.mark.parametrize("names, message", [
    (("velocity", "pressure"), "pressure does not follow velocity"),
    (("pressure", "eta"), "eta does not follow pressure"),
    (("zeta",), "zeta is neither an input array nor an output array declared in_place"),
    (("acoustic_energy",), "acoustic_energy is neither"),
])
def test_port_view_refuses_ports_that_are_not_adjacent_or_not_in_place(plant, names, message):
    with pytest.raises(ValueError, match=message):
        plant.port_view(*names)
    assert plant.port_view("actuator", "disturbance").shape == (4,)  # inputs are views anyway


def test_in_place_is_refused_for_an_input_array(plant):
    with pytest.raises(ValueError, match="in_place is for output arrays"):
        plant.add_array("extra", 2, "input", lambda i: "extra", in_place=True)
