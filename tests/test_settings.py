"""The settings grammar (jwnn.settings) of --set and --sweep: hand-made cases, errors that name the
bad key or value, and round trips (a config's settings written then read give the config back)."""
import json

import pytest
from hypothesis import HealthCheck, assume, given, settings as hsettings, strategies as st

from jwnn import settings as S
from jwnn.errors import SettingsError
from jwnn.track import TrackerConfig
from jwnn.track.flat import FLAT

DEFAULT, PAPER = TrackerConfig(), TrackerConfig.paper()


# ----------------------------------------------------------------------------- hand-made cases
def test_every_tracker_setting_has_a_text_form():
    assert list(S.FIELDS) == list(FLAT)  # every flat name of the config's parts
    assert set(S.FIELDS.values()) <= set(S.KINDS), S.FIELDS  # a new kind of setting needs a rule here


@pytest.mark.parametrize("item,key,value", [
    ("n=6", "n", 6),
    ("n = 6", "n", 6),
    ("rate=1", "rate", 1.0),
    ("eps=1e-3", "eps", 0.001),
    ("subcell=false", "subcell", False),
    ("subcell=TRUE", "subcell", True),
    ("recover=0", "recover", False),
    ("filter=otsu", "filter", "otsu"),
    ('policy="reset"', "policy", "reset"),
    ("scales=[0.95,1,1.05]", "scales", (0.95, 1.0, 1.05)),
    ("scales=[ 0.95, 1 ]", "scales", (0.95, 1.0)),
    ("scales=1", "scales", (1.0,)),
    ("filter_params.alpha=0.4", "filter_params.alpha", 0.4),
    ("filter_params.levels=4", "filter_params.levels", 4),
    ("filter_params.bins=[8,4,4]", "filter_params.bins", (8, 4, 4)),
    ("filter_params.codes=[colour,census]", "filter_params.codes", ("colour", "census")),
    ('filter_params.codes="colour+census"', "filter_params.codes", "colour+census"),
    ("filter_params.initial_variance=none", "filter_params.initial_variance", None),
    ('filter_params={"alpha": 0.4, "bins": [8, 4, 4]}', "filter_params", {"alpha": 0.4, "bins": (8, 4, 4)}),
    ("filter_params={}", "filter_params", {}),
])
def test_one_value(item, key, value):
    got = S.parse([item])
    assert got == {key: value}
    assert type(got[key]) is type(value)


def test_items_apply_in_order_over_the_base():
    assert S.parse(["n=4", "n=6"]) == {"n": 6}
    c = S.config(["n=6", "radius=4", "scales=[1]"], PAPER)
    assert c == PAPER.replace(n=6, radius=4)
    assert S.config([]) == DEFAULT and S.config(None, PAPER) == PAPER


def test_json_objects_and_files(tmp_path):
    want = DEFAULT.replace(n=6, radius=4, scales=(1.0, 1.05))
    assert S.config(['{"n": 6, "radius": 4, "scales": [1, 1.05]}']) == want
    small = TrackerConfig.paper(radius=3, max_cells=16, n=4, filter="otsu", filter_params={"focus": 0.4})
    f = tmp_path / "cfg.json"
    f.write_text(json.dumps(small.to_dict()))
    assert S.config([str(f)]) == small  # e.g. metrics.json's "config"
    assert S.config([json.dumps(small.to_dict())]) == small
    assert S.config([str(f), "n=6"]) == small.replace(n=6)  # later items win
    with pytest.raises(FileNotFoundError, match="no.json"):
        S.config([str(tmp_path / "no.json")])


