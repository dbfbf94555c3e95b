"""Controller, filter and airframe files: round trips, discretization against closed forms, bad input."""

import json
import shutil
import subprocess
from pathlib import Path
from types import SimpleNamespace

import control as ct
import numpy as np
import pytest
import scipy.io

from robustfdi.errors import InputError, ModelFileError
from robustfdi.study.airframe_file import load_airframe, write_airframe_file
from robustfdi.study.discretization import discretize, discretize_tustin_best, loop_crossover
from robustfdi.study.files import controller_signals, filter_signals, load_controller, load_filter, write_system_file

DATA = Path(__file__).parent / "data"
RNG = np.random.default_rng(12)


def _controller(n=3):
    A = -np.diag(RNG.uniform(0.5, 20.0, n)) + 0.1 * RNG.standard_normal((n, n))
    return controller_signals(ct.ss(A, RNG.standard_normal((n, 4)), RNG.standard_normal((1, n)),
                                    RNG.standard_normal((1, 4))))


DECISION = {"statistic": "moving average of |r|", "window_s": 0.5, "thresholds": [0.12, 0.05],
            "residuals": ["residual_elevator", "residual_q_sensor"],
            "isolation": {"rule": "largest residual over its threshold"}}


def test_controller_round_trip_json_and_mat(tmp_path):
    K = _controller()
    sampled = discretize(K, 100.0, prewarp_rad_s=5.0)
    trim = {"alpha": 2.11, "q": 0.0, "an": 1.0, "elevator": -0.76, "r": 0.0, "flight_condition": {"vt": 502.0}}
    json_path, mat_path = write_system_file(tmp_path / "controller.json", K, kind="controller", trim=trim,
                                            discrete=sampled, extra={"mu_peak": 1.5})
    record = json.loads(json_path.read_text())
    assert record["inputs"] == ["r", "alpha", "q", "an"] and record["outputs"] == ["elevator"]
    assert record["input_units"] == ["deg/s", "deg", "deg/s", "g"] and record["output_units"] == ["deg"]
    assert record["trim"]["elevator"] == -0.76 and record["discrete"]["method"] == "tustin"
    for path in (json_path, mat_path):
        loaded = load_controller(path)
        for name in "ABCD":
            np.testing.assert_array_equal(getattr(loaded.system, name), getattr(K, name))
            np.testing.assert_array_equal(getattr(loaded.discrete, name), getattr(sampled.system, name))
        assert loaded.discrete.dt == 0.01 and loaded.trim["alpha"] == 2.11
        assert loaded.units == {"r": "deg/s", "alpha": "deg", "q": "deg/s", "an": "g", "elevator": "deg"}
    mat = scipy.io.loadmat(mat_path, simplify_cells=True)  # what MATLAB/Octave users get
    assert list(mat["inputs"]) == ["r", "alpha", "q", "an"] and list(mat["input_units"]) == record["input_units"]
    assert mat["Ts"] == 0.01 and mat["Ad"].shape == (3, 3) and mat["trim"]["elevator"] == -0.76
    with pytest.raises(ValueError, match="'A' would overwrite"):
        write_system_file(tmp_path / "bad.json", K, kind="controller", extra={"A": 1})


def test_inputs_in_another_order_are_reordered(tmp_path):
    K = _controller()
    json_path, _ = write_system_file(tmp_path / "c.json", K, kind="controller")
    record = json.loads(json_path.read_text())
    order = [2, 0, 3, 1]
    record["inputs"] = [record["inputs"][k] for k in order]
    record["input_units"] = [record["input_units"][k] for k in order]
    record["B"] = np.asarray(record["B"])[:, order].tolist()
    record["D"] = np.asarray(record["D"])[:, order].tolist()
    (tmp_path / "c.json").write_text(json.dumps(record))
    loaded = load_controller(tmp_path / "c.json")
    np.testing.assert_array_equal(loaded.system.B, K.B)
    np.testing.assert_array_equal(loaded.system.D, K.D)


