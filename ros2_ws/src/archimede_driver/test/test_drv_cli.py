"""`archimede driver` and `archimede fakebus` argument handling, against an in-process fake bus."""

import argparse

import pytest

from archimede_driver import cli
from archimede_driver.fakebus import FakeBus
from archimede_driver.fakebus_server import FakeBusServer
from archimede_driver.fault_control import parse_ids


def test_parse_ids_accepts_ranges_and_lists_and_names_bad_parts():
    assert parse_ids("1-8") == list(range(1, 9))
    assert parse_ids("1,3,5-6") == [1, 3, 5, 6]
    with pytest.raises(argparse.ArgumentTypeError, match="x-2"):
        parse_ids("x-2")
    with pytest.raises(argparse.ArgumentTypeError, match="distinct"):
        parse_ids("1,1")
    with pytest.raises(argparse.ArgumentTypeError):
        parse_ids("300")


def test_driver_cli_scans_reads_and_writes(capsys):
    bus = FakeBus([2, 5], 1_000_000)
    with FakeBusServer(bus) as server:
        base = ["--port", server.path, "--timeout", "0.1"]
        assert cli.main([*base, "scan", "--ids", "1-6"]) == 0
        out = capsys.readouterr().out
        assert "id 2: model 1020" in out and "id 5: model 1020" in out and "2 of 6 ids answered" in out
        assert cli.main([*base, "write", "5", "led", "1"]) == 0
        assert cli.main([*base, "read", "5", "led"]) == 0
        assert capsys.readouterr().out.strip().endswith("led = 1")
        assert cli.main([*base, "read", "5", "present_position"]) == 0
        assert "(0 rad)" in capsys.readouterr().out
        assert cli.main([*base, "write", "5", "led", "7"]) == 2  # outside 0..1
        assert cli.main([*base, "ping", "3"]) == 1  # nobody there


def test_driver_cli_reports_a_missing_port(tmp_path, capsys):
    assert cli.main(["--port", str(tmp_path / "none"), "scan"]) == 2
    assert "cannot open" in capsys.readouterr().err