def test_filter_rule():
    gregor = PAPER.replace(filter_params=(("alpha", 0.4),))
    # another filter drops the base's settings and keeps the ones given, in any order
    for items in (["filter=otsu", "filter_params.focus=0.3"], ["filter_params.focus=0.3", "filter=otsu"]):
        assert S.config(items, gregor).filter_params == (("focus", 0.3),)
    assert S.config(["filter=otsu"], gregor).filter_params == ()
    assert S.config(["filter=gregor"], gregor) == gregor  # the same filter keeps them
    assert S.config(["filter_params.beta=0.7"], gregor).filter_params == (("alpha", 0.4), ("beta", 0.7))
    assert S.config(["filter_params={}"], gregor) == PAPER
    assert S.config(["filter_params.beta=0.7", "filter_params={}"], gregor).filter_params == (("beta", 0.7),)


def test_grid_and_sweep():
    grid = S.parse_grid(["n=4,6,8", "scales=[1],[0.95,1,1.05]", "filter=gregor,otsu"])
    assert grid == {"n": [4, 6, 8], "scales": [(1.0,), (0.95, 1.0, 1.05)], "filter": ["gregor", "otsu"]}
    assert S.parse_grid(["scales=0.95,1.05"]) == {"scales": [(0.95,), (1.05,)]}  # bare values: one-scale tuples
    assert S.parse_grid(['filter_params.codes=[colour,census],"colour+likelihood"']) == {
        "filter_params.codes": [("colour", "census"), "colour+likelihood"]}
    named = S.expand(PAPER, grid)
    assert len(named) == 12 and len({c for _, c in named}) == 12
    name, cfg = named[-1]
    assert name == "drasiw@n=8,scales=[0.95,1.0,1.05],filter=otsu"
    assert cfg == S.config(["n=8", "scales=[0.95,1.0,1.05]", "filter=otsu"], PAPER)
    assert S.parse_grid({"n": [4, 6], "scales": (1.0, 1.05)}) == {"n": [4, 6], "scales": [(1.0, 1.05)]}
    assert [n for n, _ in S.sweep(["policy=forget,frozen"])] == ["drasiw@policy=forget", "drasiw@policy=frozen"]


# ----------------------------------------------------------------------------- errors
@pytest.mark.parametrize("items,words", [
    (["radius"], ["--set: a setting is key=value", "'radius'"]),
    (["=4"], ["no key"]),
    (["n="], ["--set n=", "no value"]),
    (["n=a"], ["--set n=a", "n takes a whole number", "'a'"]),
    (["n=4.0"], ["n takes a whole number"]),
    (["rate=fast"], ["rate takes a number", "'fast'"]),
    (["subcell=maybe"], ["subcell takes true or false"]),
    (["filter=[a]"], []),  # text settings take the text itself: the filter name is checked below
    (["scales=[a]"], ["scales takes numbers"]),
    (["n=4,6"], ["--set n=4,6", "one value per setting", "--sweep n=4,6"]),
    (["scales=0.95,1"], ["a tuple is written in brackets: scales=[0.95,1]"]),
    (["bogus=1"], ["bad tracker setting", "unknown setting 'bogus'", "known:", "radius", "filter_params.NAME"]),
    (["filter_params.=1"], ["unknown setting 'filter_params.'"]),
    (["scales=[1"], ["bracket is not closed"]),
    (["scales=1]"], ["closing ']'"]),
    (['filter="otsu'], ["quote is not closed"]),
    (['filter_params.codes="a"b'], ["bad quoted text"]),
    (["{bad"], ["bad JSON object", "Expecting property name"]),
    (["[1, 2]"], ["a setting is key=value"]),
    (['{"n": "six"}'], ["n takes a whole number", "'six'"]),
    (['{"bogus": 1}'], ["unknown setting 'bogus'"]),
    (["filter_params=3"], ["filter_params takes a JSON object"]),
    (["filter_params.x=1"], ["filter 'multi' has no setting 'x'", "its settings:", "alpha"]),
    (["filter=otsu", "filter_params.alpha=0.4"], ["filter 'otsu' has no setting 'alpha'", "focus"]),
    (["n=99"], ["bad tracker setting", "tuple size n"]),
    (["radius=-1"], ["radius must be >= 0"]),
])
def test_errors_name_the_problem(items, words):
    if items == ["filter=[a]"]:
        with pytest.raises(SettingsError, match="unknown filter"):
            S.config(items)
        return
    with pytest.raises(SettingsError) as e:
        S.config(items)
    for w in words:
        assert w in str(e.value), (w, str(e.value))
    assert isinstance(e.value, ValueError)  # SettingsError is a ValueError too


