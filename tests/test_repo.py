"""The repository keeps its promises: README's test command is what CI runs."""
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_ci_runs_readme_test_command():
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    blocks = re.findall(r"```bash\n(.*?)```", readme, re.S)
    test_cmd = next(b.strip() for b in blocks if "pytest" in b)
    for step in test_cmd.split(" && "):
        step = step.replace(".venv/bin/python -m pip install -e", ".venv/bin/python -m pip install -q -e")
        step = step.replace("pip install --no-deps", "pip install -q --no-deps")
        assert step in ci, f"README's test step {step!r} is not in .ci/run"


def test_no_shared_data_committed():
    import subprocess

    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True).stdout.split()
    assert not [f for f in files if f.lower().endswith((".jpg", ".jpeg", ".mp4", ".webm", ".npz", ".onnx"))]
