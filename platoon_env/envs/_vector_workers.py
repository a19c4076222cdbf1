"""Worker processes of :class:`~platoon_env.envs.vector.PlatoonVectorEnv` with ``n_processes > 1``.

Each worker holds a ``PlatoonVectorEnv`` (``n_processes=1``) of one contiguous group of the
sub-environments. A step moves no pickled data: the parent writes the group's actions into a
shared byte block (one ``RawArray`` per worker, numpy views of it on both sides), sets the
command there and ``release()``s the worker's "go" semaphore; the worker writes observations,
rewards, terminated, truncated and every info array into the same block and ``release()``s its
"done" semaphore. Both sides wait on a counting semaphore, first spinning on
``acquire(block=False)`` (a userspace ``sem_trywait``) for up to ``spin_window_s`` and then
blocking: a blocked process's wake-up takes a few hundred microseconds on this kind of machine,
as long as a whole env step. Resets send their seeds and options through a pipe (their outputs
come back through the block as well); a worker's exception comes back through the pipe and is
raised again in the parent.
"""

from __future__ import annotations

import atexit
import multiprocessing as mp
import os
import pickle
import signal
import time
import traceback
import weakref

import numpy as np

#: commands written into a worker's block
_STEP, _RESET, _CLOSE = 1, 2, 3
#: how long one blocking wait lasts before the other side's liveness is checked again [s]
_POLL_S = 0.05
#: how long a worker may take to start (import, compile-cache load, env construction) [s]
_START_TIMEOUT_S = 600.0
#: how long close() waits for a worker to stop before terminating it [s]
_CLOSE_TIMEOUT_S = 10.0
_ALIGN = 64


def acquire(sem, spin_window_s: float, alive, timeout_s: float | None = None) -> bool:
    """Take one count of ``sem``: spin on ``acquire(block=False)`` for up to ``spin_window_s``,
    then block in ``_POLL_S`` slices while ``alive()`` holds. False when ``alive()`` turned false
    (or ``timeout_s`` passed) without a count."""
    if sem.acquire(False):
        return True
    start = time.perf_counter()
    if spin_window_s > 0:
        end = start + spin_window_s
        while time.perf_counter() < end:
            # let a process that waits for this core (the other side, on a loaded machine) run
            os.sched_yield()
            if sem.acquire(False):
                return True
    while True:
        if sem.acquire(True, _POLL_S):
            return True
        if not alive() or (timeout_s is not None and time.perf_counter() - start > timeout_s):
            return sem.acquire(False)


def flat_fields(prefix: str, tree: dict) -> list[tuple[str, dict | np.ndarray]]:
    """``(name, array)`` of every array of a (one-level nested) info dict, names joined by '/'."""
    out = []
    for k, v in tree.items():
        name = f"{prefix}/{k}"
        if isinstance(v, dict):
            out.extend(flat_fields(name, v))
        else:
            out.append((name, np.asarray(v)))
    return out


