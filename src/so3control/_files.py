"""Files, for every command: reading a TOML file given as a path or as the name of one shipped with
the package; safe file names from labels; atomic writes; the results folder of a one-shot command
(``Output``: run, compare, reproduce, fly) and the resumable one of a sweep or a tuning
(``ManifestDir``: the spec's manifest and a lock)."""

from __future__ import annotations

import errno
import json
import os
import re
import signal
import stat
import threading
import tomllib
from importlib import resources
from pathlib import Path

from so3control._text import suggest
from so3control.exceptions import InputError, warn

# The largest spec file read: every shipped file is a few kB, and a file of many MB is a mistake
# (or a device: ``run /dev/zero``) that would otherwise be read whole into memory.
MAX_BYTES = 1 << 20
MAX_DEPTH = 64  # levels of nested tables and arrays (the shipped files have 4)


def builtin_names(package: str) -> list[str]:
    """Names (without .toml) of the files shipped in ``package``, e.g. "so3control.scenarios"."""
    return sorted(p.name[:-5] for p in resources.files(package).iterdir() if p.name.endswith(".toml"))


def builtin_text(package: str, name: str, what: str) -> str:
    names = builtin_names(package)
    if name not in names:
        raise InputError(f"no {what} file or built-in {what} {name!r}" + suggest(name, names))
    return resources.files(package).joinpath(f"{name}.toml").read_text()


def read(path_or_name, package: str, what: str) -> tuple[str, str, Path | None]:
    """(text, source, folder of the file or None for a built-in): a path that exists or ends in
    .toml is a file, anything else the name of a built-in ``what`` of ``package``."""
    if not isinstance(path_or_name, (str, os.PathLike)):
        raise InputError(f"a {what} must be a file path or the name of a built-in {what}, got {path_or_name!r}")
    p = Path(path_or_name)
    if p.suffix != ".toml" and not exists(p):
        return builtin_text(package, str(path_or_name), what), str(path_or_name), None
    hint = f"; built-in: {', '.join(builtin_names(package))}"
    return read_file(p, what, hint), str(p), p.resolve().parent


def exists(p) -> bool:
    """Whether ``p`` names something, False (not an OSError) for a name the system refuses: too long,
    a NUL byte, a component that is not a directory."""
    try:
        return Path(p).exists()
    except (OSError, ValueError):
        return False


def read_file(p: Path, what: str, hint: str = "; give the path of a .toml file") -> str:
    """The text of the regular file ``p`` (at most ``MAX_BYTES``), or an InputError in one line:
    a FIFO, a device or a directory is refused before it is opened (reading it could hang or never end)."""
    try:
        st = p.stat()
    except FileNotFoundError:
        raise InputError(f"{what} file {str(p)!r} not found{hint}") from None
    except (OSError, ValueError) as e:
        raise InputError(f"cannot read {what} file {str(p)!r}: {e}") from None
    if not stat.S_ISREG(st.st_mode):
        kind = "a directory" if stat.S_ISDIR(st.st_mode) else "not a regular file (a FIFO, socket or device)"
        raise InputError(f"{what} file {str(p)!r} is {kind}; give the path of a .toml file")
    if st.st_size > MAX_BYTES:
        raise InputError(f"{what} file {str(p)!r} is {st.st_size / 2**20:.3g} MiB, larger than the "
                         f"{MAX_BYTES >> 20} MiB a spec file may be; a spec is a few kB (split it, or check the path)")
    try:
        with open(p, "rb") as f:
            data = f.read(MAX_BYTES + 1)  # the file may have grown since stat
    except OSError as e:
        raise InputError(f"cannot read {what} file {str(p)!r}: {e.strerror or e}") from None
    if len(data) > MAX_BYTES:
        raise InputError(f"{what} file {str(p)!r} is larger than the {MAX_BYTES >> 20} MiB a spec file may be")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise InputError(f"{what} file {str(p)!r} is not UTF-8 text ({e.reason} at byte {e.start}); "
                         "give a TOML text file") from None


