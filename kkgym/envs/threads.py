"""The choice between the vector step's serial and threaded paths, by timing both."""

from __future__ import annotations


class _AutoParallel:
    """Chooses between the serial and the threaded batch step by timing both.

    Threads pay only on idle cores: when other processes keep the cores busy, a threaded step
    waits for the slowest thread's time slice (measured on this project's 2-core machine: 7 ms
    instead of 0.4 ms at 1024 envs). Both paths give the same numbers, so choosing by measurement
    changes speed only, never results. Below MIN_ROWS rows the serial step is used; otherwise each
    path is timed over PROBE steps, the faster is used, and both are timed again after 64, 256 and
    1024 steps, then every REPROBE steps: the load on a machine changes, and on a virtual machine
    an idle core can take milliseconds to wake for many steps (seen here: the threaded step at 8 ms
    for its first 30 steps, then 0.4 ms), so a first timing alone can pick the wrong path.
    """

    MIN_ROWS = 64
    PROBE = 8
    FIRST_REPROBE = 64
    REPROBE = 2000

    def __init__(self, n: int) -> None:
        self.enabled = n >= self.MIN_ROWS and (numba_threads() > 1)
        self.best: dict[bool, float] = {}
        self.samples: dict[bool, list[float]] = {False: [], True: []}
        self.current = False
        self.count = 0
        self.next_probe = self.FIRST_REPROBE  # the step count of the next re-timing

    def choose(self) -> bool:
        if not self.enabled:
            return False
        self.count += 1
        for mode in (True, False):  # probe each path until it has PROBE samples
            if len(self.samples[mode]) < self.PROBE:
                return mode
        if self.count >= self.next_probe:  # time both again
            self.next_probe = self.count + min(3 * self.count, self.REPROBE)
            self.samples = {False: [], True: []}
            self.best = {}
            return True
        return self.current

    @property
    def probing(self) -> bool:
        """Whether a path still lacks its PROBE timings (the steps to time)."""
        return self.enabled and len(self.best) < 2

    def record(self, mode: bool, seconds: float) -> None:
        s = self.samples[mode]
        if len(s) < self.PROBE:
            s.append(seconds)
            if len(s) == self.PROBE:
                self.best[mode] = sorted(s)[self.PROBE // 2]  # the median: robust to a hiccup
                if len(self.best) == 2:
                    self.current = self.best[True] < self.best[False]


def numba_threads() -> int:
    import numba

    return int(numba.get_num_threads())
