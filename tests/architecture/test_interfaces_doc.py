"""docs/interfaces.md is the graph's interface contract; these tests keep it true. No rclpy needed.

* every topic of ``dualarm_msgs_util/names.py`` is in the topic table and has its subsection (rate,
  stamp, fields, semantics), in the table's order, and nothing else is there;
* each topic's QoS in the table is the profile of ``dualarm_msgs_util/qos.py`` it names, and the
  profile every ``create_publisher`` / ``create_subscription`` of the code uses for that topic (the
  sources are read with ``ast``, nothing is started); message types and publishers/subscribers too;
* the labelled layouts are listed with the labels of ``layouts.py``, in order;
* every parameter of every node in ``graph_schemas()`` is in that node's section with the schema's
  type, default, range and description (the markdown tables are parsed, not compared as text; a
  description cut into a cell and a note below the table is joined again);
* the documented command ``python -m dualarm_engine.schemas --markdown`` prints exactly the
  tables that are in the doc;
* the rejection reasons and exit codes in the doc are those of the code.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from dualarm_msgs_util import layouts, names
from dualarm_msgs_util.names import JOINT_NAMES
from layout import PACKAGES
from dualarm_engine import schemas as schemas_mod
from dualarm_engine.schemas import (
    graph_schemas,
    markdown_blocks,
    markdown_tables,
    update_markdown,
)

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "interfaces.md"
JOINT = "<joint>"

TOPIC_HEADER = ["topic", "type", "QoS", "publisher(s)", "subscriber(s)"]
#: The bullets of a topic's subsection ("* **Rate:** ..."): these always, Endpoints where needed.
TOPIC_KEYS = ("Rate", "Stamp", "Fields", "Semantics")
TOPIC_OPTIONAL_KEYS = ("Endpoints",)
REASON_HEADER = ["reason", "what is rejected", "where it is checked"]
EXIT_HEADER = ["code", "meaning"]
PARAM_HEADER = ["parameter", "type", "default", "range", "description"]


# ---- markdown
# ------------------------------------------------------------------------------------


def doc_text() -> str:
    return DOC.read_text()


def split_row(line: str) -> list[str]:
    body = line.strip()
    assert body.startswith("|") and body.endswith("|"), line
    return [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", body[1:-1])]


def tables(text: str) -> list[list[list[str]]]:
    """Every markdown table of ``text``: [header, row, ...] (the separator line dropped)."""
    out, cur = [], []
    for line in text.splitlines() + [""]:
        if line.lstrip().startswith("|"):
            cur.append(split_row(line))
        elif cur:
            assert len(cur) >= 2 and all(set(c) <= set("-: ") for c in cur[1]), (
                f"not a table: {cur[:2]}"
            )
            out.append([cur[0]] + cur[2:])
            cur = []
    return out


def table_with(text: str, header: list[str]) -> list[list[str]]:
    """The rows of the one table of ``text`` whose header is ``header``."""
    found = [t for t in tables(text) if t[0] == header]
    assert len(found) == 1, f"expected one table with header {header}, found {len(found)}"
    rows = found[0][1:]
    assert all(len(r) == len(header) for r in rows), f"ragged rows in table {header}"
    return rows


def code_spans(cell: str) -> list[str]:
    return re.findall(r"`([^`]*)`", cell)


def by_topic(rows: list[list[str]]) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for r in rows:
        spans = code_spans(r[0])
        assert len(spans) == 1, f"topic cell {r[0]!r} must hold one `topic`"
        assert spans[0] not in out, f"topic {spans[0]} listed twice"
        out[spans[0]] = r
    return out


def topic_sections(text: str) -> dict[str, dict[str, str]]:
    """{topic: {key: text}} of the per-topic subsections of section 2: a heading ``#### `topic```
    then bullets ``* **Key:** text`` (continuation lines, nested bullets included, joined), in doc
    order."""
    sec = text.split("\n## 2. Topics\n", 1)[1].split("\n## ", 1)[0]
    out: dict[str, dict[str, str]] = {}
    cur: dict[str, str] | None = None
    key = None
    for line in sec.splitlines():
        if line.startswith("#"):
            h = re.fullmatch(r"#### `([^`]+)`", line)
            cur, key = None, None
            if h:
                assert h[1] not in out, f"topic {h[1]}: two subsections"
                cur = out[h[1]] = {}
            continue
        if cur is None or not line.strip():
            continue
        m = re.fullmatch(r"\* \*\*(\w+):\*\*(.*)", line)
        if m:
            key = m[1]
            assert key not in cur, f"{list(out)[-1]}: {key} twice"
            cur[key] = m[2].strip()
        else:
            assert key is not None and line.startswith(" "), (
                f"{list(out)[-1]}: a line outside the bullets: {line!r}"
            )
            cur[key] += " " + line.strip()
    for topic, items in out.items():
        missing = set(TOPIC_KEYS) - set(items)
        extra = set(items) - set(TOPIC_KEYS) - set(TOPIC_OPTIONAL_KEYS)
        assert not missing and not extra, (
            f"{topic}: bullets {sorted(missing)} missing, {sorted(extra)} unknown"
        )
        assert all(items.values()), f"{topic}: an empty bullet"
    return out


def slug(heading: str) -> str:
    """GitHub's anchor of a heading."""
    s = heading.strip().lower()
    s = re.sub(r"[^\w\- ]", "", s)
    return s.replace(" ", "-")


