"""Write a file so that the target path holds either the whole new file or nothing new at all."""

import contextlib
import os
from pathlib import Path
import tempfile


@contextlib.contextmanager
def atomic_path(target):
    """Yield a temporary path beside ``target``; rename it onto ``target`` only if the block succeeds.

    On any exception (including KeyboardInterrupt) the temporary file is removed and ``target`` is
    left as it was. The temporary file is in the same folder, so the rename is atomic on POSIX.
    """
    target = Path(target)
    folder = target.parent if str(target.parent) else Path(".")
    handle, temporary = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".partial", dir=folder)
    os.close(handle)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(temporary, 0o666 & ~umask)  # mkstemp makes 0600; the result should be an ordinary file
    try:
        yield Path(temporary)
        os.replace(temporary, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(temporary)
        raise
