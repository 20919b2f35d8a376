"""TrackerConfig as parts (jwnn.track.parts) with flat names (jwnn.track.flat): the flat dicts and
settings hashes of the flat config it replaced stay byte for byte (pinned from main before the
parts, commit 8eb13c4), every stored result's settings load and re-hash, and the parts, the flat
names and the dormant settings behave as documented."""
import hashlib
import json
from pathlib import Path

import pytest
from hypothesis import given, settings as hsettings, strategies as st

from jwnn import settings as S
from jwnn.evaluate.runner import settings_hash
from jwnn.track import (Encoder, Mask, Recovery, Retina, Search, Single, TrackerConfig, TwoClass, build)
from jwnn.track import segment as SG
from jwnn.track.flat import FLAT, NEW

RESULTS = Path(__file__).resolve().parents[1] / "experiments" / "results"


def flat_digest(cfg) -> str:
    """sha256 (16 hex digits) of the config's flat dict as JSON, keys sorted."""
    return hashlib.sha256(json.dumps(cfg.to_dict(), sort_keys=True).encode()).hexdigest()[:16]


# computed with the flat TrackerConfig of commit 8eb13c4: (settings_hash("drasiw", cfg, 0), flat_digest(cfg))
PINNED = {
    "default": (TrackerConfig(), "9832e98b11344595", "b0ca9c973073a090"),
    "paper": (TrackerConfig.paper(), "9a3626d68f97e6cb", "6f0c547b4d2df2ce"),
    # a single memory with two-class settings and recovery settings that nothing reads (dormant)
    "single": (TrackerConfig(memory="single", rate=0.2, vote="hit", recover=False, lost_threshold=0.5),
               "51386f0554da7e77", "d1fd19bfb735e98e"),
    # the two-class memory with the single memory's settings changed (dormant)
    "two_class": (TrackerConfig(cap=4, policy="reset", counter_dtype="uint16", threshold=2),
                  "acab2d58a70cbfa4", "6ca84591bf49eb5a"),
}


@pytest.mark.parametrize("name", sorted(PINNED))
def test_flat_dicts_and_settings_hashes_are_those_of_the_flat_config(name):
    cfg, h, d = PINNED[name]
    assert settings_hash("drasiw", cfg, 0) == h and flat_digest(cfg) == d
    assert list(cfg.to_dict()) == list(FLAT)[:44]  # the 44 keys, in their order
    assert TrackerConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg


