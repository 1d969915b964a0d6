"""Writing a file so that a crash never leaves a half-written target or debris beside it (used by :func:`cortexdev.io.save`).

The bytes go to a temporary file in the target's directory (named
``.NAME.PID.HEX.tmp``), which is flushed, fsynced and renamed over the
target; the directory is fsynced after the rename. An existing target keeps
its permissions, a symbolic link is written through to the file it names,
and a temporary left by a save whose process has ended is removed.
"""

from __future__ import annotations

import contextlib
import os
import re
import secrets
import stat

__all__ = ["write_atomic"]


def write_atomic(path: str, data: bytes) -> None:
    target = os.path.realpath(path)  # through a symbolic link, to the file it names
    directory, name = os.path.split(target)
    _remove_stale_temporaries(directory, name)
    temporary = os.path.join(directory, f".{name}.{os.getpid()}.{secrets.token_hex(8)}.tmp")
    try:
        mode = stat.S_IMODE(os.stat(target).st_mode)
    except FileNotFoundError:
        mode = None
    # os.open with mode 0o666 lets the umask decide the permissions of a new file, as open() would.
    descriptor = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o666)
    try:
        with os.fdopen(descriptor, "wb") as file:
            if mode is not None:
                os.chmod(temporary, mode)
            file.write(data)
            file.flush()
            os.fsync(file.fileno())
        os.replace(temporary, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(temporary)
        raise
    _fsync_directory(directory)


def _remove_stale_temporaries(directory: str, name: str) -> None:
    """Remove the temporary files of earlier saves to ``name`` whose process has ended (killed mid-save)."""
    if os.name != "posix":  # os.kill(pid, 0) probes a process only on POSIX
        return
    pattern = re.compile(rf"\.{re.escape(name)}\.(\d+)\.[0-9a-f]{{16}}\.tmp")
    with contextlib.suppress(OSError):
        for entry in os.listdir(directory or "."):
            match = pattern.fullmatch(entry)
            if match and not _process_exists(int(match.group(1))):
                with contextlib.suppress(OSError):
                    os.unlink(os.path.join(directory, entry))


def _process_exists(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True  # another user's process, or a pid this system cannot have: leave its file alone
    return True


def _fsync_directory(directory: str) -> None:
    """Flush the directory entry of a renamed file to disk (POSIX; elsewhere the rename is flushed by the OS)."""
    if os.name != "posix":
        return
    descriptor = os.open(directory or ".", os.O_RDONLY)
    try:
        os.fsync(descriptor)
    finally:
        os.close(descriptor)
