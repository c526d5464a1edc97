"""What is made from parameters alone, made once per process and parameters: a sweep's
runs and an FMU's initialisations (two a run: the preview in initialisation mode, then
the real one) ask for the same validation, nominal model and matrices again and again."""
from __future__ import annotations

import functools
from collections.abc import Callable

import numpy as np


def remembered(maxsize: int) -> Callable[[Callable], Callable]:
    """functools.lru_cache(maxsize) for a function of parameters, except that arguments
    that cannot be hashed (a dataclass with lists where its tuples belong) are passed on
    uncached. An exception is never remembered: bad parameters are refused every time."""
    def decorate(function: Callable) -> Callable:
        cached = functools.lru_cache(maxsize=maxsize)(function)

        @functools.wraps(function)
        def call(*args, **kwargs):
            try:
                hash((args, tuple(kwargs.items())))
            except TypeError:
                return function(*args, **kwargs)
            return cached(*args, **kwargs)

        return call

    return decorate


def read_only(*arrays: np.ndarray) -> None:
    """Make ``arrays`` read-only: what a cache hands out is shared by every caller."""
    for array in arrays:
        array.flags.writeable = False
