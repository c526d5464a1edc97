"""The model description pythonfmu writes, completed: units, the capability flags these
FMUs have, and an honest ModelStructure (output dependencies as declared, and the
initial unknowns FMI 2 requires, with their dependencies: FMI 2.0 section 2.2.8)."""
from __future__ import annotations

from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Causality
from pythonfmu.enums import Fmi2Initial

from .declarations import SI_UNITS, Declarations


def child(element: Element, tag: str) -> Element:
    """The first child ``tag`` of an element the libraries wrote, which always has one."""
    found = element.find(tag)
    if found is None:
        raise ValueError(f"the model description has no <{tag}> in <{element.tag}>")
    return found


def complete(root: Element, variables: list, declared: Declarations) -> Element:
    """``root`` (pythonfmu's modelDescription element) with units, flags and the
    ModelStructure of ``variables`` (in value-reference order) as ``declared``."""
    cosimulation = child(root, "CoSimulation")
    cosimulation.set("maxOutputDerivativeOrder", "0")
    cosimulation.set("providesDirectionalDerivative", "false")
    _add_units(root, declared.units)
    _model_structure(child(root, "ModelStructure"), variables, declared.output_dependencies)
    return root


def _model_structure(structure: Element, variables: list, dependencies: dict[str, list[str]]) -> None:
    for child in list(structure):
        structure.remove(child)
    index = {v.name: i + 1 for i, v in enumerate(variables)}
    outputs = [v for v in variables if v.causality == Fmi2Causality.output]
    if outputs:
        node = SubElement(structure, "Outputs")
        for v in outputs:
            deps = " ".join(str(index[n]) for n in dependencies.get(v.name, []))
            SubElement(node, "Unknown", index=str(index[v.name]), dependencies=deps)
    initial_unknowns = [
        v for v in variables
        if v.causality == Fmi2Causality.calculatedParameter
        or (v.causality == Fmi2Causality.output and v.initial != Fmi2Initial.exact)
    ]
    if initial_unknowns:
        # at initialisation an unknown depends on the parameters (all of them, to be safe)
        # and on the inputs its output depends on directly: without 'dependencies' it would
        # depend on every known, inputs included, and hosts see algebraic loops that are not
        parameters = [str(index[v.name]) for v in variables if v.causality == Fmi2Causality.parameter]
        node = SubElement(structure, "InitialUnknowns")
        for v in initial_unknowns:
            inputs = [str(index[n]) for n in dependencies.get(v.name, [])]
            SubElement(node, "Unknown", index=str(index[v.name]), dependencies=" ".join(parameters + inputs))


def _add_units(root: Element, units: dict[str, str]) -> None:
    """UnitDefinitions (after CoSimulation, as the schema orders them) and each Real's unit."""
    definitions = Element("UnitDefinitions")
    for unit in sorted(set(units.values())):
        SubElement(SubElement(definitions, "Unit", name=unit), "BaseUnit",
                   {k: str(v) for k, v in SI_UNITS[unit].items()})
    position = list(root).index(child(root, "CoSimulation")) + 1
    root.insert(position, definitions)
    for scalar in child(root, "ModelVariables"):
        name_unit = units.get(scalar.get("name", ""))
        if name_unit is not None:
            child(scalar, "Real").set("unit", name_unit)
