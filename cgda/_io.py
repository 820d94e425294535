"""Small shared helpers for files and frozen arrays: safe writes and output folders, read-only copies, JSON."""

from __future__ import annotations

import contextlib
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
        with open(path, "wb") as stream:
            stream.write(payload)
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


# A folder cgda assembled holds this file; an existing output folder without it is not cgda's to replace.
OUTPUT_MARK = ".cgda-output"


def check_output_folder(out: str | os.PathLike, option: str = "--out") -> None:
    """Refuse an output folder that cgda may not replace: not a folder, or one with files cgda did not write.

    The rule: an existing output folder is replaced whole (no file of an earlier run or selection stays),
    so it must be empty or one that cgda assembled (it holds :data:`OUTPUT_MARK`).
    """
    out = Path(out)
    if out.is_symlink() or (out.exists() and not out.is_dir()):
        raise SettingsError(f"{option} {out} exists and is not a folder")
    if out.is_dir() and not (out / OUTPUT_MARK).exists() and any(out.iterdir()):
        raise SettingsError(
            f"{option} {out} holds files that cgda did not write; choose a new or empty folder "
            "(cgda replaces an output folder whole)"
        )
    if Path(os.path.realpath(out)).parent == Path(os.path.realpath(out)):
        raise SettingsError(f"{option} {out} is a root folder; choose a new or empty folder")


def _beside(out: Path, role: str) -> Path:
    return out.parent / f".{out.name}.{role}"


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


def read_json_object(path: Path, shape: str = "a JSON object") -> dict:
    """A JSON object from a file, or an InputError naming the file (``shape`` says what was expected)."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as error:
        raise InputError(path, error.strerror or str(error)) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise InputError(path, f"not valid JSON ({error})") from None
    if not isinstance(data, dict):
        raise InputError(path, f"expected {shape}")
    return data
