"""YAML reading with bounded work: file size, nesting depth and alias expansion checked first.

``yaml.safe_load`` happily expands a 1 kB file of nested aliases into billions of values,
recurses once per nesting level (``[`` 1,000 deep is a RecursionError) and parses megabytes in
pure Python for minutes. :func:`load_yaml_file` reads at most ``max_bytes``, then walks the
*event stream* (flat, no recursion, nothing built) counting depth and the values each anchor
expands to, and only then builds the data (libyaml's fast loader when present). The limits are
those of planner.limits; every error is a ScenarioError naming the file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from cdeform_env.common.errors import ScenarioError
from cdeform_env.planner.limits import MAX_DEPTH, MAX_FILE_BYTES, MAX_NODES

__all__ = ["check_yaml_events", "load_yaml_file", "load_yaml_text"]

_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
_START = (yaml.MappingStartEvent, yaml.SequenceStartEvent)
_END = (yaml.MappingEndEvent, yaml.SequenceEndEvent)


def _where(exc: yaml.YAMLError) -> str:
    """' (problem, line N)' of a YAML error, as far as known."""
    mark = getattr(exc, "problem_mark", None)
    parts = [str(getattr(exc, "problem", None) or "")]
    if mark is not None:
        parts.append(f"line {mark.line + 1}")
    text = ", ".join(p for p in parts if p)
    return f" ({text})" if text else ""


def check_yaml_events(
    text: str, source: str, *, max_depth: int = MAX_DEPTH, max_nodes: int = MAX_NODES
) -> None:
    """Refuse YAML text nesting deeper than max_depth or expanding to more than max_nodes values.

    One pass over the parser's events: each collection's expanded size is summed as it closes
    and remembered under its anchor, so an alias adds what its anchor expands to.
    """
    anchors: dict[str, int] = {}
    stack: list[list[Any]] = []  # per open collection: [anchor, values it expands to so far]
    total = 0
    try:
        for event in yaml.parse(text, Loader=_LOADER):
            if isinstance(event, _END):
                anchor, count = stack.pop()
                if anchor is not None:
                    anchors[anchor] = count
                if stack:
                    stack[-1][1] += count
                continue
            if isinstance(event, _START):
                if len(stack) >= max_depth:
                    raise ScenarioError(
                        "scenario",
                        source,
                        f"a YAML file nesting at most {max_depth} levels "
                        f"(line {event.start_mark.line + 1})",
                    )
                stack.append([event.anchor, 1])
                count = 1
            elif isinstance(event, yaml.ScalarEvent):
                if event.anchor is not None:
                    anchors[event.anchor] = 1
                count = 1
                if stack:
                    stack[-1][1] += 1
            elif isinstance(event, yaml.AliasEvent):
                count = anchors.get(event.anchor, 1)
                if stack:
                    stack[-1][1] += count
            else:
                continue
            total += count
            if total > max_nodes:
                raise ScenarioError(
                    "scenario",
                    source,
                    f"a YAML file of at most {max_nodes} values (aliases counted at every use)",
                )
    except yaml.YAMLError as exc:
        raise ScenarioError("scenario", source, f"a valid YAML file{_where(exc)}") from None


def load_yaml_text(text: str, source: str) -> Any:
    """Parse bounded YAML text (see check_yaml_events) into plain Python data."""
    check_yaml_events(text, source)
    try:
        return yaml.load(text, Loader=_LOADER)  # noqa: S506 - a safe loader
    except yaml.YAMLError as exc:
        raise ScenarioError("scenario", source, f"a valid YAML file{_where(exc)}") from None


def load_yaml_file(path: str | Path, *, max_bytes: int = MAX_FILE_BYTES) -> Any:
    """Read a YAML file of at most max_bytes (read no further) and parse it with the bounds."""
    path = Path(path)
    source = str(path)
    try:
        with open(path, "rb") as fh:
            raw = fh.read(max_bytes + 1)
    except OSError as exc:
        raise ScenarioError("scenario", source, f"a readable YAML file ({exc.strerror})") from None
    if len(raw) > max_bytes:
        raise ScenarioError("scenario", source, f"a YAML file of at most {max_bytes} bytes")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ScenarioError("scenario", source, "a valid YAML text file (UTF-8)") from None
    return load_yaml_text(text, source)
