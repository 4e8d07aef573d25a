"""The one decorator that compiles the package's equations, and what keys their disk cache.

Every equation is a plain Python function on floats and tuples. ``jit`` compiles it with numba
(``nopython``, cached on disk), and the same function runs uncompiled when ``NUMBA_DISABLE_JIT=1``
is set: that is the package's "numpy path", the same source interpreted. A user's own compiled
component (controller law, reference, disturbance term) uses the same decorator,
``so3control.jit``.

Numba's own cache checks only the source file of the function it loads, so a kernel cached in one
module would survive an edit of an equation it calls in another. ``source_digest`` follows a
module's globals to every module whose compiled functions it can reach (the imports of compiled
modules, transitively) and hashes their sources; the package's cache locator stamps each cached
function with the digest of its own module. An edit of ``components/controllers/continuous_smc.py``
therefore recompiles what reaches it (that controller and the kernels that use it), not the other
controllers, and an edit of the CLI recompiles nothing.

This module stays at the top of the package, below every layer: ``geometry`` compiles with it first,
then ``components``, the loop's kernels and a user's laws. Its cache locator covers every module
under the package's folder, whatever the layer.

Inlining: the closed loop is written as many small functions on tuples (one per equation). numba
inlines the loop's ``stage`` and the largest equations of the paper's law (``jit_inline``); LLVM
inlines the rest, and its default threshold leaves the larger shared parts (the actuator and
reference families, a law's G and H) as calls: the standard comparison's runs took 12.7 s warm at
the default, 11.7 s at 2500, 11.0 s at 5000 (numba 0.68, 2 cores, each on an empty cache), and a
kernel 12-14 % longer to compile at 5000 than at 2500. ``INLINE_THRESHOLD`` = 2500, with the
paper's law's G, H and halves inlined by numba: its loop then runs as at 5000. An LLVM option: it
applies to every numba function compiled in this process, and changes only speed and compile
time, never results.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import hmac
import io
import os
import pickle
import stat
import sys
import tempfile
import types
from pathlib import Path

import numba
from numba.core import caching, errors
from numba.core import types as nbtypes
from numba.core.registry import CPUDispatcher

_PACKAGE_DIR = Path(__file__).resolve().parent
INLINE_THRESHOLD = 2500


def _raise_inline_threshold() -> None:
    try:
        import llvmlite.binding as llvm

        llvm.set_option("so3control", f"-inline-threshold={INLINE_THRESHOLD}")
    except Exception:  # an LLVM without the option: only slower
        pass


_raise_inline_threshold()


CACHE_ENV = "SO3CONTROL_CACHE_DIR"


def cache_dir() -> Path:
    """Where compiled kernels are kept: ``$SO3CONTROL_CACHE_DIR`` or ``~/.cache/so3control``."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "so3control" / f"numba-{numba.__version__}"


# -- a private cache ----------------------------------------------------------------------------

class CacheError(OSError):
    """The compile cache cannot be used: one line naming its folder and ``SO3CONTROL_CACHE_DIR``
    (an OSError: the CLI's exit 3, the machine's problem, not the input's). ``str()`` is the whole
    sentence; ``strerror`` the same facts worded to follow "cannot read or write files: " (the
    CLI's line for any OSError), with no filename: the folder is in the text."""

    def __init__(self, message: str, errno_: int | None = None, strerror: str | None = None):
        super().__init__(message)
        self.errno = errno_
        self.strerror = strerror or message

    def __str__(self):
        return self.args[0]


def cache_write_error(folder, e: OSError) -> CacheError:
    """The one line for an OSError under the compile cache (full disk, permissions, a file in the
    way): it names the cache's folder and how to move it, never the command's output folder."""
    if isinstance(e, CacheError):
        return e
    reason = e.strerror or str(e) or type(e).__name__
    folder = os.path.abspath(folder)
    root = os.path.abspath(cache_dir())
    ours = folder == root or folder.startswith(root + os.sep)
    # numba keeps a user's compiled functions beside their file (its own locators), NUMBA_CACHE_DIR moves them
    move = f"set {CACHE_ENV} to another folder" if ours else "set NUMBA_CACHE_DIR to another folder"
    full = e.errno in (errno.ENOSPC, getattr(errno, "EDQUOT", errno.ENOSPC))
    fix = f"free space there or {move}" if full else f"make it writable or {move}"
    what = "the compile cache" if ours else "numba's compile cache"
    return CacheError(f"cannot write {what} {folder} ({reason}); {fix}", e.errno,
                      f"{reason} in {what} {folder} ({move})")


_PRIVATE: set[str] = set()  # folders checked private in this process


