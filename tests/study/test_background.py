"""The study's background worker: same files as drawn inline, errors by name, no orphan processes."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from robustfdi.errors import BackgroundWorkerError, PresetError
from robustfdi.preset import load_preset
from robustfdi.study import figures as figs
from robustfdi.study.background import FORKED_NAME, Background, can_fork, import_modules, worth_a_second_process
from robustfdi.study.pitch_axis import run_study


pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals and process checks")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie (exited, not yet reaped by its parent) no longer runs
    status = Path(f"/proc/{pid}/status")
    return not (status.exists() and "\nState:\tZ" in status.read_text())


def _background_workers(parent: int | None = None) -> list[int]:
    """PIDs of the children of ``parent`` (default: this process) running the background
    worker, spawned (its command line) or forked (its process name) (Linux /proc)."""
    if not Path("/proc/self/status").exists():
        pytest.skip("listing child processes needs Linux /proc")
    parent = os.getpid() if parent is None else parent
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                status, cmdline = (entry / "status").read_text(), (entry / "cmdline").read_bytes()
                name = (entry / "comm").read_bytes().strip()
            except OSError:
                continue
            if f"\nPPid:\t{parent}\n" in status and (b"robustfdi.study.background" in cmdline
                                                        or name == FORKED_NAME):
                pids.append(int(entry.name))
    return pids


def _until_taken(worker):
    """Wait until the worker has taken every task (else result() may run one in the caller)."""
    while worker._queued:
        time.sleep(0.01)


def _double(x):
    return 2 * x


def _figure_inputs(tmp_path, name):
    t = np.linspace(0.0, 40.0, 4001)
    panels = [("q (deg/s)", "pitch rate", [(np.sin(t), "k--", "command"), (np.cos(3 * t), {"color": "0.78"}, "noisy")]),
              ("an (g)", "", [(0.1 * t, "-", "linear")])]
    return t, panels, tmp_path / name


def test_background_figures_are_the_inline_bytes(tmp_path):
    """A plot_* call and a figure built in the caller (pickled) give the bytes drawn inline."""
    def roc_like(path):
        figure, axes = figs.new_figure(1, 2, height=3.4, width=9.0)  # constrained layout, built in the caller
        axes[0, 0].plot([1e-4, 1e-2, 1.0], [0.2, 0.9, 1.0], "o-", label="case")
        axes[0, 0].legend()
        return figs.save_figure(figure, path)

    t, panels, _ = _figure_inputs(tmp_path, "unused")
    inline = [figs.plot_time_histories(t, panels, tmp_path / "inline.png", title="Fig. 5"),
              roc_like(tmp_path / "inline_roc.png")]
    for where in ("worker", "caller"):  # drawn by the worker, or taken back by wait()
        with figs.rendering(True) as renderer:
            assert renderer is not None
            queued = [figs.plot_time_histories(t, panels, path=tmp_path / where / "bg.png", title="Fig. 5"),
                      roc_like(tmp_path / where / "bg_roc.png")]
            if where == "worker":
                _until_taken(renderer._background)
            assert renderer.wait() == queued
        for a, b in zip(inline, queued):
            assert a.read_bytes() == b.read_bytes()


def test_tasks_not_started_run_in_the_caller():
    with Background(preload=("robustfdi.study.figures",)) as worker:
        tasks = [worker.submit(sorted, [k, 1, 0]) for k in range(5)]
        worker.drain()
        assert not worker._queued
        assert [task.result() for task in tasks] == [sorted([k, 1, 0]) for k in range(5)]


def test_waiting_caller_helps_out_with_the_queue():
    """While the worker runs the task waited for, ``help_out`` runs the queued ones here,
    newest first; without it they wait for the worker."""
    with Background() as worker:
        slow = worker.submit(time.sleep, 1.0)
        _until_taken(worker)
        queued = [worker.submit(os.getpid) for _ in range(3)]
        assert slow.result(help_out=True) is None
        assert not worker._queued
        assert [task.result() for task in queued] == [os.getpid()] * 3
        slow = worker.submit(time.sleep, 0.3)
        _until_taken(worker)
        later = worker.submit(os.getpid)
        assert slow.result() is None
        _until_taken(worker)
        assert later.result() == worker.pid


def test_relative_paths_are_the_callers(tmp_path, monkeypatch):
    """The worker draws into the caller's directory of the moment, not its own start one."""
    t, panels, _ = _figure_inputs(tmp_path, "unused")
    (tmp_path / "later").mkdir()
    with figs.rendering(True) as renderer:
        monkeypatch.chdir(tmp_path / "later")
        queued = figs.plot_time_histories(t, panels, Path("rel") / "fig.png", title="x")
        assert renderer.wait() == [queued] == [Path("rel") / "fig.png"]
    assert (tmp_path / "later" / "rel" / "fig.png").exists()