def test_filter_carries_the_decision_section(tmp_path):
    R = filter_signals(ct.ss(-np.eye(2), np.ones((2, 4)), np.eye(2), np.zeros((2, 4))), ("elevator", "q_sensor"))
    json_path, mat_path = write_system_file(tmp_path / "filter.json", R, kind="filter", decision=DECISION)
    record = json.loads(json_path.read_text())
    assert record["inputs"] == ["elevator", "alpha", "q", "an"]
    assert record["outputs"] == ["residual_elevator", "residual_q_sensor"] and record["output_units"] == ["deg", "deg/s"]
    assert load_filter(json_path).decision == DECISION
    from_mat = load_filter(mat_path)
    assert from_mat.decision["thresholds"] == DECISION["thresholds"]
    assert from_mat.decision["isolation"] == DECISION["isolation"] and from_mat.fault_names == ("elevator", "q_sensor")


def test_tustin_with_prewarp_matches_the_closed_form():
    # K(s) = b/(s + a): Tustin with prewarp at wp is K(c (z-1)/(z+1)), c = wp / tan(wp T/2)
    a, b, fs, wp = 3.0, 2.0, 40.0, 6.0
    K = ct.ss([[-a]], [[b, 0.0, 0.0, 0.0]], [[1.0]], [[0.0, 0.0, 0.0, 0.0]], inputs=list("rabc"), outputs=["u"])
    sampled = discretize(K, fs, prewarp_rad_s=wp).system
    c, T = wp / np.tan(wp / fs / 2), 1 / fs
    for z in (0.3 + 0.4j, -0.5 + 0.1j, np.exp(1j * wp * T)):
        expected = b / (c * (z - 1) / (z + 1) + a)
        got = (sampled.C @ np.linalg.solve(z * np.eye(1) - sampled.A, sampled.B) + sampled.D)[0, 0]
        assert got == pytest.approx(expected, rel=1e-12)
    # at the prewarp frequency the discrete response is the continuous one, exactly
    assert b / (1j * wp + a) == pytest.approx(b / (c * (np.exp(1j * wp * T) - 1) / (np.exp(1j * wp * T) + 1) + a))


def test_zoh_matches_the_closed_form_and_the_check_sees_its_delay():
    a, fs = 2.0, 20.0
    K = ct.ss([[-a]], [[a]], [[1.0]], [[0.0]])
    zoh = discretize(K, fs, method="zoh")
    assert zoh.system.A[0, 0] == pytest.approx(np.exp(-a / fs), rel=1e-12)
    assert (zoh.system.B * zoh.system.C)[0, 0] == pytest.approx(1 - np.exp(-a / fs), rel=1e-12)
    tustin = discretize(K, fs)
    # ZOH delays by half a sample: |e^{-jwT/2} - 1| ~ wT/2 near the band top, far above Tustin's error
    assert zoh.max_relative_error > 5 * tustin.max_relative_error
    assert 0.5 * zoh.up_to_rad_s / fs < zoh.max_relative_error < 1.5 * zoh.up_to_rad_s / fs


def test_loop_crossover_of_an_integrator_loop():
    # P_yu = 1/s on every measurement but y_r; K = k on y_q only: |L| = k / w crosses 1 at w = k
    k = 7.0
    P = ct.ss([[0.0]], [[0.0, 1.0]], [[0.0], [1.0], [1.0], [1.0]], np.zeros((4, 2)))
    plant = SimpleNamespace(P=P, nmeas=4, ncon=1)
    K = ct.ss([], [], [], [[0.0, 0.0, k, 0.0]])
    assert loop_crossover(plant, K) == pytest.approx(k, rel=1e-3)


@pytest.mark.parametrize("rate, prewarp, message", [
    (0.0, None, "sample rate must be a positive number"),
    (10.0, 40.0, "prewarp frequency must lie in"),
])
def test_bad_discretization_arguments(rate, prewarp, message):
    with pytest.raises(InputError, match=message):
        discretize(_controller(), rate, prewarp_rad_s=prewarp)


