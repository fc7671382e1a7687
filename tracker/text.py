"""Text from inputs, made safe to show: control characters escaped, long values cut.

A TLE name, a station name, a configuration key, an OEM object name or a path can hold any character,
ESC and BEL included: printed raw, ``o\\x1b]0;pwned\\x07`` retitles the operator's terminal, and
other sequences move the cursor, rewrite lines or write the clipboard. The command line therefore
writes every line of stdout and stderr through a :class:`TerminalStream` (installed once, by
:func:`terminal_streams`), which shows each control character as its escape (``\\x1b``, ``\\x07``,
``\\r``, ``\\u202e``) and keeps only the line feed and the tab, which are the text's own layout. A
line feed *inside* a value cannot be told from the layout by the stream alone, so the places where
values enter (the arguments, the names read from files) register the ones that hold a line break with
:func:`note_values`, and the stream escapes those values whole. The progress bar's carriage return
is written with :meth:`TerminalStream.write_control`, the one way past the escaping. ``--json`` is
unaffected: :func:`json.dumps` writes ASCII with every control character already escaped.

:func:`shown` is the form of a value quoted in a message: every control character escaped, line
feed included, and a long value cut in the middle, saying how long it was (a configuration with a
10⁶-element array is refused in one short line, not 5 MB of echo). :func:`metadata_text` is the form
written into MCAP metadata (escaped, still readable in Foxglove).
"""

import contextlib
import io
import re
import reprlib
import sys

# C0 controls but the tab and the line feed, DEL, C1 controls (0x9b is a one-byte CSI on some terminals),
# and the invisible characters that reorder or break what is shown: the Arabic letter mark, LRM/RLM, the
# line and paragraph separators, the bidirectional embeddings, overrides and isolates ("Trojan source").
_CONTROLS = "\x00-\x08\x0b-\x1f\x7f-\x9f\u061c\u200e\u200f\u2028-\u202e\u2066-\u2069"
CONTROL = re.compile(f"[{_CONTROLS}]")
CONTROL_OR_LAYOUT = re.compile(f"[{_CONTROLS}\t\n]")
_BREAK = re.compile(r"[\n\x0b\x0c\r\x1c-\x1e\x85\u2028\u2029]")

VALUE_LIMIT = 80  # characters of a value quoted in a message
LINE_LIMIT = 2000  # characters of a line on stderr (a message), whatever it quotes


def _escape_one(match):
    return repr(match.group())[1:-1]  # '\x1b', '\n', '\u202e'


def escape(text, keep_layout=False):
    """Return ``text`` with every control character shown as its escape (``\\x1b``, ``\\n``, ``\\u202e``).

    ``keep_layout=True`` keeps line feeds and tabs (text laid out in lines). Backslashes are kept as
    they are: the result is for reading, not for parsing back.

    >>> escape("o\\x1b]0;pwned\\x07.mcap")
    'o\\\\x1b]0;pwned\\\\x07.mcap'
    >>> escape("a\\tb\\nc", keep_layout=True)
    'a\\tb\\nc'
    """
    return (CONTROL if keep_layout else CONTROL_OR_LAYOUT).sub(_escape_one, text)


def cut(text, limit=VALUE_LIMIT):
    """Return ``text`` whole, or cut in the middle when longer than ``limit`` characters, saying so.

    >>> cut("x" * 5_000_000, 20)
    'xxxxxxxxxxxxx ... (5,000,000 characters) ... xxxxxxx'
    """
    if len(text) <= limit:
        return text
    head = max(1, (limit * 2) // 3)
    tail = max(1, limit - head)
    return f"{text[:head]} ... ({len(text):,} characters) ... {text[-tail:]}"


_REPR = reprlib.Repr()  # a repr that stops early: never the whole of a 10^6-element list
for _name, _limit in {"maxlevel": 3, "maxtuple": 8, "maxlist": 8, "maxarray": 8, "maxdict": 6, "maxset": 8,
                      "maxfrozenset": 8, "maxdeque": 8, "maxstring": VALUE_LIMIT, "maxlong": 40,
                      "maxother": VALUE_LIMIT}.items():
    setattr(_REPR, _name, _limit)


def shown(value, limit=VALUE_LIMIT, quote=False):
    """Return ``value`` as quoted in a message: a string escaped and cut (:func:`cut`; in quotes with
    ``quote=True``, as ``repr`` would), anything else its ``repr`` cut the same way, a long list or table
    with its length (built without the whole ``repr``).

    >>> shown("ke\\x1by")
    'ke\\\\x1by'
    >>> shown(list(range(1_000_000)))
    '[0, 1, 2, 3, 4, 5, 6, 7, ...] (1,000,000 elements)'
    """
    if isinstance(value, str):
        text = cut(escape(value), limit)
        return f"'{text}'" if quote else text
    text = escape(_REPR.repr(value))
    try:
        count = len(value)
    except TypeError:
        count = None
    if count is not None and count > 8 and isinstance(value, (list, tuple, dict, set, frozenset)):
        text += f" ({count:,} elements)"
    return cut(text, limit + 40)


def metadata_text(text):
    """Return ``text`` as written into MCAP metadata: control characters escaped, line feeds and tabs kept
    (a TLE's three lines stay three lines), so that ``mcap info`` and Foxglove show it and cannot be
    steered by it."""
    return escape(text, keep_layout=True)


class TerminalStream(io.TextIOBase):
    """A text stream that writes through to ``stream`` with every control character escaped (see the module
    docstring): line feeds and tabs are kept, values registered with :func:`note_values` are escaped whole,
    and lines longer than ``line_limit`` characters (None: any length) are cut in the middle."""

    def __init__(self, stream, values, line_limit=None):
        super().__init__()
        self._stream = stream
        self._values = values  # a set shared with note_values, values that hold a line break
        self._line_limit = line_limit

    def write(self, text):
        shown_text = self.escaped(text)
        try:
            self._stream.write(shown_text)
        except UnicodeEncodeError:  # a terminal that cannot show a character: its escape instead
            encoding = getattr(self._stream, "encoding", None) or "ascii"
            self._stream.write(shown_text.encode(encoding, "backslashreplace").decode(encoding))
        return len(text)

    def escaped(self, text):
        """Return ``text`` as this stream writes it."""
        text = str(text)
        for value in sorted((v for v in self._values if v in text), key=len, reverse=True):
            text = text.replace(value, escape(value))
        text = escape(text, keep_layout=True)
        if self._line_limit is not None and len(text) > self._line_limit:
            # the cut's own " ... (N characters) ... " (at most 40 characters) counts towards the limit
            text = "\n".join(line if len(line) <= self._line_limit else cut(line, self._line_limit - 40)
                             for line in text.split("\n"))
        return text

    def write_control(self, text):
        """Write ``text`` as it is: the terminal's own controls (the progress bar's carriage return)."""
        self._stream.write(text)

    def flush(self):
        self._stream.flush()

    def isatty(self):
        return self._stream.isatty()

    def fileno(self):
        return self._stream.fileno()

    def writable(self):
        return True

    @property
    def encoding(self):
        return getattr(self._stream, "encoding", "utf-8")

    @property
    def errors(self):
        return getattr(self._stream, "errors", "strict")


_VALUES = []  # the stack of value sets of the installed terminal streams (the innermost last)


def note_values(*values):
    """Register values from inputs (arguments, names read from files) whose line breaks must be shown escaped
    by the installed :class:`TerminalStream` (a value without a line break needs nothing: the stream
    escapes every other control character anyway). Outside :func:`terminal_streams`: nothing."""
    if not _VALUES:
        return
    for value in values:
        if isinstance(value, str) and _BREAK.search(value.strip()):
            _VALUES[-1].add(value)


def escape_values(text):
    """Return ``text`` with the registered values in it escaped whole (for text that is split into lines
    before it is written, like a multi-line error)."""
    for value in sorted((v for v in (_VALUES[-1] if _VALUES else ()) if v in text), key=len, reverse=True):
        text = text.replace(value, escape(value))
    return text


def write_control(stream, text):
    """Write the terminal controls ``text`` to ``stream``, past a :class:`TerminalStream`'s escaping."""
    getattr(stream, "write_control", stream.write)(text)


@contextlib.contextmanager
def terminal_streams(values=()):
    """Replace ``sys.stdout`` and ``sys.stderr`` by :class:`TerminalStream` wrappers for the duration (stderr's
    lines cut at :data:`LINE_LIMIT` characters); ``values`` are registered with :func:`note_values`."""
    registered = set()
    _VALUES.append(registered)
    note_values(*values)
    saved = sys.stdout, sys.stderr
    sys.stdout = TerminalStream(saved[0], registered)
    sys.stderr = TerminalStream(saved[1], registered, LINE_LIMIT)
    try:
        yield
    finally:
        with contextlib.suppress(Exception):
            sys.stdout.flush()
            sys.stderr.flush()
        sys.stdout, sys.stderr = saved
        _VALUES.pop()
