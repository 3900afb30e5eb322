"""Every node of the graph and its full parameter schema, for checking whole params files before
anything starts. No rclpy: the schemas are the core packages' (plus the node-only parameters the
ROS adapters declare, which are defined beside the core schemas so this module stays
rclpy-free)."""

from __future__ import annotations

import re
import sys

from dualarm_msgs_util.params import yaml_text  # noqa: F401 - re-exported
from dualarm_msgs_util.names import (
    CONTROLLER_NODES,
    DISTURBANCE_NODE,
    GRIP_NODE,
    PLANT_NODE,
    TRAJECTORY_NODE,
)
from dualarm_msgs_util.robot import ROBOT_SCHEMA, TASK_SCHEMA


def graph_schemas() -> dict:
    """{node name: full schema} of every node a run may start; each package defines its node's."""
    from dualarm_fuzzy_control.params import CONTROLLER_NODE_SCHEMA, GRIP_NODE_SCHEMA
    from dualarm_hardware.effort_bridge import BRIDGE_NODE, EFFORT_BRIDGE_NODE_SCHEMA
    from dualarm_hardware.stamp_relay import RELAY_NODE, STAMP_RELAY_NODE_SCHEMA
    from dualarm_sim.disturbances import DISTURBANCE_NODE_SCHEMA
    from dualarm_sim.params import PLANT_NODE_SCHEMA
    from dualarm_trajectory.params import TRAJECTORY_NODE_SCHEMA

    out = {
        PLANT_NODE: PLANT_NODE_SCHEMA,
        TRAJECTORY_NODE: TRAJECTORY_NODE_SCHEMA,
        DISTURBANCE_NODE: DISTURBANCE_NODE_SCHEMA,
    }
    for n in CONTROLLER_NODES:
        out[n] = CONTROLLER_NODE_SCHEMA
    out[GRIP_NODE] = GRIP_NODE_SCHEMA
    # The hardware swap's bridge and stamp relay (docs/hardware.md).
    out[BRIDGE_NODE] = EFFORT_BRIDGE_NODE_SCHEMA
    out[RELAY_NODE] = STAMP_RELAY_NODE_SCHEMA
    # The controller manager: the four controllers and the reference in one node (it reads their
    # sections too; its own holds how it runs).
    from dualarm_hardware.controller_manager import CONTROLLER_MANAGER_NODE_SCHEMA, MANAGER_NODE

    out[MANAGER_NODE] = CONTROLLER_MANAGER_NODE_SCHEMA
    return out


# --- Markdown parameter tables of docs/interfaces.md
# -------------------------------------------------
# ``python -m dualarm_engine.schemas --markdown`` prints them; ``--update docs/interfaces.md``
# rewrites the generated blocks of the doc in place; tests/architecture/test_interfaces_doc.py
# keeps them equal.


def shared_groups() -> tuple:
    """Parameter groups the graph nodes share (``/**`` sections), as (key, schema) pairs."""
    return (("robot", ROBOT_SCHEMA), ("task", TASK_SCHEMA))


BEGIN_MARK = "<!-- BEGIN GENERATED parameters: {key} -->"
END_MARK = "<!-- END GENERATED parameters: {key} -->"
TABLE_HEADER = (
    "| parameter | type | default | range | description |\n| --- | --- | --- | --- | --- |"
)


#: Longest line of a generated block and longest description cell of a table (characters): a
#: longer description is cut at a clause boundary, the rest goes to a numbered note below the
#: table (tests/architecture/test_doc_lines.py holds every doc line to LINE_MAX).
LINE_MAX = 300
DESCRIPTION_CELL_MAX = 200
#: Width the notes below a table are wrapped to.
NOTE_WIDTH = 100
NOTE_MARK = " (continued in note {n})"
#: Where a description may be cut, best first: after a clause, then after a comma, then anywhere
#: between words; outside parentheses if at all possible. A cut leaves at least MIN_HEAD
#: characters in the cell.
CUT_AFTER = ((";", "."), (":", " --"), (",",), ("",))
MIN_HEAD = 30


def _cell(text: str) -> str:
    return " ".join(str(text).split()).replace("|", "\\|")


def _cut(text: str, limit: int) -> tuple[str, str]:
    """(head, tail) of ``text`` cut at a space so that ``head`` is at most ``limit`` characters,
    at the best clause boundary there is; ``head + " " + tail == text``."""
    spaces = [i for i in range(MIN_HEAD, min(limit, len(text) - 1) + 1) if text[i] == " "]
    depth = {i: text[:i].count("(") - text[:i].count(")") for i in spaces}
    for outside in (True, False):
        for marks in CUT_AFTER:
            cuts = [
                i
                for i in spaces
                if (depth[i] == 0 or not outside) and any(text[:i].endswith(m) for m in marks)
            ]
            if cuts:
                return text[: cuts[-1]], text[cuts[-1] + 1 :]
    raise ValueError(f"cannot cut {text[:40]!r}... into {limit} characters")


def _wrap(text: str, lead: str) -> list[str]:
    """``text`` as the lines of a list item starting with ``lead``, at most NOTE_WIDTH wide where
    the words allow; no continuation line starts with what markdown would read as a new block
    (a list marker, a heading, a quote, a table row)."""
    block_start = re.compile(r"^([-+*>#|]|\d+[.)])$")
    lines: list[list[str]] = [[]]
    width = len(lead)
    for word in text.split(" "):
        if lines[-1] and width + 1 + len(word) > NOTE_WIDTH:
            moved = []
            while block_start.match(word if not moved else moved[0]) and len(lines[-1]) > 1:
                moved.insert(0, lines[-1].pop())
            lines.append(moved)
            width = len(lead) + len(" ".join(moved))
        width += (1 if lines[-1] else 0) + len(word)
        lines[-1].append(word)
    indent = " " * len(lead)
    return [(lead if i == 0 else indent) + " ".join(ws) for i, ws in enumerate(lines)]