def test_a_failing_figure_is_named(tmp_path):
    t, panels, path = _figure_inputs(tmp_path, "broken.png")
    panels[1][2][0] = (np.ones(3), "-", "wrong length")  # matplotlib refuses x and y of different lengths
    with figs.rendering(True) as renderer:
        figs.plot_time_histories(t, panels, path, title="x")
        with pytest.raises(BackgroundWorkerError, match=r"figure broken\.png could not be rendered.*ValueError"):
            renderer.wait()
        assert renderer.wait() == []  # nothing left pending
    assert not path.exists()
    assert _background_workers() == []


def test_figures_after_the_worker_died_are_drawn_here(tmp_path):
    t, panels, path = _figure_inputs(tmp_path, "late.png")
    inline = figs.plot_time_histories(t, panels, tmp_path / "inline.png", title="x")
    with figs.rendering(True) as renderer:
        worker = renderer._background
        probe = worker.submit(sorted, [1])
        _until_taken(worker)
        probe.result()  # the worker is idle now, its preload done
        os.kill(worker.pid, signal.SIGKILL)
        while _alive(worker.pid):
            time.sleep(0.01)
        queued = figs.plot_time_histories(t, panels, path, title="x")  # the dispatcher finds the pipe broken
        worker._dispatcher.join()
        late = figs.plot_time_histories(t, panels, tmp_path / "later.png", title="x")  # refused: drawn here
        assert late.exists()
        assert renderer.wait() == [queued]  # taken back from the queue and drawn here
    assert path.read_bytes() == late.read_bytes() == inline.read_bytes()


@pytest.mark.parametrize("fork", [False, True])
def test_task_exceptions_keep_their_type_and_a_dead_worker_is_named(fork):
    """A task's exception keeps its type; the worker's death fails the task it was running."""
    if fork and not hasattr(os, "fork"):
        pytest.skip("no fork here")
    with Background(fork=fork) as worker:
        value = worker.submit(sorted, [3, 1, 2])
        failing = worker.submit(load_preset, "no-such-preset")
        local = worker.submit(_double, 2)  # defined in this test file: a fork holds it, a fresh worker cannot import it
        _until_taken(worker)
        assert value.result() == [1, 2, 3]
        with pytest.raises(PresetError, match="no-such-preset") as raised:
            failing.result()
        assert "load_preset" in str(raised.value.__cause__)  # the worker's traceback
        if fork:
            assert local.result() == 4
        else:
            with pytest.raises(ModuleNotFoundError, match="test_background"):
                local.result()
        with pytest.raises(BackgroundWorkerError, match="do not pickle"):
            worker.submit(sorted, [lambda: 0])
        running = worker.submit(time.sleep, 60.0)
        _until_taken(worker)
        os.kill(worker.pid, signal.SIGKILL)
        with pytest.raises(BackgroundWorkerError, match=r"exited \(code -9\) before finishing sleep"):
            running.result()
        worker._dispatcher.join()
        with pytest.raises(BackgroundWorkerError, match="closed: cannot run import_modules"):
            worker.submit(import_modules, ("json",))
    assert not _alive(worker.pid)


def test_worker_stops_when_the_block_raises():
    with pytest.raises(KeyboardInterrupt):
        with Background(preload=("robustfdi.study.figures",)) as worker:
            pid = worker.pid
            raise KeyboardInterrupt
    assert not _alive(pid)