# ---- the code, read with ast
# -----------------------------------------------------------------------


def graph_topics() -> set[str]:
    """Every topic of names.py: the *_TOPIC constants and the per-joint *_topic functions at
    <joint>."""
    out = {v for k, v in vars(names).items() if k.endswith("_TOPIC") and isinstance(v, str)}
    out |= {f(JOINT) for k, f in vars(names).items() if k.endswith("_topic") and callable(f)}
    return out


def template(topic: str) -> str:
    """A concrete per-joint topic as its <joint> template."""
    for j in JOINT_NAMES:
        topic = topic.replace(j, JOINT)
    return topic


def qos_profiles_from_source() -> dict[str, tuple[str, str, str, int]]:
    """{profile name: (history, reliability, durability, depth)} of qos.py, read with ast."""
    tree = ast.parse((ROOT / "dualarm_msgs_util" / "qos.py").read_text())
    consts: dict[str, int] = {}
    out = {}
    for node in tree.body:
        if not (
            isinstance(node, ast.Assign)
            and len(node.targets) == 1
            and isinstance(node.targets[0], ast.Name)
        ):
            continue
        name = node.targets[0].id
        v = node.value
        if isinstance(v, ast.Constant) and isinstance(v.value, int):
            consts[name] = v.value
        elif isinstance(v, ast.Call) and getattr(v.func, "id", None) == "QoSProfile":
            kw = {k.arg: k.value for k in v.keywords}
            assert set(kw) == {"history", "depth", "reliability", "durability"}, (
                f"{name}: {set(kw)}"
            )
            depth = kw["depth"]
            depth = depth.value if isinstance(depth, ast.Constant) else consts[depth.id]
            out[name] = (kw["history"].attr, kw["reliability"].attr, kw["durability"].attr, depth)
    assert out, "no QoSProfile found in qos.py"
    return out


def test_qos_source_reader_matches_rclpy():
    """The ast reading of qos.py is what rclpy builds (when rclpy is there, as in the venv)."""
    try:
        from dualarm_msgs_util import qos
    except ImportError:
        pytest.skip("rclpy not importable")
    for name, (hist, rel, dur, depth) in qos_profiles_from_source().items():
        p = getattr(qos, name)
        assert (p.history.name, p.reliability.name, p.durability.name, p.depth) == (
            hist,
            rel,
            dur,
            depth,
        ), name


