"""The lossy path's impairment: seeded loss per datagram or per burst window, delay kept in order."""

import math

import pytest

from harness.lossy_link import Impairment


def test_independent_loss_is_seeded_and_near_its_rate():
    a, b = Impairment(loss=0.2, delay_s=0.1, seed=3), Impairment(loss=0.2, delay_s=0.1, seed=3)
    ts = [i * 0.004 for i in range(20000)]  # 250 datagrams/s for 80 s
    da = [a.decide(t) for t in ts]
    assert da == [b.decide(t) for t in ts]  # the same traffic, the same fate
    lost = sum(d is None for d in da) / len(da)
    assert lost == pytest.approx(0.2, abs=0.015)  # binomial sd 0.0028
    assert all(d == pytest.approx(t + 0.1) for t, d in zip(ts, da) if d is not None)
    c = Impairment(loss=0.2, seed=4)
    assert [c.decide(t) is None for t in ts[:200]] != [d is None for d in da[:200]]


def test_burst_loss_drops_whole_windows():
    imp = Impairment(loss=0.05, burst_s=1.0, seed=7)
    ts = [i * 0.01 for i in range(100 * 400)]  # 400 s at 100 datagrams/s
    lost = [imp.decide(t) is None for t in ts]
    windows = [lost[i:i + 100] for i in range(0, len(lost), 100)]
    assert all(all(w) or not any(w) for w in windows)  # a window is lost whole or not at all
    n = sum(all(w) for w in windows)
    assert 8 <= n <= 35  # 5 % of 400 windows: mean 20, sd 4.4


def test_jitter_never_reorders():
    imp = Impairment(delay_s=0.05, jitter_s=0.2, seed=1)
    dues = [imp.decide(i * 0.001) for i in range(2000)]
    assert all(d2 >= d1 for d1, d2 in zip(dues, dues[1:]))
    assert all(d >= i * 0.001 + 0.05 for i, d in enumerate(dues))


@pytest.mark.parametrize("kw", [{"loss": 1.5}, {"loss": -0.1}, {"delay_s": math.nan}, {"burst_s": -1.0}])
def test_out_of_range_settings_are_refused(kw):
    with pytest.raises(ValueError):
        Impairment(**kw)