def param_rows(specs) -> str:
    """The markdown table of ``specs`` (header included), one row per parameter, in schema
    order; a description too long for its cell ends in "(continued in note N)", and the notes
    follow the table as a numbered list (``N. `name`, continued: ...``, wrapped)."""
    rows, notes = [TABLE_HEADER], []
    for s in specs:
        start = (
            f"| `{_cell(s.name)}` | {s.kind} | `{_cell(yaml_text(s.default))}` | "
            f"{_cell(s.range_text) or '-'} | "
        )
        desc = _cell(s.description)
        room = min(DESCRIPTION_CELL_MAX, LINE_MAX - len(start) - len(" |"))
        if len(desc) > room:
            head, tail = _cut(desc, room - len(NOTE_MARK.format(n=len(notes) + 1)))
            notes.append((s.name, tail))
            desc = head + NOTE_MARK.format(n=len(notes))
        rows.append(f"{start}{desc} |")
    if notes:
        rows.append("")
    for n, (name, tail) in enumerate(notes, 1):
        rows += _wrap(f"`{name}`, continued: {tail}", f"{n}. ")
    return "\n".join(rows)


def _split_shared(schema) -> tuple[tuple[str, ...], tuple]:
    """(keys of the shared groups ``schema`` holds entirely and unchanged, the rest in schema
    order)."""
    specs = {s.name: s for s in schema}
    included, taken = [], set()
    for key, group in shared_groups():
        if all(specs.get(g.name) == g for g in group):
            included.append(key)
            taken.update(g.name for g in group)
    return tuple(included), tuple(s for s in schema if s.name not in taken)


def markdown_blocks() -> dict[str, str]:
    """{block key: generated markdown block, markers included} of docs/interfaces.md, in doc order.

    Keys: ``shared:robot``, ``shared:task``, then one per group of nodes with the same parameters
    (node names separated by spaces, e.g. the four controllers share one block).
    """
    out: dict[str, str] = {}
    for key, group in shared_groups():
        k = f"shared:{key}"
        out[k] = "\n".join([BEGIN_MARK.format(key=k), param_rows(group), END_MARK.format(key=k)])
    groups: list[tuple[list[str], tuple, tuple]] = []
    for node, schema in graph_schemas().items():
        inc, own = _split_shared(schema)
        for nodes, g_inc, g_own in groups:
            if g_inc == inc and g_own == own:
                nodes.append(node)
                break
        else:
            groups.append(([node], inc, own))
    for nodes, inc, own in groups:
        k = " ".join(nodes)
        who = ", ".join(f"`{n}`" for n in nodes)
        if inc:
            links = " and ".join(f"[{g}](#{g}-parameters)" for g in inc)
            intro = (
                f"Parameters of {who}: every {links} parameter (shared, `/**`), "
                f"and these {len(own)}:"
            )
        else:
            intro = f"Parameters of {who} (no shared robot or task parameters), these {len(own)}:"
        out[k] = "\n".join(
            [BEGIN_MARK.format(key=k), intro, "", param_rows(own), END_MARK.format(key=k)]
        )
    return out


def markdown_tables() -> str:
    """Every generated block of docs/interfaces.md, separated by blank lines."""
    return "\n\n".join(markdown_blocks().values()) + "\n"


def update_markdown(text: str) -> str:
    """``text`` (docs/interfaces.md) with each generated block replaced by its current version.

    ValueError when a block is missing from ``text`` or ``text`` holds a block that is not
    generated
    any more (the sections around the tables are written by hand, so they must be added or removed
    by hand too)."""
    blocks = markdown_blocks()
    found = re.findall(r"<!-- BEGIN GENERATED parameters: (.+?) -->", text)
    if set(found) != set(blocks) or len(found) != len(blocks):
        raise ValueError(
            f"generated blocks in the text {found} != the blocks of the schemas {list(blocks)}"
        )
    for key, block in blocks.items():
        pat = re.compile(
            re.escape(BEGIN_MARK.format(key=key)) + r".*?" + re.escape(END_MARK.format(key=key)),
            re.S,
        )
        if not pat.search(text):
            raise ValueError(f"block {key!r}: no END marker")
        text = pat.sub(lambda _m, b=block: b, text, count=1)
    return text


def main(argv=None) -> int:
    import argparse
    from pathlib import Path

    p = argparse.ArgumentParser(
        prog="python -m dualarm_engine.schemas",
        description="Parameter tables of docs/interfaces.md, from graph_schemas().",
    )
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--markdown", action="store_true", help="print every generated block on stdout")
    g.add_argument(
        "--update",
        type=Path,
        metavar="FILE",
        help="rewrite the generated blocks of FILE (docs/interfaces.md) in place",
    )
    g.add_argument(
        "--check",
        type=Path,
        metavar="FILE",
        help="exit 1 when the generated blocks of FILE are not current",
    )
    a = p.parse_args(argv)
    if a.markdown:
        print(markdown_tables(), end="")
        return 0
    path = a.update or a.check
    text = path.read_text()
    try:
        new = update_markdown(text)
    except ValueError as exc:
        print(f"{path}: {exc}", file=sys.stderr)
        return 1
    if a.check:
        if new != text:
            print(
                f"{path}: parameter tables are out of date; run "
                f"python -m dualarm_engine.schemas --update {path}",
                file=sys.stderr,
            )
            return 1
        return 0
    if new != text:
        path.write_text(new)
        print(f"{path}: parameter tables updated")
    return 0


if __name__ == "__main__":
    sys.exit(main())
