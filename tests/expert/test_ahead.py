"""The ahead decision: distance / time-to-collision modes, near-static rule, hysteresis."""

from __future__ import annotations

import math

import numpy as np
import pytest

from expert.ahead import Ahead, ahead_decision, find_ahead
from expert.config import AheadThresholds
from expert.cot import AheadDecision, ahead_target_kmh
from expert.route_view import RouteView
from sim.route import Route
from tests.expert.helpers import switches

TH = AheadThresholds()
LIMIT_KMH = 50.0
FPS = 20


def _target(a: Ahead):
    return lambda d: ahead_target_kmh(d, LIMIT_KMH, a.speed_mps * 3.6, a.gap_m)


def _ahead(gap: float, closing: float, ahead_mps: float = 10.0) -> Ahead:
    ttc = gap / closing if closing > 1e-3 else math.inf
    return Ahead(1, gap, ahead_mps, closing, ttc)


def _decide(a: Ahead, previous=None) -> tuple[AheadDecision, bool]:
    return ahead_decision(a, previous, _target(a), TH)


def test_distance_mode_levels() -> None:
    """Distance decides below 5 m, or below 10 m with |dv| < 3 m/s."""
    assert _decide(_ahead(2.0, 0.5)) == (AheadDecision.BRAKE, True)
    assert _decide(_ahead(4.0, 0.5)) == (AheadDecision.SLOW_DOWN, True)
    assert _decide(_ahead(8.0, 0.5)) == (AheadDecision.FOLLOW_AHEAD, True)
    assert _decide(_ahead(4.5, 8.0))[1]  # below 5 m always distance mode
    assert not _decide(_ahead(8.0, 5.0))[1]  # 5-10 m with a big speed difference: ttc


def test_ttc_mode_levels() -> None:
    assert _decide(_ahead(12.0, 12.0)) == (AheadDecision.BRAKE, False)  # 1 s
    assert _decide(_ahead(20.0, 10.0)) == (AheadDecision.SLOW_DOWN, False)  # 2 s
    assert _decide(_ahead(40.0, 10.0)) == (AheadDecision.FOLLOW_AHEAD, False)  # 4 s
    assert _decide(_ahead(45.0, 1.0)) == (AheadDecision.SPEED_LIMIT, False)  # 45 s, far
    assert _decide(_ahead(45.0, -2.0)) == (AheadDecision.SPEED_LIMIT, False)  # opening


def test_near_static_approach() -> None:
    """Ahead vehicle and ego target both below 5 km/h: approach at 10 km/h (brake when close)."""
    d, _ = _decide(_ahead(8.0, 0.3, ahead_mps=0.3))
    assert d == AheadDecision.NEAR_STATIC_APPROACH
    d, _ = _decide(_ahead(3.0, 0.3, ahead_mps=0.0))
    assert d == AheadDecision.BRAKE


def test_hysteresis_widens_current_interval() -> None:
    """Just past a threshold the previous decision holds; past threshold + margin it changes."""
    thr, m = TH.slow_down_ttc_s, TH.hysteresis_s
    closing = 10.0
    just_above = _ahead((thr + 0.5 * m) * closing, closing)
    assert _decide(just_above)[0] == AheadDecision.FOLLOW_AHEAD
    assert _decide(just_above, (AheadDecision.SLOW_DOWN, False))[0] == AheadDecision.SLOW_DOWN
    well_above = _ahead((thr + m + 0.2) * closing, closing)
    assert _decide(well_above, (AheadDecision.SLOW_DOWN, False))[0] == \
        AheadDecision.FOLLOW_AHEAD
    # the margin only applies within the same mode
    dist_prev = (AheadDecision.SLOW_DOWN, True)
    assert _decide(just_above, dist_prev)[0] == AheadDecision.FOLLOW_AHEAD


