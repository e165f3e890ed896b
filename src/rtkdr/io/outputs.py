"""Output paths: a file the user names is checked before any work, and its folder is created.

Every writer that takes a user's path goes through :func:`output_file` (or
:func:`output_folder`), so ``-o /tmp`` (a directory), ``--plot
missing/dir/x.png``, a read-only file system, a folder the user may not write
or a full disk give one clear message before the work (or just work), never a
traceback. :func:`writing` wraps the write itself: a disk that fills up while
the file is written is the same one line, naming the path and the cause.

A write that fails leaves nothing half-written behind. :func:`atomic_output`
hands the writer a temporary file in the same folder and renames it onto the
path (os.replace) only when it is complete, removing it on any error: the old
file stays as it was, a new one does not appear. :func:`atomic_folder` does the
same for a command that writes several files into a folder (simulate, convert,
demo): its writers write each file atomically, and on an error the files it
added are removed, and the folder itself when this process created it.
"""

from __future__ import annotations

import contextlib
import errno
import os
import secrets
import shutil
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path

# What the probe writes: one block, so a file system with no free block refuses it (ENOSPC at write time on
# tmpfs and ext4's delayed allocation; an empty file would still be created on a full disk).
PROBE_BYTES = 4096
PROBE_PREFIX = ".rtkdr-write-check-"
TEMP_PREFIX = ".rtkdr-partial-"  # + random + the file's own name (its suffix picks the format: .png, .parquet, .kml)
# errnos that only a write gives: their message says "cannot write"
WRITE_ERRNOS = frozenset({errno.EROFS, errno.ENOSPC, errno.EDQUOT, errno.EFBIG})


class OutputPathError(ValueError):
    """A path given for an output cannot be written (a directory where a file is wanted, a file in the way,
    a read-only file system, no permission, no space left)."""


def output_file(path: str | Path, what: str = "output") -> Path:
    """``path`` as a file to write: an error if it is a directory; its parent folders are created;
    the folder (and the file, if it exists) are checked writable with a probe, and the disk for a free block."""
    path = Path(path)
    if path.name.startswith(TEMP_PREFIX) and path.is_file():
        return path  # atomic_path's temporary, made in a folder already checked: a probe now could only fail on a full disk
    if path.is_dir():
        raise OutputPathError(f"{path} is a directory; the {what} needs a file name (e.g. {path / _example(what)})")
    parent = path.parent
    if parent.exists() and not parent.is_dir():
        raise OutputPathError(f"{path}: {parent} is a file, not a folder, so the {what} cannot be written there")
    made = _make_folder(parent, f"{path}: cannot create the folder for the {what}")
    with _removed_on_error(made, parent):
        _check_file(path, what)
    return path


_CREATED_FOLDERS: dict[Path, Path] = {}  # output folder -> the topmost folder output_folder created for it