def test_grid_errors_name_the_option_and_the_setting():
    for items, words in ((["n=4,,6"], ["--sweep n=4,,6", "empty value"]),
                         (["n=4,a"], ["--sweep n=4,a", "whole number", "'a'"]),
                         (["bogus=1,2"], ["--sweep bogus=1,2", "unknown setting 'bogus'"])):
        with pytest.raises(SettingsError) as e:
            S.parse_grid(items)
        assert all(w in str(e.value) for w in words), str(e.value)
    with pytest.raises(SettingsError, match=r"--sweep n=99: bad tracker setting: tuple size n"):
        S.sweep(["n=4,99"])
    with pytest.raises(SettingsError, match="--sweep n: no values"):
        S.parse_grid({"n": []})
    with pytest.raises(SettingsError, match="n takes a whole number"):
        S.parse_grid({"n": ["6"]})  # Python values are not read as text


# ----------------------------------------------------------------------------- round trips
def scalars():
    return st.one_of(st.none(), st.booleans(), st.integers(-10**12, 10**12),
                     st.floats(allow_nan=False), st.text(max_size=12))


def tuples_of(inner):
    return st.lists(inner, max_size=4).map(tuple)


filter_values = st.recursive(scalars(), tuples_of, max_leaves=8)


@given(filter_values)
def test_any_filter_value_round_trips(v):
    got = S.read_value("filter_params.x", S.format_value(v))
    assert got == v and repr(got) == repr(v)  # same types too (True is not 1, 1.0 is not 1)


unit = st.floats(0.0, 1.0)
positive = st.floats(1e-6, 1e6)
FILTER_PARAMS = {
    "gregor": {"alpha": st.floats(0.01, 1.0), "beta": st.floats(0.01, 1.0),
               "bins": st.tuples(st.integers(1, 180), st.integers(1, 256), st.integers(1, 256))},
    "otsu": {"focus": st.floats(0.01, 1.0)},
    "kirsch": {"threshold": st.floats(0.0, 255.0)},
    "graycolour": {"levels": st.integers(2, 16)},
    "multi": {"codes": st.lists(st.sampled_from(["colour", "opponent", "census", "gradient", "likelihood"]),
                                min_size=1, max_size=3, unique=True).map(tuple),
              "levels": st.integers(2, 8), "alpha": st.floats(0.05, 1.0)},
}


@st.composite
def configs(draw):
    flt = draw(st.sampled_from(sorted(FILTER_PARAMS)))
    params = draw(st.fixed_dictionaries({}, optional=FILTER_PARAMS[flt]))
    kw = dict(
        n=draw(st.integers(1, 16)), radius=draw(st.integers(0, 20)), stride=draw(st.integers(1, 4)),
        max_cells=draw(st.integers(1, 100)), cap=draw(st.integers(1, 255)), init_repeats=draw(st.integers(1, 20)),
        threshold=draw(st.integers(0, 5)), filter=flt, filter_params=params,
        policy=draw(st.sampled_from(["forget", "reset", "accumulate", "frozen"])),
        centre=draw(st.sampled_from(["plain", "robust"])), ties=draw(st.sampled_from(["first", "centre"])),
        samples=draw(st.integers(1, 4)), seed=draw(st.integers(0, 2**31)),
        memory=draw(st.sampled_from(["single", "two_class"])), vote=draw(st.sampled_from(["ratio", "hit"])),
        rate=draw(unit), surround_rate=draw(unit), surround=draw(positive), distractors=draw(st.integers(0, 8)),
        eps=draw(positive), score_clip=draw(positive),
        scales=tuple(draw(st.lists(st.floats(0.5, 2.0), min_size=1, max_size=4, unique=True))),
        aspect=draw(st.floats(0.0, 0.99)), scale_penalty=draw(unit), velocity=draw(unit),
        coarse=draw(st.sampled_from([0, 2, 3])), learn_threshold=draw(unit), subcell=draw(st.booleans()),
        mask_threshold=draw(st.floats(-10.0, 10.0)), mask_source=draw(st.sampled_from(["support", "colour", "both"])),
        box_refit=draw(unit), recover=draw(st.booleans()), lost_threshold=draw(unit),
        reacquire=draw(st.floats(0.0, 2.0)), scan_tiles=draw(st.integers(1, 8)),
    )
    keep = draw(st.sets(st.sampled_from(sorted(kw))))  # a few settings away from a preset
    base = draw(st.sampled_from([DEFAULT, PAPER]))
    try:
        return base.replace(**{k: kw[k] for k in keep if k not in ("filter", "filter_params")},
                            **({"filter": flt, "filter_params": params} if "filter" in keep else {}))
    except (TypeError, ValueError):
        assume(False)


