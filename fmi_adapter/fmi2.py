"""The FMI 2.0 glue: a model (a :class:`~fmi_adapter.slave.GuardedSlave` subclass) as a
pythonfmu slave. An array is one Real per element, ``name[i]``; the model description
is pythonfmu's, completed by model_description.py. :func:`fmi2_slave` makes the class
pythonfmu instantiates (the builder's entry script names it).
"""
from __future__ import annotations

from xml.etree.ElementTree import Element

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Initial, Fmi2Status
from pythonfmu.variables import Boolean

from . import model_description
from .declarations import VariableSpec
from .guard import default_values, guarded, library_entry

_VARIABLES = {"real": Real, "integer": Integer, "boolean": Boolean, "string": String}
_CAUSALITY = {c.name: c for c in Fmi2Causality}
_VARIABILITY = {v.name: v for v in Fmi2Variability}

BINARY_FOLDER = "linux64"
"""Where an FMI 2.0 FMU keeps its Linux x86_64 binary."""


class Fmi2Glue(Fmi2Slave):
    """pythonfmu's side of a model: its variables, get/set entry points (guarded) and
    model description. Comes after the model in the class's bases."""

    STATUS = Fmi2Status
    elementwise_arrays = True

    DEFAULT_EXPERIMENT = DefaultExperiment
    BINARY_FOLDER = BINARY_FOLDER

    def _register(self, spec: VariableSpec) -> int:
        if spec.size:
            raise ValueError(f"{spec.name}: FMI 2.0 has no array variables (declare its elements)")
        initial = Fmi2Initial.calculated if spec.causality == "calculatedParameter" else None
        var = _VARIABLES[spec.kind](spec.name, causality=_CAUSALITY[spec.causality],
                                    variability=_VARIABILITY[spec.variability], description=spec.description,
                                    initial=initial, getter=spec.getter, setter=spec.setter)
        self.register_variable(var, nested=False)
        return var.value_reference

    @guarded("getReal", default_values(0.0))
    def get_real(self, vrs):
        values = self._get_reals(vrs)
        return super().get_real(vrs) if values is None else values

    @guarded("setReal")
    def set_real(self, vrs, values):
        if not self._set_reals(vrs, values):
            super().set_real(vrs, values)

    get_integer = library_entry(Fmi2Slave, "get_integer", "getInteger", default_values(0), refresh=True)
    get_boolean = library_entry(Fmi2Slave, "get_boolean", "getBoolean", default_values(False), refresh=True)
    get_string = library_entry(Fmi2Slave, "get_string", "getString", default_values(""))
    set_integer = library_entry(Fmi2Slave, "set_integer", "setInteger")
    set_boolean = library_entry(Fmi2Slave, "set_boolean", "setBoolean")
    set_string = library_entry(Fmi2Slave, "set_string", "setString")

    def to_xml(self, model_options: dict[str, str] = dict()) -> Element:  # noqa: B006 - pythonfmu's signature
        """pythonfmu's model description, completed (model_description.py)."""
        return model_description.complete(super().to_xml(model_options), list(self.vars.values()), self._declared)


_CLASSES: dict[type, type] = {}


def fmi2_slave(model: type) -> type:
    """The FMI 2.0 slave class of ``model`` (named like it; made once per model, so that
    pythonfmu, which runs the entry script again for every instance, gets the same class)."""
    if model not in _CLASSES:
        _CLASSES[model] = type(model.__name__, (model, Fmi2Glue), {"__module__": model.__module__,
                                                                    "__doc__": model.__doc__})
    return _CLASSES[model]
