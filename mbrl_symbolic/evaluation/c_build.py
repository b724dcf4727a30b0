"""Building the compiled planner path's C source into a shared library with the system's C
compiler, cached by the hash of the source, the flags and the host, and loading it through ctypes."""
import ctypes
import hashlib
import os
import pathlib
import platform
import shutil
import subprocess
import sys
import tempfile
from typing import Optional, Sequence

from mbrl_symbolic.atomic import replacing

def compiler() -> Optional[str]:
    """The C compiler the fast path uses: ``$CC``, else ``cc``, ``gcc`` or ``clang`` on the PATH."""
    for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def _cache_dir() -> pathlib.Path:
    root = os.environ.get("MBRL_SYMBOLIC_CACHE") or os.path.join(tempfile.gettempdir(), f"mbrl_symbolic_{os.getuid()}")
    path = pathlib.Path(root)
    path.mkdir(parents=True, exist_ok=True)
    return path


# The compiler's flags and libraries, tried in turn. -march=native tunes the library to this CPU, so
# the host is part of its name, as are the flags. The first links glibc's vector math (libmvec;
# -z defs fails the link where one of its functions is missing); the second calls the scalar ones.
_FLAGS = ("-O3", "-march=native", "-fno-math-errno", "-fopenmp-simd", "-shared", "-fPIC")
BUILDS = ((_FLAGS + ("-DMBRL_SYMBOLIC_MVEC", "-Wl,-z,defs"), ("-lmvec", "-lm")), (_FLAGS, ("-lm",)))


def build(source: str) -> ctypes.CDLL:
    """Compiles ``source`` into a shared library (cached by its hash) and loads it.

    Other processes may prune the cache at any moment, so a cached library is opened rather than
    looked for first (one that is gone is built again), and a new one is loaded before it is put
    in the cache, where a prune could take it.

    Raises:
        RuntimeError: when there is no C compiler or it fails.
    """
    cc = compiler()
    if cc is None:
        raise RuntimeError("no C compiler found (set CC, or install cc/gcc/clang)")
    folder = _cache_dir()
    for flags, libraries in BUILDS:
        digest = hashlib.sha256((source + " ".join(flags + libraries) + sys.platform + platform.node() + platform.machine()
                                 ).encode()).hexdigest()[:24]
        library = folder / f"members_{digest}.so"
        try:
            return _typed(ctypes.CDLL(str(library)), library)
        except OSError:  # not built yet, or pruned since
            pass
        try:
            lib = _compile(cc, source, flags, libraries, library)
        except RuntimeError as e:
            error = e
            continue
        _prune(folder)
        return _typed(lib, library)
    raise error  # every build failed: the last one's error, the scalar build's


def _compile(cc: str, source: str, flags: Sequence[str], libraries: Sequence[str],
             library: pathlib.Path) -> ctypes.CDLL:
    """``source`` compiled into ``library``, loaded from its temporary name; raises RuntimeError
    with the compiler's message when it fails."""
    with tempfile.NamedTemporaryFile("w", suffix=".c", dir=library.parent) as src, replacing(library) as tmp:
        src.write(source)
        src.flush()
        done = subprocess.run([cc, *flags, "-o", str(tmp), src.name, *libraries], capture_output=True, text=True)
        if done.returncode != 0:
            raise RuntimeError(f"{cc} failed: {done.stderr.strip()[:500]}")
        return ctypes.CDLL(str(tmp))


def _typed(lib: ctypes.CDLL, library: pathlib.Path) -> ctypes.CDLL:
    """``lib`` with its entry points' signatures, and ``cached``: the cache file it was built as
    (a new library is loaded from its temporary name)."""
    lib.cached = library
    for name in ("routed_f32", "routed_f64"):
        fn = getattr(lib, name)
        fn.restype = ctypes.c_int64
        fn.argtypes = [ctypes.c_void_p, ctypes.c_int64, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int64] + \
            [ctypes.c_void_p] * 5
    return lib


def _prune(folder: pathlib.Path, keep: int = 256) -> None:
    """Keeps the ``keep`` most recently built libraries: every round with new expressions adds one.
    A library that another process's prune removed meanwhile is passed over."""
    built = []
    for path in folder.glob("members_*.so"):
        try:
            built.append((path.stat().st_mtime, path))
        except FileNotFoundError:
            continue
    for _, old in sorted(built)[:len(built) - keep]:
        old.unlink(missing_ok=True)
