"""The cache of compiled shared libraries (generated OCP functions, the HPIPM C layer): only code we built is loaded.

- Location: ``codegen.cache_dir``; null (the default) is a per-user folder, ``$XDG_CACHE_HOME/gpmpc/codegen`` or
  ``~/.cache/gpmpc/codegen``, never the working directory (a checkout cannot bring libraries along).
- The folder is created owner-only (0700); one owned by another user or writable by group/others is refused.
- A library is loaded only when the SHA-256 digest written beside it at build time (``<lib>.sha256``, owner-only)
  matches its content and both files are the user's and not writable by others; anything else (a planted file, an
  overwritten library, a lost digest) is rebuilt, with a warning.
- Compiler and flags are allow-listed: a known C compiler, and flags that only set optimisation, target, warnings
  or macros (nothing like ``-wrapper``, ``-fplugin=``, ``-B``, ``-specs=`` or ``@file`` that runs or reads other
  programs).
- The compiler runs in its own process group, which is killed when the stage stops (error, Ctrl-C, SIGTERM) and
  dies with the stage on Linux; a build folder left by a killed stage (``build-<pid>-*``) is removed, and what
  still runs in it killed, by the next build in the same cache.
"""

from __future__ import annotations

import contextlib
import ctypes
import fcntl
import functools
import hashlib
import logging
import os
import platform
import re
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

from gpmpc.atomic import pid_alive
from gpmpc.errors import ConfigError, SolverError

log = logging.getLogger(__name__)

_COMPILERS = re.compile(r"^(gcc|cc|clang)(-\d+(\.\d+)*)?$")
_FLAGS = re.compile(
    r"^(-O[0-3sgz]?|-Ofast|-g[0-3]?|-pipe|-march=[\w.+-]+|-mtune=[\w.+-]+|-m[a-z0-9][\w.+-]*"
    r"|-f(no-)?[a-z0-9][a-z0-9-]*|-W[a-z][a-z0-9-]*|-D[A-Za-z_]\w*(=[\w.+-]*)?|-std=[\w+]+)$"
)
_UNSAFE_F = ("-fplugin", "-fprofile", "-fdump", "-fauto-profile", "-fdebug-prefix-map", "-ffile-prefix-map")


def default_cache_dir() -> Path:
    """The per-user cache folder: $XDG_CACHE_HOME/gpmpc/codegen, else ~/.cache/gpmpc/codegen."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "gpmpc" / "codegen"


def cache_dir(setting: str | os.PathLike | None) -> Path:
    """The ``codegen.cache_dir`` setting as a trusted folder (created owner-only; refused when others can write it)."""
    path = default_cache_dir() if setting in (None, "") else Path(str(setting)).expanduser()
    path.mkdir(parents=True, exist_ok=True, mode=0o700)
    st = path.lstat()
    if stat.S_ISLNK(st.st_mode) or not stat.S_ISDIR(st.st_mode):
        raise ConfigError("codegen.cache_dir", f"{path} is not a folder", "give a folder (null = per-user cache)")
    if st.st_uid != os.getuid() or st.st_mode & 0o022:
        raise ConfigError(
            "codegen.cache_dir",
            f"{path} is owned by another user or writable by group/others "
            f"(mode {oct(st.st_mode & 0o777)}): libraries in it cannot be trusted",
            f"chmod 700 {path}, or choose another codegen.cache_dir (null = per-user cache)",
        )
    return path


def check_toolchain(compiler: str, flags: Sequence[str]) -> str:
    """The compiler's executable (a known C compiler found on PATH or given by path) after checking the flags."""
    name = Path(str(compiler)).name
    if not _COMPILERS.match(name):
        raise ConfigError(
            "codegen.compiler",
            f"{compiler!r} is not a known C compiler",
            "use gcc, cc or clang (optionally versioned, e.g. gcc-12), by name or path",
        )
    for flag in flags:
        f = str(flag)
        if not _FLAGS.match(f) or f.startswith(_UNSAFE_F):
            raise ConfigError(
                "codegen.flags",
                f"flag {f!r} is not allowed (only optimisation, target, warning and "
                "macro flags: a flag may not run or read other programs or files)",
                "e.g. codegen.flags=[-O2] or [-O3,-march=native]",
            )
    found = shutil.which(str(compiler))
    return found or ""


def native_target(compiler: str, flags: Sequence[str]) -> str:
    """What ``-march=native`` in ``flags`` means on this machine (part of a cache key, so a cache shared by machines
    never loads a library built for another CPU); empty when the flags do not ask for the native target."""
    return _native_target(compiler) if compiler and "-march=native" in [str(f) for f in flags] else ""


@functools.lru_cache(maxsize=8)
def _native_target(compiler: str) -> str:
    """The compiler's resolved target options (GCC; empty where the compiler cannot print them) and this CPU's model
    and feature flags."""
    try:
        out = subprocess.run(
            [compiler, "-march=native", "-Q", "--help=target"], capture_output=True, text=True, timeout=30.0
        ).stdout
    except (OSError, subprocess.SubprocessError):
        out = ""
    return out + "\n" + _cpu_signature()


def _cpu_signature() -> str:
    """The first CPU's model name and feature flags (Linux /proc/cpuinfo), else the platform's processor string."""
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        lines = []
    keep = {}
    for line in lines:
        key = line.split(":", 1)[0].strip()
        if key in ("model name", "flags", "Features", "CPU part") and key not in keep:
            keep[key] = line
    return "\n".join(keep.values()) or f"{platform.machine()} {platform.processor()}"


def digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _ours(path: Path) -> bool:
    try:
        st = path.lstat()
    except FileNotFoundError:
        return False
    return stat.S_ISREG(st.st_mode) and st.st_uid == os.getuid() and not st.st_mode & 0o022


def verified(lib: Path) -> bool:
    """True when ``lib`` and its digest file are ours, not writable by others, and the digest matches."""
    sidecar = lib.with_name(lib.name + ".sha256")
    if not (_ours(lib) and _ours(sidecar)):
        return False
    try:
        return sidecar.read_text().strip() == digest(lib)
    except OSError:
        return False


def _die_with_parent() -> None:  # pragma: no cover - runs in the child between fork and exec
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except OSError:
            pass


def _kill_group(pgid: int) -> None:
    try:
        os.killpg(pgid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def remove_stale_builds(cache: Path) -> None:
    """Remove build folders of stages that died (``build-<pid>-*`` with a dead pid), killing their compiler group."""
    for entry in cache.glob("build-*-*"):
        parts = entry.name.split("-")
        if len(parts) < 3 or not parts[1].isdigit() or pid_alive(int(parts[1])) or not entry.is_dir():
            continue
        try:
            _kill_group(int((entry / "pgid").read_text()))
        except (OSError, ValueError):
            pass
        shutil.rmtree(entry, ignore_errors=True)


@contextlib.contextmanager
def _build_lock(lib: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``<lib>.lock`` (owner-only; released by the kernel if this process dies)."""
    fd = os.open(lib.with_name(lib.name + ".lock"), os.O_RDWR | os.O_CREAT, 0o600)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def build_once(lib: Path, command: Callable[[Path], list[str]], *, timeout_s: float, what: str, fix: str) -> bool:
    """Make sure the cache holds a verified ``lib``: build it (:func:`build_library`) unless it is there already.
    Processes that need the same library at once (the workers of a sweep or of the tests) build it once: the
    others wait for the lock and then find it verified. Returns whether this call built it."""
    if verified(lib):
        return False
    with _build_lock(lib):
        if verified(lib):
            return False
        build_library(lib, command, timeout_s=timeout_s, what=what, fix=fix)
        return True


def build_library(lib: Path, command: Callable[[Path], list[str]], *, timeout_s: float, what: str, fix: str) -> None:
    """Compile into ``lib`` with ``command(build_folder) -> argv`` (writing ``build_folder/out.so``), then record its
    digest. The compiler runs in its own process group, killed if this call does not return normally."""
    cache = lib.parent
    remove_stale_builds(cache)
    if lib.exists() or lib.with_name(lib.name + ".sha256").exists():
        log.warning(
            "codegen: %s in the cache is not verified (planted, changed or without its digest): rebuilding", lib.name
        )
    tmp = Path(tempfile.mkdtemp(prefix=f"build-{os.getpid()}-", dir=cache))
    t0 = time.perf_counter()
    try:
        argv = command(tmp)
        log.info(
            "[codegen] compiling %s with %s %s (once: the library is cached in %s) ...",
            what,
            Path(argv[0]).name,
            " ".join(a for a in argv[1:] if a.startswith("-O")),
            cache,
        )
        proc = subprocess.Popen(
            argv,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
            preexec_fn=_die_with_parent,
        )
        (tmp / "pgid").write_text(str(proc.pid))
        try:
            _, err = proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired as exc:
            raise SolverError(
                "codegen",
                f"compiling {what} exceeded {timeout_s} s",
                "raise codegen.timeout_s or use lower optimisation flags (-O1)",
            ) from exc
        finally:
            if proc.poll() is None:
                _kill_group(proc.pid)
                proc.wait()
        if proc.returncode != 0:
            raise SolverError("codegen", f"{Path(argv[0]).name} failed on {what}: {err[-400:]}", fix)
        out = tmp / "out.so"
        os.chmod(out, 0o700)
        sidecar = tmp / "out.sha256"
        sidecar.write_text(digest(out) + "\n")
        os.chmod(sidecar, 0o600)
        os.replace(out, lib)  # atomic: concurrent builds of the same key are harmless
        os.replace(sidecar, lib.with_name(lib.name + ".sha256"))
        log.info("[codegen] compiled %s in %.1f s", what, time.perf_counter() - t0)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
