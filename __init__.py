"""rijke-cosim: FMI 2.0 (and FMI 3.0) co-simulation components for the active control of
thermoacoustic (Rijke-tube) oscillations.

One import package; its subpackages are the repository's top-level folders (mapped in
pyproject.toml):

- :mod:`rijke_cosim.plant`: the Rijke duct (physics only; ``fmu.py`` is its FMU adapter);
- :mod:`rijke_cosim.controller`: the learning-enabled robust controller (idem);
- :mod:`rijke_cosim.fmi_adapter`: generic FMU glue (pythonfmu, pythonfmu3) and the FMUs' C binaries;
- :mod:`rijke_cosim.orchestration`: the co-simulation master, scenarios, runs, studies.
"""


def __getattr__(name: str):
    """``__version__``, looked up when first asked for: importlib.metadata is slow to
    import, and the command line imports this package before it can defer Ctrl-C (see
    orchestration/cli)."""
    if name != "__version__":
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    from importlib.metadata import PackageNotFoundError, version

    try:
        found = version("rijke-cosim")
    except PackageNotFoundError:  # run from sources that were never installed
        found = "0+unknown"
    globals()["__version__"] = found  # asked once
    return found
