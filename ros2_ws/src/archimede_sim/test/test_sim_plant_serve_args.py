"""`archimede sim serve` refuses bad arguments with a message naming them, before touching ROS."""

import pytest

from archimede_sim import cli


@pytest.mark.parametrize(("argv", "named"), [
    (["--terrain", "no_such_terrain"], "--terrain 'no_such_terrain'"),
    (["--x", "nan"], "--x must be finite"),
    (["--rate", "0"], "--rate"),
    (["--y", "inf"], "--y must be finite"),
])
def test_bad_serve_arguments_are_named(tmp_path, capsys, argv, named):
    code = cli.main(["serve", "--link", str(tmp_path / "bus"), *argv])
    assert code == 2
    assert named in capsys.readouterr().err
    assert not (tmp_path / "bus").exists()
