"""A second process for work that can overlap the study's main line (figure rendering).

:class:`Background` runs picklable calls ``function(*args, **kwargs)`` (module-level
functions of importable modules) one after the other, in submission order, in one worker
that reads pickled tasks from a pipe and writes pickled answers to another (its ``print``
output goes to stderr).  The worker is a fork of the caller where :func:`can_fork` says
that is safe (a single thread, so no BLAS pool or lock to inherit, and no pyplot figure
open), else a fresh interpreter running this module as ``__main__`` on its stdin and
original stdout.  Not ``multiprocessing``: its ``spawn`` method re-runs the caller's
``__main__`` script in the child (a script calling ``run_study`` at top level, or code
piped to ``python -``, would break or run twice), and its ``fork`` method does not check
that forking is safe.

:meth:`Background.submit` returns at once with a :class:`Pending` (a dispatcher thread
feeds the worker, so a large task never blocks the caller); :meth:`Pending.result` waits for
the value or re-raises the task's own exception, chained to the worker's traceback text
(a task not yet started then runs in the caller instead: same function, same arguments).
When the worker itself fails (it exits early, or an answer does not pickle) the caller gets
:class:`robustfdi.errors.BackgroundWorkerError` naming the task.

Process hygiene: the worker runs in its own session, so Ctrl-C in the terminal reaches the
caller only, which stops the worker (:meth:`Background.terminate`, also on any exception
through ``with``); it exits by itself when its stdin closes, i.e. when the caller exits
or dies, even by SIGKILL.  :func:`worth_a_second_process` says whether a worker can pay
off at all: with one usable CPU, or all of them busy, the work is only delayed by the
worker's start-up.
"""

from __future__ import annotations

import collections
import os
import pickle
import signal
import subprocess
import sys
import threading
import traceback
from pathlib import Path

from robustfdi.errors import BackgroundWorkerError


#: The worker's command (``python -P -c _BOOTSTRAP <root>``): no current directory on its
#: path (``-P``), the caller's robustfdi first unless its directory is already on the
#: path (an installed package: site-packages must stay behind the standard library).
_BOOTSTRAP = ("import runpy, sys\n"
              "if sys.argv[1] not in sys.path:\n"
              "    sys.path.insert(0, sys.argv[1])\n"
              "runpy.run_module('robustfdi.study.background', run_name='__main__', alter_sys=True)\n")


def usable_cpus() -> int:
    """CPUs this process may run on (its affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def worth_a_second_process(*, min_cpus: int = 2, min_idle_cpus: float = 0.5) -> bool:
    """Whether a worker would run beside the caller rather than take CPU from it: at
    least ``min_cpus`` CPUs are usable and either the worker can be a fork of the caller
    (:func:`can_fork`: it starts in milliseconds, importing nothing) or, by the 1-minute
    load average (where the OS has one), at least ``min_idle_cpus`` of them are idle.  On a
    saturated machine a fresh-interpreter worker only adds its own start-up (about 0.6 s
    CPU, more with the study's tasks' imports) to the CPUs the caller competes for:
    measured at load 3 on 2 CPUs, the study took 0.8 s longer with it."""
    cpus = usable_cpus()
    if cpus < min_cpus:
        return False
    if can_fork():
        return True
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):
        return True
    return load <= cpus - min_idle_cpus


def can_fork() -> bool:
    """Whether a worker may be a fork of this process: POSIX ``fork``, this process runs
    a single thread, native ones included (Linux ``/proc/self/task``; a BLAS or other
    thread pool, or a Python thread, could hold a lock the child would wait on forever),
    and it has no pyplot figure open (whose GUI connection the child would share)."""
    if not hasattr(os, "fork") or sys.platform == "darwin":  # macOS: system libraries are not fork-safe
        return False
    pyplot = sys.modules.get("matplotlib.pyplot")
    if pyplot is not None and pyplot.get_fignums():
        return False
    try:
        return len(os.listdir("/proc/self/task")) == 1
    except OSError:
        return False


#: The forked worker's process name (Linux ``/proc/<pid>/comm``; its command line is the caller's).
FORKED_NAME = b"robustfdi-bg"


class _ForkedWorker:
    """A worker forked from the caller, with the part of ``subprocess.Popen``'s interface
    :class:`Background` uses (``stdin``/``stdout`` pipes, ``pid``, ``poll``, ``kill``, ``wait``).

    The child leaves the caller's session (Ctrl-C in the terminal reaches the caller only),
    sends its ``print`` output to stderr, serves tasks as the spawned worker does
    (:func:`_serve`) and ends with ``os._exit``: it never returns into the caller's code,
    nor runs its exit handlers."""

    def __init__(self):
        tasks_read, tasks_write = os.pipe()
        answers_read, answers_write = os.pipe()
        sys.stdout.flush()  # else the child would write the caller's buffered output again
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:  # the worker
            code = 0
            try:
                os.close(tasks_write)
                os.close(answers_read)
                os.setsid()
                _name_process(FORKED_NAME)
                os.dup2(sys.stderr.fileno(), sys.stdout.fileno())
                with os.fdopen(tasks_read, "rb") as tasks, os.fdopen(answers_write, "wb") as answers:
                    _serve(tasks, answers)
            except BaseException:  # noqa: BLE001  (the caller sees the closed pipe)
                code = 1
            finally:
                os._exit(code)
        os.close(tasks_read)
        os.close(answers_write)
        self.pid = pid
        self.stdin = os.fdopen(tasks_write, "wb")
        self.stdout = os.fdopen(answers_read, "rb")
        self.returncode = None
        self._reaping = threading.Lock()

    def poll(self):
        return self._reap(os.WNOHANG)

    def wait(self):
        return self._reap(0)

    def _reap(self, options: int):
        with self._reaping:  # the dispatcher and the caller may both wait
            if self.returncode is None:
                pid, status = os.waitpid(self.pid, options)
                if pid:
                    self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def kill(self):
        if self.returncode is None:
            os.kill(self.pid, signal.SIGKILL)


def _name_process(name: bytes) -> None:
    """Set this process's name (Linux prctl PR_SET_NAME; elsewhere nothing)."""
    try:
        import ctypes

        ctypes.CDLL(None).prctl(15, name, 0, 0, 0)
    except (OSError, AttributeError):
        pass


class _RemoteTraceback(Exception):
    """The worker's traceback text, chained as the cause of a task's re-raised exception."""

    def __str__(self) -> str:
        return "\n" + self.args[0]


class Pending:
    """A submitted task: :meth:`result` waits for its value."""

    def __init__(self, background: "Background", task_id: int, name: str):
        self._background, self._id, self.name = background, task_id, name

    def result(self, *, help_out: bool = False):
        """The task's value; its exception (re-raised here) if it raised one.  A task the
        worker has not started yet runs here, in the caller, which would only wait.
        ``help_out``: while the worker runs this one, the caller runs the tasks the worker
        has not started (the newest first, as :meth:`Background.drain`) instead of idling."""
        return self._background._result(self._id, self.name, help_out=help_out)

    def discard(self) -> None:
        """The value is not wanted: a task not started is dropped, one running is not
        waited for when the worker closes (its answer is thrown away)."""
        self._background._discard(self._id)


class Background:
    """One worker process running submitted calls in order (see the module docstring).

    The worker receives a task only when it has finished the previous one, so the
    caller can take back those not started: :meth:`drain` runs them in the caller, the
    last submitted first, while the worker goes on from the front.  ``preload``: modules
    the worker imports first (while the caller goes on), so its first task does not wait
    for them.  ``fork``: start the worker as a fork of the caller (:func:`can_fork`: it
    then holds every module the caller has imported, and starts in milliseconds instead
    of importing them again, 1-2.5 s CPU for the study's tasks); None (default): where
    :func:`can_fork` says it is safe, else a fresh interpreter.
    """

    def __init__(self, *, preload: tuple[str, ...] = (), fork: bool | None = None):
        if fork or (fork is None and can_fork()):
            self._process = _ForkedWorker()
        else:
            package_root = str(Path(__file__).resolve().parents[2])  # the worker imports this robustfdi
            self._process = subprocess.Popen([sys.executable, "-P", "-c", _BOOTSTRAP, package_root],
                                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, start_new_session=True)
        self._lock = threading.Condition()
        self._queued: collections.deque = collections.deque()  # (task_id, name, pickled call), not yet sent
        self._answers: dict[int, tuple] = {}  # task_id -> ("value", v) | ("raised", exc, traceback) | ("worker", msg)
        self._discarded: set[int] = set()  # tasks whose answers nobody waits for
        self._in_flight = None  # the task_id the worker is running
        self._next_id = 0
        self._closing = False
        self._dispatcher = threading.Thread(target=self._dispatch, name="robustfdi-background", daemon=True)
        self._dispatcher.start()
        if preload:
            self.submit(import_modules, preload)

    @property
    def pid(self) -> int:
        return self._process.pid

    def submit(self, function, *args, **kwargs) -> Pending:
        """Queue ``function(*args, **kwargs)`` (a module-level function; arguments picklable)."""
        return self._submit(function, args, kwargs, first=False)

    def submit_first(self, function, *args, **kwargs) -> Pending:
        """As :meth:`submit`, but ahead of every task not yet started (work on the study's
        critical path overtakes the figures queued before it)."""
        return self._submit(function, args, kwargs, first=True)

    def _submit(self, function, args, kwargs, *, first: bool) -> Pending:
        name = function.__qualname__
        if self._closing:
            raise BackgroundWorkerError(f"background process closed: cannot run {name}")
        try:  # here, so that an argument that does not pickle fails the caller at once
            call = pickle.dumps((function, args, kwargs), protocol=pickle.HIGHEST_PROTOCOL)
        except Exception as exc:
            raise BackgroundWorkerError(f"{name}: its arguments do not pickle ({type(exc).__name__}: {exc})") from exc
        with self._lock:
            task_id, self._next_id = self._next_id, self._next_id + 1
            if first:
                self._queued.appendleft((task_id, name, call))
            else:
                self._queued.append((task_id, name, call))
            self._lock.notify_all()
        return Pending(self, task_id, name)

    def _dispatch(self) -> None:
        """Dispatcher thread: send one task, read its answer, repeat; on closing, stop
        when nothing is queued.  A worker that dies fails the task it was running; one
        it never received goes back to the queue, for the caller to run."""
        task = None
        sent = False
        try:
            while True:
                with self._lock:
                    while not self._queued and not self._closing:
                        self._lock.wait()
                    if not self._queued:
                        return
                    task, sent = self._queued.popleft(), False
                    self._in_flight = task[0]
                task_id, name, call = task
                pickle.dump((task_id, call), self._process.stdin, protocol=pickle.HIGHEST_PROTOCOL)
                self._process.stdin.flush()
                sent = True
                answer_id, ok, payload = pickle.load(self._process.stdout)
                try:
                    answer = _decode(ok, payload)
                except Exception as exc:
                    answer = ("worker", f"{name}: the background process's answer does not unpickle "
                                        f"({type(exc).__name__}: {exc})")
                with self._lock:
                    if answer_id in self._discarded:
                        self._discarded.discard(answer_id)
                    else:
                        self._answers[answer_id] = answer
                    task = self._in_flight = None
                    self._lock.notify_all()
        except BaseException as exc:  # noqa: BLE001  (the worker died: its task's error)
            if task is not None and not sent:  # the worker never had it: the caller runs it
                with self._lock:
                    self._queued.appendleft(task)
            elif task is not None:
                code = self._process.wait()
                with self._lock:
                    self._answers[task[0]] = ("worker", f"the background process exited (code {code}) before "
                                                        f"finishing {task[1]} ({type(exc).__name__}: {exc})")
        finally:
            with self._lock:
                self._closing = True  # later submissions are refused; queued ones run in the caller
                self._lock.notify_all()
            try:
                self._process.stdin.close()  # the worker sees EOF and exits
            except OSError:
                pass

    def _run_here(self, task_id: int, name: str, call: bytes) -> None:
        """Run a task taken back from the queue in the caller and store its answer; a
        KeyboardInterrupt (or SystemExit) is stored as its answer and passed on."""
        interrupted = None
        try:
            function, args, kwargs = pickle.loads(call)
            answer = ("value", function(*args, **kwargs))
        except BaseException as exc:  # noqa: BLE001  (stored for result(); interrupts also go on)
            answer = ("raised", exc, None)
            interrupted = None if isinstance(exc, Exception) else exc
        with self._lock:
            self._answers[task_id] = answer
            self._lock.notify_all()
        if interrupted is not None:
            raise interrupted

    def _discard(self, task_id: int) -> None:
        with self._lock:
            queued = next((task for task in self._queued if task[0] == task_id), None)
            if queued is not None:
                self._queued.remove(queued)
            elif task_id not in self._answers:
                self._discarded.add(task_id)
            self._answers.pop(task_id, None)
            self._lock.notify_all()

    def drain(self) -> None:
        """Run every task the worker has not started in the caller, the newest first."""
        while True:
            with self._lock:
                if not self._queued:
                    return
                task = self._queued.pop()
            self._run_here(*task)

    def _result(self, task_id: int, name: str, *, help_out: bool = False):
        while True:
            queued = other = None
            with self._lock:
                while task_id not in self._answers:
                    queued = next((task for task in self._queued if task[0] == task_id), None)
                    if queued is not None:
                        self._queued.remove(queued)
                        break
                    if not self._dispatcher.is_alive():  # terminated: the task was dropped
                        raise BackgroundWorkerError(f"background process stopped before running {name}")
                    if help_out and self._queued:
                        other = self._queued.pop()
                        break
                    self._lock.wait(0.5)
            if other is None:
                break
            self._run_here(*other)
        if queued is not None:
            self._run_here(*queued)
        with self._lock:
            kind, *value = self._answers.pop(task_id)
        if kind == "value":
            return value[0]
        if kind == "worker":
            raise BackgroundWorkerError(value[0])
        exc, remote = value
        if exc is None:
            raise BackgroundWorkerError(f"{name} failed in the background process with an exception that "
                                        f"does not pickle:\n{remote}")
        if remote is None:
            raise exc
        raise exc from _RemoteTraceback(remote)

    def close(self, *, timeout_s: float | None = None) -> None:
        """Let the worker finish what is queued (waiting at most ``timeout_s``; None: as
        long as that takes), then stop it.  An idle worker is killed rather than left to
        tear its interpreter down: it holds nothing unwritten (a task answers only once
        it is complete), and its exit took up to 2 s on the loaded machine.  A running task
        whose value was discarded (:meth:`Pending.discard`), with nothing queued after it,
        is not waited for.  Idempotent."""
        with self._lock:
            self._closing = True
            self._lock.notify_all()
            only_discarded_left = not self._queued and self._in_flight in self._discarded
        if not only_discarded_left:
            self._dispatcher.join(timeout_s)
        self.terminate()

    def terminate(self) -> None:
        """Stop the worker now (queued tasks are dropped).  Idempotent."""
        with self._lock:
            self._closing = True
            self._queued.clear()
            self._lock.notify_all()
        if self._process.poll() is None:
            self._process.kill()
        self._process.wait()
        self._dispatcher.join()
        self._process.stdout.close()

    def __enter__(self) -> "Background":
        return self

    def __exit__(self, kind, value, tb) -> None:
        if kind is None:
            self.close()
        else:
            self.terminate()


