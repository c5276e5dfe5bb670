"""Which topics a recording takes, from the command line's choice: names, `-a`, an exclude pattern."""

from __future__ import annotations

import re
from dataclasses import dataclass


def absolute(name: str) -> str:
    """Topic names from the command line may omit the leading slash, as with ros2 bag."""
    return name if name.startswith("/") else "/" + name


def is_hidden(name: str) -> bool:
    """ROS hides names with a component starting with an underscore from `-a`, as rosbag2 does."""
    return any(part.startswith("_") for part in name.split("/"))


@dataclass(frozen=True)
class TopicSelection:
    names: frozenset[str] = frozenset()
    all_topics: bool = False
    exclude: re.Pattern[str] | None = None
    include_hidden: bool = False

    def __post_init__(self) -> None:
        if not self.names and not self.all_topics:
            raise ValueError("nothing to record: name topics or pass -a for all of them")

    def wants(self, name: str) -> bool:
        if self.exclude is not None and self.exclude.search(name):
            return False
        if name in self.names:
            return True
        return self.all_topics and (self.include_hidden or not is_hidden(name))


def selection(names: list[str], all_topics: bool, exclude: str | None,
              include_hidden: bool = False) -> TopicSelection:
    try:
        pattern = re.compile(exclude) if exclude else None
    except re.error as exc:
        raise ValueError(f"--exclude {exclude!r} is not a regular expression: {exc}") from None
    return TopicSelection(frozenset(absolute(n) for n in names), all_topics, pattern, include_hidden)