class _Calls(ast.NodeVisitor):
    """create_publisher / create_subscription calls whose topic and QoS are named constants."""

    def __init__(self, path: Path):
        self.path = path
        self.imports: dict[str, str] = {}
        self.calls: list[dict] = []

    def visit_ImportFrom(self, node: ast.ImportFrom):
        if node.module and node.module.endswith(".msg"):
            for a in node.names:
                self.imports[a.asname or a.name] = f"{node.module.replace('.', '/')}/{a.name}"

    def _topic(self, e):
        if isinstance(e, ast.Name) and e.id.endswith("_TOPIC") and hasattr(names, e.id):
            return getattr(names, e.id)
        if isinstance(e, ast.Attribute) and e.attr.endswith("_TOPIC") and hasattr(names, e.attr):
            return getattr(names, e.attr)
        if isinstance(e, ast.Call):
            fn = e.func.id if isinstance(e.func, ast.Name) else getattr(e.func, "attr", "")
            if fn.endswith("_topic") and callable(getattr(names, fn, None)):
                return getattr(names, fn)(JOINT)
        return None

    @staticmethod
    def _qos(e):
        if isinstance(
            e, ast.IfExp
        ):  # a choice of profiles, e.g. LATEST_QOS if latest else DATA_QOS
            both = (_Calls._qos(e.body), _Calls._qos(e.orelse))
            return both if all(isinstance(b, str) for b in both) else None
        n = e.id if isinstance(e, ast.Name) else getattr(e, "attr", "")
        return n if n.endswith("_QOS") else None

    def visit_Call(self, node: ast.Call):
        self.generic_visit(node)
        kind = getattr(node.func, "attr", None)
        if kind not in ("create_publisher", "create_subscription"):
            return
        qos_pos = 2 if kind == "create_publisher" else 3
        args = list(node.args)
        kw = {k.arg: k.value for k in node.keywords}
        if len(args) < 2:
            return
        topic = self._topic(args[1])
        qos_e = args[qos_pos] if len(args) > qos_pos else kw.get("qos_profile")
        if topic is None or qos_e is None:
            return
        typ = args[0].id if isinstance(args[0], ast.Name) else None
        self.calls.append(
            {
                "file": self.path.name,
                "kind": kind,
                "topic": topic,
                "qos": self._qos(qos_e),
                "type": self.imports.get(typ) if typ else None,
                "line": node.lineno,
            }
        )


def code_endpoints() -> list[dict]:
    out = []
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            v = _Calls(path)
            v.visit(ast.parse(path.read_text()))
            out += v.calls
    return out


#: Topics of the graph whose publisher is not our code: a real robot's joint_state_broadcaster.
EXTERNAL_TOPICS = {names.HARDWARE_JOINT_STATES_TOPIC}

#: Which node a source file's endpoints belong to, as the doc's publisher/subscriber cells name it.
FILE_NODE = {
    "plant_node.py": "plant",
    "trajectory_node.py": "trajectory",
    "disturbance_node.py": "disturbance",
    "fuzzy_controller_node.py": "controller",
    "grip_controller_node.py": "grip_controller",
    "effort_bridge_node.py": "effort_bridge",
    "stamp_relay_node.py": "stamp_relay",
    "collector.py": "collector",
    "runtime.py": "every graph node",
}


# ---- topics
# ---------------------------------------------------------------------------------------


def test_every_topic_of_names_is_in_the_topic_tables():
    text = doc_text()
    want = graph_topics()
    assert len(want) >= 12
    table = list(by_topic(table_with(text, TOPIC_HEADER)))
    sections = list(topic_sections(text))
    for where, got in (("topic table", set(table)), ("topic subsections", set(sections))):
        assert got - want == set(), f"{where}: topics not in names.py: {sorted(got - want)}"
        assert want - got == set(), f"{where}: topics of names.py missing: {sorted(want - got)}"
    assert sections == table, "the topic subsections are not in the table's order"


QOS_CELL = re.compile(
    r"^(reliable|best effort), (volatile|transient local), keep_last (\d+) \(`(\w+)`\)$"
)
REL = {"reliable": "RELIABLE", "best effort": "BEST_EFFORT"}
DUR = {"volatile": "VOLATILE", "transient local": "TRANSIENT_LOCAL"}


