"""CCSDS OEM XML (502.0-B-3 section 8; the NDM/XML schema's element names) to the raw records of
:mod:`tracker.sky.oem.parse`, each value with its line.

The ``<oem>`` message, or the one ``<oem>`` inside an ``<ndm>`` combined message; namespace prefixes
are ignored. Read with the standard library's expat, which gives each element's line; a DOCTYPE
(and so any entity) is refused. ``units`` attributes, when present, must be the OEM's (km, km/s,
km**2, ...).
"""

import xml.parsers.expat

from tracker.sky.oem.parse import (
    ACCELERATION_KEYS,
    COVARIANCE_KEYS,
    HEADER_KEYS,
    HEADER_REQUIRED,
    META_KEYS,
    META_REQUIRED,
    STATE_KEYS,
    EphemerisError,
    Field,
    RawCovariance,
    RawOem,
    RawSegment,
    parse_number,
)

XML_UNITS = {**{k: "km" for k in STATE_KEYS[:3]}, **{k: "km/s" for k in STATE_KEYS[3:]},
             **{k: "km/s**2" for k in ACCELERATION_KEYS},
             **{k: "km**2" if "DOT" not in k else "km**2/s" if k.count("DOT") == 1 else "km**2/s**2"
                for k in COVARIANCE_KEYS}}


class _Node:
    __slots__ = ("tag", "attrib", "line", "parts", "children")

    def __init__(self, tag, attrib, line):
        self.tag, self.attrib, self.line, self.parts, self.children = tag, attrib, line, [], []

    @property
    def text(self):
        return "".join(self.parts).strip()


def _local(name):
    return name.rpartition(":")[2]


def _xml_tree(text, path):
    parser = xml.parsers.expat.ParserCreate()
    stack, top = [], []

    def start(name, attrs):
        node = _Node(_local(name), {_local(k): v for k, v in attrs.items()} if attrs else {}, parser.CurrentLineNumber)
        (stack[-1].children if stack else top).append(node)
        stack.append(node)

    def end(name):
        stack.pop()

    def characters(data):
        if stack:
            stack[-1].parts.append(data)

    def doctype(*args):
        raise EphemerisError(f"{path}:{parser.CurrentLineNumber}: a DOCTYPE is not allowed in an OEM"
                             " (no entities are expanded)")

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.CharacterDataHandler = characters
    parser.StartDoctypeDeclHandler = doctype
    try:
        parser.Parse(text, True)
    except xml.parsers.expat.ExpatError as exc:
        reason = xml.parsers.expat.ErrorString(exc.code)
        raise EphemerisError(f"{path}:{exc.lineno}: not well-formed XML: {reason}") from None
    return top[0], text.count("\n") + 1


