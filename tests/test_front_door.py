"""``import jwnn`` is the front door: its names resolve, importing it stays light, and README's
Python example runs (with a small config) and gives one box a frame."""
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("jax", "cv2", "onnx", "got10k", "sklearn", "matplotlib")
OPTIONAL = ("onnx", "got10k", "sklearn")


def _run(code: str) -> str:
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_import_is_light_and_every_name_resolves():
    out = _run(
        "import sys\n"
        "import jwnn\n"
        f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))\n"
        "missing = [n for n in jwnn.__all__ if getattr(jwnn, n, None) is None]\n"
        "print(missing)\n"
        f"print(sorted(m for m in {OPTIONAL!r} if m in sys.modules))\n"
        "print(sorted(set(jwnn.__all__) - set(dir(jwnn))))\n"
    )
    light, missing, optional, undir = out.splitlines()
    assert light == "[]", f"import jwnn imports {light}"
    assert missing == "[]", f"names of jwnn.__all__ that do not resolve: {missing}"
    assert optional == "[]", f"jwnn's names import optional dependencies: {optional}"
    assert undir == "[]"


def test_names_are_the_packages_own():
    import jwnn
    import jwnn.clips
    import jwnn.evaluate
    import jwnn.track

    assert set(jwnn.__all__) == {"TrackerConfig", "build", "track", "track_batch", "summarize", "TrackResult",
                                 "TrackerState", "StepOutput", "load_clip", "make_dough_clip", "evaluate",
                                 "__version__"}
    for name in ("TrackerConfig", "build", "track_batch", "summarize", "TrackResult", "TrackerState", "StepOutput"):
        assert getattr(jwnn, name) is getattr(jwnn.track, name)
    assert jwnn.load_clip is jwnn.clips.load_clip and jwnn.make_dough_clip is jwnn.clips.make_dough_clip
    assert jwnn.evaluate is sys.modules["jwnn.evaluate"] and callable(jwnn.evaluate.run)
    assert jwnn.track is sys.modules["jwnn.track"] and callable(jwnn.track)
    assert jwnn.__version__ == "0.1.0"
    try:
        jwnn.no_such_name
    except AttributeError as e:
        assert "no_such_name" in str(e)
    else:
        raise AssertionError("jwnn.no_such_name resolved")


def test_track_is_callable_whatever_is_imported_first():
    """The subpackage jwnn.track is bound on jwnn by whoever imports it first; it is callable as
    the track function either way, and the usual import forms of its modules still work."""
    out = _run(
        "import inspect\n"
        "import jwnn.evaluate.runner\n"  # jwnn.track imported before jwnn's names are touched
        "import jwnn.track.mask as mask\n"
        "from jwnn.track import rollout\n"
        "import jwnn\n"
        "from jwnn import track\n"
        "print(callable(jwnn.track), track is jwnn.track, mask.__name__, rollout.__name__)\n"
        "print(list(inspect.signature(jwnn.track).parameters)[:2])\n"
    )
    assert out.splitlines() == ["True True jwnn.track.mask jwnn.track.rollout", "['clip', 'config']"]


def readme_example() -> str:
    readme = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", readme, re.S)
    assert len(blocks) == 1, "README has one Python example"
    return blocks[0]


#: The small config the example runs with here (README's runs the default).
SMALL = "jwnn.TrackerConfig(max_cells=8, radius=4, mask_cells=32)"


@pytest.mark.slow
def test_readme_example_runs_and_gives_one_box_a_frame():
    code = readme_example()
    assert len(code.strip().splitlines()) <= 12
    assert "import jwnn\n" in code and "config = jwnn.TrackerConfig()" in code
    namespace: dict = {}
    exec(compile(code.replace("jwnn.TrackerConfig()", SMALL), "README.md", "exec"), namespace)
    clip, result = namespace["clip"], namespace["result"]
    assert len(clip) <= 60
    assert result.boxes.shape == (len(clip), 4)
    assert result.outputs.mask.shape[1:] == (32, 32)


def test_readme_and_docs_links_resolve():
    """Every relative link of README.md and docs/*.md names a file that exists."""
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    assert len(pages) > 1
    bad = []
    for page in pages:
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", page.read_text()):
            if "://" not in target and not (page.parent / target).exists():
                bad.append(f"{page.relative_to(ROOT)}: {target}")
    assert not bad, bad