def _edited(tmp_path, change, kind="controller"):
    if kind == "controller":
        path, _ = write_system_file(tmp_path / "mine.json", _controller(), kind="controller")
    else:
        path, _ = write_airframe_file(tmp_path / "mine.json", load_airframe(DATA / "f16_vt700_h10000.json").system)
    record = json.loads(path.read_text())
    change(record)
    path.write_text(json.dumps(record))  # json writes nan as NaN, which json.loads reads back
    return path


def _set(**fields):
    return lambda record: record.update(fields)


@pytest.mark.parametrize("change, message", [
    (_set(inputs=["r", "alpha", "q"]), "field 'inputs' has 3 entries, expected 4"),
    (_set(inputs=["y[3]", "y[4]", "y[5]", "y[6]"]), "field 'inputs': unknown signal 'y[3]'; expected r, alpha, q, an"),
    (_set(outputs=["u[6]"]), "field 'outputs': unknown signal 'u[6]'; expected elevator"),
    (_set(input_units=["deg/s", "rad", "deg/s", "g"]), "field 'input_units': signal 'alpha' must be in deg, got 'rad'"),
    (_set(output_units=["rad"]), "field 'output_units': signal 'elevator' must be in deg"),
    (lambda r: r["A"][1].__setitem__(2, float("nan")), "field 'A' has a non-finite entry nan at row 2, column 3"),
    (lambda r: r["D"][0].__setitem__(0, float("inf")), "field 'D' has a non-finite entry inf at row 1, column 1"),
    (lambda r: r.pop("C"), "field 'C' is missing"),
    (lambda r: r["B"].pop(), "field 'B' has shape (2, 4), expected (3, 4)"),
    (lambda r: r["B"].__setitem__(0, ["x", 1, 2, 3]), "field 'B' must be a real matrix"),
    (_set(kind="filter"), "field 'kind' is 'filter', expected 'controller'"),
])
def test_bad_controller_file_names_file_field_and_expectation(tmp_path, change, message):
    path = _edited(tmp_path, change)
    with pytest.raises(ModelFileError) as info:
        load_controller(path)
    assert str(info.value).startswith(str(path)) and message in str(info.value)


def test_bad_mat_controller_names_the_field(tmp_path):
    _, mat_path = write_system_file(tmp_path / "mine.json", _controller(), kind="controller")
    mat = scipy.io.loadmat(mat_path)
    mat["A"][0, 0] = np.nan
    scipy.io.savemat(mat_path, {k: v for k, v in mat.items() if not k.startswith("__")})
    with pytest.raises(ModelFileError, match=r"mine.mat: field 'A' has a non-finite entry nan at row 1, column 1"):
        load_controller(mat_path)


def test_unreadable_files(tmp_path):
    (tmp_path / "x.json").write_text("{not json")
    with pytest.raises(ModelFileError, match="x.json: not a JSON file"):
        load_controller(tmp_path / "x.json")
    with pytest.raises(ModelFileError, match="nothing.json: no such file"):
        load_controller(tmp_path / "nothing.json")


@pytest.mark.parametrize("change, message", [
    (_set(outputs=["alpha", "q", "nz"]), "field 'outputs' = ['alpha', 'q', 'nz'] does not match the preset: "
                                         "expected the preset's sensors alpha, q, an"),
    (_set(inputs=["stabilator", "w_gust"]), "field 'inputs' = ['stabilator', 'w_gust'] does not match the preset: "
                                            "expected the actuator input 'elevator'"),
    (_set(output_units=["deg", "rad/s", "g"]), "field 'output_units': signal 'q' must be in deg/s, got 'rad/s'"),
    (_set(kind="controller"), "field 'kind' is 'controller', expected 'airframe'"),
])
def test_bad_airframe_file(tmp_path, change, message):
    path = _edited(tmp_path, change, kind="airframe")
    with pytest.raises(ModelFileError) as info:
        load_airframe(path)
    assert str(info.value).startswith(str(path)) and message in str(info.value)


