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


def test_cli_doc_commands_match_the_parser():
    """Every option the command-line block of docs/cli.md names exists on its subcommand, and its
    --set / --sweep examples read in the settings grammar."""
    import argparse

    from jwnn import settings
    from jwnn.cli import COMMANDS

    sub = argparse.ArgumentParser(prog="jwnn").add_subparsers()
    helps = {p.prog.split()[-1]: p.format_help() for p in (c.add_parser(sub) for c in COMMANDS)}
    doc = (ROOT / "docs" / "cli.md").read_text()
    block = re.search(r"## Command line\n\n```bash\n(.*?)```", doc, re.S).group(1)
    lines = [line.split("#")[0] for line in block.splitlines() if line.startswith("jwnn ")]
    assert {line.split()[1] for line in lines} == set(helps)
    examples = 0
    for line in lines:
        command = line.split()[1]
        for opt in re.findall(r"(?<![\w-])--[a-z][a-z-]*", line):
            assert re.search(rf"(?<![\w-]){opt}\b", helps[command]), f"docs/cli.md: jwnn {command} {opt} does not exist"
        for option, items in re.findall(r"(--set|--sweep) ((?:[\w.]+=\S+ ?)+)", line):
            items = [i[:-1] if i.count("]") > i.count("[") else i for i in items.split()]
            (settings.parse_grid if option == "--sweep" else settings.parse)(items, option)
            examples += 1
    assert examples >= 2
