"""Output work in a forked child beside the main process (issue 18, speed of ``track``).

``thermaltrack track`` is one short process: after the analysis, writing the superlog
(the float-to-text of about 90,000 numbers) and drawing the figures (matplotlib's import,
0.3 CPU s, and three PNGs) are most of its time, and none of them needs the others. On a
machine with a second core they run there: :class:`Background` runs one function in a
forked child that inherits the parent's memory (nothing to send), and :class:`Worker`
is a forked child that prepares itself first (imports matplotlib while the parent reads
and analyses the flight) and then runs the jobs it is sent. The outputs are the same
bytes as the serial run's (each file written atomically by the child, as the parent
would); :func:`available` says whether to use them (``os.fork`` exists, at least two
CPUs are usable, and ``THERMALTRACK_SERIAL`` is not set), and the callers run serially
otherwise.

Why not :mod:`multiprocessing`: importing ``multiprocessing.pool`` alone takes 23-30 ms here
(``python -X importtime``, idle), a tenth of ``track``'s 0.3 s budget without figures, and its
pool's threads are more than one child per job needs; a fork, two pipes and pickle do it.

Robustness: a child's exception comes back to the parent and is raised there (the same
exception when it can be pickled, else a :class:`BackgroundError` with the child's
traceback), so the command still prints one line and exits non-zero; a child that dies
without answering (a signal) is a :class:`BackgroundError` naming the signal. A child
always ends with ``os._exit`` (never the parent's ``atexit`` handlers, ``finally``
blocks or buffered output); the parent reaps every child it started (:meth:`close`,
also on its own errors), and a waiting worker ends when its job pipe closes, so no child
outlives the parent by more than the job it is running.
"""
from __future__ import annotations

import os
import pickle
import struct
import sys
from collections.abc import Callable
from typing import Any

from ..errors import ThermaltrackError

__all__ = ["available", "others_running", "Background", "Worker", "BackgroundError", "start_background", "start_worker"]

#: set (to anything but "" or "0") to run every output step in the main process
SERIAL_ENV = "THERMALTRACK_SERIAL"

_HEADER = struct.Struct("<Q")  # a message's length in bytes, then its pickle


class BackgroundError(ThermaltrackError):
    """A forked child failed in a way its own exception cannot say (not picklable, or killed)."""


def available() -> bool:
    """Whether output work may go to forked children: ``os.fork`` exists, at least two CPUs
    are usable by this process, the machine is not busy (:func:`others_running`: on a
    busy machine a child only adds the fork's cost), and ``THERMALTRACK_SERIAL`` is unset
    (or "" or "0")."""
    if os.environ.get(SERIAL_ENV, "") not in ("", "0") or not hasattr(os, "fork"):
        return False
    try:
        n_cpu = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        n_cpu = os.cpu_count() or 1
    if n_cpu < 2:
        return False
    others, instant = others_running()
    # now: at most n_cpu - 1 others (one other process on two cores: this command's two
    # processes then have 4/3 of the cores instead of one; a count of now is noisy, and
    # a single other process running at that instant is common on an idle machine); the
    # 1-minute average (where there is no count of now) below n_cpu - 1/2
    return others <= n_cpu - 1 if instant else others < n_cpu - 0.5


def others_running() -> tuple[float, bool]:
    """``(how many other processes run or wait for a CPU, whether that is a count of now)``:
    on Linux the running count of ``/proc/loadavg`` less this process (a count of this
    instant: the 1-minute load average lags, and a benchmark running ``track`` after
    ``track`` raises it itself), elsewhere the 1-minute load average (0 if unknown)."""
    try:
        with open("/proc/loadavg", "rb") as fh:
            return float(int(fh.read().split()[3].split(b"/")[0]) - 1), True
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.getloadavg()[0], False
    except (AttributeError, OSError):
        return 0.0, False


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def _read_exactly(fd: int, n: int) -> bytes | None:
    """``n`` bytes from ``fd``, or None at end of file before any (a closed pipe)."""
    parts, got = [], 0
    while got < n:
        chunk = os.read(fd, min(n - got, 1 << 20))
        if not chunk:
            if got:
                raise BackgroundError("a forked child's message was cut short")
            return None
        parts.append(chunk)
        got += len(chunk)
    return b"".join(parts)


def _send(fd: int, obj: Any) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    _write_all(fd, _HEADER.pack(len(data)) + data)


def _receive(fd: int) -> tuple[bool, Any]:
    """(True, the next message) or (False, None) at a closed pipe."""
    head = _read_exactly(fd, _HEADER.size)
    if head is None:
        return False, None
    body = _read_exactly(fd, _HEADER.unpack(head)[0])
    if body is None:
        raise BackgroundError("a forked child's message was cut short")
    return True, pickle.loads(body)


def _outcome(fn: Callable, args: tuple, kwargs: dict) -> tuple[str, Any]:
    """``("ok", fn(*args, **kwargs))`` or ``("error", the exception or its text)``."""
    try:
        return "ok", fn(*args, **kwargs)
    except BaseException as exc:  # noqa: BLE001 -- everything goes back to the parent
        try:
            pickle.loads(pickle.dumps(exc))  # the same exception, if it survives the trip
            return "error", exc
        except Exception:  # noqa: BLE001
            import traceback

            return "error", "".join(traceback.format_exception(exc)).rstrip()


def _raise(status: str, value: Any) -> Any:
    if status == "ok":
        return value
    if isinstance(value, BaseException):
        raise value
    raise BackgroundError(f"a forked child failed:\n{value}")