def parse_toml(text: str, source: str, folder: Path | None = None) -> dict:
    """The TOML ``text`` as a dict, or an InputError naming ``source`` and where the syntax breaks
    (or that it is too large, or nests too deeply for the parser).

    ``folder``: the folder of the file the text was read from (``read``'s third value). Every
    ``file.py:Class`` the file names is then resolved against it and must lie in its tree, or under a
    root of ``--allow-code`` (``_trust.locate_code``): the paths of the dict returned are absolute.
    ``None`` is text that no file gave (a built-in spec, a string from the caller's own Python)."""
    if not isinstance(text, str):
        raise InputError(f"{source}: TOML text must be a string, got {type(text).__name__}")
    if len(text) > MAX_BYTES:
        raise InputError(f"{source} is {len(text) / 2**20:.3g} M characters, larger than the "
                         f"{MAX_BYTES >> 20} MiB a spec may be")
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"{source} is not valid TOML: {e}") from None
    except RecursionError:
        raise InputError(f"{source} nests tables or arrays too deeply for the TOML parser; "
                         f"a spec needs a few levels (at most {MAX_DEPTH}), not thousands") from None
    depth = nesting_depth(raw)
    if depth > MAX_DEPTH:
        raise InputError(f"{source} nests tables or arrays {depth} deep, more than the {MAX_DEPTH} levels a spec "
                         "may have; a spec needs a few levels")
    if folder is not None:
        from so3control._trust import locate_code

        raw = locate_code(raw, folder, source)
    return raw


def nesting_depth(value) -> int:
    """How deeply tables and arrays nest in ``value`` (a scalar: 0), without recursion."""
    depth, stack = 0, [(value, 0)]
    while stack:
        v, d = stack.pop()
        if isinstance(v, dict):
            v = list(v.values())
        if isinstance(v, (list, tuple)):
            depth = max(depth, d + 1)
            if depth > MAX_DEPTH:
                return depth
            stack.extend((x, d + 1) for x in v)
    return depth


def safe_name(label: str) -> str:
    """``label`` as a file name that stays in its folder: letters, digits, '-', '.' and '_' kept,
    anything else (a '/', '..', a space) becomes '_', no leading '.' or '-'."""
    name = "".join(ch if (ch.isalnum() and ch.isascii()) or ch in "-._" else "_" for ch in str(label))
    name = name.lstrip("._-").rstrip("_")
    return name[:100] or "unnamed"


def distinct_names(labels, what: str) -> dict:
    """label → :func:`safe_name` of each label, refusing two labels that would share a file name."""
    out, seen = {}, {}
    for label in labels:
        name = safe_name(label)
        if name.lower() in seen and seen[name.lower()] != label:
            raise InputError(f"{what} labels {seen[name.lower()]!r} and {label!r} would write the same files "
                             f"({name}_*); give them distinct `label`s")
        seen[name.lower()] = label
        out[label] = name
    return out


# -- writing ------------------------------------------------------------------------------------


_HELD_BACK = {getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n)}


class _Uninterrupted:
    """Hold back Ctrl-C (SIGINT), SIGTERM and SIGHUP while a file is written, so that a signal never
    leaves half a chunk or a temporary file behind: each is recorded meanwhile and raised again,
    to the handler it had, as soon as the write is done (the CLI's raise KeyboardInterrupt; a
    default SIGTERM ends the process then). Python runs signal handlers in the main thread
    whichever thread the system delivers a signal to, so a handler is what holds it back, not a
    thread's signal mask (which misses a signal delivered to the log's or pyarrow's threads)."""

    def __enter__(self):
        self.pending, self.replaced = [], {}
        if threading.current_thread() is threading.main_thread():
            for sig in _HELD_BACK:
                old = signal.getsignal(sig)
                if old is None or old is signal.SIG_IGN:  # a handler not set from Python, or ignored
                    continue
                self.replaced[sig] = old
                signal.signal(sig, self._hold)
        return self

    def _hold(self, signum, frame):
        self.pending.append(signum)

    def __exit__(self, *exc):
        for sig, old in self.replaced.items():
            signal.signal(sig, old)
        for sig in dict.fromkeys(self.pending):
            signal.raise_signal(sig)
        return False