def private_dir(folder) -> Path:
    """``folder`` (the compile cache or a folder in it), made private to this user.

    What the cache holds is code that runs: a folder another user can write to would let them
    plant it. Missing folders are created with mode 0700 (the cache's own parents too). An
    existing folder owned by another user, or a ``SO3CONTROL_CACHE_DIR`` writable by group or
    others, is refused (``CacheError``, nothing loaded from it): it is the user's folder, and
    changing its mode (``/tmp`` given as the cache) would be worse than the refusal. A folder the
    package created (below the cache, or the default cache itself) that is writable by others, as
    an older release made them under a umask of 002, is made 0700 again: it is this user's, and
    nothing read from it is trusted without a check (the kernels' text is compared with what the
    run generates, numba's files are signed)."""
    folder = Path(folder)
    if str(folder) in _PRIVATE:
        return folder
    try:
        _make_private(folder)
    except OSError as e:
        raise cache_write_error(e.filename if isinstance(e.filename, str) else folder, e) from None
    _PRIVATE.add(str(folder))
    return folder


def _make_private(folder: Path) -> None:
    root = cache_dir()
    given = bool(os.environ.get(CACHE_ENV))
    top = root if given else root.parent  # the highest folder the package creates and owns
    missing = []
    p = folder
    while not os.path.lexists(p) and p != p.parent:
        missing.append(p)
        p = p.parent
    for q in reversed(missing):
        try:
            os.mkdir(q, 0o700)
        except FileExistsError:  # another process made it meanwhile: checked below
            pass
    chain = [folder, *folder.parents]
    mine = chain[:chain.index(top) + 1] if top in chain else [folder]
    for q in reversed(mine):
        _check_private(q, fixable=not (given and q == root))


def _check_private(folder: Path, fixable: bool) -> None:
    st = os.stat(folder)
    if not stat.S_ISDIR(st.st_mode):
        raise CacheError(f"the compile cache {folder} is not a folder; set {CACHE_ENV} to a folder of your own",
                         errno.ENOTDIR, f"the compile cache {folder} is not a folder (set {CACHE_ENV} to a folder)")
    if st.st_uid != os.geteuid():
        raise CacheError(f"the compile cache {folder} belongs to another user (uid {st.st_uid}); nothing is loaded "
                         f"from it: set {CACHE_ENV} to a folder of your own", errno.EPERM,
                         f"the compile cache {folder} belongs to another user (uid {st.st_uid}), nothing is loaded "
                         f"from it (set {CACHE_ENV} to a folder of your own)")
    if st.st_mode & 0o022:
        if not fixable:
            mode = f"{stat.S_IMODE(st.st_mode):o}"
            raise CacheError(f"the compile cache {folder} can be written by other users (mode {mode}); nothing is "
                             f"loaded from it: make it private (chmod 700 {folder}) or set {CACHE_ENV} to a folder "
                             "of your own", errno.EPERM,
                             f"the compile cache {folder} can be written by other users (mode {mode}), nothing is "
                             f"loaded from it (chmod 700 {folder}, or set {CACHE_ENV} to a folder of your own)")
        os.chmod(folder, 0o700)


# -- dependency digests -------------------------------------------------------------------------

_MODULE_DEPS: dict[str, frozenset[str]] = {}  # module name -> module names its compiled code can reach


def _is_compiled(obj) -> bool:
    return isinstance(obj, CPUDispatcher) or getattr(obj, "_so3control_jit", False)


def _direct_deps(module: types.ModuleType) -> set[str]:
    """Modules whose compiled functions ``module``'s globals name: itself, the modules of compiled
    functions imported by name, and imported modules that define compiled functions."""
    deps = {module.__name__}
    for value in vars(module).values():
        if _is_compiled(value):
            deps.add(getattr(value, "__module__", None) or getattr(value.py_func, "__module__", ""))
        elif isinstance(value, types.ModuleType) and value is not module:
            if any(_is_compiled(v) for v in vars(value).values()):
                deps.add(value.__name__)
    deps.discard("")
    return deps


def module_closure(name: str) -> frozenset[str]:
    """Every module whose compiled code the module ``name`` can reach, itself included."""
    if name in _MODULE_DEPS:
        return _MODULE_DEPS[name]
    seen: set[str] = set()
    todo = [name]
    while todo:
        n = todo.pop()
        if n in seen or n not in sys.modules:
            continue
        seen.add(n)
        todo.extend(_direct_deps(sys.modules[n]) - seen)
    result = frozenset(seen)
    if all(m in sys.modules for m in seen):
        _MODULE_DEPS[name] = result
    return result


