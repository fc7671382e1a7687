"""Reading inputs and writing outputs so that nothing is ever lost.

An output path receives either the whole new file or nothing new at all:

- a regular file (or a new name) is written to a temporary file in the same folder, flushed to disk,
  and renamed onto the target only when the writer succeeded (POSIX rename is atomic); on any error,
  Ctrl-C or SIGTERM (:func:`ending_on_signals`), the temporary file is removed and the target is as
  it was;
- a symbolic link is followed: its final target is written that way, and the link stays a link;
- a character device, a FIFO or a socket (``/dev/null``, ``/dev/stdout``, a named pipe) is written
  through, never replaced by a regular file;
- a directory, a missing folder, a read-only place, a full disk, a path that is the same file as
  one of the command's inputs, or two outputs of one command that are the same file is an
  :class:`~tracker.exceptions.OutputError`: one line with the path and the reason.

A command's inputs are an :class:`Inputs`: declared before any work (the command line's
``tracker.cli.common.command_inputs`` lists them from the options and the configuration) and collected
as they are read (:func:`read_text`, :func:`note_input`, while :func:`collecting` is active). Every
output is checked against all of them, before any work (:func:`check_outputs`) and again when it is
opened (:func:`output_file`).
"""

import contextlib
import contextvars
import itertools
import os
from pathlib import Path
import signal
import stat
import tempfile
import threading

from tracker.exceptions import OutputError


def read_text(path, error, what):
    """Return the UTF-8 text of ``path``; an unreadable file raises ``error("PATH: cannot read WHAT: ...")``.

    The path is added to the active collection of inputs (:func:`collecting`), so that no output of
    the command can replace it.
    """
    note_input(path, what)
    try:
        with open(path, encoding="utf-8") as f:
            return f.read()
    except IsADirectoryError:
        raise error(f"{_shown(path)}: cannot read {what}: it is a directory") from None
    except OSError as exc:
        raise error(f"{_shown(path)}: cannot read {what}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise error(f"{_shown(path)}: not a UTF-8 text file") from None


def _resolved(target):
    """The path that will really be written: symbolic links followed (a dangling link: its target)."""
    return Path(os.path.realpath(target))


def _is_special(path):
    """True for an existing character device, block device, FIFO or socket."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return False
    return stat.S_ISCHR(mode) or stat.S_ISBLK(mode) or stat.S_ISFIFO(mode) or stat.S_ISSOCK(mode)


class Inputs:
    """The files one command reads, each with what it is (``--config``, ``earth_orientation.finals_file``).

    A command declares them before any work, from its options and its configuration, and every file
    read while the collection is active (:func:`collecting`) is added as it is read (:func:`read_text`,
    :func:`note_input`); every output is checked against all of them (:func:`check_output`).
    """

    def __init__(self, paths=()):
        self._paths = {}  # path -> (what, declared)
        for path in paths:
            self.add(path)

    def add(self, path, what=None, declared=True):
        """Add ``path`` (None, or a traversable that is not a file path: nothing) as ``what`` (``--config``).

        ``declared=False`` (a reader noting what it read): a declaration of the same path names it instead.
        """
        if path is None:
            return
        try:
            key = os.fspath(path)
        except TypeError:
            return
        known = self._paths.get(key)
        if key and (known is None or known[0] is None or (declared and not known[1])):
            self._paths[key] = (what, declared)

    def __iter__(self):
        """Yield ``(path, what)`` in the order they were added."""
        return iter([(path, what) for path, (what, _) in self._paths.items()])

    def __len__(self):
        return len(self._paths)


_COLLECTING = contextvars.ContextVar("tracker_inputs", default=None)


@contextlib.contextmanager
def collecting(inputs=None):
    """Make ``inputs`` (a new :class:`Inputs` when None) the collection of the files read from now on; yield it."""
    inputs = Inputs() if inputs is None else inputs
    token = _COLLECTING.set(inputs)
    try:
        yield inputs
    finally:
        _COLLECTING.reset(token)


def collected():
    """Return the active :class:`Inputs` collection (see :func:`collecting`), or None."""
    return _COLLECTING.get()


def note_input(path, what=None):
    """Add ``path`` to the active collection of inputs, if any: a reader calls this for each file it opens."""
    inputs = _COLLECTING.get()
    if inputs is not None:
        inputs.add(path, what, declared=False)


def _pairs(inputs):
    for item in inputs:
        yield item if isinstance(item, tuple) else (item, None)


def check_output(target, inputs=()):
    """Raise :class:`OutputError` now if ``target`` cannot be written, before any work is done.

    Refuses a directory, a missing folder, a folder without write permission, and a path that is
    the same file as any of ``inputs`` (paths, ``(path, what)`` pairs or an :class:`Inputs`) or of the
    active collection (:func:`collecting`); inputs that do not exist are ignored. A device, a FIFO or
    a socket is written through, never replaced, so nothing of it can be lost.
    """
    target = Path(target)
    real = _resolved(target)
    if _is_special(real):
        return
    active = _COLLECTING.get()
    for source, what in itertools.chain(_pairs(inputs), active if active is not None else ()):
        if source is None:
            continue
        same = False
        with contextlib.suppress(OSError, TypeError, ValueError):  # an input that does not exist: nothing to lose
            same = real.exists() and os.path.samefile(real, source)
        if same:
            raise OutputError(f"{_shown(target)}: is the same file as the input {_shown(source)}"
                              f"{f' ({what})' if what else ''}; choose another output path")
    if real.is_dir():
        raise OutputError(f"{_shown(target)}: cannot write: it is a directory")
    folder = real.parent
    if not folder.exists():
        raise OutputError(f"{_shown(target)}: cannot write: no such folder {_shown(folder)}")
    if not folder.is_dir():
        raise OutputError(f"{_shown(target)}: cannot write: {_shown(folder)} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputError(f"{_shown(target)}: cannot write: permission denied in {_shown(folder)}")


def check_outputs(outputs, inputs=()):
    """Check every ``(option, path)`` of ``outputs`` (None paths skipped) with :func:`check_output`, and that
    no two of them are the same file (``--out F --plot F``): one :class:`OutputError` naming both."""
    seen = []
    for option, path in outputs:
        if path is None:
            continue
        check_output(path, inputs)
        real = _resolved(path)
        if _is_special(real):
            continue
        for earlier_option, earlier, earlier_real in seen:
            same = earlier_real == real
            with contextlib.suppress(OSError):
                same = same or (real.exists() and earlier_real.exists() and os.path.samefile(real, earlier_real))
            if same:
                raise OutputError(f"{_shown(path)}: {option} is the same file as {earlier_option} {_shown(earlier)}; "
                                  "give each output its own path")
        seen.append((option, path, real))


def _shown(path):
    from tracker.text import shown

    return shown(os.fspath(path), 240)


class _Through:
    """A write-through stream onto a device or a pipe, which cannot seek: ``tell()`` counts what was written
    (writers of MCAP ask for offsets)."""

    def __init__(self, stream):
        self._stream = stream
        self._written = 0

    def write(self, data):
        count = self._stream.write(data)
        self._written += len(data)
        return count

    def tell(self):
        return self._written

    def flush(self):
        self._stream.flush()

    def writable(self):
        return True


def _reason(exc):
    return exc.strerror or str(exc)


@contextlib.contextmanager
def output_file(target, text=False, inputs=()):
    """Yield an open file that writes ``target`` all or nothing (see the module docstring).

    ``text=True`` yields a UTF-8 text file (newline ``""``, as :mod:`csv` wants). ``inputs`` are the
    command's inputs (:func:`check_output`; the active collection is always checked too). Errors of the
    output (opening, writing, flushing, renaming) become :class:`OutputError` naming ``target``.
    SIGINT and SIGTERM while the temporary file is made, renamed or removed take effect just after
    (:func:`ending_on_signals`), so that no temporary file is left behind.
    """
    check_output(target, inputs)
    real = _resolved(target)
    mode = "w" if text else "wb"
    options = {"encoding": "utf-8", "newline": ""} if text else {}
    if _is_special(real):
        try:
            stream = open(real, mode, **options)
        except OSError as exc:
            raise OutputError(f"{_shown(target)}: cannot write: {_reason(exc)}") from None
        try:
            with stream:
                yield _Through(stream)
        except OSError as exc:
            if exc.filename not in (None, str(real)):
                raise
            raise OutputError(f"{_shown(target)}: cannot write: {_reason(exc)}") from None
        return
    stream = temporary = None
    try:
        with _signals_deferred():
            try:
                handle, temporary = tempfile.mkstemp(prefix=f".{real.name}.", suffix=".partial", dir=real.parent)
            except OSError as exc:
                raise OutputError(f"{_shown(target)}: cannot write: {_reason(exc)}") from None
            try:
                stream = os.fdopen(handle, mode, **options)  # the stream owns the descriptor from here
            except BaseException:
                os.close(handle)
                raise
            try:
                previous = os.stat(real).st_mode & 0o7777
            except OSError:
                umask = os.umask(0)
                os.umask(umask)
                previous = 0o666 & ~umask  # mkstemp makes 0600; the result should be an ordinary file
            os.chmod(temporary, previous)
        with stream:
            yield stream
            stream.flush()
            os.fsync(stream.fileno())
        with _signals_deferred():
            os.replace(temporary, real)
            temporary = None
    except OSError as exc:
        partial = temporary
        _discard(stream, temporary)
        if exc.filename not in (None, partial, str(real)):
            raise
        raise OutputError(f"{_shown(target)}: cannot write: {_reason(exc)}") from None
    except BaseException:
        _discard(stream, temporary)
        raise


def _discard(stream, temporary):
    """Close and remove a temporary output (signals deferred: a second Ctrl-C must not leave it behind)."""
    with _signals_deferred():
        if stream is not None:
            with contextlib.suppress(OSError):
                stream.close()
        if temporary is not None:
            with contextlib.suppress(OSError):
                os.unlink(temporary)


def write_output(target, data, inputs=()):
    """Write ``data`` (bytes or str) to ``target`` with :func:`output_file`."""
    with output_file(target, text=isinstance(data, str), inputs=inputs) as stream:
        stream.write(data)


# --- signals ---------------------------------------------------------------------------------------

class Terminated(BaseException):
    """SIGTERM or SIGHUP arrived (under :func:`ending_on_signals`): unwinds like Ctrl-C; the command exits with
    128 + the signal (143, 129)."""

    def __init__(self, signum=signal.SIGTERM):
        super().__init__(signum)
        self.exit_status = 128 + int(signum)


#: what ends a command cleanly: Ctrl-C, a kill, and the terminal going away (an ssh session dropped)
ENDING_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name))


_DEFERRING = [0]  # depth of the sections (of the main thread) that take a signal only when they end
_PENDING = []  # signals that arrived during such a section


def _take(signum):
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    raise Terminated(signum)


def _on_signal(signum, frame):
    if _DEFERRING[0]:
        _PENDING.append(signum)
        return
    _take(signum)


@contextlib.contextmanager
def _signals_deferred():
    """A section of the main thread that a SIGINT or SIGTERM (under :func:`ending_on_signals`) does not cut:
    the signal takes effect when the section ends (the first one, if several came)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _DEFERRING[0] += 1
    try:
        yield
    finally:
        _DEFERRING[0] -= 1
        if not _DEFERRING[0] and _PENDING:
            signum = _PENDING[0]
            _PENDING.clear()
            _take(signum)  # the signal decides how the command ends, whatever else was under way


@contextlib.contextmanager
def ending_on_signals():
    """For the duration, SIGINT raises :class:`KeyboardInterrupt` and SIGTERM or SIGHUP :class:`Terminated`, so
    that every ``finally`` runs (temporary outputs are removed) — except inside the few steps of
    :func:`output_file` that create, rename or remove a temporary file, after which they take effect.
    Handlers are restored after; from a thread other than the main one, nothing is changed."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {signum: signal.signal(signum, _on_signal) for signum in ENDING_SIGNALS}
    try:
        yield
    finally:
        for signum, handler in previous.items():
            if handler is not None:
                signal.signal(signum, handler)