def parse_xml(text, path):
    """Return the :class:`~tracker.sky.oem.parse.RawOem` of an OEM's XML text."""
    def fail(node_or_line, message):
        line = node_or_line if isinstance(node_or_line, int) else node_or_line.line
        raise EphemerisError(f"{path}:{line}: {message}")

    root, last = _xml_tree(text, path)
    if root.tag == "ndm":
        messages = [c for c in root.children if c.tag == "oem"]
        if len(messages) != 1:
            fail(root, f"this reader takes an <ndm> holding exactly one <oem>, found {len(messages)}")
        root = messages[0]
    if root.tag != "oem":
        fail(root, f"the root element is <{root.tag}>, not <oem> (or <ndm>)")
    if root.attrib.get("id", "CCSDS_OEM_VERS") != "CCSDS_OEM_VERS":
        fail(root, f"<oem id={root.attrib['id']!r}>: expected id=\"CCSDS_OEM_VERS\"")
    if "version" not in root.attrib:
        fail(root, "<oem> has no version attribute")
    raw = RawOem(path, "XML", Field(root.attrib["version"], root.line), last_line=last)
    if "classification" in root.attrib:
        raw.header["CLASSIFICATION"] = Field(root.attrib["classification"], root.line)

    def children(node, expected):
        found = [c.tag for c in node.children]
        if found != list(expected):
            fail(node, f"<{node.tag}> holds {', '.join(f'<{t}>' for t in found) or 'nothing'};"
                       f" expected {', '.join(f'<{t}>' for t in expected)}")
        return node.children

    def keys(node, allowed, where, comments):
        values = {}
        for c in node.children:
            if c.tag == "COMMENT":
                comments.append(c.text)
                continue
            if c.tag not in allowed:
                fail(c, f"<{c.tag}> is not an OEM {where} element")
            if c.tag in values:
                fail(c, f"<{c.tag}> is repeated (first at line {values[c.tag].line})")
            if c.children:
                fail(c, f"<{c.tag}> holds elements; expected a value")
            if not c.text:
                fail(c, f"<{c.tag}> has no value")
            values[c.tag] = Field(c.text, c.line)
        return values

    def numbers(node, names):
        values = keys(node, names, f"<{node.tag}>", [])
        missing = [k for k in names if k not in values]
        if missing:
            fail(node, f"<{node.tag}> lacks {', '.join(f'<{k}>' for k in missing)}")
        out = []
        for k in names:
            units = next(c.attrib.get("units") for c in node.children if c.tag == k)
            if units is not None and units != XML_UNITS[k]:
                fail(values[k].line, f"<{k} units={units!r}>: an OEM gives it in {XML_UNITS[k]}")
            try:
                out.append(parse_number(values[k].value))
            except ValueError as exc:
                fail(values[k].line, f"<{k}>: {exc}")
        return out

    header, body = children(root, ("header", "body"))
    for key, value in keys(header, HEADER_KEYS[1:], "header", raw.comments).items():
        raw.header[key] = value
    missing = [k for k in HEADER_REQUIRED[1:] if k not in raw.header]
    if missing:
        fail(header, f"<header> lacks {', '.join(f'<{k}>' for k in missing)}")
    if not body.children:
        fail(body, "<body> holds no <segment>")
    for node in body.children:
        if node.tag != "segment":
            fail(node, f"<{node.tag}> in <body>: expected <segment>")
        metadata, data = children(node, ("metadata", "data"))
        segment = RawSegment(node.line, meta_end_line=metadata.line)
        segment.meta = keys(metadata, META_KEYS, "metadata", segment.comments)
        missing = [k for k in META_REQUIRED if k not in segment.meta]
        if missing:
            fail(metadata, f"<metadata> lacks {', '.join(f'<{k}>' for k in missing)}")
        for item in data.children:
            if item.tag == "COMMENT":
                segment.comments.append(item.text)
            elif item.tag == "stateVector":
                if segment.covariances:
                    fail(item, "<stateVector> after a <covarianceMatrix>: the states come first")
                names = STATE_KEYS + (ACCELERATION_KEYS if any(c.tag == "X_DDOT" for c in item.children) else ())
                row = numbers(_without(item, "EPOCH"), names)
                epoch = [c for c in item.children if c.tag == "EPOCH"]
                if len(epoch) != 1 or not epoch[0].text:
                    fail(item, "<stateVector> needs one <EPOCH>")
                if segment.rows and len(row) != len(segment.rows[0]):
                    fail(item, f"{len(row)} numbers, but the segment's first <stateVector> "
                               f"(line {segment.epochs[0].line}) has {len(segment.rows[0])}")
                segment.epochs.append(Field(epoch[0].text, epoch[0].line))
                segment.rows.append(row)
            elif item.tag == "covarianceMatrix":
                epoch = [c for c in item.children if c.tag == "EPOCH"]
                frame = [c for c in item.children if c.tag == "COV_REF_FRAME"]
                if len(epoch) != 1 or not epoch[0].text:
                    fail(item, "<covarianceMatrix> needs one <EPOCH>")
                if len(frame) > 1:
                    fail(frame[1], "<COV_REF_FRAME> is repeated")
                matrix = RawCovariance(item.line, Field(epoch[0].text, epoch[0].line),
                                       Field(frame[0].text, frame[0].line) if frame else None)
                matrix.values = numbers(_without(item, "EPOCH", "COV_REF_FRAME"), COVARIANCE_KEYS)
                segment.covariance_line = segment.covariance_line or item.line
                segment.covariances.append(matrix)
            else:
                fail(item, f"<{item.tag}> is not an OEM <data> element")
        if not segment.rows:
            fail(data, "<data> holds no <stateVector>")
        raw.segments.append(segment)
    return raw


def _without(node, *tags):
    copy = _Node(node.tag, node.attrib, node.line)
    copy.children = [c for c in node.children if c.tag not in tags]
    return copy
