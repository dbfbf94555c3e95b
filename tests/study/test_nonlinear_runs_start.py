"""The study hands the nonlinear runs to the worker for the D-K iterate being verified
(pitch_axis._start_nonlinear_runs): runs of that controller are kept, runs of another are
dropped and replaced."""

from types import SimpleNamespace

import pytest

import robustfdi.sim.scenarios as scenarios
import robustfdi.study.evaluation as evaluation
import robustfdi.study.nonlinear_deviation as nonlinear_deviation
import robustfdi.study.nonlinear_runs as nonlinear_runs
import robustfdi.study.pitch_axis as pitch_axis


class _Runs:
    """Stands for NonlinearRuns: records the controller it flies and whether it was dropped."""

    made = []

    def __init__(self, components, trim_point, scenarios, background):
        self.controller, self.discarded = components, False
        _Runs.made.append(self)

    def discard(self):
        self.discarded = True


@pytest.fixture
def study(monkeypatch):
    _Runs.made = []
    designs = []
    monkeypatch.setattr(nonlinear_runs, "NonlinearRuns", _Runs)
    monkeypatch.setattr(pitch_axis, "study_filters",
                        lambda plant, preset, airframe: designs.append(1) or ({"main": "filter"}, "main", None))
    monkeypatch.setattr(evaluation, "loop_components", lambda plant, K, detection: K)
    monkeypatch.setattr(evaluation, "noise_std", lambda plant: None)
    monkeypatch.setattr(scenarios, "scenarios_from_preset", lambda settings, noise: {"faults": "faults"})
    monkeypatch.setattr(nonlinear_deviation, "scaled_scenario", lambda faults: "scaled")
    plant = SimpleNamespace(trim_point="trim")
    return SimpleNamespace(objects={"background": object(), "trim_point": "trim", "plant": plant, "airframe": None},
                           steps=("dk", "scenarios"), preset={"scenario": {}}, designs=designs)


def test_runs_of_the_verified_controller_are_kept(study):
    K = object()
    pitch_axis._start_nonlinear_runs(study, K)  # the candidate, before its verification
    pitch_axis._start_nonlinear_runs(study, K)  # after D-K: the same iterate was verified
    assert len(_Runs.made) == 1 and _Runs.made[0].controller is K and not _Runs.made[0].discarded
    assert study.objects["nonlinear_runs"] is _Runs.made[0] and len(study.designs) == 1


def test_runs_of_a_candidate_that_failed_verification_are_replaced(study):
    first, verified = object(), object()
    pitch_axis._start_nonlinear_runs(study, first)
    pitch_axis._start_nonlinear_runs(study, verified)
    assert [runs.controller for runs in _Runs.made] == [first, verified]
    assert _Runs.made[0].discarded and not _Runs.made[1].discarded
    assert study.objects["nonlinear_runs"] is _Runs.made[1] and len(study.designs) == 1


def test_nothing_is_handed_over_without_a_worker(study):
    study.objects["background"] = None
    pitch_axis._start_nonlinear_runs(study, object())
    assert _Runs.made == [] and "nonlinear_runs" not in study.objects