def output_folder(path: str | Path, what: str = "output folder") -> Path:
    """``path`` as a folder to write into: an error if it is a file; created with its parents; checked
    writable (a probe file is created, written one block and removed)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputPathError(f"{path} is a file; the {what} must be a folder")
    made = _make_folder(path, f"{path}: cannot create the {what}")
    problem = _probe_folder(path)
    if problem is not None:
        with _removed_on_error(made, path):
            raise OutputPathError(f"cannot write the {what} {path}: {cause(problem)}") from problem
    if made is not None:
        _CREATED_FOLDERS[path.absolute()] = made.absolute()  # atomic_folder removes it again if the work fails
    return path


@contextlib.contextmanager
def writing(path: str | Path, what: str = "output") -> Iterator[Path]:
    """Around the write itself: an OSError on ``path`` (or a file inside it), or one only a write gives (a
    write() or close() names no file: disk full meanwhile, /dev/full), becomes an OutputPathError naming the path
    and the cause. Any other OSError (an input read on the way, a network error) passes unchanged."""
    path = Path(path)
    try:
        yield path
    except OSError as exc:
        named = Path(os.fsdecode(exc.filename)) if exc.filename is not None else None
        if named is not None and named.name.startswith(TEMP_PREFIX):
            named = named.parent / _final_name(named.name)  # the file being written, not its temporary
        if named is not None and not (_within(named, path) or named.absolute() in (path.absolute(), Path(os.path.realpath(path)))):
            raise
        if named is None and exc.errno not in WRITE_ERRNOS:
            raise
        inner = f" ({named})" if named is not None and named.absolute() not in (path.absolute(), Path(os.path.realpath(path))) else ""
        raise OutputPathError(f"cannot write the {what} {path}{inner}: {cause(exc)}") from exc


@contextlib.contextmanager
def atomic_output(path: str | Path, what: str = "output") -> Iterator[Path]:
    """Write ``path`` all or nothing: yields a temporary file in the same folder for the writer to write,
    renamed onto ``path`` when the block ends, removed on any error (see :func:`atomic_path`). Errors as
    :func:`writing`."""
    with writing(path, what), atomic_path(path) as partial:
        yield partial


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """The temporary of :func:`atomic_output` without the error wording (for a writer inside a folder that
    :func:`writing` or :func:`atomic_folder` wraps): an empty file in ``path``'s folder with the permissions a new
    file gets (or the old file's), ``os.replace``-d onto ``path`` when the block ends, unlinked on any error (the
    old file, if any, untouched). A device or pipe (/dev/null) is written in place; a symbolic link's target is
    replaced, not the link."""
    path = Path(path)
    if path.exists() and not path.is_file():
        yield path
        return
    target = Path(os.path.realpath(path)) if path.is_symlink() else path
    partial = target.parent / f"{TEMP_PREFIX}{secrets.token_hex(4)}-{target.name}"
    os.close(os.open(partial, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))  # the umask applies, as for any new file
    try:
        with contextlib.suppress(FileNotFoundError):
            os.chmod(partial, stat.S_IMODE(target.stat().st_mode))  # rewriting a file keeps its permissions
        yield partial
        os.replace(partial, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(partial)
        raise


def _final_name(name: str) -> str:
    """The file name a temporary of :func:`atomic_path` stands for (``.rtkdr-partial-1a2b3c4d-t.csv`` -> ``t.csv``)."""
    return name[len(TEMP_PREFIX):].split("-", 1)[-1]


@contextlib.contextmanager
def atomic_folder(path: str | Path, what: str = "output folder") -> Iterator[Path]:
    """Around a command that writes several files into the folder ``path`` (its writers each atomic, see
    :func:`atomic_output`): on any error the files added meanwhile are removed (and empty folders they were in),
    and the folder itself, with the parents made for it, when :func:`output_folder` created it in this process.
    Files that were there before stay. Errors as :func:`writing`."""
    path = Path(path)
    before, dirs_before = _below(path), _below(path, folders=True)
    try:
        with writing(path, what):
            yield path
    except BaseException:
        made = _CREATED_FOLDERS.pop(path.absolute(), None)
        if made is not None and not before:
            with contextlib.suppress(OSError):
                shutil.rmtree(path)  # all of it is this command's
            for f in path.parents:  # and the folders made for it, up to the topmost
                if not f.absolute().is_relative_to(made):
                    break
                with contextlib.suppress(OSError):
                    f.rmdir()
        else:
            for p in sorted(_below(path) - before, key=lambda q: len(q.parts), reverse=True):
                with contextlib.suppress(OSError):
                    p.unlink()
            _remove_empty_dirs(path, keep=dirs_before)
        raise


def _below(folder: Path, folders: bool = False) -> set[Path]:
    """Every file (or, with ``folders``, every folder) under ``folder``; empty when it does not exist or cannot be
    listed."""
    out: set[Path] = set()
    with contextlib.suppress(OSError):
        for root, dirs, names in os.walk(folder):
            out.update(Path(root) / n for n in (dirs if folders else names))
    return out


def _remove_empty_dirs(folder: Path, keep: set[Path]) -> None:
    """Remove the empty folders under ``folder`` (not ``folder`` itself, nor those in ``keep``), deepest first."""
    with contextlib.suppress(OSError):
        for root, dirs, _ in os.walk(folder, topdown=False):
            for d in dirs:
                if Path(root) / d not in keep:
                    with contextlib.suppress(OSError):
                        (Path(root) / d).rmdir()



def cause(exc: OSError) -> str:
    """The errno text, lower case ("read-only file system", "permission denied", "no space left on device")."""
    if exc.errno is not None:
        text = os.strerror(exc.errno)
    else:
        text = exc.strerror or str(exc)  # pyarrow and others: the text only
    return text[:1].lower() + text[1:]


def _check_file(path: Path, what: str) -> None:
    """The probe of :func:`output_file`: a problem is an OutputPathError naming ``path`` and the cause."""
    if path.exists() and not path.is_file():
        return  # a device (/dev/null, /dev/full) or a pipe: not probed; its write says what is wrong (see writing)
    if path.exists():
        try:
            with open(path, "ab"):  # append: the file is not truncated nor touched
                pass
        except OSError as exc:
            raise OutputPathError(f"cannot write the {what} {path}: {cause(exc)}") from exc
    problem = _probe_folder(path.parent)
    if problem is not None and not (path.exists() and isinstance(problem, PermissionError)):
        # (an existing file that opens for append may be rewritten in place in a folder the user cannot add to)
        kind = _virtual_file_system(path.parent)
        if kind is not None or (isinstance(problem, FileNotFoundError) and path.parent.is_dir()):
            # /proc/t.csv: "no such file or directory" of a folder that exists says nothing; say what the folder is
            what_fs = f"a {kind} file system, the kernel's: it holds no files of yours" if kind else "it takes no new files"
            raise OutputPathError(f"cannot create a file in {path.parent} ({what_fs}) for the {what} {path}: {cause(problem)}") from problem
        raise OutputPathError(f"cannot write the {what} {path}: {cause(problem)}") from problem


VIRTUAL_FILE_SYSTEMS = frozenset({"proc", "sysfs", "devpts", "cgroup", "cgroup2", "debugfs", "securityfs", "configfs", "tracefs",
                                  "pstore", "bpf", "efivarfs", "mqueue", "hugetlbfs", "fusectl", "binfmt_misc"})


def _virtual_file_system(folder: Path) -> str | None:
    """The type of the kernel's virtual file system ``folder`` is on (/proc, /sys), None for any other (or unknown).
    Read only after a probe failed: one read of /proc/self/mounts."""
    try:
        where = os.path.realpath(folder)
        best, kind = "", None
        with open("/proc/self/mounts", encoding="utf-8", errors="replace") as f:
            for line in f:
                parts = line.split()
                if len(parts) < 3:
                    continue
                mount = parts[1].replace("\\040", " ")
                if (where == mount or where.startswith(mount.rstrip("/") + "/")) and len(mount) >= len(best):
                    best, kind = mount, parts[2]
    except OSError:
        return None
    return kind if kind in VIRTUAL_FILE_SYSTEMS else None


def _probe_folder(folder: Path) -> OSError | None:
    """Create a probe file in ``folder``, write one block, remove it: the error if a step fails, else None.

    ``os.access`` knows nothing of a full disk (nor of ACLs, quotas, network file systems), and as root it
    says yes to any permission bits; the probe asks the file system itself."""
    try:
        fd, name = tempfile.mkstemp(prefix=PROBE_PREFIX, dir=folder)
    except OSError as exc:
        return exc
    try:
        try:
            if os.write(fd, b"\0" * PROBE_BYTES) < PROBE_BYTES:  # a short write: less than a block left
                return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(folder))
        finally:
            os.close(fd)
    except OSError as exc:
        return exc
    finally:
        with contextlib.suppress(OSError):
            os.unlink(name)
    return None


def _within(p: Path, root: Path) -> bool:
    try:
        p.resolve().relative_to(root.resolve())
    except (ValueError, OSError):
        return False
    return True


@contextlib.contextmanager
def _removed_on_error(top: Path | None, folder: Path) -> Iterator[None]:
    """The folders :func:`_make_folder` made (``folder`` up to ``top``) removed again when the check fails: a
    refused output leaves no empty folders behind (a full disk still takes a mkdir)."""
    try:
        yield
    except OutputPathError:
        if top is not None:
            for f in (folder, *folder.parents):
                with contextlib.suppress(OSError):
                    f.rmdir()  # empty: only what was made here
                if f == top:
                    break
        raise


def _make_folder(folder: Path, failure: str) -> Path | None:
    """mkdir -p, a failure (a file on the way, a read-only file system, no permission) as an OutputPathError
    starting with ``failure``; the topmost folder it created (None if ``folder`` existed)."""
    top = None
    for f in (folder, *folder.parents):
        if f.exists():
            break
        top = f
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError) as exc:
        raise OutputPathError(f"{failure}: {exc}") from exc
    except OSError as exc:
        raise OutputPathError(f"{failure}: {cause(exc)}") from exc
    return top


def _example(what: str) -> str:
    w = what.lower()
    for key, name in (("csv", "track.csv"), ("json", "metrics.json"), ("png", "plot.png"), ("plot", "plot.png"),
                      ("html", "report.html"), ("report", "report.html"), ("calib", "car.json"), ("trace", "trace.parquet")):
        if key in w:
            return name
    return "out"
