"""DecisionLogic: record round trip, the plain-numpy runner, and its pieces together."""

import json
import math

import control as ct
import numpy as np
import pytest

from robustfdi.errors import InputError
from robustfdi.fdi.decision import DecisionLogic, run_decision_record
from robustfdi.fdi.guaranteed import DeltaBound
from robustfdi.fdi.sequential import cusum, dead_zone

DT = 0.01
G_RD = ct.ss(ct.tf([[[3.0]], [[0.5]]], [[[1.0, 2.0]], [[1.0, 4.0]]]))   # d -> two raw residuals
W_U = ct.ss(ct.tf([2.0, 4.0], [1.0, 20.0])) * ct.ss(ct.tf([25.0], [1.0, 25.0]))


def _logic(adaptive=True):
    bound = DeltaBound.from_systems(ct.ss(G_RD), W_U, DT, math.exp(-DT / 0.5)) if adaptive else None
    return DecisionLogic(("elevator", "q_sensor"), DT, 0.5, (0.3, 0.05), (0.2, 0.1), bound,
                         {"alarms_per_hour": 0.1})


def _recorded(seed, fault_at=600):
    rng = np.random.default_rng(seed)
    r = 0.1 * rng.standard_normal((2, 1500))
    r[0, fault_at:] += 1.0
    u = 0.5 * np.sin(np.arange(1500) * DT) + 0.05 * rng.standard_normal(1500)
    return r, u


@pytest.mark.parametrize("adaptive", [True, False])
def test_record_round_trip_and_plain_numpy_runner_agree(adaptive):
    logic = _logic(adaptive)
    record = json.loads(json.dumps(logic.to_dict()))
    again = DecisionLogic.from_dict(record)
    assert again.to_dict() == record
    for seed in range(5):
        r, u = _recorded(seed)
        expected = logic.decide(r, u if adaptive else None)
        assert run_decision_record(record, r, u) == expected
    # the fault at sample 600 is detected soon after and isolated to residual 0
    index, decided = logic.decide(*_recorded(0))
    assert 600 <= index < 800 and decided == 0


def test_statistic_is_cusum_of_dead_zoned_post_filtered_residual():
    logic = _logic()
    r, u = _recorded(3)
    z = logic.post_filter(r)
    a = math.exp(-DT / 0.5)
    np.testing.assert_allclose(z[0, 1], a * (1 - a) * r[0, 0] + (1 - a) * r[0, 1], rtol=1e-12)
    expected = cusum(dead_zone(z, logic.bound(u[None])[0]), [0.3, 0.05], DT)
    np.testing.assert_allclose(logic.statistic(r, u), expected, rtol=1e-12, atol=1e-15)


def test_per_residual_post_filters():
    """One time constant per residual: each residual is low-passed with its own pole, the dead zone's
    gains are those of a single-pole logic for that residual, and the record runs in plain numpy."""
    taus = (0.5, 0.1)
    poles = [math.exp(-DT / tau) for tau in taus]
    bound = DeltaBound.from_systems(ct.ss(G_RD), W_U, DT, poles)
    logic = DecisionLogic(("elevator", "q_sensor"), DT, taus, (0.3, 0.05), (0.2, 0.1), bound)
    assert logic.pole == tuple(poles) and logic.time_constants == taus
    r, u = _recorded(3)
    z = logic.post_filter(r)
    for i, tau in enumerate(taus):
        single = DecisionLogic(("a", "b"), DT, tau, (0.3, 0.05), (0.2, 0.1))
        np.testing.assert_allclose(z[i], single.post_filter(r)[i], rtol=1e-13, atol=1e-16)
        alone = DeltaBound.from_systems(ct.ss(G_RD), W_U, DT, poles[i])
        assert bound.gains[i] == pytest.approx(alone.gains[i], rel=1e-12)
    assert bound.gains[1] != pytest.approx(DeltaBound.from_systems(ct.ss(G_RD), W_U, DT, poles[0]).gains[1], rel=1e-3)
    record = json.loads(json.dumps(logic.to_dict()))
    assert record["post_filter"]["time_constant"] == list(taus)
    assert DecisionLogic.from_dict(record).to_dict() == record
    for seed in range(3):
        r, u = _recorded(seed, fault_at=700)
        r[1, 900:] -= 0.5                                    # a q-residual step after the elevator one
        assert run_decision_record(record, r, u) == logic.decide(r, u)
    with pytest.raises(InputError, match="one post-filter time_constant per residual"):
        DecisionLogic(("a", "b"), DT, (0.5,), (0.1, 0.1), (0.2, 0.2))
    with pytest.raises(InputError, match="one post-filter pole per residual"):
        DeltaBound.from_systems(ct.ss(G_RD), W_U, DT, poles[:1])


def test_bad_records_are_named():
    with pytest.raises(InputError, match="one drift and one threshold"):
        DecisionLogic(("a", "b"), DT, 0.5, (0.1,), (0.2, 0.2))
    with pytest.raises(InputError, match="thresholds must be positive"):
        DecisionLogic(("a",), DT, 0.5, (0.1,), (0.0,))
    with pytest.raises(InputError, match="time_constant"):
        DecisionLogic(("a",), DT, -1.0, (0.1,), (0.1,))
    with pytest.raises(InputError, match="pass the command"):
        _logic().statistic(np.zeros((2, 10)))