def _sweep(center: float, amplitude: float, noise: float, seconds: float = 30.0,
           period_s: float = 10.0, seed: int = 0) -> tuple[np.ndarray, int]:
    """A slow sinusoid around `center` plus uniform noise, and the number of times the clean
    signal crosses `center`."""
    t = np.arange(0.0, seconds, 1.0 / FPS)
    clean = center + amplitude * np.sin(2 * np.pi * t / period_s + 0.3)
    x = clean + np.random.default_rng(seed).uniform(-noise, noise, len(t))
    crossings = int(np.sum(np.diff(np.sign(clean - center)) != 0))
    return x, crossings


def _count(xs: np.ndarray, make, hysteresis: bool) -> int:
    prev, seq = None, []
    for x in xs:
        a = make(float(x))
        d = ahead_decision(a, prev if hysteresis else None, _target(a), TH)
        prev = d
        seq.append(d[0])
    return switches(seq)


SWEEPS = {
    # distance mode (closing 0 m/s, gap < 10 m): around slow_down_m = 6 m
    "distance_slow": (TH.slow_down_m, 2.0, 0.5, lambda g: _ahead(g, 0.0)),
    # ttc mode (closing 10 m/s, gap >= 25 m): around follow_ttc_s = 6 s
    "ttc_follow": (TH.follow_ttc_s, 2.5, 0.6, lambda ttc: _ahead(ttc * 10.0, 10.0)),
    # ttc mode (closing 8 m/s, gap 8-16 m): around brake_ttc_s = 1.5 s
    "ttc_brake": (TH.brake_ttc_s, 0.25, 0.2, lambda ttc: _ahead(ttc * 8.0, 8.0)),
}


@pytest.mark.parametrize("name", sorted(SWEEPS))
def test_hysteresis_damps_switching(name: str) -> None:
    """Sweeping the gap / ttc slowly (with noise) around a threshold: with hysteresis the
    decision flips at most once per crossing of the clean signal, and less often than without
    (previous=None every step)."""
    center, amp, noise, make = SWEEPS[name]
    xs, crossings = _sweep(center, amp, noise)
    with_h = _count(xs, make, hysteresis=True)
    without = _count(xs, make, hysteresis=False)
    assert without > crossings  # the noise makes the plain rule chatter
    assert with_h <= crossings
    assert with_h < without


def test_hysteresis_still_follows_large_changes() -> None:
    """A sweep wider than the margin changes the decision on (almost) every crossing."""
    center, amp, noise, make = SWEEPS["distance_slow"]
    xs, crossings = _sweep(center, amp, noise)
    assert _count(xs, make, hysteresis=True) >= crossings - 1


def _straight_view(length_m: float = 120.0) -> RouteView:
    """A route along +x from the origin, a point per metre, the ego at its start."""
    x = np.arange(0.0, length_m + 1.0)
    n = len(x)
    route = Route(np.stack([x, np.zeros(n)], 1), np.zeros(n, np.int64), np.zeros(n, np.int64),
                  x.copy(), np.zeros(n))
    view = RouteView(route)
    view.update(np.zeros(2))
    return view


@pytest.mark.parametrize(("y", "found"), [(0.4, True), (1.9, True), (3.5, False)])
def test_find_ahead_sees_a_car_standing_across_two_lanes(y: float, found: bool) -> None:
    """A car whose centre is beyond the lane's half width (1.75 m) but whose body reaches into
    the ego's (ego half width 1 m + its half width 0.95 m > 1.9 m), as one stopped halfway
    through a lane change, is the ahead vehicle; one on the next lane (3.5 m) is not."""
    xy = np.array([[25.0, y]])
    a = find_ahead(_straight_view(), xy, np.zeros(1), np.zeros(1), np.array([4.5]),
                   np.array([1.9]), np.ones(1, bool), 8.0, 2.4, 1.0, 1.75, 50.0)
    assert (a is not None) == found
    if found:
        assert a.row == 0 and a.gap_m == pytest.approx(25.0 - 2.4 - 2.25)
        assert a.ttc_s == pytest.approx(a.gap_m / 8.0)
