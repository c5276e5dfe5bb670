"""Command-line checks of `archimede record` made before any DDS starts, and topic selection."""

from __future__ import annotations

import pytest

from archimede_bringup.recording import record_cli, replay_cli
from archimede_bringup.recording.topics import selection


@pytest.mark.parametrize("argv, fragment", [
    ([], "nothing to record"),
    (["-a", "--exclude", "(["], "not a regular expression"),
    (["-a", "--max-size", "10"], "minimum of 1024"),
    (["-a", "--max-duration", "0"], "must be positive"),
    (["-a", "--duration", "-1"], "--duration must be positive"),
    (["-a", "-o", "run.bag"], "must end in .mcap"),
    (["-a", "--chunk-size", "0"], "--chunk-size must be positive"),
])
def test_record_refuses_bad_options_with_the_reason(argv, fragment, capsys):
    with pytest.raises(SystemExit) as exit_info:
        record_cli.main(argv)
    assert exit_info.value.code == 2
    assert fragment in capsys.readouterr().err


@pytest.mark.parametrize("extra, existing", [([], "run.mcap"), (["--max-size", "2048"], "run_0.mcap"),
                                             (["--max-duration", "60"], "run_3.mcap")])
def test_record_never_overwrites_a_recording(tmp_path, capsys, extra, existing):
    (tmp_path / existing).write_bytes(b"precious")
    assert record_cli.main(["-a", "-o", str(tmp_path / "run.mcap"), *extra]) == 1
    assert "already exists" in capsys.readouterr().err
    assert (tmp_path / existing).read_bytes() == b"precious"


def test_record_names_an_output_it_cannot_write(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert record_cli.main(["-a", "-o", str(blocker / "run.mcap")]) == 1
    err = capsys.readouterr().err
    assert "cannot write" in err and "run.mcap" in err


@pytest.mark.parametrize("argv, fragment", [
    (["x.mcap", "--rate", "0"], "--rate must be positive"),
    (["x.mcap", "--rate", "inf"], "--rate must be finite"),
    (["x.mcap", "--remap", "/a=/b"], "is not OLD:=NEW"),
    (["x.mcap", "--start-offset", "-2"], "--start-offset must not be negative"),
    (["x.mcap", "--delay", "nan"], "--delay must be finite"),
    (["x.mcap", "--clock", "fast"], "--clock must be a number"),
])
def test_replay_refuses_bad_options(argv, fragment, capsys):
    with pytest.raises(SystemExit):
        replay_cli.main(argv)
    assert fragment in capsys.readouterr().err


def test_selection_by_name_all_hidden_and_exclude():
    named = selection(["joint_states", "/tf"], False, None)
    assert named.wants("/joint_states") and named.wants("/tf") and not named.wants("/odom")
    everything = selection([], True, r"^/rosout$")
    assert everything.wants("/odom") and not everything.wants("/rosout")
    assert not everything.wants("/_internal/state") and not everything.wants("/ns/_hidden")
    assert selection([], True, None, include_hidden=True).wants("/_internal/state")
    assert not selection(["/tf"], True, "tf").wants("/tf")  # exclude wins, as in rosbag2


def test_the_core_and_the_bag_command_work_without_rclpy():
    """Functional core: everything but the two nodes imports with rclpy made unimportable."""
    import subprocess
    import sys

    code = (
        "import sys; sys.modules['rclpy'] = None\n"
        "import importlib\n"
        "for m in ('bagfile', 'check', 'info', 'reader', 'recover', 'topics',"
        " 'bag_cli', 'record_cli', 'replay_cli'):\n"
        "    importlib.import_module('archimede_bringup.recording.' + m)\n"
        "for m in ('qos', 'schema', 'writer'):\n"
        "    importlib.import_module('archimede_description.bag.' + m)\n"
        "print('ok')\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr
