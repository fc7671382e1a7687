"""tracker's own protobuf messages, built in code from the channel declarations; their MCAP schemas; ``tracker.proto``.

A :class:`Message` declares one of tracker's messages once: its layout (:class:`~tracker.record.jsonlayout.Field`
list, the same as the JSON encoding's), the per-recording constants and their docs. From it come the JSON
Schema (:func:`tracker.record.channels.layout_schema`), the protobuf descriptor (:func:`message_proto`), the
vectorised encoder and decoder (:mod:`tracker.record.protobuf.wire`) and the text of ``tracker.proto``
(:func:`proto_text`); a new channel is one declaration in :data:`tracker.record.messages.MESSAGES`.

The protobuf form of a field (proto3; field numbers are the layout's order from 1, then the constants, so
a field is only ever *added at the end*: ``tests/test_protobuf.py`` compiles the shipped ``tracker.proto``
with protoc and compares it with the descriptors built here, so a renumbering cannot pass unnoticed):

=========================  ====================================================================
layout field               protobuf
=========================  ====================================================================
float                      ``double`` (``repeated double``, packed, for an array)
int                        ``sfixed32`` (fixed width: the rows keep one layout)
bool                       ``bool``
enum (``choices``)         an enum of the field's name in CamelCase, values the choices in order
constant float / int / str ``double`` / ``sfixed64`` / ``string``
=========================  ====================================================================

The encoder writes every field, default values included (proto3 parsers accept them: the protobuf
encoding guide, "Default values"), so that every row of a recording has the same length and layout.
"""

from dataclasses import dataclass, field

PACKAGE = "tracker"
FILE_NAME = "tracker.proto"


@dataclass(frozen=True)
class Message:
    """One of tracker's messages: ``name`` (``tracker.HexapodLegs``), its ``fields`` (a Layout's, in order),
    its ``constants`` (``{name: "float" | "int" | "str"}``: the same in every message of a recording),
    ``docs`` (``{member: text}``) and ``summary`` (what one message is, for ``tracker.proto``)."""

    name: str
    fields: tuple
    constants: dict = field(default_factory=dict)
    docs: dict = field(default_factory=dict)
    summary: str = ""

    @property
    def short_name(self):
        return self.name.rsplit(".", 1)[-1]

    def numbers(self):
        """``{member: field number}``: the layout's fields from 1 in order, then the constants."""
        names = [f.name for f in self.fields] + list(self.constants)
        return {name: k + 1 for k, name in enumerate(names)}


def enum_name(field_name):
    """The enum type of an enum field: ``phase`` -> ``Phase``."""
    return "".join(part.capitalize() for part in field_name.split("_"))


def message_proto(message):
    """Return the ``descriptor_pb2.DescriptorProto`` of a :class:`Message` (enums nested in it)."""
    from google.protobuf import descriptor_pb2 as pb

    F = pb.FieldDescriptorProto
    kinds = {"float": F.TYPE_DOUBLE, "int": F.TYPE_SFIXED32, "bool": F.TYPE_BOOL, "enum": F.TYPE_ENUM}
    constant_kinds = {"float": F.TYPE_DOUBLE, "int": F.TYPE_SFIXED64, "str": F.TYPE_STRING}
    proto = pb.DescriptorProto(name=message.short_name)
    numbers = message.numbers()
    # protobuf scopes enum values like C++: beside the enum, in the message, so they must be unique there
    symbols = [f.name for f in message.fields] + list(message.constants)
    symbols += [c for f in message.fields if f.kind == "enum" for c in f.choices]
    if len(set(symbols)) != len(symbols):
        twice = sorted({s for s in symbols if symbols.count(s) > 1})
        raise ValueError(f"{message.name}: {twice[0]!r} names two fields or enum values (protobuf scopes enum values "
                         "in the message)")
    for f in message.fields:
        entry = proto.field.add(name=f.name, number=numbers[f.name], type=kinds[f.kind],
                                label=F.LABEL_REPEATED if f.size else F.LABEL_OPTIONAL, json_name=_json_name(f.name))
        if f.kind == "enum":
            enum = proto.enum_type.add(name=enum_name(f.name))
            for k, choice in enumerate(f.choices):
                enum.value.add(name=choice, number=k)
            entry.type_name = f".{message.name}.{enum.name}"
    for name, kind in message.constants.items():
        proto.field.add(name=name, number=numbers[name], type=constant_kinds[kind], label=F.LABEL_OPTIONAL,
                        json_name=_json_name(name))
    return proto


def _json_name(name):
    """protoc's ``json_name`` of a field: lowerCamelCase (descriptor.proto, FieldDescriptorProto.json_name)."""
    head, *rest = name.split("_")
    return head + "".join(part[:1].upper() + part[1:] for part in rest)


def file_proto(messages):
    """Return the ``FileDescriptorProto`` of ``tracker.proto``: every :class:`Message` of ``messages``."""
    from google.protobuf import descriptor_pb2 as pb

    proto = pb.FileDescriptorProto(name=FILE_NAME, package=PACKAGE, syntax="proto3")
    for message in messages:
        proto.message_type.append(message_proto(message))
    return proto


