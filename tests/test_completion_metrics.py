"""Completion-sense metrics against hand-worked examples (paper §4.1 definitions)."""

import math

import numpy as np
import pytest

from rzjax.completion import evaluator as m_

C4 = [0.0, 0.33, 0.66, 1.0]


def test_rising_sequence_scores_perfectly():
    m = m_.episode_metrics(C4, [0.0, 0.1, 0.2, 0.3])
    assert (m.fta_hits, m.n_transitions, m.jump, m.monotonic) == (3, 3, True, True)
    assert m.rising_fraction == 1.0 and m.rho == pytest.approx(1.0)
    assert m.jump_reward == pytest.approx(0.3) and m.min_reward == pytest.approx(0.1)


def test_epsilon_boundary_is_strict():
    # rewards 0.001 (== eps: not a hit), 0.0015 (hit), 0 (tie: neither hit nor rising)
    phi = [0.0, 0.001, 0.0025, 0.0025]
    m = m_.episode_metrics(C4, phi)
    assert m.fta_hits == 1 and not m.monotonic
    assert m.rising_fraction == pytest.approx(2 / 3)  # 0.001 > 0 rises although it misses eps
    assert m.jump  # 0.0025 > 0.001
    # ranks of phi with a tie: [1, 2, 3.5, 3.5] -> rho = 4.5 / sqrt(5 * 4.5) = 3 / sqrt(10)
    assert m.rho == pytest.approx(3 / math.sqrt(10))
    assert not m_.episode_metrics(C4, [0.0, 0.0005, 0.0008, 0.001]).jump  # exactly eps
    assert m_.episode_metrics(C4, [0.0, 0.0005, 0.0008, 0.0010001]).jump
    assert m_.episode_metrics([0.0, 1.0], [0.0, 0.0015], eps=0.002).fta_hits == 0


def test_decreasing_sequence():
    m = m_.episode_metrics(C4, [0.3, 0.2, 0.1, 0.0])
    assert (m.fta_hits, m.jump, m.monotonic, m.rising_fraction) == (0, False, False, 0.0)
    assert m.rho == pytest.approx(-1.0)
    assert m.jump_reward == pytest.approx(-0.3)


def test_constant_potential_ties():
    m = m_.episode_metrics(C4, [0.5, 0.5, 0.5, 0.5])
    assert (m.fta_hits, m.jump, m.monotonic, m.rising_fraction) == (0, False, False, 0.0)
    assert math.isnan(m.rho)  # undefined, not silently 0


def test_dip_then_rise_still_jumps():
    # rewards -0.1, 0.05, 0.1; ranks [3, 1, 2, 4] -> d^2 = 6 -> rho = 1 - 6*6 / (4*15) = 0.4
    m = m_.episode_metrics(C4, [0.2, 0.1, 0.15, 0.25])
    assert (m.fta_hits, m.jump, m.monotonic) == (2, True, False)
    assert m.rising_fraction == pytest.approx(2 / 3)
    assert m.rho == pytest.approx(0.4)


def test_spearman_known_data():
    # y ranks [1, 2, 3.5, 5, 3.5]: rho = 8 / sqrt(10 * 9.5)
    assert m_.spearman([1, 2, 3, 4, 5], [5, 6, 7, 8, 7]) == pytest.approx(8 / math.sqrt(95))
    assert m_.spearman([1, 2, 3], [3, 1, 2]) == pytest.approx(-0.5)


@pytest.mark.parametrize(
    "completion, phi, match",
    [
        (C4, [0.0, 0.1, math.nan, 0.2], "non-finite"),
        ([0.0, 0.5, 0.5, 1.0], [0, 1, 2, 3], "strictly increase"),
        (C4, [0.0, 0.1, 0.2], "differ in length"),
        (C4, [0.1], "at least 2"),
    ],
)
def test_bad_input_raises(completion, phi, match):
    with pytest.raises(ValueError, match=match):
        m_.episode_metrics(completion, phi)


def test_counts_sum_like_the_paper_table():
    eps = [
        m_.episode_metrics(C4, [0.0, 0.1, 0.2, 0.3]),  # 3 hits, J+, mono
        m_.episode_metrics(C4, [0.2, 0.1, 0.15, 0.25]),  # 2 hits, J+
        m_.episode_metrics(C4, [0.5, 0.5, 0.5, 0.5]),  # 0, rho undefined
    ]
    c = m_.counts(eps)
    assert [c[k] for k in ("fta_hits", "n_transitions", "jump", "mono", "n_episodes")] == [
        5, 9, 2, 1, 3]
    assert c["rising"] == pytest.approx((1 + 2 / 3 + 0) / 3)
    assert c["rho"] == pytest.approx((1.0 + 0.4) / 2) and c["rho_undefined"] == 1
    with pytest.raises(ValueError, match="at least one episode"):
        m_.counts([])


def test_bootstrap_ci():
    lo, hi = m_.bootstrap_mean_ci(np.full(10, 0.7))
    assert lo == pytest.approx(0.7) and hi == pytest.approx(0.7)
    # constant within equal-size strata: stratified resampling has zero variance
    vals = np.array([0.0] * 5 + [1.0] * 5)
    lo, hi = m_.bootstrap_mean_ci(vals, ["a"] * 5 + ["b"] * 5)
    assert lo == pytest.approx(0.5) and hi == pytest.approx(0.5)
    lo, hi = m_.bootstrap_mean_ci(vals, n_boot=4000, seed=1)  # unstratified: wide, around 0.5
    assert lo < 0.5 < hi and hi - lo > 0.3
    lo, hi = m_.bootstrap_mean_ci(np.array([1.0, np.nan, 3.0]))  # NaNs dropped
    assert 1.0 <= lo <= hi <= 3.0
    with pytest.raises(ValueError, match="strata length"):
        m_.bootstrap_mean_ci(vals, ["a"])


def test_seeded_summary():
    eps = [
        m_.episode_metrics(C4, p) for p in ([0, 1, 2, 3], [3, 2, 1, 0], [0, 1, 2, 3], [0, 2, 1, 3])
    ]
    strata = ["a", "a", "b", "b"]
    s = {name: m_.summarise(np.array([value(m) for m in eps]), strata, n_boot=500)
         for name, value in m_.METRICS.items()}
    assert s["fta"]["mean"] == pytest.approx((1 + 0 + 1 + 2 / 3) / 4)
    assert s["jump"]["mean"] == pytest.approx(0.75) and s["jump"]["n"] == 4
    assert s["mono"]["mean"] == pytest.approx(0.5) and s["mono"]["std"] == pytest.approx(
        np.std([1, 0, 1, 0], ddof=1)
    )
    assert s["rho"]["ci_low"] <= s["rho"]["mean"] <= s["rho"]["ci_high"]
    with pytest.raises(ValueError, match="strata labels"):
        m_.summarise(np.zeros(3), strata, n_boot=500)
