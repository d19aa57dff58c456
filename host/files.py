"""Files the tools write: atomically, and with the permissions the user's
umask gives a new file (not tempfile's private 0600).

    with atomic_open(path, "wb") as fh:     # a reader sees the old file or the whole new one
        fh.write(data)
"""

import contextlib
import os
import tempfile


def umask_mode(base=0o666):
    """Mode a new file gets from `open()` under the current umask."""
    mask = os.umask(0)
    os.umask(mask)
    return base & ~mask


def give_umask_mode(fd):
    """chmod the open file `fd` (a mkstemp file) to the umask's mode."""
    os.fchmod(fd, umask_mode())


@contextlib.contextmanager
def atomic_open(path, mode="wb", fsync=True):
    """Temp file in the same folder, then fsync and os.replace onto `path`;
    removed on any error (the old file stays). Mode of the result: the umask's."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".%s." % os.path.basename(path), suffix=".tmp", dir=folder)
    try:
        give_umask_mode(fd)
        with os.fdopen(fd, mode) as fh:
            yield fh
            fh.flush()
            if fsync:
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
