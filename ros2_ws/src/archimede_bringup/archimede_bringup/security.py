"""DDS-Security (SROS2) where the middleware has it, and a plain refusal where it does not.

The Fast DDS in the PyPI wheels is built without the security plugins: with
ROS_SECURITY_ENABLE=true and the Enforce strategy every node fails to start ("This Fast DDS
version doesn't have the security libraries"), and with Permissive it runs unprotected. So
`archimede up --secure KEYSTORE` first looks at the library the RMW loads: if its security
plugins (the builtin PKI-DH authentication) are there, every node starts enforced with its own
enclave /archimede/<node>; if not, nothing starts and the reason is named. docs/operator.md
says what a user with a full ROS install does to make a keystore.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace
from pathlib import Path

ENCLAVE_ROOT = "/archimede"
# Present in a Fast DDS library built with -DSECURITY=ON (the authentication plugin's name).
SECURITY_MARKER = b"builtin.PKI-DH"
FASTDDS_LIBRARIES = ("libfastrtps.so", "libfastdds.so")


class SecurityError(RuntimeError):
    """Security was asked for and cannot be had; the message says why and what to do."""


@dataclass(frozen=True)
class Support:
    available: bool
    library: str  # the Fast DDS library looked at, or "" when none was found
    reason: str


def _library_dirs(environ) -> list[Path]:
    dirs = [Path(p) / "lib" for p in environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    dirs += [Path(p) for p in environ.get("LD_LIBRARY_PATH", "").split(os.pathsep) if p]
    return dirs


def detect(environ=None) -> Support:
    """Does the Fast DDS the RMW loads have its security plugins? (Other RMWs are not checked.)"""
    env = os.environ if environ is None else environ
    rmw = env.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    if not rmw.startswith("rmw_fastrtps"):
        return Support(True, "", f"{rmw}: not checked here (the stack checks Fast DDS only)")
    for directory in _library_dirs(env):
        for name in FASTDDS_LIBRARIES:
            path = directory / name
            if not path.is_file():
                continue
            real = path.resolve()
            with open(real, "rb") as f:
                found = SECURITY_MARKER in f.read()
            if found:
                return Support(True, str(real), "Fast DDS has its security plugins")
            return Support(False, str(real), "this Fast DDS is built without the DDS security libraries "
                                             "(as the PyPI wheels are)")
    return Support(False, "", "no Fast DDS library found on AMENT_PREFIX_PATH or LD_LIBRARY_PATH")


def enclave(name: str) -> str:
    return f"{ENCLAVE_ROOT}/{name}"


def check_keystore(keystore: Path, names: list[str]) -> None:
    """The keystore must hold an enclave for every node (made by `ros2 security create_enclave`)."""
    if not keystore.is_dir():
        raise SecurityError(f"--secure {keystore}: not a directory (make one with "
                            f"`ros2 security create_keystore {keystore}`)")
    for name in names:
        folder = keystore / "enclaves" / enclave(name).lstrip("/")
        if not (folder / "cert.pem").is_file():
            raise SecurityError(f"--secure {keystore}: no enclave {enclave(name)} (make it with "
                                f"`ros2 security create_enclave {keystore} {enclave(name)}`)")


def secure(specs: tuple, keystore: Path, support: Support) -> tuple[tuple, dict[str, str]]:
    """The processes with their enclaves, and the environment that enforces security.

    Raises SecurityError when the middleware has no security or the keystore lacks an enclave.
    """
    if not support.available:
        where = f" ({support.library})" if support.library else ""
        raise SecurityError(f"--secure: {support.reason}{where}; nothing started. DDS-Security needs a "
                            "ROS 2 install whose Fast DDS has it (docs/operator.md, 'Security')")
    nodes = [s.name for s in specs if s.ros]
    check_keystore(keystore, nodes)
    out = tuple(replace(s, ros_arguments=(*s.ros_arguments, "--enclave", enclave(s.name)))
                if s.ros else s for s in specs)
    env = {"ROS_SECURITY_ENABLE": "true", "ROS_SECURITY_STRATEGY": "Enforce",
           "ROS_SECURITY_KEYSTORE": str(keystore.resolve())}
    return out, env


def refuse_insecure_request(environ=None, support: Support | None = None) -> None:
    """ROS_SECURITY_ENABLE=true on a middleware without security would fail every node (Enforce)
    or silently run unprotected (Permissive): say so before starting anything."""
    env = os.environ if environ is None else environ
    if env.get("ROS_SECURITY_ENABLE", "").strip().lower() != "true":
        return
    support = support or detect(env)
    if not support.available:
        strategy = env.get("ROS_SECURITY_STRATEGY", "Permissive")
        raise SecurityError(f"ROS_SECURITY_ENABLE=true ({strategy}): {support.reason}; with Enforce no node "
                            "would start, with Permissive none would be protected. Unset it, or run on a "
                            "ROS 2 install with DDS security (docs/operator.md, 'Security')")
