"""Configuration: scenario and study files, their schema, and resolving a scenario
against its FMUs' model descriptions into a system the core can run.

- ``choices``: the one list of the allowed algorithms, built-in models, plant variants;
- ``schema``: every key of a scenario or study file, its type and range (pydantic);
- ``scenario``: scenario files -> a validated :class:`Scenario` (data, no FMU);
- ``study``: study files -> a :class:`Study` (runs of a scenario, no Dask);
- ``timing``: where timed events land on the communication grid;
- ``system``: a scenario and its FMU files -> a :class:`System` (builds nothing).
"""
