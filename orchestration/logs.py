"""A library's logger held at ERROR for a while: the warnings it would give are said
otherwise (a note in a summary) or are about what the caller set up on purpose."""
from __future__ import annotations

import logging
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def errors_only(name: str) -> Iterator[None]:
    """Within the block, the logger ``name`` passes on only errors."""
    logger = logging.getLogger(name)
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        yield
    finally:
        logger.setLevel(level)