@pytest.mark.parametrize("fork", [False, True])
def test_worker_exits_when_its_parent_is_killed(tmp_path, fork):
    """SIGKILL leaves the parent no chance to clean up: the worker sees its stdin close."""
    script = ("import sys, time\nfrom robustfdi.study.background import Background\n"
              f"worker = Background(fork={fork})\nprint(worker.pid, flush=True)\ntime.sleep(60)\n")
    parent = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True,
                              env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    worker_pid = int(parent.stdout.readline())
    assert _alive(worker_pid)
    parent.kill()
    parent.wait()
    deadline = time.monotonic() + 10.0
    while _alive(worker_pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(worker_pid)


def test_interrupted_study_waits_for_its_figures_and_leaves_no_worker(tmp_path):
    """Ctrl-C after the plant step: report.html embeds fig3 drawn in the background, equal to
    the inline drawing, and no worker process survives."""
    def interrupt_at_hinf(message):
        if message.startswith("[4/"):
            raise KeyboardInterrupt

    outputs = {}
    for background in (True, False):
        out = tmp_path / f"background_{background}"
        with pytest.raises(KeyboardInterrupt):
            run_study("paper", out, progress=interrupt_at_hinf, background=background)
        assert _background_workers() == []
        results = json.loads((out / "results.json").read_text())
        assert results["status"] == "interrupted" and results["figures"] == {"fig3": "fig3_weights.png"}
        outputs[background] = (out / "fig3_weights.png").read_bytes()
    assert outputs[True] == outputs[False]


def test_ctrl_c_on_reproduce_exits_130_and_leaves_no_worker(tmp_path):
    """SIGINT to the command's process group, as a terminal sends it, once the worker runs
    (``--background on``: also on a machine whose CPUs are busy)."""
    command = subprocess.Popen([sys.executable, "-m", "robustfdi", "reproduce", "--out", str(tmp_path),
                                "--background", "on"],
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True,
                               env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    try:
        for line in command.stderr:
            if line.startswith("[4/"):  # the H-infinity step: Fig. 3 has gone to the worker
                break
        workers = _background_workers(command.pid)
        assert len(workers) == 1
        os.killpg(command.pid, signal.SIGINT)
        assert "interrupted" in command.stderr.read()
        assert command.wait(60) == 130
    finally:
        if command.poll() is None:
            command.kill()
    assert not _alive(workers[0])
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["status"] == "interrupted" and "fig3" in results["figures"]


def test_a_forked_worker_only_from_a_single_thread():
    """A thread (Python or native, e.g. a BLAS pool) could hold a lock a fork would wait on
    forever: with one running, the worker is a fresh interpreter."""
    if not Path("/proc/self/task").exists() or not hasattr(os, "fork"):
        pytest.skip("counting threads needs Linux /proc")
    import threading

    release = threading.Event()
    thread = threading.Thread(target=release.wait)
    thread.start()
    try:
        assert not can_fork()
        with Background() as worker:
            assert b"robustfdi.study.background" in Path(f"/proc/{worker.pid}/cmdline").read_bytes()
            assert worker.submit(sorted, [2, 1]).result() == [1, 2]
    finally:
        release.set()
        thread.join()
    if len(os.listdir("/proc/self/task")) == 1:  # as a test process normally is (else nothing to fork here)
        import matplotlib.pyplot as plt

        figure = plt.figure()  # a GUI backend's figure: its connection is not to be shared
        try:
            assert not can_fork()
        finally:
            plt.close(figure)
        assert can_fork()
        with Background() as worker:
            task = worker.submit(_double, 21)
            _until_taken(worker)  # else result() may run it here
            assert task.result() == 42  # the fork holds this test module
            assert Path(f"/proc/{worker.pid}/comm").read_bytes().strip() == FORKED_NAME


def test_a_busy_or_single_cpu_machine_draws_inline(monkeypatch):
    import robustfdi.study.background as background

    monkeypatch.setattr(background, "usable_cpus", lambda: 2)
    monkeypatch.setattr(background, "can_fork", lambda: True)  # a fork costs no start-up: busy or not
    monkeypatch.setattr(background.os, "getloadavg", lambda: (3.0, 3.0, 3.0))
    assert worth_a_second_process()
    monkeypatch.setattr(background, "can_fork", lambda: False)
    monkeypatch.setattr(background.os, "getloadavg", lambda: (1.2, 1.0, 1.0))
    assert worth_a_second_process()
    monkeypatch.setattr(background.os, "getloadavg", lambda: (1.6, 1.0, 1.0))
    assert not worth_a_second_process()
    with figs.rendering(None) as renderer:
        assert renderer is None
    monkeypatch.setattr(background, "usable_cpus", lambda: 1)
    monkeypatch.setattr(background.os, "getloadavg", lambda: (0.0, 0.0, 0.0))
    assert not worth_a_second_process()