def test_airframe_file_without_gust_and_in_another_output_order(tmp_path):
    G = load_airframe(DATA / "f16_vt700_h10000.json").system
    order = [2, 0, 1]  # an, alpha, q
    mine = ct.ss(G.A, G.B[:, [0]], G.C[order], G.D[order][:, [0]], inputs=["elevator"],
                 outputs=[G.output_labels[k] for k in order], states=list(G.state_labels))
    _, mat_path = write_airframe_file(tmp_path / "plane.json", mine)
    loaded = load_airframe(mat_path)
    assert not loaded.has_gust and list(loaded.system.output_labels) == ["alpha", "q", "an"]
    np.testing.assert_array_equal(loaded.system.C, G.C)
    np.testing.assert_array_equal(loaded.system.B[:, 0], G.B[:, 0])
    assert not np.any(loaded.system.B[:, 1])


OCTAVE = shutil.which("octave")


@pytest.mark.skipif(OCTAVE is None, reason="octave is not installed (apt-get install octave; not in CI: too large)")
def test_octave_reads_the_mat_file_with_the_same_names(tmp_path):
    K = _controller()
    _, mat_path = write_system_file(tmp_path / "controller.json", K, kind="controller",
                                    discrete=discretize(K, 100.0, prewarp_rad_s=5.0), decision=DECISION)
    script = (f"load('{mat_path}'); printf('%s;%s', strjoin(inputs, ','), strjoin(input_units, ',')); "
              "printf(';%s;%d %d;%d %d;%.17g;%.17g;%.17g', outputs{1}, size(A), size(Ad), Ts, A(2,3), Ad(1,1)); "
              "printf(';%s;%.17g', decision.statistic, decision.thresholds(2));")
    out = subprocess.run([OCTAVE, "--no-gui", "--quiet", "--eval", script], capture_output=True, text=True,
                         timeout=120, check=True).stdout.strip().split(";")
    assert out[0] == "r,alpha,q,an" and out[1] == "deg/s,deg,deg/s,g" and out[2] == "elevator"
    assert out[3] == "3 3" and out[4] == "3 3" and float(out[5]) == 0.01
    assert float(out[6]) == K.A[1, 2]
    assert float(out[7]) == discretize(K, 100.0, prewarp_rad_s=5.0).system.A[0, 0]
    assert out[8] == DECISION["statistic"] and float(out[9]) == DECISION["thresholds"][1]


def test_best_tustin_keeps_a_lightly_damped_slow_mode_in_place():
    # a zeta = 0.016 mode at 0.11 rad/s (as D-K controllers have): prewarping at 10 rad/s moves it
    wn, zeta = 0.11, 0.016
    K = ct.ss(ct.tf([wn**2], [1.0, 2 * zeta * wn, wn**2]))
    warped = discretize(K, 50.0, prewarp_rad_s=10.0)
    best = discretize_tustin_best(K, 50.0, (10.0, None))
    assert best.prewarp_rad_s is None and best.max_relative_error < 0.5 * warped.max_relative_error
    assert discretize(K, 50.0).at_rad_s > 100 * wn  # unwarped, the worst error is at the band top, not the mode
    # the relative frequency shift (2/T) tan(wp T/2)/wp - 1 over the resonance's relative width 2 zeta
    shift = (100.0 * np.tan(10.0 / 100.0) / 10.0 - 1.0)
    assert warped.at_rad_s == pytest.approx(wn, rel=0.05) and warped.max_relative_error > shift / (2 * zeta)


