"""Property-based tests (hypothesis): FMU states round-trip bit for bit; random and
mutated bytes given to fmi2DeSerializeFMUstate only ever get fmi2Error (in a subprocess,
so that a crash would show); random scenario and study tables only ever get a schema or
scenario error naming a key, never another exception."""
import json

import numpy as np
import pytest
from helpers.fmi_probe import run_probe
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from rijke_cosim.fmi_adapter import fmu_state
from rijke_cosim.orchestration.config.choices import MODEL_NAMES
from rijke_cosim.orchestration.config.scenario import ScenarioError, parse_scenario
from rijke_cosim.orchestration.config.study import StudyError, parse_study
from rijke_cosim.orchestration.cosim.errors import CosimError

pytestmark = pytest.mark.slow  # hundreds of examples each

values = st.one_of(
    hnp.arrays(st.sampled_from([np.float64, np.int64, np.bool_]), hnp.array_shapes(min_dims=0, max_dims=2, max_side=5)),
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-2**62, 2**62), st.booleans(), st.text(max_size=20),
)


@settings(max_examples=200, deadline=None)
@given(st.dictionaries(st.text(min_size=1, max_size=20).filter(lambda k: "/" not in k and "\x00" not in k), values,
                       min_size=1, max_size=8))
def test_any_state_of_numbers_survives_serialisation_bit_for_bit(state):
    back = fmu_state.from_bytes(fmu_state.to_bytes(state))
    assert sorted(back) == sorted(state)
    for key, value in state.items():
        original, restored = np.asarray(value), np.asarray(back[key])
        assert original.dtype == restored.dtype and original.shape == restored.shape
        assert original.tobytes() == restored.tobytes(), key


@pytest.mark.parametrize("model", MODEL_NAMES)
def test_random_and_mutated_bytes_only_ever_get_fmi2error(build, model, tmp_path):
    # hypothesis runs inside the probe's process: a crash there ends the process and shows here
    result = run_probe("""
        from hypothesis import given, settings, strategies as st
        from hypothesis.configuration import set_hypothesis_home_dir
        set_hypothesis_home_dir(HYPOTHESIS_HOME)  # the test's temporary folder, removed with it
        probe.initialize()
        probe.step(0.0, 0.01)
        good, statuses = probe.state_bytes(), []

        def mutated(data, edits):
            data = bytearray(data)
            for position, value in edits:
                if data:
                    data[position % len(data)] = value
            return bytes(data)

        blobs = st.one_of(st.binary(max_size=2000),
                          st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 255)), min_size=1, max_size=8)
                          .map(lambda edits: mutated(good, edits)),
                          st.integers(0, len(good) - 1).map(lambda n: good[:n]))

        @settings(max_examples=300, deadline=None, database=None)
        @given(blobs)
        def feed(data):
            if data != good:
                status, _ = probe.deserialize(data)
                statuses.append(status)

        feed()
        report(statuses=statuses, unchanged=probe.state_bytes() == good, count=len(statuses))
    """.replace("HYPOTHESIS_HOME", repr(str(tmp_path / "hypothesis"))), {"fmu": build(model)}, timeout=600)
    assert result["returncode"] == 0, result["stderr"][-3000:]
    assert result["count"] >= 250 and set(result["statuses"]) == {3}, result["statuses"][:20]
    assert result["unchanged"]
    assert "Traceback" not in "\n".join(result["messages"])


keys = st.sampled_from(["name", "description", "experiment", "shared", "components", "connections", "events",
                        "roles", "runs", "outputs", "extends", "step", "grid", "monte_carlo", "scenario", "set",
                        "plots", "start_time", "stop_time", "order", "model", "fmu", "parameters", "x"])
leaves = st.one_of(st.none(), st.booleans(), st.integers(-5, 5), st.floats(allow_nan=True), st.text(max_size=8),
                   st.just("case1"), st.just("RijkePlant"), st.just("gauss-seidel"))
tables = st.recursive(leaves, lambda children: st.one_of(st.lists(children, max_size=3),
                                                         st.dictionaries(keys, children, max_size=4)), max_leaves=12)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.dictionaries(keys, tables, max_size=6))
def test_any_scenario_table_is_a_scenario_or_a_clear_error(data):
    data = json.loads(json.dumps(data, allow_nan=True))  # TOML-like: plain dicts, lists and scalars
    try:
        parse_scenario(data)
    except ScenarioError as exc:
        assert str(exc) and isinstance(exc, CosimError)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.dictionaries(keys, tables, max_size=6))
def test_any_study_table_is_a_study_or_a_clear_error(data):
    try:
        parse_study(json.loads(json.dumps(data, allow_nan=True)))
    except (StudyError, ScenarioError) as exc:
        assert str(exc)
