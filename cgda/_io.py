"""Small shared helpers for files and frozen arrays: safe writes and output folders, read-only copies, JSON."""

from __future__ import annotations

import contextlib
import errno
import fcntl
import glob
import json
import os
import shutil
import stat
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path

import numpy as np

from cgda.errors import InputError, SettingsError

_UMASK = os.umask(0o022)
os.umask(_UMASK)


def read_only(array: np.ndarray, dtype: type | None = float) -> np.ndarray:
    """A copy that cannot be written to, for the arrays of frozen results (None keeps the dtype)."""
    array = np.array(array, dtype=dtype)
    array.setflags(write=False)
    return array


def atomic_write(path: str | os.PathLike, data: str | bytes) -> None:
    """Write a file so that it is either whole or absent: a crash never leaves half of it.

    Only a regular file (or a new one) is written through a temporary file renamed over it; a target that
    is not a regular file (a device, a FIFO, a terminal, ``/dev/stdout``) is written into, never replaced;
    a symbolic link stays a link, and the file it points to is the one replaced.
    """
    path = Path(path)
    payload = data.encode("utf-8") if isinstance(data, str) else data
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        mode = None
    if mode is not None and stat.S_ISDIR(mode):
        raise InputError(path, "is a folder, not a file to write")
    if mode is not None and not stat.S_ISREG(mode):
        _write_through(path, payload)
        return
    target = Path(os.path.realpath(path))
    target.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(target)
    descriptor, temporary = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.{os.getpid()}.", suffix=_PART)
    try:
        with os.fdopen(descriptor, "wb") as stream:
            stream.write(payload)
        # mkstemp makes the file private; give it the permissions the file had, or a new file would have.
        os.chmod(temporary, 0o666 & ~_UMASK if mode is None else stat.S_IMODE(mode))
        os.replace(temporary, target)
    except BaseException:
        # Quietly: an error here must not replace the one (or the Ctrl-C) being raised.
        with contextlib.suppress(OSError):
            os.unlink(temporary)
        raise


_PART = ".part"

# Writable non-regular outputs (FIFOs) opened while checking them, to be written by atomic_write: a FIFO's
# reader sees its end when the last writer closes it, so the check cannot close what it opened.
_opened_outputs: dict[str, int] = {}


def _write_through(path: Path, payload: bytes) -> None:
    """Write into a device or FIFO; a FIFO with no reader is refused, never waited for."""
    descriptor = _opened_outputs.pop(os.path.realpath(path), None)
    if descriptor is None:
        descriptor = _open_without_waiting(path)
    # Blocking again for the write itself: a slow reader is waited for, not an error.
    os.set_blocking(descriptor, True)
    with os.fdopen(descriptor, "wb") as stream:
        stream.write(payload)