#: The filter-file example of docs/USAGE.md ("Decision logic: a post-filter per residual", filter files):
#: keep the two identical.  It runs filter.json on a recorded flight (flight.npz) in plain numpy.
FILTER_FILE_EXAMPLE = '''
import json
import numpy as np
from scipy.linalg import expm
from robustfdi.fdi.decision import run_decision_record

record = json.load(open("filter.json"))
A, B, C, D = (np.atleast_2d(np.array(record[k], dtype=float)) for k in "ABCD")
decision = record["decision"]
flight = np.load("flight.npz")              # u (nt,) elevator command deg; y (3, nt) alpha deg, q deg/s, an g
signals = np.vstack([flight["u"], flight["y"]])   # the filter's inputs (elevator, alpha, q, an), from trim
n, m = B.shape
E = expm(np.block([[A, B], [np.zeros((m, n + m))]]) * decision["dt"])   # zero-order hold over dt
x, residuals = np.zeros(n), np.empty((C.shape[0], signals.shape[1]))
for k in range(signals.shape[1]):
    residuals[:, k] = C @ x + D @ signals[:, k]
    x = E[:n, :n] @ x + E[:n, n:] @ signals[:, k]
alarm, isolated = run_decision_record(decision, residuals, flight["u"])
print(alarm * decision["dt"] if alarm >= 0 else None, decision["residuals"][isolated] if alarm >= 0 else None)
'''


def test_filter_file_example_is_the_one_usage_documents():
    from pathlib import Path

    usage = (Path(__file__).resolve().parents[2] / "docs" / "USAGE.md").read_text()
    assert "```python" + FILTER_FILE_EXAMPLE + "```" in usage


def test_filter_file_example_runs_the_file_on_a_recorded_flight(tmp_path, monkeypatch, capsys):
    """The example reads filter.json (per-residual post-filters, adaptive dead zone, thresholds,
    isolation rule) and a recorded flight, and decides as DecisionLogic does on the same file."""
    import math

    from robustfdi.fdi.decision import DecisionLogic
    from robustfdi.fdi.guaranteed import DeltaBound
    from robustfdi.sim.lti import simulate_batch

    dt = 0.01
    rng = np.random.default_rng(5)
    A = -np.diag([2.0, 5.0, 3.0]) + 0.2 * rng.standard_normal((3, 3))
    R = filter_signals(ct.ss(A, rng.standard_normal((3, 4)), rng.standard_normal((2, 3)), np.zeros((2, 4))),
                       ("elevator", "q_sensor"))
    taus = (0.3, 0.1)
    bound = DeltaBound.from_systems(ct.ss(ct.tf([[[3.0]], [[0.5]]], [[[1.0, 2.0]], [[1.0, 4.0]]])),
                                    ct.ss(ct.tf([2.0, 4.0], [1.0, 20.0])), dt, [math.exp(-dt / t) for t in taus])
    nt = 3000
    u = 0.2 * np.sin(np.arange(nt) * dt)
    y = 0.01 * rng.standard_normal((3, nt))
    y[1, 1500:] += 0.5                                        # a q-sensor bias from 15 s
    residuals = simulate_batch(R, dt, np.vstack([u, y]))
    logic = DecisionLogic(("elevator", "q_sensor"), dt, taus, (0.05, 0.02), (1.0, 1.0), bound)
    before = logic.statistic(residuals, u)[:, :1500].max(axis=1)     # thresholds above the fault-free part
    logic = logic.with_thresholds(1.5 * before + 1e-3, {})
    monkeypatch.chdir(tmp_path)
    write_system_file("filter.json", R, kind="filter", decision=logic.to_dict())
    np.savez("flight.npz", u=u, y=y)
    exec(compile(FILTER_FILE_EXAMPLE, "FILTER_FILE_EXAMPLE", "exec"), {})
    printed = capsys.readouterr().out.split()
    index, isolated = logic.decide(residuals, u)
    assert index > 1500                                        # no alarm before the bias, one after
    assert printed == [repr(index * dt), logic.residuals[isolated]]
    # the .mat twin carries the same decision record
    from_mat = load_filter(tmp_path / "filter.mat").decision
    from robustfdi.fdi.decision import run_decision_record
    assert run_decision_record(from_mat, residuals, u) == (index, isolated)
    assert DecisionLogic.from_dict(from_mat).decide(residuals, u) == (index, isolated)