def schema_bytes(messages):
    """Return the MCAP ``protobuf`` schema data of tracker's messages: a serialized ``FileDescriptorSet``
    holding ``tracker.proto`` (it depends on no other file)."""
    from google.protobuf import descriptor_pb2 as pb

    return pb.FileDescriptorSet(file=[file_proto(messages)]).SerializeToString(deterministic=True)


def foxglove_schema_bytes(name):
    """Return the MCAP ``protobuf`` schema data of Foxglove's message ``name`` (``foxglove.SceneUpdate``): a
    serialized ``FileDescriptorSet`` of its file and every file it depends on, dependencies first, from the
    compiled descriptors of the ``foxglove-schemas-protobuf`` package."""
    from google.protobuf import descriptor_pb2 as pb

    descriptor = foxglove_class(name).DESCRIPTOR
    files, seen = [], set()

    def add(file):
        if file.name in seen:
            return
        seen.add(file.name)
        for dependency in file.dependencies:
            add(dependency)
        proto = pb.FileDescriptorProto()
        file.CopyToProto(proto)
        files.append(proto)

    add(descriptor.file)
    return pb.FileDescriptorSet(file=files).SerializeToString(deterministic=True)


def foxglove_class(name):
    """The message class of Foxglove's ``name`` (``foxglove.Log`` -> ``foxglove_schemas_protobuf.Log_pb2.Log``)."""
    from importlib import import_module

    short = name.split(".", 1)[-1]
    try:
        return getattr(import_module(f"foxglove_schemas_protobuf.{short}_pb2"), short)
    except (ImportError, AttributeError):
        raise ValueError(f"{name}: not one of Foxglove's protobuf schemas (foxglove-schemas-protobuf)") from None


def message_classes(schema_data):
    """Return ``{full name: message class}`` of every message of a serialized ``FileDescriptorSet`` (a
    recording's schema), built in a pool of its own. Raises ValueError when it is not a complete set."""
    from google.protobuf import descriptor_pb2 as pb
    from google.protobuf import descriptor_pool, message_factory
    from google.protobuf.message import DecodeError

    try:
        files = pb.FileDescriptorSet.FromString(bytes(schema_data)).file
    except (DecodeError, RecursionError) as exc:
        raise ValueError(f"the schema is not a FileDescriptorSet ({exc})") from None
    pool = descriptor_pool.DescriptorPool()
    try:
        for file in files:
            pool.Add(file)
        classes = {}
        for file in files:
            described = pool.FindFileByName(file.name)
            for message in described.message_types_by_name.values():
                classes[message.full_name] = message_factory.GetMessageClass(message)
    except (TypeError, KeyError, ValueError, RecursionError) as exc:
        raise ValueError(f"the schema's FileDescriptorSet does not build ({type(exc).__name__}: {exc})") from None
    return classes


def proto_text(messages):
    """Return ``tracker.proto``: the messages as protobuf text, with the docs as comments (the descriptors
    built here compile from it; ``python -m tracker.record.protobuf.descriptors`` prints it)."""
    types = {"float": "double", "int": "sfixed32", "bool": "bool"}
    constant_types = {"float": "double", "int": "sfixed64", "str": "string"}
    lines = ["// tracker's own messages (generated by `python -m tracker.record.protobuf.descriptors`; the recording's",
             "// schemas are these, built in code: tests/test_protobuf.py compiles this file and compares).",
             "// Units are in the field names (SI inside tracker; mm, deg, urad at the recording's edge).",
             "// Every field is written in every message, zeros included, so the rows of a channel have one layout.",
             "", 'syntax = "proto3";', "", f"package {PACKAGE};"]
    for message in messages:
        numbers = message.numbers()
        lines += ["", *_comment(message.summary, ""), f"message {message.short_name} {{"]
        for f in message.fields:
            if f.kind == "enum":
                values = " ".join(f"{choice} = {k};" for k, choice in enumerate(f.choices))
                lines.append(f"  enum {enum_name(f.name)} {{ {values} }}")
        for f in message.fields:
            lines += _comment(message.docs.get(f.name, ""), "  ")
            kind = enum_name(f.name) if f.kind == "enum" else types[f.kind]
            lines.append(f"  {'repeated ' if f.size else ''}{kind} {f.name} = {numbers[f.name]};"
                         + (f"  // {f.size} values" if f.size else ""))
        if message.constants:
            lines.append("  // the same in every message of a recording")
        for name, kind in message.constants.items():
            lines += _comment(message.docs.get(name, ""), "  ")
            lines.append(f"  {constant_types[kind]} {name} = {numbers[name]};")
        lines.append("}")
    return "\n".join(lines) + "\n"


def _comment(text, indent, width=110):
    """``text`` as ``//`` comment lines of at most ``width`` characters."""
    out, line = [], ""
    for word in text.split():
        if line and len(indent) + 3 + len(line) + 1 + len(word) > width:
            out.append(f"{indent}// {line}")
            line = word
        else:
            line = f"{line} {word}".strip()
    if line:
        out.append(f"{indent}// {line}")
    return out


def shipped_proto_text():
    """The text of the ``tracker.proto`` shipped beside this module."""
    from importlib import resources

    return resources.files("tracker.record.protobuf").joinpath(FILE_NAME).read_text()


if __name__ == "__main__":  # pragma: no cover - the way to regenerate tracker.proto
    from tracker.record.messages import MESSAGES

    print(proto_text(MESSAGES.values()), end="")