def _open_without_waiting(path: Path, option: str | None = None) -> int:
    try:
        return os.open(path, os.O_WRONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as error:
        if error.errno == errno.ENXIO:
            problem = "a FIFO with no reader; start its reader first"
            raise (
                InputError(path, problem) if option is None else SettingsError(f"{option} {path}: {problem}")
            ) from None
        raise


def remove_stale_temporaries(path: Path) -> None:
    """Remove the temporary files that writes of ``path`` left when their process was killed (SIGKILL)."""
    prefix = f".{path.name}."
    for temporary in path.parent.glob(f"{glob.escape(prefix)}*{_PART}"):
        pid = temporary.name[len(prefix) :].split(".", 1)[0]
        if pid.isdigit() and not _alive(int(pid)):
            with contextlib.suppress(OSError):
                temporary.unlink()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def refuse_overlap(outputs: Mapping[str, object], inputs: Mapping[str, object]) -> None:
    """Inputs are never modified: refuse any output that is, holds or lies inside an input.

    ``outputs`` and ``inputs`` map what each is called (``"--json"``, ``"the input"``) to its path, None for
    absent; ``"-"`` (standard output) is no path. Paths are compared with their links resolved.

    Raises
    ------
    SettingsError
        Naming the output and the input.
    """
    for label, output in outputs.items():
        if output is None or str(output) == "-":
            continue
        written = Path(os.path.realpath(str(output)))
        for name, given in inputs.items():
            if given is None:
                continue
            read = Path(os.path.realpath(str(given)))
            if written == read or written.is_relative_to(read) or read.is_relative_to(written):
                how = "is" if written == read else "is inside" if written.is_relative_to(read) else "holds"
                raise SettingsError(
                    f"{label} {output} {how} {name} {given}, which is never written to; choose another place"
                )


def refuse_output_clash(outputs: Mapping[str, str | os.PathLike | None]) -> None:
    """Refuse two outputs that are the same path or one inside the other (``--json sel --out sel``).

    ``outputs`` maps each output's option to its path, None for absent, ``"-"`` for standard output.
    """
    given = [(label, output) for label, output in outputs.items() if output is not None and str(output) != "-"]
    for k, (label, output) in enumerate(given):
        written = Path(os.path.realpath(output))
        for other_label, other in given[k + 1 :]:
            other_written = Path(os.path.realpath(other))
            if (
                written == other_written
                or written.is_relative_to(other_written)
                or other_written.is_relative_to(written)
            ):
                raise SettingsError(
                    f"{label} {output} and {other_label} {other} are the same place or one holds the other; "
                    "choose separate places"
                )


def _stat_problem(error: OSError) -> str:
    """Why a path to write cannot be reached, from the error of its ``stat``."""
    if error.errno == errno.ELOOP:
        return "is a link loop"
    if error.errno == errno.ENOTDIR:
        return "lies under a file that is not a folder"
    return error.strerror or str(error)


def check_output_file(path: str | os.PathLike, option: str) -> None:
    """Refuse, before any work, a file output that cannot be written: a folder, a link loop, a path under a
    regular file, a FIFO that nobody reads. A FIFO with a reader is opened here and written by
    :func:`atomic_write` later (closing it now would end its reader)."""
    path = Path(path)
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return  # a new file (or a dangling link's new target); atomic_write makes its folders
    except OSError as error:
        raise SettingsError(f"{option} {path} {_stat_problem(error)}") from None
    if stat.S_ISDIR(mode):
        raise SettingsError(f"{option} {path} is a folder, not a file to write")
    if stat.S_ISFIFO(mode) and os.path.realpath(path) not in _opened_outputs:
        _opened_outputs[os.path.realpath(path)] = _open_without_waiting(path, option)


# A folder cgda assembled holds this file; an existing output folder without it is not cgda's to replace.
OUTPUT_MARK = ".cgda-output"


def check_output_folder(
    out: str | os.PathLike, option: str = "--out", *, except_for: str | os.PathLike | None = None
) -> None:
    """Refuse an output folder that cgda may not replace: not a folder, or one with files cgda did not write.

    The rule: an existing output folder is replaced whole (no file of an earlier run or selection stays), or
    written into (a sweep's), so it must be empty or one that cgda assembled (it holds :data:`OUTPUT_MARK`).
    ``except_for`` names a path inside it that does not count as another's file (a cache the user placed there).
    """
    out = Path(out)
    try:
        os.stat(out)
    except FileNotFoundError:
        pass
    except OSError as error:
        raise SettingsError(f"{option} {out} {_stat_problem(error)}") from None
    if out.is_symlink() or (out.exists() and not out.is_dir()):
        raise SettingsError(f"{option} {out} exists and is not a folder")
    mine = None if except_for is None else Path(os.path.realpath(except_for))
    if out.is_dir() and not (out / OUTPUT_MARK).exists() and any(_not(mine, entry) for entry in out.iterdir()):
        raise SettingsError(f"{option} {out} holds files that cgda did not write; choose a new or empty folder")
    if Path(os.path.realpath(out)).parent == Path(os.path.realpath(out)):
        raise SettingsError(f"{option} {out} is a root folder; choose a new or empty folder")


def _not(mine: Path | None, entry: Path) -> bool:
    return mine is None or Path(os.path.realpath(entry)) != mine


def _beside(out: Path, role: str) -> Path:
    return out.parent / f".{out.name}.{role}"


# The lock files this process holds (their descriptors): a command that locks its output early takes the same
# lock again when it assembles the folder.
_held_locks: dict[Path, int] = {}


@contextlib.contextmanager
def output_lock(out: str | os.PathLike, option: str = "--out") -> Iterator[None]:
    """Hold an advisory lock on ``out`` while it is written: ``.<name>.lock`` beside it, ``flock``-ed.

    A second process that asks for the same folder is refused (naming the holder's PID, which the lock file
    holds) instead of mixing its files with the first's. The kernel releases the lock on any exit of the
    holder, SIGKILL included, so a lock file left behind locks nothing. Re-entered in the same process, it
    is held once. ``cgda select --out`` and ``cgda generalize --out`` hold it; a run's or a sweep's folder is
    locked the same way (``with output_lock(out): ...`` around everything that writes it).

    Raises
    ------
    SettingsError
        When another process holds the lock.
    """
    lock = _beside(Path(os.path.realpath(out)), "lock")
    if lock in _held_locks:
        yield
        return
    _held_locks[lock] = _acquire(lock, f"{option} {out}")
    try:
        yield
    finally:
        # Removed while still held: a process waiting on this file then finds it gone and locks a new one.
        with contextlib.suppress(OSError):
            lock.unlink()
        os.close(_held_locks.pop(lock))


def _acquire(lock: Path, what: str) -> int:
    lock.parent.mkdir(parents=True, exist_ok=True)
    while True:
        descriptor = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(descriptor, 32, 0).decode("ascii", "replace").strip() or "unknown"
            os.close(descriptor)
            raise SettingsError(
                f"{what} is being written by another cgda process (PID {holder}); wait for it or choose another folder"
            ) from None
        try:
            same = os.path.samestat(os.fstat(descriptor), os.stat(lock))
        except FileNotFoundError:
            same = False
        if same:
            os.ftruncate(descriptor, 0)
            os.pwrite(descriptor, f"{os.getpid()}\n".encode(), 0)
            return descriptor
        os.close(descriptor)  # its holder removed it between our open and our lock: lock the file there now


def resumed_folder(out: str | os.PathLike) -> Path:
    """The folder a resumed build of ``out`` continues: its partial folder if one was left, else ``out``."""
    out = Path(os.path.realpath(out))
    partial = _beside(out, "partial")
    return partial if partial.is_dir() else out


@contextlib.contextmanager
def assembled_folder(
    out: str | os.PathLike, *, resume: bool = False, keep_partial: bool = False, option: str = "--out"
) -> Iterator[Path]:
    """A folder in which to build ``out``, moved into place whole when the block ends without an error.

    The folder is ``.<name>.partial`` beside ``out``. Until the move, ``out`` keeps what it held (an earlier
    complete result, or nothing), so an interrupted or failed build never looks complete and never mixes
    with an earlier one; its partial folder stays for ``resume``, which continues it (or, without one,
    continues from a copy of the complete ``out``). Without ``resume`` a leftover partial folder is removed.
    See :func:`check_output_folder` for which existing folders may be replaced.
    """
    out = Path(os.path.realpath(out))
    with output_lock(out, option):
        yield from _assemble(out, resume, keep_partial, option)


def _assemble(out: Path, resume: bool, keep_partial: bool, option: str) -> Iterator[Path]:
    check_output_folder(out, option)
    partial, old = _beside(out, "partial"), _beside(out, "old")
    if old.is_dir() and not out.exists():
        os.rename(old, out)  # a build killed between its two renames: the earlier result comes back
    shutil.rmtree(old, ignore_errors=True)
    if resume and not partial.is_dir() and out.is_dir():
        shutil.copytree(out, partial, symlinks=True)
    elif not resume or not partial.is_dir():
        shutil.rmtree(partial, ignore_errors=True)
    partial.mkdir(parents=True, exist_ok=True)
    (partial / OUTPUT_MARK).write_text("assembled by cgda, which replaces this folder whole\n")
    try:
        yield partial
    except BaseException:
        if not keep_partial:
            shutil.rmtree(partial, ignore_errors=True)
        raise
    if out.exists():
        os.rename(out, old)
    os.rename(partial, out)
    shutil.rmtree(old, ignore_errors=True)


def read_json(path: str | os.PathLike) -> object:
    """A file's JSON, or an InputError naming the file (also for nesting too deep to parse)."""
    try:
        content = Path(path).read_bytes()
    except OSError as error:
        raise InputError(path, error.strerror or str(error)) from None
    return parse_json(path, content)


def parse_json(where: object, content: bytes | str) -> object:
    """The JSON value of ``content`` (UTF-8 bytes, or text), or an InputError naming ``where`` (also for nesting
    too deep to parse)."""
    try:
        return json.loads(content.decode("utf-8") if isinstance(content, bytes) else content)
    except RecursionError:
        raise InputError(where, "not valid JSON (nested too deeply)") from None
    except (ValueError, UnicodeDecodeError) as error:  # JSONDecodeError is a ValueError
        raise InputError(where, f"not valid JSON ({error})") from None


def read_json_object(path: Path, shape: str = "a JSON object") -> dict:
    """A JSON object from a file (:func:`read_json`), or an InputError naming the file (``shape`` says what
    was expected)."""
    data = read_json(path)
    if not isinstance(data, dict):
        raise InputError(path, f"expected {shape}")
    return data