def doc_qos() -> dict[str, tuple[str, str, str, int, str]]:
    """{topic: (history, reliability, durability, depth, profile name)} as the topic table states
    it."""
    out = {}
    for topic, row in by_topic(table_with(doc_text(), TOPIC_HEADER)).items():
        m = QOS_CELL.match(row[2])
        assert m, (
            f"{topic}: QoS cell {row[2]!r} is not 'reliability, durability, keep_last N "
            f"(`PROFILE`)'"
        )
        out[topic] = ("KEEP_LAST", REL[m[1]], DUR[m[2]], int(m[3]), m[4])
    return out


def test_topic_qos_equals_the_profile_in_qos_py():
    profiles = qos_profiles_from_source()
    for topic, (hist, rel, dur, depth, name) in doc_qos().items():
        assert name in profiles, f"{topic}: profile {name} is not in qos.py"
        assert (hist, rel, dur, depth) == profiles[name], (
            f"{topic}: doc says {rel}, {dur}, depth {depth}; qos.py {name} is {profiles[name]}"
        )


def test_topic_qos_and_type_equal_what_the_nodes_use():
    doc = doc_qos()
    rows = by_topic(table_with(doc_text(), TOPIC_HEADER))
    sections = topic_sections(doc_text())
    calls = code_endpoints()
    assert len(calls) >= 20, (
        f"only {len(calls)} endpoints found in the code; is the ast reader broken?"
    )
    for c in calls:
        where = f"{c['file']}:{c['line']} {c['kind']}({c['topic']})"
        assert c["topic"] in doc, f"{where}: topic not in the doc's table"
        if isinstance(c["qos"], tuple):
            # a reader choosing its profile: the doc's is one of them, the others are named in
            # the topic's row or subsection (e.g. a keep-last-1 reader of the newest state only)
            assert doc[c["topic"]][4] in c["qos"], (
                f"{where} uses {c['qos']}, the doc says {doc[c['topic']][4]}"
            )
            said = " ".join(rows[c["topic"]] + list(sections[c["topic"]].values()))
            for other in set(c["qos"]) - {doc[c["topic"]][4]}:
                assert f"`{other}`" in said, (
                    f"{where} may use {other}; the doc's row and subsection for {c['topic']} "
                    "do not say so"
                )
            continue
        assert c["qos"] == doc[c["topic"]][4], (
            f"{where} uses {c['qos']}, the doc says {doc[c['topic']][4]}"
        )
        if c["type"] is not None:
            assert rows[c["topic"]][1] == c["type"], (
                f"{where}: type {c['type']}, the doc says {rows[c['topic']][1]}"
            )
    published = {c["topic"] for c in calls if c["kind"] == "create_publisher"}
    assert published | EXTERNAL_TOPICS == set(doc), (
        f"topics without a publisher in the code: {sorted(set(doc) - published - EXTERNAL_TOPICS)}"
    )


def test_publishers_and_subscribers_are_documented():
    rows = by_topic(table_with(doc_text(), TOPIC_HEADER))
    for c in code_endpoints():
        node = FILE_NODE.get(c["file"])
        if node is None:
            continue
        col = 3 if c["kind"] == "create_publisher" else 4
        assert re.search(rf"(?<![A-Za-z]){re.escape(node)}", rows[c["topic"]][col]), (
            f"{c['file']}:{c['line']}: {node} {c['kind']} {c['topic']} but the doc's cell is "
            f"{rows[c['topic']][col]!r}"
        )


def test_recorder_topics_are_documented():
    """dualarm-record subscribes to every topic of the graph with the publishers' reliability and
    durability."""
    from dualarm_recording import bag as record_node

    rows = by_topic(table_with(doc_text(), TOPIC_HEADER))
    doc = doc_qos()
    kinds = {
        record_node.QOS_STATE: ("RELIABLE", "VOLATILE"),
        record_node.QOS_CLOCK: ("BEST_EFFORT", "VOLATILE"),
        record_node.QOS_EVENTS: ("RELIABLE", "TRANSIENT_LOCAL"),
    }
    recorded = set()
    for t in record_node.graph_topics():
        topic = template(names.relative_to(t.name, "/"))
        recorded.add(topic)
        assert topic in rows, f"the recorder records {t.name}, which the doc does not list"
        assert "recorder" in rows[topic][4], f"{topic}: recorder missing from the subscribers"
        assert rows[topic][1] == t.msgtype, (
            f"{topic}: recorder type {t.msgtype}, doc {rows[topic][1]}"
        )
        assert kinds[t.qos] == doc[topic][1:3], (
            f"{topic}: recorder QoS kind {t.qos}, doc {doc[topic][1:3]}"
        )
    skipped = set(record_node.NOT_RECORDED)
    assert recorded == set(rows) - skipped
    for topic in skipped:
        assert "recorder" not in rows[topic][4], f"{topic}: not recorded, but the doc says so"