class Layout:
    """Named arrays laid out in one byte block, each 64-byte aligned.

    Args:
        fields: ``(name, shape, dtype string)``.
    """

    def __init__(self, fields: list[tuple[str, tuple, str]]) -> None:
        self.fields = [(name, tuple(shape), np.dtype(dtype).str) for name, shape, dtype in fields]
        self.offsets = []
        pos = 0
        for _, shape, dtype in self.fields:
            self.offsets.append(pos)
            pos += -(-(int(np.prod(shape, dtype=np.int64)) * np.dtype(dtype).itemsize) // _ALIGN) * _ALIGN
        self.nbytes = max(pos, _ALIGN)

    def views(self, buf) -> dict[str, np.ndarray]:
        """Numpy views of the block ``buf`` (a ``RawArray`` of bytes), one per field."""
        raw = np.frombuffer(buf, dtype=np.uint8)
        out = {}
        for (name, shape, dtype), off in zip(self.fields, self.offsets, strict=True):
            n = int(np.prod(shape, dtype=np.int64)) * np.dtype(dtype).itemsize
            out[name] = raw[off : off + n].view(dtype).reshape(shape)
        return out


def _write(views: dict, obs, infos, rewards=None, terminated=None, truncated=None) -> None:
    views["obs"][...] = obs
    for name, v in flat_fields("info", infos):
        views[name][...] = v
    if rewards is not None:
        views["rewards"][...] = rewards
        views["terminated"][...] = terminated
        views["truncated"][...] = truncated


def _worker_main(env_cls, n_envs, offset, env_kwargs, fields, buf, go, done, conn, spin_window_s) -> None:
    """A worker's loop: build the group's env, then serve commands until close (or the parent's end)."""
    # Ctrl-C in a terminal reaches every process of its group: the parent's is the one to act on
    # (an interrupted wait leaves a reply that the next command takes first), the worker carries on
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    views = Layout(fields).views(buf)
    seq = views["seq"]
    parent = mp.parent_process()
    alive = parent.is_alive if parent is not None else (lambda: True)
    env = None
    error = None
    try:
        env = env_cls(n_envs, _index_offset=offset, **env_kwargs)
    except BaseException as e:  # noqa: BLE001  (any failure is the parent's to raise)
        error = _error_message(0, e)
    _answer(views, done, conn, 0, error)
    if env is None:
        return
    while True:
        if not acquire(go, spin_window_s, alive):
            break  # the parent is gone
        cmd, n = int(views["command"][0]), int(seq[0])
        if cmd == _CLOSE:
            env.close()
            _answer(views, done, conn, n, None)
            break
        error = None
        try:
            if cmd == _STEP:
                obs, rewards, terminated, truncated, infos = env.step(views["actions"].copy())
                _write(views, obs, infos, rewards, terminated, truncated)
            elif cmd == _RESET:
                seeds, options = conn.recv()
                obs, infos = env.reset(seed=seeds, options=options)
                _write(views, obs, infos)
            else:
                raise RuntimeError(f"unknown worker command {cmd}")
        except BaseException as e:  # noqa: BLE001
            error = _error_message(n, e)
        _answer(views, done, conn, n, error)
    conn.close()


def _error_message(n: int, e: BaseException) -> tuple:
    """``(n, exception, traceback)`` of command ``n``'s failure, picklable."""
    tb = traceback.format_exc()
    try:
        pickle.dumps(e)
    except Exception:  # noqa: BLE001  (an exception that does not pickle)
        e = RuntimeError(f"{type(e).__name__}: {e}")
    return n, e, tb


def _answer(views: dict, done, conn, n: int, error) -> None:
    """Reply to command ``n``: status and reply in the block, ``done`` released, then the error
    (if any) through the pipe. In this order, because an error larger than the pipe's buffer
    blocks its send until the parent reads it, which it does once it has the reply."""
    views["status"][0] = 0 if error is None else 1
    views["reply"][0] = n
    done.release()
    if error is not None:
        conn.send(error)


class _Worker:
    """The parent's handle of one worker: its process, block views, semaphores and pipe."""

    def __init__(self, ctx, env_cls, start: int, stop: int, env_kwargs: dict, fields, spin_window_s: float) -> None:
        self.start, self.stop = start, stop
        self.layout = Layout(fields)
        self.buf = ctx.RawArray("b", self.layout.nbytes)
        self.views = self.layout.views(self.buf)
        self.go, self.done = ctx.Semaphore(0), ctx.Semaphore(0)
        self.seq = 0  # the number of the last command sent (0: the start, answered once the env is built)
        self.answered = -1  # the number of the last command whose reply the parent took
        self.views["reply"][0] = -1  # nothing answered yet
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(
            target=_worker_main,
            args=(env_cls, stop - start, start, env_kwargs, fields, self.buf, self.go, self.done, child, spin_window_s),
            daemon=True,
            name=f"platoon-vector-worker-{start}-{stop - 1}",
        )
        self.process.start()
        child.close()

    def describe(self) -> str:
        return f"worker process {self.process.pid} (sub-environments {self.start}..{self.stop - 1})"


class WorkerPool:
    """The worker processes of one vector env (see the module docstring).

    Args:
        env_cls: the vector env class each worker builds.
        groups: ``(start, stop)`` of each worker's sub-environments.
        env_kwargs: the keyword arguments of each worker's env (picklable).
        template: ``(name, array)`` of the outputs of a group of ``n`` sub-environments, the
            leading axis of every array being ``n``; ``actions_shape``: one sub-environment's.
        spin_window_s: how long each side spins before it blocks.
        start_method: "forkserver", "spawn" (or "fork").
    """

    def __init__(
        self,
        env_cls,
        groups: list[tuple[int, int]],
        env_kwargs: dict,
        template: list[tuple[str, np.ndarray]],
        actions_shape: tuple,
        spin_window_s: float,
        start_method: str,
    ) -> None:
        self.spin_window_s = float(spin_window_s)
        self.workers: list[_Worker] = []
        ctx = mp.get_context(start_method)
        _live_pools.add(self)
        for start, stop in groups:
            n = stop - start
            fields = [(name, (1,), "i8") for name in ("command", "seq", "reply", "status")]
            fields += [("actions", (n, *actions_shape), "f8")]
            fields += [("rewards", (n,), "f8"), ("terminated", (n,), "?"), ("truncated", (n,), "?")]
            fields += [(name, (n, *a.shape[1:]), a.dtype.str) for name, a in template]
            self.workers.append(_Worker(ctx, env_cls, start, stop, env_kwargs, fields, self.spin_window_s))

    def wait_started(self) -> None:
        """Wait until every worker built its env; raises a worker's construction error."""
        for w in self.workers:
            self._wait(w, timeout_s=_START_TIMEOUT_S)

    # ------------------------------------------------------------------
    def _wait(self, w: _Worker, timeout_s: float | None = None) -> None:
        """Wait for the reply to ``w``'s last command; raises its error. Each reply releases
        ``done`` once; a count left over by a wait that was cut short brings an earlier reply
        number, and the wait goes on."""
        while w.answered != w.seq:
            if not acquire(w.done, self.spin_window_s, w.process.is_alive, timeout_s):
                code = w.process.exitcode
                self.close()
                if code is None:
                    raise RuntimeError(f"{w.describe()} did not answer within {timeout_s} s; the workers were stopped")
                raise RuntimeError(
                    f"{w.describe()} died (exit code {code}); the vector env's workers were stopped, build a new env"
                )
            w.answered = int(w.views["reply"][0])
        if w.views["status"][0] != 0:
            exc, tb = self._error(w)
            if hasattr(exc, "add_note"):
                exc.add_note(f"raised in {w.describe()}:\n{tb}")
            raise exc

    @staticmethod
    def _error(w: _Worker) -> tuple:
        """The exception and traceback that ``w`` sends after its failed reply to the last command
        (an earlier command's, whose wait was cut short, is skipped)."""
        while True:
            if w.conn.poll(_POLL_S):
                n, exc, tb = w.conn.recv()
                if n == w.seq:
                    return exc, tb
            elif not w.process.is_alive() and not w.conn.poll(0):
                raise RuntimeError(f"{w.describe()} reported an error and died before sending it")

    def _drain(self, w: _Worker) -> None:
        """Take the reply to ``w``'s last command if a wait for it was cut short (by
        KeyboardInterrupt, say): the worker may still be running it, so the block must not be
        written before it answered. That command's outputs and error are dropped; a dead worker
        still raises."""
        if w.answered == w.seq:
            return
        if w.views["reply"][0] == w.seq:
            # answered, and the cut-short wait took its count just before it stopped, or the count
            # is (about to be) there: take it if so (an extra one would only be skipped later)
            w.done.acquire(True, _POLL_S)
            w.answered = w.seq
            if w.views["status"][0] != 0:
                self._error(w)  # read, so that a large error does not block the worker's send
            return
        try:
            self._wait(w)
        except Exception:  # noqa: BLE001
            if not w.process.is_alive():
                raise

    def _command(self, w: _Worker, cmd: int) -> None:
        """Send command ``cmd`` to ``w`` (its data already in the block). The block's number is
        written before the release and ``w.seq`` after it: a KeyboardInterrupt before the
        release leaves the command unsent and nothing pending (the next command takes the same
        number); one in the single step between the release and ``w.seq`` is not covered."""
        n = w.seq + 1
        w.views["command"][0] = cmd
        w.views["seq"][0] = n
        w.go.release()
        w.seq = n

    def send_step(self, actions: np.ndarray) -> None:
        """Start a step of every worker on its slice of ``actions`` (the whole batch)."""
        for w in self.workers:
            self._drain(w)
            w.views["actions"][...] = actions[w.start : w.stop]
            self._command(w, _STEP)

    def send_reset(self, seeds: list, options_of) -> None:
        """Start a reset of every worker; ``options_of(start, stop)`` gives a worker's options."""
        for w in self.workers:
            self._drain(w)
            # the command first, then its data: the worker reads the pipe once it has the command,
            # and data larger than the pipe's buffer blocks the send until it does
            self._command(w, _RESET)
            w.conn.send((seeds[w.start : w.stop], options_of(w.start, w.stop)))

    def collect(self) -> list[dict]:
        """Wait for every worker's reply; their block views (raises the first worker error
        after all replies are in, so that no reply is left pending)."""
        error = None
        for w in self.workers:
            try:
                self._wait(w)
            except Exception as e:  # noqa: BLE001
                if not self.workers:  # a dead worker: the pool is closed
                    raise
                error = error or e
        if error is not None:
            raise error
        return [w.views for w in self.workers]

    def close(self) -> None:
        """Stop and join every worker (terminating one that does not stop in time)."""
        workers, self.workers = self.workers, []
        for w in workers:
            if w.process.is_alive():
                try:
                    self._drain(w)  # a command whose wait was cut short: its error is dropped
                    self._command(w, _CLOSE)
                except Exception:  # noqa: BLE001  (closing a broken worker: terminate it below)
                    pass
            w.process.join(_CLOSE_TIMEOUT_S)
            if w.process.is_alive():
                w.process.terminate()
                w.process.join(_CLOSE_TIMEOUT_S)
            w.conn.close()
        _live_pools.discard(self)


_live_pools: weakref.WeakSet = weakref.WeakSet()


@atexit.register
def _close_live_pools() -> None:
    for pool in list(_live_pools):
        try:
            pool.close()
        except Exception:  # noqa: BLE001  (interpreter exit: best effort)
            pass
