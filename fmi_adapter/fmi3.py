"""The FMI 3.0 glue: a model (a :class:`~fmi_adapter.slave.GuardedSlave` subclass) as a
pythonfmu3 slave. An array port or parameter is one Float64 array variable with its
dimension; the model description is pythonfmu3's, completed here (units, capability
flags, DefaultExperiment, an honest ModelStructure).

pythonfmu3 finds the slave class by reading the entry script's text for
``class X(... Fmi3Slave ...):``, so the builder's entry script defines it there, with
this glue and ``Fmi3Slave`` among its bases (orchestration/build.py).
"""
from __future__ import annotations

from typing import Any
from xml.etree.ElementTree import Element, SubElement

from pythonfmu3 import Boolean, Dimension, Float64, Fmi3Causality, Fmi3Slave, Fmi3Status, Fmi3Variability, Int32, String
from pythonfmu3.default_experiment import DefaultExperiment
from pythonfmu3.enums import Fmi3Initial

from .declarations import SI_UNITS, VariableSpec
from .guard import default_values, guarded, library_entry
from .model_description import child

_VARIABLES = {"real": Float64, "integer": Int32, "boolean": Boolean, "string": String}
_CAUSALITY = {c.name: c for c in Fmi3Causality}
_VARIABILITY = {v.name: v for v in Fmi3Variability}

BINARY_FOLDER = "x86_64-linux"
"""Where an FMI 3.0 FMU keeps its Linux x86_64 binary."""

CAPABILITIES = {
    "needsExecutionTool": "false",  # the model ships in the FMU; it needs a Python runtime, as it needs libc
    "canBeInstantiatedOnlyOncePerProcess": "false",
    "canGetAndSetFMUState": "true",
    "canSerializeFMUState": "true",
    "providesDirectionalDerivatives": "false",
    "providesAdjointDerivatives": "false",
    "providesPerElementDependencies": "false",
    "canHandleVariableCommunicationStepSize": "true",  # pythonfmu3's builder writes "false" by mistake
    "maxOutputDerivativeOrder": "0",
    "providesIntermediateUpdate": "false",
    "mightReturnEarlyFromDoStep": "false",
    "canReturnEarlyAfterIntermediateUpdate": "false",
    "hasEventMode": "false",
    "providesEvaluateDiscreteStates": "false",
}
"""The CoSimulation element's attributes: what the FMU's binary (fmi3_entry.c) offers."""


def _values_of(self, vrs, *rest) -> list:
    """What a failed get answers: zeros, as many as the references hold."""
    sizes = self._declared.sizes
    return [0] * sum(sizes.get(vr, 1) for vr in vrs)


