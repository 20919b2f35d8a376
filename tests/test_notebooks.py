"""The notebooks run top to bottom (nbclient, the python3 kernel of this interpreter) so they cannot rot.

Each notebook executes in its own temporary working directory (nothing is written beside the
repository); the real clips are handed over through ``JWNN_CLIPS`` when ../shared/clips is there,
and the notebooks skip their real-clip parts gracefully otherwise. The committed notebooks carry
no outputs. JAX's persistent compilation cache is pointed at one folder for the whole session
(unless ``JAX_COMPILATION_CACHE_DIR`` is already set), so a step compiled by one notebook is reused
by the next. They run in their quick form (``JWNN_NOTEBOOK_QUICK=1``: fewer settings swept and
fewer frames, every cell the same); ``JWNN_NOTEBOOK_QUICK=0 pytest tests/test_notebooks.py`` runs them in full.
"""
from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat", reason="the notebooks extra is not installed (pip install -e .[notebooks])")
nbclient = pytest.importorskip("nbclient", reason="the notebooks extra is not installed (pip install -e .[notebooks])")
pytest.importorskip("ipykernel", reason="the notebooks extra is not installed (pip install -e .[notebooks])")

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "notebooks"
CLIPS = ROOT.parent / "shared" / "clips"  # as tests/conftest.py: read in place, never copied
NAMES = ["01_tour.ipynb", "02_filters.ipynb", "03_compare.ipynb", "04_segmentation.ipynb"]
KERNEL = "python3"
TIMEOUT_S = 600  # per cell


def _kernel_ok() -> str | None:
    """None when the ``python3`` kernel starts this interpreter, else what is wrong."""
    from jupyter_client.kernelspec import KernelSpecManager, NoSuchKernel

    try:
        spec = KernelSpecManager().get_kernel_spec(KERNEL)
    except NoSuchKernel:
        return f"no '{KERNEL}' kernelspec; install one with: {sys.executable} -m ipykernel install --sys-prefix"
    exe = spec.argv[0] if spec.argv else ""
    # jupyter_client replaces a bare python / pythonX / pythonX.Y with sys.executable
    plain = {"python", f"python{sys.version_info[0]}", "python%d.%d" % sys.version_info[:2]}
    if exe not in plain and Path(exe).resolve() != Path(sys.executable).resolve():
        return (f"the '{KERNEL}' kernel runs {exe!r}, not this interpreter {sys.executable!r}; "
                f"reinstall it with: {sys.executable} -m ipykernel install --sys-prefix")
    return None


@pytest.fixture(scope="session")
def notebook_env():
    """Environment for the kernels: the clips folder and a shared JAX compilation cache."""
    env = {"JAX_PLATFORMS": os.environ.get("JAX_PLATFORMS", "cpu"),
           # fewer settings and frames through the same cells (JWNN_NOTEBOOK_QUICK=0: the notebooks as a reader runs them)
           "JWNN_NOTEBOOK_QUICK": os.environ.get("JWNN_NOTEBOOK_QUICK", "1")}
    if CLIPS.is_dir():
        env["JWNN_CLIPS"] = str(CLIPS)
    if not os.environ.get("JAX_COMPILATION_CACHE_DIR"):  # the session's folder (conftest.py), else one of their own
        cache = os.environ.get("JWNN_CACHE_DIR") or Path(tempfile.gettempdir()) / (
            f"jwnn-notebooks-jax-cache-{os.getuid() if hasattr(os, 'getuid') else 0}")
        env["JAX_COMPILATION_CACHE_DIR"] = str(cache)
        env["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0.2"  # as jwnn.cache
    return env


def test_notebooks_are_saved_without_outputs():
    for name in NAMES:
        nb = nbformat.read(NOTEBOOKS / name, as_version=4)
        nbformat.validate(nb)
        assert nb.metadata.get("kernelspec", {}).get("name") == KERNEL, name
        for cell in nb.cells:
            if cell.cell_type == "code":
                assert not cell.get("outputs"), f"{name}: a code cell was saved with outputs"
                assert cell.get("execution_count") is None, f"{name}: a code cell was saved with an execution count"


def _execute(name, workdir: Path, env: dict, monkeypatch):
    """Run notebook ``name`` in ``workdir`` with ``env`` added; returns the executed notebook."""
    problem = _kernel_ok()
    assert problem is None, problem
    for k, v in env.items():
        monkeypatch.setenv(k, v)  # the kernel inherits this process's environment
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=TIMEOUT_S, kernel_name=KERNEL,
                                     resources={"metadata": {"path": str(workdir)}})
    t0 = time.perf_counter()
    try:
        client.execute()
    finally:
        nbformat.write(nb, workdir / f"executed_{name}")  # for a look after a failure
    print(f"{name}: {time.perf_counter() - t0:.0f} s")
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.output_type == "error"]
    assert not errors, errors
    return nb


def _stdout(nb) -> str:
    return "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
                   if o.output_type == "stream")


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_notebook_runs(name, tmp_path, monkeypatch, notebook_env):
    _execute(name, tmp_path, notebook_env, monkeypatch)


@pytest.mark.slow
def test_compare_notebook_loads_an_eval_run(tmp_path, monkeypatch, notebook_env):
    """03_compare reads a harness output folder (JWNN_EVAL_OUT) instead of running its own evaluation."""
    import numpy as np

    from jwnn.clips import make_dough_clip
    from jwnn.evaluate import ReplayTracker, run, write_report

    clip = make_dough_clip(seed=3, n_frames=30)
    run_dir = tmp_path / "run"
    shifted = clip.boxes + np.array([6.0, -4.0, 0.0, 0.0])
    run([("truth", lambda: ReplayTracker(clip.boxes)), ("shifted", lambda: ReplayTracker(shifted))],
        [clip], run_dir, progress=False)
    rep = write_report(run_dir, plots=False)
    assert set(rep) == {"truth", "shifted"}
    work = tmp_path / "work"
    work.mkdir()
    nb = _execute("03_compare.ipynb", work, {**notebook_env, "JWNN_EVAL_OUT": str(run_dir)}, monkeypatch)
    text = _stdout(nb)
    assert f"loading the run in {run_dir}" in text, text
    assert "trackers: ['shifted', 'truth']" in text or "trackers: ['truth', 'shifted']" in text, text
    assert not (work / "eval_small").exists()  # nothing was evaluated
