"""CLI error paths of `robustfdi reproduce` / `robustfdi design`: bad presets exit 2 naming the key."""

import json

import pytest

from robustfdi.cli import main


def _preset(tmp_path, text, name="mine.toml"):
    path = tmp_path / name
    path.write_text('base = "paper"\n' + text, encoding="utf-8")
    return str(path)


@pytest.mark.parametrize("text, expected", [
    ("[plant.weights]\nW_x = 1.0\n", "unknown key 'plant.weights.W_x'"),
    ("[dk]\nmax_iter = \"four\"\n", "key 'dk.max_iter' must be an integer"),
    ("[trim]\nvt = -5.0\n", "key 'trim.vt' must be > 0"),
    ("[plant.weights]\nW_e = { num = [1.0], den = [1.0, -2.0] }\n", "weight W_e is not stable: pole +2"),
    ("[plant.weights]\nW_r = { num = [1.0, 0.0, 1.0], den = [1.0, 1.0] }\n", "weight W_r is improper"),
    ("[trim]\nvt = 100.0\n", "[trim] vt = 100.0"),
])
def test_bad_preset_exits_2_naming_the_problem(tmp_path, capsys, text, expected):
    out = tmp_path / "out"
    code = main(["design", "--preset", _preset(tmp_path, text), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    assert expected in err and err.startswith("robustfdi design: error:")
    if (out / "results.json").exists():  # failures after the preset loaded are recorded
        results = json.loads((out / "results.json").read_text())
        assert results["status"] == "failed" and expected in results["error"]


def test_unreachable_trim_names_the_condition(tmp_path, capsys):
    code = main(["reproduce", "--preset", _preset(tmp_path, "[trim]\nvt = 100.0\n"), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and "TrimError" not in err and "no trim at vt=100" in err


def test_missing_preset_file_and_unknown_name(tmp_path, capsys):
    assert main(["reproduce", "--preset", str(tmp_path / "nope.toml"), "--out", str(tmp_path)]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["reproduce", "--preset", "no_such_case", "--out", str(tmp_path)]) == 2
    assert "no bundled preset named 'no_such_case'" in capsys.readouterr().err


def test_design_requires_a_preset(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["design"])
    assert exc.value.code == 2
    assert "--preset" in capsys.readouterr().err


def test_design_on_own_preset_writes_controller_and_filter(tmp_path, capsys):
    # A user's case: the paper's with a heavier control penalty and one D-K iteration.
    preset = _preset(tmp_path, "name = \"mine\"\n[plant.weights]\nW_u = 0.05\n[dk]\nmax_iter = 1\n")
    out = tmp_path / "out"
    assert main(["design", "--preset", preset, "--out", str(out), "--quiet"]) == 0
    summary = capsys.readouterr().out
    assert "H-infinity gamma (optimal)" in summary and "D-K peak mu (RP)" in summary
    results = json.loads((out / "results.json").read_text())
    assert results["status"] == "complete" and "scenarios" not in results
    assert results["preset"]["plant"]["weights"]["W_u"] == {"num": [0.05], "den": [1.0]}
    assert len(results["dk"]["table"]) == 1
    for name in ("controller.json", "controller.mat", "filter.json", "filter.mat", "report.html"):
        assert (out / name).stat().st_size > 0, name
    assert not (out / "fig5_pitch_rate.png").exists()


def test_reproduce_strict_exits_1_on_a_failed_check(tmp_path, capsys):
    # Short case (one D-K iteration, 20 s) running the paper's 4-state filter: it fails
    # its q-sensor residual check (the elevator fault's an feedthrough leaks into it).
    preset = _preset(tmp_path, "[dk]\nmax_iter = 1\n[fdi]\ndesign_model = \"airframe\"\n[scenario]\nt_final = 20.0\n"
                               "elevator_fault_time_s = 12.0\nsensor_fault_start_s = 6.0\nsensor_fault_end_s = 16.0\n")
    out = tmp_path / "out"
    assert main(["reproduce", "--preset", preset, "--out", str(out), "--quiet", "--strict"]) == 1
    summary = capsys.readouterr().out
    assert "[FAIL] residual_q_sensor[four_state]" in summary and "[pass] settling_time" in summary
    results = json.loads((out / "results.json").read_text())
    assert results["status"] == "complete"
    # this short loop's nonlinear departure is not the airframe's alone (exponent far from 1):
    # the term split misses its superposition check, and the diagnosis says so instead of aborting
    deviation = results["nonlinear_deviation"]
    assert deviation["decomposition"] is None and "split by nonlinear term is not verified" in deviation["cause"]