def _module_source(name: str) -> bytes:
    module = sys.modules.get(name)
    path = getattr(module, "__file__", None)
    if path and os.path.exists(path):
        return Path(path).read_bytes()
    return name.encode()  # no file (e.g. an interactive session): the name only


_OWN_SOURCE = Path(__file__).read_bytes()  # how everything is compiled: part of every compiled function's identity


def source_digest(*module_names: str) -> str:
    """Hex digest of the sources of every module the given modules' compiled code can reach, and of
    this file (its decorators' options and call typing change the machine code of all of them)."""
    names = sorted(set().union(*(module_closure(n) for n in module_names)))
    digest = hashlib.sha256(numba.__version__.encode() + _OWN_SOURCE)
    for n in names:
        digest.update(n.encode() + b"\0")
        digest.update(_module_source(n))
    return digest.hexdigest()


def _package_source_hash() -> bytes:
    """Hash of every package module that holds compiled code: the sweeps' record of which sources
    computed a table (see ``sweep``)."""
    digest = hashlib.sha256()
    for path in sorted(_PACKAGE_DIR.rglob("*.py")):
        text = path.read_bytes()
        if b"so3control._jit import" in text or path.name == "_jit.py":
            digest.update(str(path.relative_to(_PACKAGE_DIR)).encode())
            digest.update(text)
    return digest.digest()


_SOURCE_HASH = _package_source_hash()


# -- the package's cache locator ----------------------------------------------------------------

# numba 0.68 made these names public; older releases have them with a leading underscore.
_BaseLocator = getattr(caching, "UserProvidedCacheLocator", None) or caching._UserProvidedCacheLocator
_CacheImpl = getattr(caching, "CacheImpl", None) or caching._CacheImpl


class _PackageCacheLocator(_BaseLocator):
    """Cache locator for this package's functions, stamped with the digest of the sources their
    module's compiled code can reach (computed when the cache is first read, after imports)."""

    def __init__(self, py_func, py_file):
        self._py_file = py_file
        self._module = py_func.__module__
        self._lineno = py_func.__code__.co_firstlineno
        self._cache_path = str(cache_dir() / self.get_suitable_cache_subpath(py_file))

    def get_source_stamp(self):
        return source_digest(self._module)

    def ensure_cache_path(self):
        private_dir(self._cache_path)
        tempfile.TemporaryFile(dir=self._cache_path).close()  # as numba's: the folder can be written

    @classmethod
    def from_function(cls, py_func, py_file):
        try:
            inside = Path(py_file).resolve().is_relative_to(_PACKAGE_DIR)
        except (OSError, ValueError):
            return None
        if not inside:
            return None
        self = cls(py_func, py_file)
        try:
            self.ensure_cache_path()
        except OSError:
            return None
        return self


if _PackageCacheLocator not in _CacheImpl._locator_classes:
    _CacheImpl._locator_classes.insert(0, _PackageCacheLocator)


# -- numba's files, signed --------------------------------------------------------------------

_KEY_NAME = "signing.key"
_KEYS: dict[str, bytes] = {}  # cache folder -> the key that signs the numba files written under it
_MAGIC = b"so3control signed numba cache 1\n"


def signing_key(root=None) -> bytes:
    """The secret that signs numba's cache files: 32 random bytes in ``<cache>/signing.key`` (0600),
    made on first use. One that is not a regular file of this user's, mode 0600, of 32 bytes (an
    older or a tampered one) is replaced: what it signed is then compiled again."""
    root = Path(root if root is not None else cache_dir())
    found = _KEYS.get(str(root))
    if found is not None:
        return found
    private_dir(root)
    try:
        key = _make_key(root / _KEY_NAME)
    except OSError as e:
        raise cache_write_error(root, e) from None
    _KEYS[str(root)] = key
    return key


def _make_key(path: Path) -> bytes:
    root = path.parent
    key = _read_key(path)
    if key is None:
        fd, tmp = tempfile.mkstemp(dir=root, prefix=".key.")  # mode 0600
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(os.urandom(32))
            try:
                os.link(tmp, path)  # atomic, and never over another process's key
            except FileExistsError:
                if _read_key(path) is None:
                    os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
        key = _read_key(path)
        if key is None:
            raise CacheError(f"cannot keep the compile cache's key in {root}; set {CACHE_ENV} to a folder of your own")
    return key


def _read_key(path: Path) -> bytes | None:
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    except FileNotFoundError:
        return None
    except OSError as e:
        if e.errno == errno.ELOOP:  # a symbolic link: not ours
            return None
        raise
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(f.fileno())
        if not stat.S_ISREG(st.st_mode) or st.st_uid != os.geteuid() or st.st_mode & 0o077 or st.st_size != 32:
            return None
        return f.read()


