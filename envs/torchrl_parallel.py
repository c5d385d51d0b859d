"""A torchrl ParallelEnv that leaves its workers the cores on small machines."""

from __future__ import annotations

import time

from torchrl.envs import ParallelEnv

__all__ = ["SleepingParallelEnv"]


class SleepingParallelEnv(ParallelEnv):
    """:class:`~torchrl.envs.ParallelEnv` whose parent sleeps while its workers step.

    torchrl 0.14's parent spin-polls shared-memory flags while the workers step
    (pytorch/rl#3457). With no more cores than workers, as with two workers on
    a 2-core laptop, the spinning parent takes a core from them: a stock
    ``ParallelEnv(2)`` of :class:`envs.RearrangeEnv` is then no faster than one
    env (``benchmarks/env_throughput.py`` measures both). This subclass polls
    the same flags but sleeps between polls, from 50 us doubling to 0.5 ms, so
    it adds at most half a millisecond to a step (a benchmark step takes about
    12 ms) and uses almost no CPU. Everything else is torchrl's.

    Args:
        *args: as :class:`~torchrl.envs.ParallelEnv`.
        **kwargs: as :class:`~torchrl.envs.ParallelEnv`.

    Examples:
        >>> import functools
        >>> from envs import RearrangeEnv
        >>> env = SleepingParallelEnv(2, functools.partial(RearrangeEnv, width=64, height=64))
        >>> env.rollout(10)["next", "rgb"].shape
        torch.Size([2, 10, 64, 64, 3])
        >>> env.close()
    """

    NAP_MIN_S = 5e-5
    NAP_MAX_S = 5e-4
    HEALTH_CHECK_S = 1.0  # how often a waiting parent checks its workers are alive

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
