"""QoS profiles as rosbag2 stores them in `offered_qos_profiles`, and the rules for choosing one.

Plain data, no rclpy: the node converts to and from `rclpy.qos.QoSProfile` at its edge. The YAML
form is rosbag2 Jazzy's (metadata version 9: policy names as strings, durations as sec/nsec);
reading also accepts the older integer form so files from earlier distributions load.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import yaml

INFINITE_NS = 2**63 - 1  # RMW_DURATION_INFINITE, written as sec 9223372036 nsec 854775807

HISTORY = ("system_default", "keep_last", "keep_all", "unknown")
RELIABILITY = ("system_default", "reliable", "best_effort", "unknown", "best_available")
DURABILITY = ("system_default", "transient_local", "volatile", "unknown", "best_available")
LIVELINESS = ("system_default", "automatic", "manual_by_node", "manual_by_topic", "unknown",
              "best_available")

# Integer codes of metadata version <= 8 (rmw enum values), per policy.
_LEGACY = {"history": HISTORY, "reliability": RELIABILITY, "durability": DURABILITY, "liveliness": LIVELINESS}


class QosYamlError(ValueError):
    """`offered_qos_profiles` text that is not a list of QoS profiles."""


@dataclass(frozen=True)
class Qos:
    history: str = "keep_last"
    depth: int = 10
    reliability: str = "reliable"
    durability: str = "volatile"
    deadline_ns: int = INFINITE_NS
    lifespan_ns: int = INFINITE_NS
    liveliness: str = "automatic"
    liveliness_lease_duration_ns: int = INFINITE_NS
    avoid_ros_namespace_conventions: bool = False

    def __post_init__(self) -> None:
        for policy, allowed in _LEGACY.items():
            if getattr(self, policy) not in allowed:
                raise QosYamlError(f"{policy} {getattr(self, policy)!r} is not one of {', '.join(allowed)}")
        if self.depth < 0:
            raise QosYamlError(f"depth {self.depth} is negative")


DEFAULT = Qos()  # rmw_qos_profile_default: keep_last 10, reliable, volatile


def _duration(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def to_dict(qos: Qos) -> dict:
    return {
        "history": qos.history,
        "depth": qos.depth,
        "reliability": qos.reliability,
        "durability": qos.durability,
        "deadline": _duration(qos.deadline_ns),
        "lifespan": _duration(qos.lifespan_ns),
        "liveliness": qos.liveliness,
        "liveliness_lease_duration": _duration(qos.liveliness_lease_duration_ns),
        "avoid_ros_namespace_conventions": qos.avoid_ros_namespace_conventions,
    }


def to_yaml(offers: list[Qos]) -> str:
    """The `offered_qos_profiles` string for a channel (`[]` when nothing was offered)."""
    if not offers:
        return "[]"
    return yaml.safe_dump([to_dict(q) for q in offers], sort_keys=False, default_flow_style=False)


def _policy(entry: dict, key: str, index: int):
    value = entry.get(key, getattr(DEFAULT, key))
    allowed = _LEGACY[key]
    if isinstance(value, bool) or not isinstance(value, int | str):
        raise QosYamlError(f"profile {index}: {key} {value!r} is neither a name nor a code")
    if isinstance(value, int):
        if not 0 <= value < len(allowed):
            raise QosYamlError(f"profile {index}: {key} code {value} is unknown")
        return allowed[value]
    return value.lower()


def _ns(entry: dict, key: str, index: int) -> int:
    value = entry.get(key)
    if value is None:
        return INFINITE_NS
    if not isinstance(value, dict) or not {"sec", "nsec"} <= set(value):
        raise QosYamlError(f"profile {index}: {key} must be a mapping with sec and nsec, got {value!r}")
    sec, nsec = int(value["sec"]), int(value["nsec"])
    if (sec, nsec) == (0, 0) or sec >= INFINITE_NS // 1_000_000_000 or sec >= 2**31 - 1:
        # 0/0 = unspecified; 2**31-1 s is the legacy (Foxy) way of writing "infinite".
        return INFINITE_NS
    return sec * 1_000_000_000 + nsec


def from_yaml(text: str) -> list[Qos]:
    try:
        data = yaml.safe_load(text) if text.strip() else []
    except yaml.YAMLError as exc:
        raise QosYamlError(f"not YAML: {exc}") from None
    if data is None:
        return []
    if not isinstance(data, list):
        raise QosYamlError(f"expected a list of profiles, got {type(data).__name__}")
    offers = []
    for i, entry in enumerate(data):
        if not isinstance(entry, dict):
            raise QosYamlError(f"profile {i} is {type(entry).__name__}, not a mapping")
        offers.append(Qos(
            history=_policy(entry, "history", i),
            depth=int(entry.get("depth", DEFAULT.depth)),
            reliability=_policy(entry, "reliability", i),
            durability=_policy(entry, "durability", i),
            deadline_ns=_ns(entry, "deadline", i),
            lifespan_ns=_ns(entry, "lifespan", i),
            liveliness=_policy(entry, "liveliness", i),
            liveliness_lease_duration_ns=_ns(entry, "liveliness_lease_duration", i),
            avoid_ros_namespace_conventions=bool(entry.get("avoid_ros_namespace_conventions", False)),
        ))
    return offers


def adapt_to_offers(offers: list[Qos], depth: int) -> tuple[Qos, str | None]:
    """The subscription QoS that matches every publisher, as rosbag2's recorder chooses it.

    Reliable only if every publisher is reliable, transient_local only if every one is; otherwise
    the weaker policy (which still matches all of them) and a warning saying what is lost.
    """
    if not offers:
        return replace(DEFAULT, depth=depth), None
    reliable = sum(q.reliability == "reliable" for q in offers)
    latched = sum(q.durability == "transient_local" for q in offers)
    warnings = []
    if 0 < reliable < len(offers):
        warnings.append("some publishers are best_effort: subscribing best_effort")
    if 0 < latched < len(offers):
        warnings.append("some publishers are volatile: subscribing volatile, latched messages may be missed")
    chosen = replace(
        DEFAULT,
        depth=depth,
        reliability="reliable" if reliable == len(offers) else "best_effort",
        durability="transient_local" if latched == len(offers) else "volatile",
    )
    return chosen, "; ".join(warnings) or None


def for_listeners(requests: list[Qos], depth: int) -> Qos:
    """The subscription QoS for a topic that has subscribers but no publisher yet.

    Whatever publisher later matches any of those subscribers must match this one too, so its first
    message is heard: reliable only if every subscriber requests reliable (a best_effort listener
    admits best_effort publishers), transient_local only if every one requests it.
    """
    reliable = bool(requests) and all(q.reliability == "reliable" for q in requests)
    latched = bool(requests) and all(q.durability == "transient_local" for q in requests)
    return replace(DEFAULT, depth=depth, reliability="reliable" if reliable else "best_effort",
                   durability="transient_local" if latched else "volatile")


def history_upgrade(current: Qos, offers: list[Qos], depth: int) -> Qos | None:
    """For a topic subscribed to ahead of its publishers (for_listeners): the QoS to subscribe again
    with once they are known, if they keep a history the subscription cannot receive (every one
    transient_local, the subscription volatile); else None. Why: a publisher that matches the
    volatile subscription late (discovery on a loaded machine takes seconds) has already sent what
    it keeps for late joiners, the simulator's first 15 s of ground truth among it."""
    if current.durability == "transient_local" or not offers:
        return None
    chosen, _ = adapt_to_offers(offers, depth)
    return chosen if chosen.durability == "transient_local" else None


def for_playback(offers: list[Qos]) -> tuple[Qos, str | None]:
    """The publisher QoS for replaying a topic, as rosbag2's player chooses it.

    If all recorded offers agree (ignoring history), the first one with default history, so latched
    topics are replayed transient_local; if they disagree, the default profile and a warning.
    """
    if not offers:
        return DEFAULT, None
    first = offers[0]

    def policies(q: Qos) -> Qos:
        return replace(q, history=DEFAULT.history, depth=DEFAULT.depth)

    if all(policies(q) == policies(first) for q in offers):
        return policies(first), None
    return DEFAULT, "recorded publishers offered different QoS: replaying with the default profile"