class NotSignedError(Exception):
    """A numba cache file this package did not write (or that changed since): never unpickled."""


class _SignedCacheFile(caching.IndexDataCacheFile):
    """numba's index (``.nbi``) and data (``.nbc``) files, signed: both are pickles, and unpickling
    runs whatever code the pickle names, so a file planted in a cache folder (a scenario's
    ``__pycache__`` shared with it, a cache another user could write to) ran at load.

    Each file is written as ``_MAGIC``, an HMAC-SHA256 of its name and payload keyed with
    ``signing_key()`` of the cache it belongs to, then numba's own bytes; a file is read whole and
    its HMAC checked before anything in it is unpickled: one that does not match raises
    ``NotSignedError`` (``_HealingCache`` warns and compiles again). In the file itself rather than in a
    sidecar: one ``os.replace`` writes both, so two processes of a sweep saving the same function
    cannot leave a file and a signature of different writes. The files are named ``*.signed.nbi``
    and ``*.signed.<n>.nbc``: numba's unsigned files of an older release are not read (compiled
    again once, silently), and numba's own caches never meet these."""

    def __init__(self, cache_path, filename_base, source_stamp, root):
        super().__init__(cache_path, f"{filename_base}.signed", source_stamp)
        self._root = root

    def _mac(self, path, payload: bytes) -> bytes:
        message = os.path.basename(path).encode() + b"\0" + payload
        return hmac.new(signing_key(self._root), message, hashlib.sha256).digest()

    def _read_signed(self, path) -> bytes:
        with open(path, "rb") as f:
            blob = f.read()
        n = len(_MAGIC)
        mac, payload = blob[n:n + 32], blob[n + 32:]
        if not blob.startswith(_MAGIC) or not hmac.compare_digest(mac, self._mac(path, payload)):
            raise NotSignedError(f"{os.path.basename(path)} is not signed by this cache")
        return payload

    def save(self, key, data):
        try:
            return super().save(key, data)
        except NotSignedError:  # an index not ours appeared since the load: replaced by this one
            Path(self._index_path).unlink(missing_ok=True)
            return super().save(key, data)

    def _load_index(self):
        """numba's ``_load_index``, on the checked bytes."""
        try:
            payload = self._read_signed(self._index_path)
        except FileNotFoundError:
            return {}
        f = io.BytesIO(payload)
        if pickle.load(f) != self._version:
            return {}
        stamp, overloads = pickle.loads(f.read())
        return overloads if stamp == self._source_stamp else {}

    def _load_data(self, name):
        return pickle.loads(self._read_signed(self._data_path(name)))

    @contextlib.contextmanager
    def _open_for_write(self, filepath):
        """numba's writer (a temporary file, then ``os.replace``) of the signed bytes, mode 0600."""
        buffer = io.BytesIO()
        yield buffer
        payload = buffer.getvalue()
        blob = _MAGIC + self._mac(filepath, payload) + payload
        tmp = f"{filepath}.tmp.{os.urandom(8).hex()}"
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
            try:
                with os.fdopen(fd, "wb") as f:
                    f.write(blob)
                os.replace(tmp, filepath)
            finally:
                if os.path.exists(tmp):
                    os.unlink(tmp)
        except OSError as e:
            raise cache_write_error(self._cache_path, e) from None


_COMPILE_LISTENERS: list = []  # called with a loop's label as numba starts compiling it (on_loop_compile)


def on_loop_compile(listener):
    """Call ``listener(label)`` each time a loop (``jit_nogil``: a kernel's ``run_chunk``) is not
    in the compile cache and numba starts compiling it, which takes tens of seconds; ``label``
    names the loop. Not called for a loop loaded from the cache. The library prints nothing: the
    CLI listens. Returns a function that removes the listener."""
    _COMPILE_LISTENERS.append(listener)
    return lambda: _COMPILE_LISTENERS.remove(listener)


def loop_compiles() -> int:
    """How many loops this process compiled (not found in the compile cache) so far."""
    return _compiled_loops[0]


_compiled_loops = [0]


