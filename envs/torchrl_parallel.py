"""A torchrl ParallelEnv that leaves its workers the cores on small machines."""

from __future__ import annotations

import os
import time

from torchrl.envs import ParallelEnv

__all__ = ["FewCoreParallelEnv"]


class FewCoreParallelEnv(ParallelEnv):
    """:class:`~torchrl.envs.ParallelEnv` tuned for machines with about as many cores as workers.

    Two changes, both measured by ``benchmarks/env_throughput.py`` on a 2-core
    machine with 2 workers (a stock ``ParallelEnv(2)`` of
    :class:`envs.RearrangeEnv` is there slower than one env):

    - the parent sleeps while its workers step: torchrl 0.14's parent
      spin-polls shared-memory flags (pytorch/rl#3457), which takes a core
      from the workers. This one polls the same flags but sleeps between
      polls, from 50 us doubling to 0.5 ms: at most half a millisecond added
      to a step (a benchmark step takes about 12 ms), almost no CPU;
    - each worker is pinned to its own core (round robin over the cores this
      process may use), so the scheduler never stacks both workers on one
      core while the other idles, and runs under ``SCHED_BATCH``, so a worker
      woken by its command does not preempt the parent before it has sent
      the next worker's (measured: a pipe write of the parent took 1-3 ms
      without it, under 1 ms with it). The parent is left as it is.

    Everything else is torchrl's.

    Args:
        *args: as :class:`~torchrl.envs.ParallelEnv`.
        pin_workers: keyword-only; pin worker ``i`` to the ``i``-th allowed
            core and schedule the workers as ``SCHED_BATCH`` (default True;
            Linux only, a no-op elsewhere).
        **kwargs: as :class:`~torchrl.envs.ParallelEnv`.

    Examples:
        >>> import functools
        >>> from envs import RearrangeEnv
        >>> env = FewCoreParallelEnv(2, functools.partial(RearrangeEnv, width=64, height=64))
        >>> env.rollout(10)["next", "rgb"].shape
        torch.Size([2, 10, 64, 64, 3])
        >>> env.close()
    """

    NAP_MIN_S = 5e-5
    NAP_MAX_S = 5e-4
    HEALTH_CHECK_S = 1.0  # how often a waiting parent checks its workers are alive

    def __init__(self, *args, pin_workers: bool = True, **kwargs):
        self.pin_workers = bool(pin_workers)
        super().__init__(*args, **kwargs)

    def _start_workers(self) -> None:
        super()._start_workers()
        if self.pin_workers and hasattr(os, "sched_setaffinity"):
            cores = sorted(os.sched_getaffinity(0))
            for k, process in enumerate(self._workers):
                os.sched_setaffinity(process.pid, {cores[k % len(cores)]})
                os.sched_setscheduler(process.pid, os.SCHED_BATCH, os.sched_param(0))

    def _wait_for_workers(self, workers_range) -> None:
        if not self._use_buffers:  # the pipe path already blocks in the OS
            return super()._wait_for_workers(workers_range)
        flags, index = self._shm_done_flags, self._worker_indices
        workers = list(workers_range)
        start = checked = time.monotonic()
        nap = self.NAP_MIN_S
        while not all(flags[index[i]] for i in workers):
            time.sleep(nap)
            nap = min(2 * nap, self.NAP_MAX_S)
            now = time.monotonic()
            if now - checked > self.HEALTH_CHECK_S:
                checked = now
                self._check_workers(workers, waited_s=now - start)
        for i in workers:
            flags[index[i]] = 0

    def _check_workers(self, workers: list[int], *, waited_s: float) -> None:
        """Fail like torchrl does on a timeout or a dead worker."""
        if waited_s > self.BATCHED_PIPE_TIMEOUT:
            raise RuntimeError(
                f"Failed to run all workers within the {self.BATCHED_PIPE_TIMEOUT} sec time "
                f"limit. This threshold can be increased via the BATCHED_PIPE_TIMEOUT env variable."
            )
        flags, index = self._shm_done_flags, self._worker_indices
        dead = [i for i in workers if not flags[index[i]] and not self._workers[i].is_alive()]
        if dead:
            try:
                self._shutdown_workers()
            finally:
                raise RuntimeError(f"Cannot proceed, worker {dead[0]} dead.")
