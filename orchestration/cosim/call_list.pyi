# Types of the C extension call_list.c (see its comment for what an entry holds).
from collections.abc import Sequence

DO_STEP2: int
VALUES2: int
DO_STEP3: int
VALUES3: int
GATHER: int

class CallList:
    def __init__(self, calls: Sequence[tuple[int, ...]], owners: object) -> None: ...
    def run(self, t: float, h: float, /) -> tuple[int, int] | None:
        """Make the calls in order; None, or (index, status) of the first that failed."""