class _HealingCache(caching.FunctionCache):
    """numba's function cache on signed files (``_SignedCacheFile``), healing what it cannot read.
    A damaged, foreign or unsigned index (``.nbi``) or data file (``.nbc``): empty, truncated,
    garbage, another function's, planted, raises at every later load, for good. Here that is one
    warning: the index is removed, the function compiled again and its cache written anew
    (atomically). ``label``: set on a loop's cache (``jit_nogil``), whose misses are announced
    (``on_loop_compile``)."""

    label = None

    def __init__(self, py_func):
        super().__init__(py_func)
        plain = self._cache_file
        self._cache_file = _SignedCacheFile(plain._cache_path, self._impl.filename_base, plain._source_stamp,
                                            cache_dir())

    def save_overload(self, sig, data):
        try:
            return super().save_overload(sig, data)
        except OSError as e:  # the folder made (numba's locators), the key, a file written
            raise cache_write_error(self._cache_path, e) from None

    def load_overload(self, sig, target_context):
        found = self._load_or_heal(sig, target_context)
        if found is None and self.label is not None:  # numba compiles it next
            _compiled_loops[0] += 1
            for listener in list(_COMPILE_LISTENERS):
                listener(self.label)
        return found

    def _load_or_heal(self, sig, target_context):
        try:
            signing_key(self._cache_file._root)
        except OSError:  # a cache that cannot be used: nothing loaded (kernel() or the save says why)
            return None
        try:
            return super().load_overload(sig, target_context)
        except Exception as e:  # whatever a damaged file makes pickle or numba raise
            index = Path(self._cache_file._index_path)
            from so3control.exceptions import warn

            name = f"{self._py_func.__module__}.{self._py_func.__qualname__}"
            reason = str(e) if isinstance(e, NotSignedError) else type(e).__name__
            warn(f"the compile cache of {name} was unreadable ({reason}); compiling it again "
                 f"and rewriting {index.name} in {index.parent}")
            try:
                index.unlink()
            except OSError:
                pass
            return None


def on_disk(dispatcher) -> bool:
    """Whether numba's disk cache holds a compiled version of ``dispatcher`` (its index file)."""
    try:
        return os.path.exists(dispatcher._cache._cache_file._index_path)
    except AttributeError:  # uncompiled (NUMBA_DISABLE_JIT) or another numba's cache layout
        return True


def _compile(func, **options):
    """numba.njit(cache=True, error_model="numpy", **options) with the package's cache and call typing."""
    compiled = numba.njit(cache=True, error_model="numpy", **options)(func)
    if not isinstance(compiled, CPUDispatcher):  # NUMBA_DISABLE_JIT=1
        compiled._so3control_jit = True
        return compiled
    compiled._cache = _HealingCache(compiled.py_func)
    compiled.get_call_template = _plain_int_calls(compiled)
    return compiled


def _plain_int_calls(dispatcher):
    """The dispatcher's ``get_call_template`` typing whole-number constants as int64.

    A compiled caller passes a constant (``_la.store(out, 5, v)``, ``mat_at(p, 1)``) as a literal
    type, and numba compiles, caches and loads the callee once per distinct value: 11 versions of
    ``_la.store`` in one loop, 4 of a rotor's command, 3 of an Euler angle's derivatives. Typed as
    int64 they share one version; LLVM still sees the constant once the callee is inlined, so the
    machine code is the same, and the compile is shorter. A callee that needs the literal (a
    heterogeneous tuple indexed by the argument) is typed with it, as before."""
    base = dispatcher.get_call_template

    def get_call_template(args, kws):
        plain = tuple(nbtypes.int64 if isinstance(a, nbtypes.IntegerLiteral) else a for a in args)
        if plain != tuple(args):
            try:
                return base(plain, kws)
            except errors.TypingError:
                pass
        return base(args, kws)

    return get_call_template


def jit_inline(func):
    """``jit`` that numba inlines into every compiled caller before typing it (``inline="always"``).
    For the loop's ``stage`` (inlined by LLVM instead it stayed a call, too large for the threshold,
    whose entry and exit counted references on its arrays: with the loop's arrays borrowed,
    ``_loop_parts.borrowed``, the loop is ≈ 13 % faster, bench_core, numba 0.68); for the kernel's
    own ``control``, summed disturbance and user metrics (not compiled and cached on their own: each
    kernel compiles 6-10 % faster); and for the paper's law's largest equations (see above)."""
    return _compile(func, inline="always")


def jit_nogil(func):
    """``jit`` that releases the GIL while it runs (the loop's entry, ``_loop.run_chunk``): a thread
    beside it (the log written as the run goes, ``results.LogWriter``) runs on another core."""
    compiled = _compile(func, nogil=True)
    if isinstance(compiled, CPUDispatcher):
        compiled._cache.label = f"{func.__module__}.{func.__qualname__}"  # a kernel names it by its controller
    return compiled


def jit(func):
    """Compile ``func`` in nopython mode, cached, with numpy's error model (no zero-division checks).

    Under ``NUMBA_DISABLE_JIT=1`` the function is returned uncompiled, marked so that the
    dependency digests still see it."""
    return _compile(func)