# The temporary files of so3control's writers: .NAME.PID.part (``atomic_write``) and .NAME.PID.tmp
# (a run's log as it is written, ``loop.results.LogWriter``).
TEMPORARY = re.compile(r"^\.(.+)\.[0-9]+\.(?:part|tmp)$")


def clear_temporaries(root, names=None) -> list[Path]:
    """Remove the temporary files an earlier so3control left in the results folder ``root`` (a
    kill -9, a power loss), at any depth, links not followed (a link of that name is removed as a
    link). Called with the folder's lock held, so none of them is being written. Returns them.

    ``names`` (a predicate on the file a temporary one was for): only those, and only in ``root``
    itself, for a folder that need not be so3control's alone (``sweep --trial``'s)."""
    root, gone, stack = Path(root), [], [Path(root)]
    if not root.is_dir():
        return gone
    while stack:
        with os.scandir(stack.pop()) as it:
            for entry in it:
                if entry.is_dir(follow_symlinks=False):
                    if names is None:
                        stack.append(Path(entry.path))
                elif (m := TEMPORARY.match(entry.name)) and (names is None or names(m.group(1))):
                    os.unlink(entry.path)
                    gone.append(Path(entry.path))
    return gone


def _create_new(path: Path) -> int:
    """A descriptor of a new, empty file at ``path``, created by this call: ``O_EXCL`` never opens a
    file that is there, ``O_NOFOLLOW`` never goes through a link. An entry already of that name (a
    leftover of an earlier process with this pid, or a link planted there) is unlinked first: the
    entry itself, never what a link points to."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        return os.open(path, flags, 0o666)
    except FileExistsError:
        os.unlink(path)
        return os.open(path, flags, 0o666)


def atomic_write(path: Path, write, durable: bool = True) -> None:
    """write(file) into a temporary file beside ``path``, flushed to disk (``durable``: whole after a
    power loss too, as a sweep's chunks must be), then renamed over it. A symbolic link at ``path``
    is replaced by the file (its target is not touched); the temporary file is created new
    (``_create_new``), never written through a link."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.part")
    with _Uninterrupted():
        try:
            with os.fdopen(_create_new(tmp), "wb") as f:
                write(f)
                if durable:
                    f.flush()
                    os.fsync(f.fileno())
            os.replace(tmp, path)  # rename(2) replaces a link at ``path``, not its target
        finally:
            tmp.unlink(missing_ok=True)


