"""The fixed folds over the 31 shared clips for choosing the default's settings (issue 34): a
setting is chosen on three folds and judged on the fourth, and the headline is the mean AUC over
the held-out folds, so no number reported for a clip was tuned on that clip.

Stratified: every fold holds DAVIS clips (3-4) and OTB / VOT / UAV ones (4-5, the UAV and VOT
clips in different folds). Dealt once with ``random.Random(34)`` (DAVIS shuffled and dealt round
the folds; the others sorted by source after a shuffle and dealt from fold 1) and written out
here, so a clip added later never moves the others: it must be given a fold by hand.

    python experiments/folds.py [--clips ../shared/clips]   # checks the folds against the clips there
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT_CLIPS = REPO.parent / "shared" / "clips"

FOLDS: tuple[tuple[str, ...], ...] = (
    ("davis_camel", "davis_car-shadow", "davis_dog", "davis_flamingo",
     "otb_DragonBaby", "otb_Human3_first199", "otb_Panda_first300", "uav_wakeboard10_first60"),
    ("davis_blackswan", "davis_breakdance", "davis_lucia",
     "otb_Car4_first200", "otb_Crossing", "otb_Girl_first300", "otb_MotorRolling", "uav_wakeboard7"),
    ("davis_bmx-trees", "davis_horsejump-high", "davis_parkour",
     "otb_Biker_first80", "otb_Dog", "otb_Freeman1", "otb_Skiing", "vot_bag"),
    ("davis_dance-jump", "davis_dance-twirl", "davis_libby",
     "otb_Deer", "otb_Ironman", "otb_Surfer_first200", "otb_Tiger2_first100"),
)


def held_out(k: int) -> tuple[str, ...]:
    """The clips of fold ``k`` (0-3): where a setting chosen on the others is judged."""
    return FOLDS[k]


def training(k: int) -> tuple[str, ...]:
    """The clips of every fold but ``k``: where a setting is chosen for fold ``k``."""
    return tuple(c for j, f in enumerate(FOLDS) if j != k for c in f)


def is_davis(name: str) -> bool:
    return name.startswith("davis_")


def check(names) -> None:
    """A ValueError naming the clips that are in ``names`` but in no fold, or in a fold but not in ``names``."""
    have, folded = set(names), {c for f in FOLDS for c in f}
    missing, extra = sorted(folded - have), sorted(have - folded)
    if missing or extra:
        raise ValueError(f"the folds and the clips differ: in no fold {extra}; in a fold but not there {missing}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clips", type=Path, default=DEFAULT_CLIPS)
    args = ap.parse_args(argv)
    manifest = json.loads((args.clips / "manifest.json").read_text())
    check([s["name"] for s in manifest["sequences"]])
    for k, f in enumerate(FOLDS):
        print(f"fold {k}: {sum(map(is_davis, f))} DAVIS, {len(f) - sum(map(is_davis, f))} others: {', '.join(f)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