LABELLED = {
    names.terms_topic(JOINT): layouts.TERMS_FIELDS,
    names.DISTURBANCE_COMPONENTS_TOPIC: layouts.DISTURBANCE_FIELDS,
    names.INTERACTION_TOPIC: layouts.INTERACTION_FIELDS,
    names.EFFORT_COMMANDS_TOPIC: layouts.EFFORT_COMMAND_FIELDS,
    names.GRIP_TERMS_TOPIC: layouts.GRIP_TERMS_FIELDS,
}


def test_labelled_layouts_are_listed_in_order():
    sections = topic_sections(doc_text())
    assert set(layouts.LAYOUTS.values()) == set(LABELLED.values()), (
        "a layout of layouts.py has no topic here"
    )
    for topic, fields in LABELLED.items():
        assert layouts.label(fields) in code_spans(sections[topic]["Fields"]), (
            f"{topic}: label {layouts.label(fields)!r} not in {sections[topic]['Fields']!r}"
        )


# ---- parameters
# ------------------------------------------------------------------------------------

BLOCK = re.compile(
    r"<!-- BEGIN GENERATED parameters: (.+?) -->\n(.*?)<!-- END GENERATED parameters: \1 -->", re.S
)


def doc_blocks() -> dict[str, str]:
    text = doc_text()
    found = [(m[1], m[0]) for m in BLOCK.finditer(text)]
    keys = [k for k, _ in found]
    assert len(keys) == len(set(keys)), f"a parameter block appears twice: {keys}"
    assert len(keys) == text.count("<!-- BEGIN GENERATED"), "a BEGIN marker without its END marker"
    return dict(found)


CONTINUED = re.compile(r"(.*) \(continued in note (\d+)\)")
NOTE = re.compile(r"(\d+)\. `(\w+)`, continued: (.*)")


def block_notes(block: str) -> dict[int, tuple[str, str]]:
    """{n: (parameter, text)} of the numbered notes below a block's table (``N. `name`,
    continued: text``, continuation lines indented and joined)."""
    notes: dict[int, list[str]] = {}
    cur = None
    for line in block.splitlines():
        m = NOTE.fullmatch(line)
        if m:
            cur = int(m[1])
            assert cur not in notes, f"note {cur} twice"
            notes[cur] = [m[2], m[3]]
        elif cur is not None and line.startswith(" ") and line.strip():
            notes[cur][1] += " " + line.strip()
        else:
            cur = None
    assert list(notes) == list(range(1, len(notes) + 1)), f"notes numbered {list(notes)}"
    return {n: (p, t.replace("\\|", "|")) for n, (p, t) in notes.items()}


def parse_block(block: str) -> tuple[list[str], dict[str, list[str]]]:
    """(shared groups the block's text links to, {parameter: [type, default, range,
    description]}); a description cell ending in "(continued in note N)" is joined with its
    note."""
    shared = re.findall(r"\[(\w+)\]\(#(\w+)-parameters\)", block)
    assert all(a == b for a, b in shared), shared
    rows = table_with(block, PARAM_HEADER)
    notes = block_notes(block)
    used: set[int] = set()
    params: dict[str, list[str]] = {}
    for r in rows:
        spans = code_spans(r[0])
        assert len(spans) == 1, r[0]
        assert spans[0] not in params, f"parameter {spans[0]} twice in one table"
        m = CONTINUED.fullmatch(r[4])
        if m:
            n = int(m[2])
            assert n in notes and n not in used, f"{spans[0]}: no note {n}, or it is taken"
            assert notes[n][0] == spans[0], f"note {n} is of {notes[n][0]}, not {spans[0]}"
            used.add(n)
            r = r[:4] + [f"{m[1]} {notes[n][1]}"]
        params[spans[0]] = r[1:]
    assert used == set(notes), f"notes no row continues in: {sorted(set(notes) - used)}"
    return [a for a, _ in shared], params