def _fork() -> int:
    sys.stdout.flush()  # nothing buffered twice (the child never flushes: os._exit)
    sys.stderr.flush()
    return os.fork()


def _reap(pid: int, what: str) -> str | None:
    """Wait for child ``pid``; a line saying how it ended if not normally, else None."""
    try:
        _, status = os.waitpid(pid, 0)
    except ChildProcessError:
        return None
    if os.WIFSIGNALED(status):
        import signal  # here: a child killed is rare (0.5 ms of the command's start otherwise)

        sig = os.WTERMSIG(status)
        return f"{what}: its process was killed by signal {sig} ({signal.Signals(sig).name})"
    code = os.waitstatus_to_exitcode(status)
    return None if code == 0 else f"{what}: its process exited with code {code}"


class Background:
    """``fn(*args, **kwargs)`` in a forked child, started now; :meth:`result` waits for it
    and returns its value (pickled back) or raises its exception. ``what`` names the work
    in errors ("the superlog")."""

    def __init__(self, what: str, fn: Callable, /, *args: Any, **kwargs: Any):
        self.what = what
        read_fd, write_fd = os.pipe()
        pid = _fork()
        if pid == 0:  # the child: run, answer, leave
            code = 1
            try:
                os.close(read_fd)
                _send(write_fd, _outcome(fn, args, kwargs))
                code = 0
            finally:
                os._exit(code)
        os.close(write_fd)
        self._pid, self._fd = pid, read_fd
        self._done: tuple[str, Any] | None = None

    def result(self) -> Any:
        if self._done is None:
            try:
                ok, message = _receive(self._fd)
            finally:
                self.close()
            why = self._exit_note
            if not ok:
                raise BackgroundError(why or f"{self.what}: its process ended without an answer")
            self._done = message
        return _raise(*self._done)

    def close(self) -> None:
        """Wait for the child (idempotent); the result, if not read yet, is dropped."""
        if self._pid is not None:
            os.close(self._fd)
            self._exit_note = _reap(self._pid, self.what)
            self._pid = None

    _exit_note: str | None = None


class Worker:
    """A forked child that runs ``setup()`` first (an import, while the parent goes on) and
    then each job :meth:`submit` sends it, one at a time, answering each in order
    (:meth:`result`). The job (function and arguments) is pickled to the child: a
    module-level function. :meth:`close` (or the parent's exit: the job pipe closes)
    ends it."""

    def __init__(self, what: str, setup: Callable[[], Any] | None = None):
        self.what = what
        job_r, job_w = os.pipe()
        ans_r, ans_w = os.pipe()
        pid = _fork()
        if pid == 0:
            code = 1
            try:
                os.close(job_w)
                os.close(ans_r)
                code = self._serve(setup, job_r, ans_w)
            finally:
                os._exit(code)
        os.close(job_r)
        os.close(ans_w)
        self._pid, self._job, self._ans = pid, job_w, ans_r
        self._pending = 0

    @staticmethod
    def _serve(setup, job_fd: int, answer_fd: int) -> int:
        prepared = ("ok", None) if setup is None else _outcome(setup, (), {})
        while True:
            ok, job = _receive(job_fd)
            if not ok or job is None:  # the parent closed the pipe or said stop
                return 0
            fn, args, kwargs = job
            _send(answer_fd, _outcome(fn, args, kwargs) if prepared[0] == "ok" else prepared)

    def submit(self, fn: Callable, /, *args: Any, **kwargs: Any) -> None:
        """Send a job; it runs once the setup and the jobs before it are done."""
        if self._pid is None:
            raise BackgroundError(f"{self.what}: the worker is closed")
        try:
            _send(self._job, (fn, args, kwargs))
        except BrokenPipeError:
            raise BackgroundError(self._died()) from None
        self._pending += 1

    def result(self) -> Any:
        """The answer of the oldest job not yet read (its value, or its error raised)."""
        if self._pending <= 0:
            raise BackgroundError(f"{self.what}: no job is waiting for its answer")
        ok, message = _receive(self._ans)
        self._pending -= 1
        if not ok:
            raise BackgroundError(self._died())
        return _raise(*message)

    def _died(self) -> str:
        pid, self._pid = self._pid, None
        os.close(self._job)
        os.close(self._ans)
        return (_reap(pid, self.what) if pid is not None else None) or f"{self.what}: its process ended early"

    def close(self) -> None:
        """End the worker and wait for it; idempotent. A worker with a job running finishes
        it (its files are written whole); one with none is stopped at once (a run that
        failed before its figures does not wait for matplotlib's import)."""
        if self._pid is not None:
            pid, self._pid = self._pid, None
            if self._pending == 0:
                import signal

                try:
                    os.kill(pid, signal.SIGTERM)
                except ProcessLookupError:
                    pass
            try:  # "stop" (the pipe's end alone is not enough while a Background child holds a copy)
                _send(self._job, None)
            except OSError:
                pass
            os.close(self._job)
            os.close(self._ans)  # an answer still being written fails in the child, which then leaves
            _reap(pid, self.what)

    def __enter__(self) -> Worker:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def start_background(what: str, fn: Callable, /, *args: Any, **kwargs: Any) -> Background | None:
    """A :class:`Background` call, or None if the system cannot fork now (out of
    processes or memory): the caller then does the work itself."""
    try:
        return Background(what, fn, *args, **kwargs)
    except OSError:
        return None


def start_worker(what: str, setup: Callable[[], Any] | None = None) -> Worker | None:
    """A :class:`Worker`, or None if the system cannot fork now (as :func:`start_background`)."""
    try:
        return Worker(what, setup)
    except OSError:
        return None