class Fmi3Glue(Fmi3Slave):
    """pythonfmu3's side of a model: its variables, get/set entry points (guarded) and
    model description. Comes after the model in the class's bases."""

    STATUS = Fmi3Status
    elementwise_arrays = False

    DEFAULT_EXPERIMENT = DefaultExperiment
    BINARY_FOLDER = BINARY_FOLDER

    def _register(self, spec: VariableSpec) -> int:
        if not self.vars:
            self._register_time()
        if spec.size and spec.kind != "real":
            raise ValueError(f"{spec.name}: only Float64 arrays are declared")
        options: dict[str, Any] = {"dimensions": [Dimension(start=str(spec.size))]} if spec.size else {}
        if spec.kind == "real":
            options["unit"] = spec.unit
        initial = Fmi3Initial.calculated if spec.causality == "calculatedParameter" else None
        var = _VARIABLES[spec.kind](spec.name, causality=_CAUSALITY[spec.causality],
                                    variability=_VARIABILITY[spec.variability], description=spec.description,
                                    initial=initial, getter=spec.getter, setter=spec.setter, **options)
        self.register_variable(var, nested=False)
        if var.setter is not None and spec.setter is None and spec.size:
            var.setter = None  # pythonfmu3 adds a setter that replaces the array (its own fails on numpy 2.4)
        return var.value_reference

    def _register_time(self) -> None:
        """FMI 3.0 requires the independent variable; the FMU's binary answers it with the
        time it keeps (the start time, then where the last step ended)."""
        spec = self._declared.variable("time", "real", "independent", "Simulation time, in units of L0/c0 [-]",
                                       lambda: self.start_time)
        var = Float64("time", causality=Fmi3Causality.independent, variability=Fmi3Variability.continuous,
                      description=spec.description, getter=spec.getter, unit=spec.unit)
        self.register_variable(var, nested=False)
        self._declared.registered(var.value_reference, spec)

    @guarded("getFloat64", _values_of)
    def get_float64(self, vrs):
        values = self._get_reals(vrs)
        return super().get_float64(vrs) if values is None else values

    @guarded("setFloat64")
    def set_float64(self, vrs, values):
        if not self._set_reals(vrs, values):
            super().set_float64(vrs, values)

    get_int32 = library_entry(Fmi3Slave, "get_int32", "getInt32", _values_of, refresh=True)
    get_boolean = library_entry(Fmi3Slave, "get_boolean", "getBoolean", _values_of, refresh=True)
    get_string = library_entry(Fmi3Slave, "get_string", "getString", default_values(""))
    set_int32 = library_entry(Fmi3Slave, "set_int32", "setInt32")
    set_boolean = library_entry(Fmi3Slave, "set_boolean", "setBoolean")
    set_string = library_entry(Fmi3Slave, "set_string", "setString")

    def to_xml(self, model_options: dict[str, str] = dict()) -> Element:  # noqa: B006 - pythonfmu3's signature
        """pythonfmu3's model description, completed (see the module docstring)."""
        root = super().to_xml(model_options)
        cosimulation = root.find("CoSimulation")
        for name, value in CAPABILITIES.items():
            cosimulation.set(name, value)
        _add_units(root, self._declared.units)
        _model_structure(root.find("ModelStructure"), list(self.vars.values()), self._declared.output_dependencies)
        return root


def _model_structure(structure: Element, variables: list, dependencies: dict[str, list[str]]) -> None:
    """Outputs with their direct dependencies, and the initial unknowns with theirs: the
    parameters and the inputs their output depends on (FMI 3.0 section 2.4.8; without
    ``dependencies`` an unknown depends on every known and hosts see algebraic loops)."""
    for element in list(structure):
        structure.remove(element)
    vr = {v.name: str(v.value_reference) for v in variables}
    inputs_of = _whole_variables(dependencies, vr)
    for v in variables:
        if v.causality == Fmi3Causality.output:
            SubElement(structure, "Output", valueReference=vr[v.name], dependencies=" ".join(inputs_of.get(v.name, [])))
    parameters = [vr[v.name] for v in variables if v.causality == Fmi3Causality.parameter]
    for v in variables:
        if v.causality == Fmi3Causality.calculatedParameter or (
                v.causality == Fmi3Causality.output and v.initial != Fmi3Initial.exact):
            SubElement(structure, "InitialUnknown", valueReference=vr[v.name],
                       dependencies=" ".join(parameters + inputs_of.get(v.name, [])))


def _whole_variables(dependencies: dict[str, list[str]], vr: dict[str, str]) -> dict[str, list[str]]:
    """The declared dependencies (by element names ``x[i]``, as a model declares them) as
    output variable -> the value references of the input variables it depends on."""
    def variable(name: str) -> str:
        return name if name in vr else name[:name.rindex("[")]

    out: dict[str, list[str]] = {}
    for output, inputs in dependencies.items():
        known = out.setdefault(variable(output), [])
        for name in inputs:
            if vr[variable(name)] not in known:
                known.append(vr[variable(name)])
    return out


def _add_units(root: Element, units: dict[str, str]) -> None:
    """UnitDefinitions, after CoSimulation as the schema orders them (each Float64 has
    its unit attribute from its declaration)."""
    definitions = Element("UnitDefinitions")
    for unit in sorted(set(units.values())):
        SubElement(SubElement(definitions, "Unit", name=unit), "BaseUnit",
                   {k: str(v) for k, v in SI_UNITS[unit].items()})
    existing = root.find("UnitDefinitions")
    if existing is not None:
        root.remove(existing)
    root.insert(list(root).index(child(root, "CoSimulation")) + 1, definitions)
