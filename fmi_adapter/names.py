"""Array element names, ``name[i]`` with i from 1: FMI's structured naming convention as
this project writes it. The one place that builds, parses and expands them (the slave's
array ports, the master's components and connections, results, the SSP export)."""
from __future__ import annotations

from collections.abc import Iterable


def element_name(name: str, index: int) -> str:
    """``element_name("eta", 2)`` -> ``"eta[2]"`` (index from 1)."""
    return f"{name}[{index}]"


def element_names(name: str, size: int) -> list[str]:
    """``name[1]`` .. ``name[size]``."""
    return [element_name(name, i) for i in range(1, size + 1)]


def element_index(variable: str) -> int:
    """The index of ``x[i]``, 0 for a scalar name."""
    if variable.endswith("]") and "[" in variable:
        index = variable[variable.rindex("[") + 1:-1]
        if index.isdigit():
            return int(index)
    return 0


def is_element_of(variable: str, name: str) -> bool:
    """True if ``variable`` is ``name[i]``."""
    return variable.startswith(name + "[") and element_index(variable) > 0


def expand(name: str, variables: Iterable[str]) -> list[str]:
    """``name`` itself if it is one of ``variables``, else its elements ``name[1]``,
    ``name[2]``, ... in index order; empty if neither."""
    variables = list(variables)
    if name in variables:
        return [name]
    return sorted((v for v in variables if is_element_of(v, name)), key=element_index)
