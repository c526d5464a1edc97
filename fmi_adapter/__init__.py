"""Generic FMU glue shared by the project's FMUs, for FMI 2.0 (pythonfmu) and FMI 3.0
(pythonfmu3); no physics here. One module per concern, composed by :class:`GuardedSlave`
and one version's glue:

- :mod:`fmi_adapter.slave`: :class:`GuardedSlave`, the life cycle (initialisation,
  doStep with finite checks and rollback, FMU state), on top of
- :mod:`fmi_adapter.variables`: declaring and serving variables (array ports, units,
  dependencies, build defaults) and :mod:`fmi_adapter.declarations`, what is declared;
- :mod:`fmi_adapter.guard`: nothing escapes a slave (failures, deferred Ctrl-C);
- :mod:`fmi_adapter.port_block`: the block of status and port values shared with the
  binary, its layout defined once;
- :mod:`fmi_adapter.fmu_state`: FMU states checked as a whole and serialised;
- :mod:`fmi_adapter.fmi2`, :mod:`fmi_adapter.fmi3`: each version's library side
  (variables, get/set, the model description; :mod:`fmi_adapter.model_description`
  completes FMI 2.0's: units, flags, an honest ModelStructure); nothing above names a version;
- :mod:`fmi_adapter.build_config`: the build options an FMU carries;
- :mod:`fmi_adapter.names`: array element names ``x[i]``;
- :mod:`fmi_adapter.binary`: the FMU's C binary (one version-neutral core, ``fmu_core.c``
  on ``fmu_runtime.c``, under ``fmi2_entry.c`` or ``fmi3_entry.c``) in front of the
  library's: it starts Python in hosts without
  one, checks the FMI calling sequence, reports errors as fmi2Error / fmi3Error and
  serves port values from memory (build time only).
"""
from .guard import ERROR, OK, SlaveError
from .slave import GuardedSlave

__all__ = ["ERROR", "OK", "GuardedSlave", "SlaveError"]