def atomic_write_to(path: Path, write_path) -> None:
    """write_path(tmp) writes a temporary file beside ``path`` by its name (a library's own fast
    writer), then it is renamed over ``path``; removed when the write fails. The temporary file is
    created first (``_create_new``), so the library opens a new regular file, not a link. Not
    flushed to disk: whole or absent after a kill of the process, not after a power loss (what a
    one-shot result needs; the sweeps' chunks use ``atomic_write``)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.part")
    with _Uninterrupted():
        try:
            os.close(_create_new(tmp))
            write_path(str(tmp))
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)


def atomic_write_bytes(path: Path, data: bytes, durable: bool = True) -> None:
    atomic_write(path, lambda f: f.write(data), durable)


def atomic_write_table(path: Path, table) -> None:
    import pyarrow.parquet as pq

    atomic_write(path, lambda f: pq.write_table(table, f))


def save_figure(fig, path, dpi: int = 110) -> Path:
    """``fig.savefig`` into ``path`` atomically (``atomic_write``: never through a link), in the
    format its suffix names."""
    path = Path(path)
    atomic_write(path, lambda f: fig.savefig(f, format=path.suffix.lstrip(".") or "png", dpi=dpi), durable=False)
    return path


# -- no link followed inside a results folder ----------------------------------------------------


def _link_message(root: Path, link: Path) -> str:
    try:
        target = f" → {os.readlink(link)}"
    except OSError:
        target = ""
    return (f"`--out` {root} holds a symbolic link, {link.relative_to(root)}{target}; so3control never writes "
            "through a link in its results folder: remove the link (or choose another folder)")


def real_dir(root, rel="") -> Path:
    """``root/rel`` as a real folder: every folder below ``root`` made when missing, and one that
    is a symbolic link (even a dangling one) or a file refused in one line (InputError), so nothing
    is written through a link inside a results folder. ``root`` itself (the user's --out) may be a link."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    p = root
    for part in Path(rel).parts:
        if part in ("..", os.sep) or Path(part).is_absolute():
            raise InputError(f"{rel!r} leaves the results folder {root}")
        p = p / part
        try:
            os.mkdir(p)
        except FileExistsError:
            mode = os.lstat(p).st_mode
            if stat.S_ISLNK(mode):
                raise InputError(_link_message(root, p)) from None
            if not stat.S_ISDIR(mode):
                raise InputError(f"`--out` {root}: {p.relative_to(root)} is a file where so3control writes a "
                                 "folder; remove it (or choose another folder)") from None
    return p


def links_below(root) -> list[Path]:
    """Every symbolic link inside ``root`` (at any depth; links are not followed)."""
    found, stack = [], [Path(root)]
    while stack:
        with os.scandir(stack.pop()) as it:
            for entry in it:
                if entry.is_symlink():
                    found.append(Path(entry.path))
                elif entry.is_dir(follow_symlinks=False):
                    stack.append(Path(entry.path))
    return sorted(found)


def refuse_links(root) -> None:
    """An InputError in one line naming the first symbolic link inside ``root``, if there is one: a
    results folder is so3control's alone, and a link in it (planted, or left by a user) would send a
    write, a figure or a rerun's clean-up outside it."""
    root = Path(root)
    if root.is_dir():
        links = links_below(root)
        if links:
            raise InputError(_link_message(root, links[0]))


def _remove_entry(root: Path, name: str) -> None:
    """Remove the file ``root/name`` an earlier run listed, or the link that replaced it (the link
    itself, never its target); nothing when a folder on the way is a link or not a folder (then
    ``refuse_links`` names it)."""
    parts = Path(name).parts
    if not parts or any(part in ("..", os.sep) for part in parts) or Path(name).is_absolute():
        return
    p = root
    for part in parts[:-1]:
        p = p / part
        try:
            if not stat.S_ISDIR(os.lstat(p).st_mode):
                return
        except OSError:
            return
    p = p / parts[-1]
    try:
        mode = os.lstat(p).st_mode
    except OSError:
        return
    if stat.S_ISREG(mode) or stat.S_ISLNK(mode):
        p.unlink()


# -- one command at a time in a results folder ------------------------------------------------------

LOCK = ".lock"  # in every results folder; not a result (a manifest ignores it)


class FolderLock:
    """An exclusive lock on a results folder for one command's whole run: ``fcntl.flock`` on
    ``DIR/.lock`` (non-blocking), which holds the pid of the holder. A second so3control on the
    same folder is refused at once in one line; the lock goes with the process (a kill -9
    included), and forked workers share it."""

    def __init__(self, out):
        self.out = Path(out)
        self._fd = None

    def acquire(self) -> FolderLock:
        import fcntl

        path = self.out / LOCK
        flags = os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
        try:
            fd = os.open(path, flags, 0o644)
        except OSError as e:
            if e.errno == errno.ELOOP:
                raise InputError(_link_message(self.out, path)) from None
            raise
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            pid = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise InputError(f"`--out {self.out}` is in use by another so3control (pid {pid}); wait for it or "
                             "choose another folder") from None
        except OSError as e:  # a file system without locks (some network ones): the run goes on, unlocked
            warn(f"cannot lock {path} ({e.strerror or e}); two commands on {self.out} at once would mix their files")
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()
        return False


class Output:
    """The results folder of a one-shot command (run, compare, reproduce, fly), marked complete
    only when everything in it is: ``manifest.json`` says ``"complete": false`` from the start and
    lists each file as it is added; ``done()`` writes it last with ``"complete": true``.

    Opening a folder that holds an earlier run of the same command removes the files that run
    listed (no stale figure beside new results; a link that took a listed file's place is removed
    as a link) and, when that run was not complete, says so. A folder that holds something else
    (another command's results, a sweep's or a tuning's, files without a manifest) is refused:
    nothing of the user's is overwritten. Nothing is written through a link: a link left in the
    folder is refused in one line (``refuse_links``), files replace links (``atomic_write``) and
    subfolders are real folders (``real_dir``)."""

    MANIFEST = "manifest.json"

    def __init__(self, out, command: str):
        self.out, self.command, self.files = Path(out), command, []
        self._check()  # before anything is created: a folder of the user's gets no .lock
        self.out.mkdir(parents=True, exist_ok=True)
        self._lock = FolderLock(self.out).acquire()  # held until done() (or the process ends)
        try:
            old = self._check()  # again, now that no other so3control can change it
            if old is not None:
                if not old.get("complete"):
                    warn(f"{self.out} holds an incomplete `{command}` (interrupted, or a write failed); "
                         "replacing its files")
                for name in old.get("files", []):
                    _remove_entry(self.out, str(name))
            clear_temporaries(self.out)  # of a run killed before it could remove them
            refuse_links(self.out)
            self._write_manifest(False)
        except BaseException:
            self.close()
            raise

    def _check(self) -> dict | None:
        """The earlier run's manifest (None: a new or empty folder), or an InputError for a folder
        that holds something else."""
        command, old = self.command, None
        if self.out.is_dir():
            path = self.out / self.MANIFEST
            if path.exists():
                try:
                    old = json.loads(path.read_text())
                except (OSError, ValueError):
                    old = {}
                if not isinstance(old, dict) or old.get("command") != command:
                    raise InputError(f"`--out` {self.out} holds other results than a `{command}` "
                                     f"({self.MANIFEST} is not one of `{command}`'s); give another directory")
            elif any(p.name != LOCK for p in self.out.iterdir()):
                raise InputError(f"`--out` {self.out} is not empty and holds no results of so3control "
                                 f"(no {self.MANIFEST}); give a new or empty directory")
        return old

    def path(self, name: str) -> Path:
        """The path of file ``name`` in the folder (subfolders made, real folders: ``real_dir``),
        listed in the manifest."""
        real_dir(self.out, Path(name).parent)
        p = self.out / name
        if name not in self.files:
            self.files.append(name)
            self._write_manifest(False)
        return p

    def add(self, paths) -> None:
        """List files already written into the folder (by matplotlib, a library)."""
        for p in paths:
            p = Path(p)  # the folder resolved, not the file: it is a file of ours, not a link
            name = str((p.parent.resolve() / p.name).relative_to(self.out.resolve()))
            if name not in self.files:
                self.files.append(name)
        self._write_manifest(False)

    def write_text(self, name: str, text: str) -> Path:
        path = self.path(name)
        atomic_write_bytes(path, text.encode(), durable=False)
        return path

    def done(self) -> None:
        """Mark the folder complete and let another command have it."""
        self._write_manifest(True)
        self.close()

    def close(self) -> None:
        """Release the folder's lock (``done`` does; a failed run's is released with the process)."""
        self._lock.release()

    def _write_manifest(self, complete: bool) -> None:
        from so3control._version import __version__

        body = {"command": self.command, "complete": complete, "version": __version__, "files": self.files}
        atomic_write_bytes(self.out / self.MANIFEST, (json.dumps(body, indent=1) + "\n").encode(), durable=False)


# -- a resumable results directory (a sweep's, a tuning's) -----------------------------------------


def first_difference(a, b, where="spec") -> str | None:
    if type(a) is not type(b):
        return where
    if isinstance(a, dict):
        for k in sorted(set(a) | set(b), key=str):
            if k not in a or k not in b:
                return f"{where}.{k}"
            d = first_difference(a[k], b[k], f"{where}.{k}")
            if d:
                return d
        return None
    if isinstance(a, list):
        if len(a) != len(b):
            return f"{where} (length {len(a)} vs {len(b)})"
        for i, (x, y) in enumerate(zip(a, b)):
            d = first_difference(x, y, f"{where}[{i}]")
            if d:
                return d
        return None
    return None if a == b else where


class ManifestDir:
    """A results directory of one spec (a sweep's, a tuning's): ``MANIFEST`` (the spec, its digest,
    the results format, the package version and sources) and a lock held by the one process that
    writes it. Opening it again with the same spec resumes; with another spec it is refused with
    the first field that differs."""

    MANIFEST = "manifest.json"
    WHAT = "results"  # what it holds, for the messages ("sweep", "tuning")

    def __init__(self, out, format: int):
        self.out = Path(out)
        self.format = format
        self.manifest_path = self.out / self.MANIFEST
        self._lock = None

    def open_manifest(self, digest: str, spec: dict, **extra) -> bool:
        """Create or check DIR against (digest, spec) and lock it; True when it holds this spec's
        results already (resume). ``extra`` goes into a new manifest."""
        from so3control._jit import _SOURCE_HASH
        from so3control._version import __version__

        if self.out.exists() and not self.out.is_dir():
            raise InputError(f"--out {str(self.out)!r} is a file; give a directory")
        if self.out.is_dir() and any(p.name != LOCK for p in self.out.iterdir()) and not self.manifest_path.exists():
            raise InputError(f"--out {str(self.out)!r} exists and is not a {self.WHAT} directory (no "
                             f"{self.MANIFEST}); give a new or empty directory")
        self.out.mkdir(parents=True, exist_ok=True)
        self._acquire_lock()
        try:
            clear_temporaries(self.out)  # of a run killed before it could remove them
            refuse_links(self.out)
        except InputError:
            self.close()
            raise
        if not self.manifest_path.exists():
            manifest = {"format": self.format, "digest": digest, "version": __version__,
                        "source_hash": _SOURCE_HASH.hex(), **extra, "spec": spec}
            atomic_write_bytes(self.manifest_path, (json.dumps(manifest, indent=1, default=str) + "\n").encode())
            return False
        try:
            old = json.loads(self.manifest_path.read_text())
        except (OSError, ValueError) as e:
            self.close()
            raise InputError(f"{self.manifest_path} is unreadable ({e}); use a new --out directory") from None
        if old.get("digest") != digest:
            what = []
            if old.get("format") != self.format:
                what.append(f"it was written in results format {old.get('format')}, this is {self.format}")
            if old.get("version") != __version__:
                what.append(f"it was made by so3control {old.get('version')}, this is {__version__}")
            diff = first_difference(old.get("spec"), json.loads(json.dumps(spec, default=str)))
            if diff:
                what.append(f"the spec differs at `{diff}`")
            self.close()
            raise InputError(
                f"{self.out} holds the results of a different {self.WHAT} ({'; '.join(what) or 'digest differs'}); "
                f"refusing to mix them: use a new --out directory, or delete {self.out} to start over")
        if old.get("source_hash") != _SOURCE_HASH.hex():
            warn(f"the package's source changed since this {self.WHAT} started in {self.out}; "
                 "what remains runs the current code")
        return True

    def _acquire_lock(self) -> None:
        self._lock = FolderLock(self.out).acquire()

    def close(self) -> None:
        if self._lock is not None:
            self._lock.release()
            self._lock = None
