"""Each update preset fires on exactly the frames its rule says."""
import pytest

from jwnn.baselines.hiob.strategies import PRESETS, UpdateRule, get_rule, update_frames

# frame t = 1..45 (index t-1): mostly confident, a few low / very low / band edges
CONFS = [0.9] * 45
CONFS[2] = 0.3  # t=3: in HGC's band, low for LCC/Dynamic
CONFS[4] = 0.1  # t=5: very low (LCC, Dynamic; not HGC)
CONFS[6] = 0.4  # t=7: upper edge: LCC/HGC yes (<=), Dynamic no (<)
CONFS[8] = 0.2  # t=9: lower edge of HGC (inclusive)
CONFS[9] = 0.0  # t=10: lost (conf 0)


def test_none():
    assert update_frames("none", CONFS) == []


def test_full():
    assert update_frames("full", CONFS) == list(range(1, 46))


def test_static():
    assert update_frames("static", CONFS) == [20, 40]


def test_dynamic():
    assert update_frames("dynamic", CONFS) == [3, 5, 9, 10]


def test_lcc():
    # band updates at 3,5,7,9,10; forced 20 frames after the last update: 30
    assert update_frames("lcc", CONFS) == [3, 5, 7, 9, 10, 30]


def test_hgc():
    # band 0.2..0.4 at 3, 7, 9; forced at 29 (20 after 9)
    assert update_frames("hgc", CONFS) == [3, 7, 9, 29]


def test_forced_interval_counts_from_initial_training():
    assert update_frames("hgc", [0.9] * 41) == [20, 40]
    assert update_frames("lcc", [0.9] * 41) == [20, 40]


def test_rule_and_errors():
    assert set(PRESETS) == {"none", "full", "static", "dynamic", "lcc", "hgc"}
    assert get_rule("HGC") is PRESETS["hgc"]
    r = UpdateRule(band=(0.2, 0.4), lower_strict=True)
    assert not r.fires(0.2, 1) and r.fires(0.21, 1)
    with pytest.raises(ValueError, match="unknown update strategy"):
        get_rule("sometimes")
    with pytest.raises(ValueError, match="lower <= upper"):
        UpdateRule(band=(0.5, 0.1))
    with pytest.raises(ValueError, match="positive integer"):
        UpdateRule(interval=0)