def _decode(ok: bool, payload: bytes) -> tuple:
    """A worker's answer as stored by :class:`Background` (see ``_answers``)."""
    value = pickle.loads(payload)
    if ok:
        return ("value", value)
    return ("raised", *value)


def import_modules(names) -> None:
    """Import ``names`` (the worker's preload task)."""
    import importlib

    for name in names:
        importlib.import_module(name)


def _serve(tasks, answers) -> None:
    """The worker's loop: run each ``(task_id, pickled (function, args, kwargs))`` read
    from ``tasks``, write ``(task_id, ok, pickled value or (exception, traceback text))``
    to ``answers`` (pickled twice, so that the caller always reads the envelope); stop
    when ``tasks`` ends.  A call that does not unpickle here (its
    function's module is not importable) is that task's error."""
    while True:
        try:
            task_id, call = pickle.load(tasks)
        except EOFError:  # the caller closed the pipe or is gone
            return
        try:
            function, args, kwargs = pickle.loads(call)
            value = pickle.dumps(function(*args, **kwargs), protocol=pickle.HIGHEST_PROTOCOL)
            answer = pickle.dumps((task_id, True, value), protocol=pickle.HIGHEST_PROTOCOL)
        except BaseException as exc:  # noqa: BLE001  (handed to the caller, which re-raises it)
            remote = traceback.format_exc()
            try:
                answer = pickle.dumps((task_id, False, pickle.dumps((exc, remote))))
            except Exception:  # an exception that does not pickle: its text goes back instead
                answer = pickle.dumps((task_id, False, pickle.dumps((None, remote))))
        try:
            answers.write(answer)
            answers.flush()
        except BrokenPipeError:  # the caller is gone: nobody to answer
            return


if __name__ == "__main__":
    # The protocol owns the original stdout; anything printed goes to stderr.
    _answers = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())
    _serve(sys.stdin.buffer, _answers)
    try:
        _answers.close()
    except BrokenPipeError:
        pass