def same_typed(a, b) -> bool:
    """a == b with the same Python types (1 != 1.0 != True), lists element by element."""
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)):
        return (
            isinstance(a, (list, tuple))
            and isinstance(b, (list, tuple))
            and len(a) == len(b)
            and all(same_typed(x, y) for x, y in zip(a, b))
        )
    return type(a) is type(b) and a == b


def doc_params_of(node: str) -> dict[str, list[str]]:
    """The parameters the doc gives node ``node``: its own block plus the shared blocks it links
    to."""
    blocks = doc_blocks()
    mine = [k for k in blocks if not k.startswith("shared:") and node in k.split()]
    assert len(mine) == 1, f"node {node}: expected one parameter block, found {mine}"
    shared, params = parse_block(blocks[mine[0]])
    assert f"`{node}`" in blocks[mine[0]].split("\n\n")[0].split("-->", 1)[1], (
        f"block of {node} does not name it"
    )
    out = dict(params)
    for g in shared:
        _, gp = parse_block(blocks[f"shared:{g}"])
        dup = set(gp) & set(out)
        assert not dup, f"{node}: {sorted(dup)} both shared and its own"
        out.update(gp)
    return out


@pytest.mark.parametrize("node", list(graph_schemas()))
def test_every_parameter_is_documented_with_type_and_default(node):
    schema = graph_schemas()[node]
    doc = doc_params_of(node)
    want = [s.name for s in schema]
    assert set(doc) - set(want) == set(), (
        f"{node}: doc lists parameters it does not have: {sorted(set(doc) - set(want))}"
    )
    assert set(want) - set(doc) == set(), (
        f"{node}: parameters missing from the doc: {sorted(set(want) - set(doc))}"
    )
    for s in schema:
        kind, default, rng, desc = doc[s.name]
        assert kind == s.kind, f"{node}.{s.name}: doc type {kind}, schema {s.kind}"
        spans = code_spans(default)
        assert len(spans) == 1, f"{node}.{s.name}: default cell {default!r}"
        value = yaml.safe_load(spans[0])
        assert same_typed(value, s.default), (
            f"{node}.{s.name}: doc default {spans[0]!r}, schema {s.default!r}"
        )
        assert rng == (s.range_text or "-"), (
            f"{node}.{s.name}: doc range {rng!r}, schema {s.range_text!r}"
        )
        assert desc == " ".join(s.description.split()), (
            f"{node}.{s.name}: description differs from the schema's"
        )


def test_parameter_blocks_sit_in_their_node_sections():
    """A node's block follows the heading of its section; a shared block's anchor exists."""
    text = doc_text()
    headings = [(m.start(), m[1], m[2]) for m in re.finditer(r"^(#{2,4}) (.+)$", text, re.M)]
    anchors = {slug(h) for _, _, h in headings}
    for key in doc_blocks():
        start = text.index(f"<!-- BEGIN GENERATED parameters: {key} -->")
        heading = [h for pos, _, h in headings if pos < start][-1]
        if key.startswith("shared:"):
            assert slug(heading) == f"{key.split(':')[1]}-parameters", (
                f"block {key} under {heading!r}"
            )
            continue
        for node in key.split():
            assert (
                any(node in heading.replace(JOINT, j) for j in JOINT_NAMES) or node in heading
            ), f"block of {node} is under the heading {heading!r}"
    for m in re.finditer(r"\]\(#([\w-]+)\)", text):
        assert m[1] in anchors, f"link to #{m[1]}: no such heading"