@hsettings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(configs(), st.sampled_from([DEFAULT, PAPER]))
def test_format_then_parse_is_the_same_config(cfg, base):
    items = S.format_settings(cfg, base)
    assert S.config(items, base) == cfg
    assert S.format_settings(cfg, cfg) == []
    assert S.expand(base, S.parse_grid(items)) == [(S.tag(S.parse(items)), cfg)]  # one sweep point


def test_round_trip_of_hand_made_configs():
    for cfg, base in ((PAPER, DEFAULT), (DEFAULT, PAPER),
                      (PAPER.replace(filter_params=(("alpha", 0.4),)), PAPER.replace(filter_params=(("beta", 0.7),))),
                      (DEFAULT.replace(filter="gregor", filter_params={"bins": (8, 4, 4)}), DEFAULT)):
        items = S.format_settings(cfg, base)
        assert S.config(items, base) == cfg, items
    alpha, beta = PAPER.replace(filter_params=(("alpha", 0.4),)), PAPER.replace(filter_params=(("beta", 0.7),))
    assert S.format_settings(alpha, beta) == ["filter_params={}", "filter_params.alpha=0.4"]


# ----------------------------------------------------------------------------- the command line
def test_every_subcommand_reads_the_same_grammar():
    from jwnn.cli import build_parser
    from jwnn.cli.common import tracker_config

    parser = build_parser()
    items = ["n=4", "scales=[1,1.05]", "filter=otsu", "filter_params.focus=0.3"]
    want = S.config(items, PAPER)
    for argv in (["demo", "--preset", "paper"], ["track", "clip", "--preset", "paper"], ["follow", "default"]):
        args = parser.parse_args([*argv, "--set", *items])
        assert tracker_config(args) == want, argv
    args = parser.parse_args(["demo", "--set", "n=4", "--set", "radius=3", "--filter", "otsu"])
    assert tracker_config(args) == S.config(["n=4", "radius=3", "filter=otsu"])  # --set adds up, --filter last


def test_eval_set_applies_over_each_drasiw_preset(tmp_path, capsys):
    from jwnn import cli
    from jwnn.cli.evaluate import tracker_config
    from jwnn.evaluate import registry

    assert tracker_config(registry.get("drasiw-paper"), {"n": 6}, 3) == TrackerConfig.paper(n=6, seed=3)
    assert tracker_config(registry.get("drasiw"), S.parse(["n=6"]), 0) == TrackerConfig(n=6)
    assert tracker_config(registry.get("MIL"), {"n": 6}, 0) is None
    # --config: the deprecated name of --set (one warning line, then the same error as --set)
    assert cli.main(["eval", "--clips", str(tmp_path), "--out", str(tmp_path / "e"), "--config", "n=99"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0] == "jwnn eval: warning: --config is deprecated; use --set (the same settings)"
    assert err[1].startswith("jwnn eval: --config: bad tracker setting: tuple size n") and len(err) == 2
