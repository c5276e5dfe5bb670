"""Where the stack's DDS traffic goes: one domain, this host only by default, named peers for two.

Without this every `archimede` process joined domain 0 and multicast discovery over the whole
subnet, so two rovers, or a rover and a classroom of ROS users, heard each other. Now every
command that speaks DDS resolves the same three settings, the user's environment first:

- ROS_DOMAIN_ID: the stack's own domain (DEFAULT_DOMAIN) unless set;
- ROS_AUTOMATIC_DISCOVERY_RANGE: LOCALHOST unless set, so nothing leaves the machine by itself;
- ROS_STATIC_PEERS: the other host of a rover/operator pair (`--peer`), the only remote
  participants discovered. LOCALHOST plus static peers carries the traffic between two hosts
  (measured over a veth pair, tests/test_operator_two_hosts.py); LOCALHOST alone does not.

docs/operator.md says how to set up the two machines.
"""

from __future__ import annotations

import ipaddress
import os
import re
from dataclasses import dataclass

DEFAULT_DOMAIN = 42
# Fast DDS maps a domain to UDP ports 7400 + 250 * domain + ...; above 232 they leave the 16-bit range.
MAX_DOMAIN = 232
RANGES = ("LOCALHOST", "SUBNET", "OFF", "SYSTEM_DEFAULT")
DEFAULT_RANGE = "LOCALHOST"
_LABEL = r"[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?"
_HOSTNAME = re.compile(rf"^(?=.{{1,253}}$){_LABEL}(\.{_LABEL})*\.?$")
# The commands that speak DDS: the command line resolves the settings for these before they run.
DDS_COMMANDS = frozenset({"up", "drive", "record", "replay", "teleop", "view"})


class DiscoveryError(ValueError):
    """A discovery setting is malformed; the message names the variable or option."""


@dataclass(frozen=True)
class Discovery:
    domain: int
    range: str
    peers: tuple[str, ...]

    def environment(self) -> dict[str, str]:
        env = {"ROS_DOMAIN_ID": str(self.domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": self.range}
        if self.peers:
            env["ROS_STATIC_PEERS"] = ";".join(self.peers)
        return env

    def describe(self) -> str:
        peers = ", ".join(self.peers) if self.peers else "none"
        return f"DDS domain {self.domain}, discovery range {self.range}, static peers: {peers}"


def parse_domain(text: str, where: str) -> int:
    value = str(text).strip()
    if not value.isdigit() or len(value) > 3 or int(value) > MAX_DOMAIN:
        shown = value if len(value) <= 40 else value[:40] + "..."
        raise DiscoveryError(f"{where}: {shown!r} is not a DDS domain (an integer 0..{MAX_DOMAIN})")
    return int(value)


def parse_peer(text: str, where: str) -> str:
    """A peer is an IP address or a host name; Fast DDS resolves names itself."""
    value = str(text).strip()
    try:
        return str(ipaddress.ip_address(value))
    except ValueError:
        pass
    if _HOSTNAME.match(value) and not value.replace(".", "").isdigit():
        return value
    shown = value if len(value) <= 40 else value[:40] + "..."
    raise DiscoveryError(f"{where}: {shown!r} is neither an IP address nor a host name")


def resolve(environ: dict[str, str] | None = None, *, domain: str | int | None = None,
            peers: list[str] | None = None) -> Discovery:
    """The settings in force: command-line values, else the environment, else the defaults."""
    env = os.environ if environ is None else environ
    if domain is not None:
        dom = parse_domain(str(domain), "--domain")
    elif env.get("ROS_DOMAIN_ID", "").strip():
        dom = parse_domain(env["ROS_DOMAIN_ID"], "ROS_DOMAIN_ID")
    else:
        dom = DEFAULT_DOMAIN
    scope = env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "").strip() or DEFAULT_RANGE
    if scope not in RANGES:
        shown = scope if len(scope) <= 40 else scope[:40] + "..."
        raise DiscoveryError(f"ROS_AUTOMATIC_DISCOVERY_RANGE: {shown!r} is not one of {', '.join(RANGES)}")
    if peers:
        found = tuple(parse_peer(p, "--peer") for p in peers)
    else:
        raw = env.get("ROS_STATIC_PEERS", "")
        found = tuple(parse_peer(p, "ROS_STATIC_PEERS") for p in raw.split(";") if p.strip())
    return Discovery(dom, scope, found)


def apply(settings: Discovery, environ=None) -> None:
    """Put the settings into the environment this process and its children use."""
    (os.environ if environ is None else environ).update(settings.environment())


def add_arguments(parser) -> None:
    """`--domain` and `--peer` for a command that speaks DDS."""
    parser.add_argument("--domain", metavar="ID",
                        help=f"DDS domain (default: $ROS_DOMAIN_ID, else {DEFAULT_DOMAIN})")
    parser.add_argument("--peer", action="append", default=[], metavar="HOST",
                        help="the other machine of a rover/operator pair (IP or host name; repeatable); "
                             "sets ROS_STATIC_PEERS")


def from_arguments(args) -> Discovery:
    """Resolve and apply the settings a command's --domain/--peer ask for (before rclpy starts)."""
    settings = resolve(domain=args.domain, peers=args.peer)
    apply(settings)
    return settings
