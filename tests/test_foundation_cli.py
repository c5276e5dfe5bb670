"""The `./archimede` wrapper: help, unknown commands, and the description check."""

from __future__ import annotations

import subprocess
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]


def _run(*args, env=None):
    return subprocess.run([str(ROOT / "archimede"), *args], capture_output=True, text=True, timeout=120,
                          env=env)


def test_help_lists_every_subcommand():
    from archimede_bringup.cli import SUBCOMMANDS

    result = _run("--help")
    assert result.returncode == 0
    for name in SUBCOMMANDS:
        assert f"  {name} " in result.stdout


def test_unknown_command_is_named():
    result = _run("fly")
    assert result.returncode == 2
    assert "unknown command 'fly'" in result.stderr


def test_describe_check_names_the_bad_key(tmp_path):
    from archimede_description.rover import default_description_path

    data = yaml.safe_load(default_description_path().read_text())
    data["steering"]["limits"]["fr"]["upper"] = 9.0
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(data))
    result = _run("describe", "--check", str(bad))
    assert result.returncode == 1
    assert "steering.limits.fr.upper: must be at most" in result.stderr
    good = _run("describe", "--check", str(default_description_path()))
    assert good.returncode == 0 and "valid" in good.stdout
