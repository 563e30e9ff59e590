"""Timing on a shared, noisy machine: interleave the candidates, repeat, take medians.

A comparison's ratio is the median over repeats of the ratio of the two measurements
taken back to back in the same repeat, so slow phases of the machine (other jobs on
the two cores) hit both sides of a ratio alike. The order alternates between repeats
so that neither side always runs on a cache warmed by the other.
"""

from __future__ import annotations

import gc
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass

#: A measurement: does its own untimed setup, then returns the seconds of the timed part.
Measure = Callable[[], float]


def clock(work: Callable[[], object]) -> float:
    """Seconds taken by ``work()``; garbage from earlier work is collected first so that
    neither side pays for the other's."""
    gc.collect()
    start = time.perf_counter()
    work()
    return time.perf_counter() - start


@dataclass(frozen=True)
class Paired:
    """The seconds of two candidates, one pair per repeat."""

    value: tuple[float, ...]
    reference: tuple[float, ...]

    @property
    def repeats(self) -> int:
        return len(self.value)

    def median(self) -> float:
        return statistics.median(self.value)

    def reference_median(self) -> float:
        return statistics.median(self.reference)

    def ratio(self) -> float:
        """Median over repeats of value / reference, each pair measured back to back."""
        return statistics.median(v / r for v, r in zip(self.value, self.reference, strict=True))


def paired(value: Measure, reference: Measure, repeats: int) -> Paired:
    """Run both measurements ``repeats`` times, interleaved, alternating which goes first."""
    if repeats < 1:
        raise ValueError(f"Expected repeats >= 1, got {repeats}")
    values, references = [], []
    for i in range(repeats):
        if i % 2 == 0:
            values.append(value())
            references.append(reference())
        else:
            references.append(reference())
            values.append(value())
    return Paired(tuple(values), tuple(references))


def repeated(measure: Measure, repeats: int) -> list[float]:
    """``repeats`` measurements of one candidate (absolute numbers, no reference)."""
    if repeats < 1:
        raise ValueError(f"Expected repeats >= 1, got {repeats}")
    return [measure() for _ in range(repeats)]
