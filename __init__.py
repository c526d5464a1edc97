"""rijke-cosim: FMI 2.0 (and FMI 3.0) co-simulation components for the active control of
thermoacoustic (Rijke-tube) oscillations.

One import package; its subpackages are the repository's top-level folders (mapped in
pyproject.toml):

- :mod:`rijke_cosim.plant`: the Rijke duct (physics only; ``fmu.py`` is its FMU adapter);
- :mod:`rijke_cosim.controller`: the learning-enabled robust controller (idem);
- :mod:`rijke_cosim.fmi_adapter`: generic FMU glue (pythonfmu, pythonfmu3) and the FMUs' C binaries;
- :mod:`rijke_cosim.orchestration`: the co-simulation master, scenarios, runs, studies.

The Python API (docs/guide/python.md): ``load_scenario``, ``run``, ``summarize``,
``load_study``, ``run_study`` and ``RunResult``, importable from the package itself.
"""
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the names __getattr__ gives, for type checkers
    from .orchestration.config.scenario import load_scenario
    from .orchestration.config.study import load_study
    from .orchestration.cosim.result import RunResult
    from .orchestration.rijke.summary import summarize
    from .orchestration.run import run
    from .orchestration.sweep import run_study

API = {
    "load_scenario": "orchestration.config.scenario", "run": "orchestration.run",
    "summarize": "orchestration.rijke.summary", "load_study": "orchestration.config.study",
    "run_study": "orchestration.sweep", "RunResult": "orchestration.cosim.result",
}
"""The Python API by name (``from rijke_cosim import load_scenario, run``), each loaded
from its module when first asked for, as ``__version__`` is."""

__all__ = ["RunResult", "__version__", "load_scenario", "load_study", "run", "run_study", "summarize"]


def __getattr__(name: str):
    """The API's names and ``__version__``, looked up when first asked for: importing the
    package stays cheap (the command line imports it before it can defer Ctrl-C, see
    orchestration/cli), and importlib.metadata is slow to import."""
    if name in API:
        from importlib import import_module

        value = getattr(import_module(f".{API[name]}", __name__), name)
    elif name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            value = version("rijke-cosim")
        except PackageNotFoundError:  # run from sources that were never installed
            value = "0+unknown"
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value  # asked once
    return value
