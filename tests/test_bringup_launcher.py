"""`archimede up` with real child processes: prefixes, stop on a death, stop on Ctrl-C."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time

import pytest

DRIVER = textwrap.dedent('''
    import sys
    from pathlib import Path
    from archimede_bringup.launcher import Launcher
    from archimede_bringup.stack import ProcessSpec
    bindir = Path(sys.argv[1])
    specs = tuple(ProcessSpec(n, "pkg", n, ros=False) for n in sys.argv[2:])
    sys.exit(Launcher(specs, resolve=lambda pkg, exe: bindir / exe).run())
''')

TALKER = '''#!{py}
import signal, sys, time
def bye(signum, frame):
    print("{name} caught", signal.Signals(signum).name, flush=True)
    sys.exit(0)
signal.signal(signal.SIGINT, bye)
print("{name} ready", flush=True)
time.sleep({life})
print("{name} leaving", flush=True)
sys.exit({code})
'''


def _script(tmp_path, name, life=60.0, code=0):
    path = tmp_path / name
    path.write_text(TALKER.format(py=sys.executable, name=name, life=life, code=code))
    path.chmod(0o755)


def _start(tmp_path, *names):
    return subprocess.Popen([sys.executable, "-c", DRIVER, str(tmp_path), *names],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _wait_for(proc, text, timeout=20.0):
    seen = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        seen.append(line)
        if text in line:
            return seen
    pytest.fail(f"never saw {text!r}; got:\n{''.join(seen)}")


def test_one_death_stops_all_and_says_which(tmp_path):
    _script(tmp_path, "steady")
    _script(tmp_path, "fragile", life=0.5, code=3)
    proc = _start(tmp_path, "steady", "fragile")
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 1
    assert "[fragile] fragile leaving" in out
    assert "stopping all: fragile exited with code 3" in out
    assert "[steady ] steady caught SIGINT" in out
    assert "steady exited with code 0" in out


def test_ctrl_c_stops_every_process(tmp_path):
    _script(tmp_path, "alpha")
    _script(tmp_path, "beta")
    proc = _start(tmp_path, "alpha", "beta")
    _wait_for(proc, "[beta ] beta ready")
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0
    assert "stopping all: received SIGINT" in out
    for name in ("alpha", "beta"):
        assert f"{name} caught SIGINT" in out
        assert f"{name} exited with code 0" in out


def test_stubborn_process_is_terminated(tmp_path, monkeypatch):
    stubborn = tmp_path / "stubborn"
    stubborn.write_text(f"#!{sys.executable}\nimport signal, time\nsignal.signal(signal.SIGINT, "
                        "signal.SIG_IGN)\nprint('stubborn ready', flush=True)\ntime.sleep(60)\n")
    stubborn.chmod(0o755)
    _script(tmp_path, "quick", life=0.5, code=0)
    proc = _start(tmp_path, "stubborn", "quick")
    out, _ = proc.communicate(timeout=60)
    assert "stubborn needed SIGTERM to stop" in out
    assert "stubborn killed by SIGTERM" in out


def test_unknown_override_names_the_node():
    from archimede_bringup.launcher import LaunchError, apply_overrides
    from archimede_bringup.stack import PROFILES

    with pytest.raises(LaunchError, match="no process named 'drivr'"):
        apply_overrides(PROFILES["hardware"], ["drivr.port=/dev/ttyUSB0"])
    specs = apply_overrides(PROFILES["hardware"], ["driver.port=/dev/ttyUSB0", "driver.rate_hz=200"])
    assert specs[0].parameters["port"] == "/dev/ttyUSB0"
    assert specs[0].parameters["rate_hz"] == 200.0 and isinstance(specs[0].parameters["rate_hz"], float)


@pytest.mark.parametrize("override, complaint", [
    ("driver.prot=/dev/ttyUSB0", "driver has no parameter 'prot'"),  # a typo is not silently ignored
    ("driver.rate_hz=fast", "rate_hz must be a number"),
    ("driver.rate_hz=5000", r"rate_hz must be in \[1, 1000\]"),
    ("driver.baudrate=12345", "baudrate must be one of"),
    ("driver.hardware_error_policy=ignore", "hardware_error_policy must be one of"),
    ("kinematics.cmd_timeout=.nan", "cmd_timeout must be finite"),
    ("kinematics.use_sim_time=yes please", "use_sim_time must be true or false"),
    ("sim.lnk=/tmp/x", "sim has no option 'lnk'"),
    ("sim.x=north", "sim.x must be like 0.0"),
    ("sim.terrain=[", "the value is not YAML"),
    ("driver.rate_hz=1" + "0" * 400, "rate_hz"),
])
def test_every_override_lands_or_is_refused_by_name(override, complaint):
    from archimede_bringup.launcher import LaunchError, apply_overrides
    from archimede_bringup.stack import PROFILES

    with pytest.raises(LaunchError, match=complaint):
        apply_overrides(PROFILES["sim"], [override])


def test_each_launch_takes_a_bus_link_of_its_own_and_the_driver_opens_it():
    import os

    from archimede_bringup.launcher import apply_overrides, bus_link, resolve_link
    from archimede_bringup.stack import LINK, PROFILES

    for profile in ("fake", "sim"):
        bus, driver, _ = resolve_link(PROFILES[profile], bus_link(profile))
        link = bus.options["link"]
        assert link != LINK and str(os.getuid()) in link and str(os.getpid()) in link
        assert profile in link and driver.parameters["port"] == link
    # A link set by hand is the bus's and the driver's.
    bus, driver, _ = resolve_link(apply_overrides(PROFILES["sim"], ["sim.link=/tmp/mine"]), bus_link("sim"))
    assert bus.options["link"] == driver.parameters["port"] == "/tmp/mine"


def test_a_second_bus_on_a_link_in_use_fails_naming_it(tmp_path):
    from archimede_driver.fakebus import FakeBus
    from archimede_driver.fakebus_server import FakeBusServer, LinkInUse

    link = tmp_path / "bus"
    with FakeBusServer(FakeBus(range(1, 3)), link=link) as first:
        target = link.resolve()
        with pytest.raises(LinkInUse, match=f"{link} is in use by another bus"):
            FakeBusServer(FakeBus(range(1, 3)), link=link).start()
        assert link.resolve() == target  # the first keeps its link
        assert first.path == str(link)


def test_processes_stop_in_reverse_start_order(tmp_path):
    _script(tmp_path, "bus")
    _script(tmp_path, "driver")
    proc = _start(tmp_path, "bus", "driver")
    _wait_for(proc, "driver ready")
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=60)
    assert out.index("driver caught SIGINT") < out.index("bus caught SIGINT")
