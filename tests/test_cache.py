"""jwnn.cache: JAX's persistent compilation cache, on by default in the jwnn command and off by
``--no-compile-cache`` (or JWNN_NO_COMPILE_CACHE=1), in $JWNN_CACHE_DIR or the user's cache folder."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

from jwnn import cache
from jwnn.cli import COMMANDS, build_parser


def test_the_folder_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("JWNN_CACHE_DIR", str(tmp_path / "mine"))
    assert cache.default_dir() == tmp_path / "mine"
    monkeypatch.delenv("JWNN_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.default_dir() == tmp_path / "xdg" / "jwnn" / "xla"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert cache.default_dir() == Path.home() / ".cache" / "jwnn" / "xla"


@pytest.mark.parametrize("value, wanted", [("", True), ("0", True), ("1", False), ("yes", False)])
def test_the_environment_can_turn_it_off(monkeypatch, value, wanted):
    monkeypatch.setenv("JWNN_NO_COMPILE_CACHE", value)
    assert cache.wanted() is wanted


def test_a_folder_that_cannot_be_made_leaves_it_off(tmp_path):
    (tmp_path / "file").write_text("not a folder")
    assert cache.enable(tmp_path / "file" / "xla") is None


def test_every_subcommand_takes_the_flag():
    parser = build_parser()
    argv = {"demo": ["demo"], "track": ["track", "clip"], "eval": ["eval", "--list"], "follow": ["follow", "clip"]}
    assert len(argv) == len(COMMANDS)
    for args in argv.values():
        assert parser.parse_args([*args, "--no-compile-cache"]).no_compile_cache
        assert not parser.parse_args(args).no_compile_cache


def _demo(tmp_path, cache_dir, *flags):
    env = dict(os.environ, JWNN_CACHE_DIR=str(cache_dir))
    env.pop("JWNN_NO_COMPILE_CACHE", None)
    cmd = [sys.executable, "-m", "jwnn", "demo", "--frames", "25", "--no-video", "--no-masks", "--quiet",
           "--preset", "paper", "--set", "radius=3", "max_cells=10", "--out", str(tmp_path / "out"), *flags]  # (compiles fast)
    done = subprocess.run(cmd, env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


@pytest.mark.slow
def test_the_command_fills_the_cache_and_the_flag_keeps_out(tmp_path):
    _demo(tmp_path, tmp_path / "on")
    assert any((tmp_path / "on").iterdir())  # XLA's executables, written by the first run
    _demo(tmp_path, tmp_path / "off", "--no-compile-cache")
    assert not (tmp_path / "off").exists() or not any((tmp_path / "off").iterdir())