def test_doc_tables_equal_the_generated_ones():
    blocks = doc_blocks()
    gen = markdown_blocks()
    assert list(blocks) == list(gen), (
        "blocks differ or are out of order; run "
        "python -m dualarm_engine.schemas --update docs/interfaces.md"
    )
    for k in gen:
        assert blocks[k] == gen[k], (
            f"block {k} is out of date; run python -m dualarm_engine.schemas "
            "--update docs/interfaces.md"
        )
    assert update_markdown(doc_text()) == doc_text()


def test_regenerate_command_prints_the_doc_tables():
    """The command the doc names prints exactly the doc's blocks."""
    text = doc_text()
    assert "python -m dualarm_engine.schemas --markdown" in text
    out = subprocess.run(
        [sys.executable, "-m", "dualarm_engine.schemas", "--markdown"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout == markdown_tables()
    printed = [m[0] for m in BLOCK.finditer(out.stdout)]
    assert printed == list(doc_blocks().values())


def test_check_and_update_commands(tmp_path):
    stale = tmp_path / "interfaces.md"
    first = next(iter(markdown_blocks()))
    text = doc_text()
    begin = f"<!-- BEGIN GENERATED parameters: {first} -->"
    stale.write_text(text.replace(begin, begin + "\n| stale |", 1))
    run = lambda *a: subprocess.run(
        [sys.executable, "-m", "dualarm_engine.schemas", *a],
        cwd=ROOT,  # noqa: E731
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run("--check", str(stale)).returncode == 1
    assert run("--update", str(stale)).returncode == 0
    assert stale.read_text() == text
    assert run("--check", str(DOC)).returncode == 0


def test_yaml_text_reads_back_typed():
    for v in (
        1e-06,
        0.001,
        10.0,
        -0.3,
        2.827433388230814,
        0,
        201,
        True,
        False,
        "paper",
        "",
        "true",
        "1.5",
        "On",
        "a: b",
        " x",
        "#c",
        "NULL",
        "pi_pd",
        "arm1_joint1",
        "x.y/z",
        [1.0, 2.0],
        ["a", "b"],
        [True],
    ):
        assert same_typed(yaml.safe_load(schemas_mod.yaml_text(v)), v), v


# ---- malformed messages, exit codes
# ----------------------------------------------------------------


def code_rejection_reasons() -> set[str]:
    """The first argument of every MessageError(...) in the packages."""
    out = set()
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                if (
                    isinstance(node, ast.Call)
                    and getattr(node.func, "id", None) == "MessageError"
                    and node.args
                    and isinstance(node.args[0], ast.Constant)
                ):
                    out.add(node.args[0].value)
    return out


def test_rejection_reasons_are_those_of_the_code():
    rows = table_with(doc_text(), REASON_HEADER)
    doc = [code_spans(r[0])[0] for r in rows]
    assert len(doc) == len(set(doc))
    assert set(doc) == code_rejection_reasons()


def _int_constants(path: Path) -> dict[str, int]:
    out = {}
    for node in ast.parse(path.read_text()).body:
        if (
            isinstance(node, ast.Assign)
            and len(node.targets) == 1
            and isinstance(node.targets[0], ast.Name)
            and isinstance(node.value, ast.Constant)
            and isinstance(node.value.value, int)
        ):
            out[node.targets[0].id] = node.value.value
    return out


def test_exit_codes_are_those_of_the_code():
    consts = {
        **_int_constants(ROOT / "dualarm_msgs_util" / "runtime.py"),
        **_int_constants(ROOT / "dualarm_msgs_util" / "ros_params.py"),
    }
    codes = {consts[k] for k in ("EXIT_OK", "EXIT_ERROR", "EXIT_BAD_PARAMS", "EXIT_RUN_FAILED")}
    rows = table_with(doc_text(), EXIT_HEADER)
    assert {int(r[0]) for r in rows} == codes
    meaning = {int(r[0]): r[1] for r in rows}
    assert "bad parameters" in meaning[consts["EXIT_BAD_PARAMS"]]
    assert "lockstep timeout" in meaning[consts["EXIT_RUN_FAILED"]]
    assert "unexpected exception" in meaning[consts["EXIT_ERROR"]]