def stored_configs(obj, path=""):
    """Every flat settings dict in a stored result (``config`` / ``configs`` / ``settings`` values that
    look like one) with the record that holds it."""
    if isinstance(obj, dict):
        if "n" in obj and "radius" in obj and "memory" in obj:
            yield path, obj
            return
        for k, v in obj.items():
            yield from stored_configs(v, f"{path}/{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from stored_configs(v, f"{path}[{i}]")


def hashed_records(obj):
    if isinstance(obj, dict):
        if "settings_hash" in obj and isinstance(obj.get("config") or obj.get("settings"), dict):
            yield obj
        for v in obj.values():
            yield from hashed_records(v)
    elif isinstance(obj, list):
        for v in obj:
            yield from hashed_records(v)


def test_every_stored_setting_loads_and_rehashes():
    files = sorted(RESULTS.glob("*.json"))
    assert files
    seen = hashed = 0
    for f in files:
        data = json.loads(f.read_text())
        for path, d in stored_configs(data):
            cfg = TrackerConfig.from_dict(d)
            assert json.dumps(cfg.to_dict(), sort_keys=True) == json.dumps(d, sort_keys=True), (f.name, path)
            seen += 1
        for rec in hashed_records(data):
            cfg = TrackerConfig.from_dict(rec.get("config") or rec["settings"])
            assert settings_hash(rec["tracker"], cfg, cfg.retina.seed) == rec["settings_hash"], (f.name, rec["tracker"])
            hashed += 1
    assert seen > 200 and hashed > 200  # ablation.json alone holds 220 and 210


# ----------------------------------------------------------------------------- the parts
def test_the_parts_of_the_presets():
    d, p = TrackerConfig(), TrackerConfig.paper()
    assert isinstance(d.memory, TwoClass) and isinstance(p.memory, Single) and p.recovery is None
    assert d.recovery == Recovery() and d.retina == Retina() and d.search == Search() and d.mask == Mask()
    assert (p.retina.n, p.search.radius, p.encoder, p.mask.cells) == (8, 10, Encoder("gregor"), 0)
    assert p.dormant == (("distractors", 0), ("vote", "hit"))  # the papers' preset set them, nothing reads them


def test_flat_names_and_parts_build_the_same_config():
    flat = TrackerConfig(n=4, radius=3, memory="single", recover=False, cap=4, filter="otsu")
    nested = TrackerConfig(retina=Retina(n=4), search=Search(radius=3), memory=Single(cap=4), recovery=None,
                           encoder=Encoder("otsu"))
    assert flat == nested and hash(flat) == hash(nested) and flat.to_dict() == nested.to_dict()
    assert (flat.n, flat.radius, flat.recover, flat.filter, flat.cap) == (4, 3, False, "otsu", 4)  # flat reads
    assert flat.memory.KIND == "single" and flat.flat()["memory"] == "single"
    assert TrackerConfig(retina=Retina(n=4), n=6).retina.n == 6  # the flat names apply after the parts
    with pytest.raises(AttributeError):
        flat.no_such_setting  # noqa: B018


def test_replace_takes_flat_names_and_parts_and_keeps_what_is_switched_off():
    base = TrackerConfig(rate=0.2, lost_threshold=0.5)
    off = base.replace(memory="single", recover=False)
    assert isinstance(off.memory, Single) and off.recovery is None
    assert off.dormant == (("rate", 0.2), ("lost_threshold", 0.5)) and off.to_dict()["rate"] == 0.2
    assert off.replace(memory="two_class", recover=True) == base  # switched back: the settings again
    assert base.replace(recovery=None) == base.replace(recover=False)
    assert base.replace(search=Search(radius=3)).search.radius == 3 and base.replace(n=4).retina.n == 4
    assert TrackerConfig.paper(n=6).retina.n == 6 and TrackerConfig.paper(n=6).preset is None


def test_each_part_checks_its_own_fields_by_their_flat_names():
    for part, kwargs, msg in ((Retina, dict(max_cells=0), "TrackerConfig.max_cells"),
                              (Search, dict(fit_step=0.9), "TrackerConfig.fit_step"),
                              (Search, dict(coarse=1), "coarse"),
                              (TwoClass, dict(rate=2.0), "TrackerConfig.rate"),
                              (Single, dict(cap=300), "does not fit"),
                              (Recovery, dict(scan_tiles=0), "TrackerConfig.scan_tiles"),
                              (Mask, dict(rgb_levels=12), "TrackerConfig.mask_rgb_levels"),
                              (Mask, dict(bins=(32, 8)), "TrackerConfig.mask_bins"),
                              (Encoder, dict(name="sobel"), "sobel")):
        with pytest.raises((ValueError, TypeError), match=msg):
            part(**kwargs)
    with pytest.raises(ValueError, match="TrackerConfig.rate"):  # a dormant setting is checked too
        TrackerConfig(memory="single", rate=2.0)
    with pytest.raises(TypeError, match="unknown setting 'bogus'"):
        TrackerConfig(bogus=1)


# ----------------------------------------------------------------------------- the once-constants
def test_the_later_settings_are_written_only_off_their_defaults():
    assert set(NEW) == {"fit_step", "fit_floor", "fit_pad", "fit_contrast", "mask_bins", "mask_rgb_levels",
                        "mask_lut_bits", "mask_ring", "mask_rate", "mask_min_share", "mask_samples",
                        "mask_ring_cells", "mask_ring_samples", "mask_update_stride", "confidence"}
    cfg = TrackerConfig(mask_ring=3, fit_step=1.2, mask_bins=[16, 8, 8])
    d = cfg.to_dict()
    assert [k for k in d if k in NEW] == ["fit_step", "mask_bins", "mask_ring"] and len(d) == 47
    assert (cfg.mask.ring, cfg.search.fit_step, cfg.mask.bins) == (3.0, 1.2, (16, 8, 8))
    assert TrackerConfig.from_dict(json.loads(json.dumps(d))) == cfg
    assert settings_hash("drasiw", cfg) != settings_hash("drasiw", TrackerConfig())
    items = S.format_settings(cfg)
    assert items == ["fit_step=1.2", "mask_bins=[16,8,8]", "mask_ring=3.0"] and S.config(items) == cfg
    assert S.config(["mask_update_stride=4"]).mask.update_stride == 4


def test_the_later_settings_are_in_the_build_key():
    a = build(TrackerConfig.paper(radius=2), (8, 8))
    assert build(TrackerConfig.paper(radius=2), (8, 8)) is a
    assert build(TrackerConfig.paper(radius=2, fit_step=1.2), (8, 8)) is not a


def test_the_segmenter_reads_its_settings():
    assert SG.n_bins() == 32 * 8 * 8 + 16**3 and SG.n_bins(Mask(rgb_levels=0, bins=(8, 4, 4))) == 128
    import jax.numpy as jnp
    rgb = jnp.asarray([[255.0, 0.0, 0.0], [0.0, 0.0, 255.0]])
    assert SG.colour_bins(rgb).shape == (2, 2) and SG.colour_bins(rgb, 1, Mask(rgb_levels=0)).shape == (2, 1)


# ----------------------------------------------------------------------------- round trips
@hsettings(max_examples=60, deadline=None)
@given(st.fixed_dictionaries({}, optional={
    "n": st.integers(1, 12), "radius": st.integers(0, 12), "memory": st.sampled_from(["single", "two_class"]),
    "recover": st.booleans(), "rate": st.floats(0.0, 1.0), "cap": st.integers(1, 255), "policy":
    st.sampled_from(["forget", "reset"]), "lost_threshold": st.floats(0.0, 1.0), "vote": st.sampled_from(["ratio", "hit"]),
    "mask_ring": st.floats(1.0, 4.0), "fit_pad": st.floats(0.0, 2.0), "scan_tiles": st.integers(1, 8)}),
    st.sampled_from(["default", "paper"]))
def test_flat_dicts_round_trip(changes, preset):
    cfg = (TrackerConfig() if preset == "default" else TrackerConfig.paper()).replace(**changes)
    d = json.loads(json.dumps(cfg.to_dict()))
    again = TrackerConfig.from_dict(d)
    assert again == cfg and again.to_dict() == cfg.to_dict() and hash(again) == hash(cfg)
    assert {k: cfg.flat()[k] for k in changes} == changes  # every setting given reads back, dormant or not
