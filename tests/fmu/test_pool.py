"""Instances reused between runs (orchestration/cosim/pool.py, a sweep worker's): a run
on reset instances is the run on fresh ones, whatever ran on them before, in both FMI
versions."""
from __future__ import annotations

import dataclasses

import pytest

from rijke_cosim.orchestration.config.scenario import load_scenario
from rijke_cosim.orchestration.cosim.pool import InstancePool
from rijke_cosim.orchestration.run import run_cosimulation


@pytest.mark.parametrize("fmi_version", ["2.0", "3.0"])
def test_a_run_on_reset_instances_is_the_run_on_fresh_ones(build, fmi_version):
    fmus = {m: build(m, fmi_version=fmi_version) for m in ("RijkePlant", "LearningController")}
    base = load_scenario("case1").with_overrides(stop_time=3.0)
    base = dataclasses.replace(base, components={
        name: dataclasses.replace(spec, model=None, fmu=fmus[spec.model]) for name, spec in base.components.items()})
    runs = [base.with_values({"controller.mass_scale": s, "plant.noise_std": n})
            for s, n in ((0.8, 0.0), (1.2, 0.01), (0.8, 0.0))]
    fresh = [run_cosimulation(s) for s in runs]
    pool = InstancePool()
    seen = set()
    try:
        for scenario, expected in zip(runs, fresh, strict=True):
            pooled = run_cosimulation(scenario, pool=pool)
            assert pooled.status == expected.status == "complete"
            assert pooled.rows.tolist() == expected.rows.tolist()
            seen |= {id(c) for c in pool.waiting()}
        assert len(seen) == 2  # the same two instances served all three runs
    finally:
        pool.close()
