"""Faults for the tests of issue 16: signals at chosen moments, full and read-only disks, another user.

Everything here waits for *events* (a file appearing, a line on stderr, a
process ending), never for a time: the timeouts are only guards against a
hang, generous enough for a machine whose every core is busy.

* :func:`hooked_cli` runs ``missionplan ARGS`` in a fresh interpreter after
  a few lines of hook code (patching a function so that the process sends
  itself a signal, or fills its disk, at an exact point of the run).
* :class:`Stderr` collects a running process's stderr in a thread, so a test
  can wait for a line while the process goes on writing.
* :func:`wait_for` polls a condition until it holds (or the process ends,
  or the guard runs out).
* :func:`small_filesystem` mounts a tmpfs of a given size (root only; skips otherwise).
* :func:`other_user` gives ``subprocess`` keyword arguments that run a command as
  the user ``nobody`` when the tests run as root, so file permissions apply.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Sequence

import pytest

#: guard against a hang (seconds): never reached on a working build, however busy the machine
GUARD_S = 600.0


def cli_env(extra: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment e2e_util.run_cli gives the command line."""
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    env.setdefault("PYTHONHASHSEED", "0")
    env["COLUMNS"] = "200"
    if extra:
        env.update(extra)
    return env


def hooked_cli(args: Sequence[str], cwd: Path, hook: str = "", *, env: Mapping[str, str] | None = None,
               **popen: Any) -> subprocess.Popen[str]:
    """Start ``missionplan ARGS`` in ``cwd`` after running ``hook`` (Python source) in the same interpreter.

    The hook sees ``os``, ``signal``, ``sys`` and ``Path`` and usually wraps a function of
    missionplan. Output is captured as text; stdin is closed.
    """
    code = ("import os, signal, sys\nfrom pathlib import Path\n"
            "os.environ.setdefault('NUMBA_THREADING_LAYER', 'workqueue')\n"     # as main() sets it, before numba
            + textwrap.dedent(hook) + (
        "\nfrom missionplan.cli import main\nsys.exit(main(sys.argv[1:]))\n"))
    return subprocess.Popen([sys.executable, "-c", code, *map(str, args)], cwd=str(cwd), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True, env=cli_env(env), **popen)


def wrap_hook(module: str, name: str, *, before: str = "", after: str = "", once: bool = True) -> str:
    """Hook code (for :func:`hooked_cli`) that wraps the function ``module.name``.

    ``before`` runs before the call (it sees the arguments as ``a`` and ``k``), ``after`` after it
    (it also sees ``result``); with ``once`` only around the first call. Callers that look the name up in
    ``module`` at call time (a module global, or an import inside a function) get the wrapper.
    """
    indent = " " * 8
    body_before = textwrap.indent(textwrap.dedent(before).strip() or "pass", indent)
    body_after = textwrap.indent(textwrap.dedent(after).strip() or "pass", indent)
    return f"""
import importlib as _il
_mod = _il.import_module({module!r})
_real_{name} = getattr(_mod, {name!r})
_fired_{name} = []
def _wrapped_{name}(*a, **k):
    first = not _fired_{name}
    _fired_{name}.append(1)
    if first or not {once!r}:
{body_before}
    result = _real_{name}(*a, **k)
    if first or not {once!r}:
{body_after}
    return result
setattr(_mod, {name!r}, _wrapped_{name})
"""


def raise_signals(*names: str) -> str:
    """Hook statement(s): the process sends itself these signals (``"SIGINT"``, ``"SIGTERM"``), one by one."""
    return "\n".join(f"signal.raise_signal(signal.{n})" for n in names)


class Stderr:
    """The stderr (or stdout) of a running process, read in a thread; :meth:`wait_for` a text in it."""

    def __init__(self, proc: subprocess.Popen[str], stream: str = "stderr") -> None:
        self.proc = proc
        self._stream = getattr(proc, stream)
        self._chunks: list[str] = []
        self._cond = threading.Condition()
        self._done = False
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while True:
            chunk = self._stream.read(1) if self._stream is not None else ""
            with self._cond:
                if not chunk:
                    self._done = True
                    self._cond.notify_all()
                    return
                self._chunks.append(chunk)
                self._cond.notify_all()

    @property
    def text(self) -> str:
        with self._cond:
            return "".join(self._chunks)

    def wait_for(self, needle: str, guard_s: float = GUARD_S) -> str:
        """Block until ``needle`` appears; fail if the stream ends first (the process exited)."""
        end = time.monotonic() + guard_s
        with self._cond:
            while needle not in "".join(self._chunks):
                if self._done:
                    raise AssertionError(f"the process ended (exit {self.proc.poll()}) before printing {needle!r}:\n"
                                         + "".join(self._chunks)[-3000:])
                left = end - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"{needle!r} not printed within the {guard_s:.0f} s guard")
                self._cond.wait(timeout=min(left, 1.0))
            return "".join(self._chunks)

    def finish(self, guard_s: float = GUARD_S) -> str:
        """Wait for the stream to end (the process exited) and return all of it."""
        self._thread.join(timeout=guard_s)
        return self.text


def wait_for(condition: Callable[[], Any], what: str, proc: subprocess.Popen[str] | None = None,
             guard_s: float = GUARD_S, poll_s: float = 0.02) -> Any:
    """Poll ``condition()`` until it is truthy (returned); fail when ``proc`` exits first or the guard runs out."""
    end = time.monotonic() + guard_s
    while True:
        value = condition()
        if value:
            return value
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"the process ended (exit {proc.returncode}) before {what}")
        if time.monotonic() > end:
            raise AssertionError(f"{what}: not within the {guard_s:.0f} s guard")
        time.sleep(poll_s)


@contextmanager
def ended_at_exit(proc: subprocess.Popen[str]) -> Iterator[subprocess.Popen[str]]:
    """Make sure ``proc`` is gone when the block ends, also when an assertion inside it failed.

    SIGTERM first (a sweep then stops its pool workers), SIGKILL if it is still there after a minute.
    """
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.communicate(timeout=60)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.communicate()


def hidden_entries(folder: Path) -> list[str]:
    """Hidden entries of ``folder`` (staging folders, lock files, temporary files)."""
    return sorted(p.name for p in Path(folder).iterdir() if p.name.startswith("."))


# ----------------------------------------------------------------------------------------------
# file systems and users


def _can_mount() -> bool:
    return hasattr(os, "geteuid") and os.geteuid() == 0 and shutil.which("mount") is not None


@contextmanager
def small_filesystem(size: str, where: Path) -> Iterator[Path]:
    """A tmpfs of ``size`` (mount's syntax: ``"1m"``) mounted on the new folder ``where``; unmounted at the end.

    Skips the test when the tests do not run as root or the mount is refused (a container without
    CAP_SYS_ADMIN).
    """
    if not _can_mount():
        pytest.skip("mounting a small file system needs root (tests run as another user)")
    where = Path(where)
    where.mkdir(parents=True, exist_ok=True)
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size},mode=0755", "tmpfs", str(where)],
                         capture_output=True, text=True)
    if res.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {res.stderr.strip()}")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], capture_output=True)


def remount_read_only(where: Path) -> None:
    """Make the tmpfs mounted on ``where`` read-only."""
    subprocess.run(["mount", "-o", "remount,ro", str(where)], check=True, capture_output=True)


def other_user() -> dict[str, Any]:
    """``subprocess`` keyword arguments that run a command as ``nobody`` when we are root (else: as we are).

    Running as root, the tests would never see a permission refused; a child that drops to
    ``nobody`` does. The child's folders must be reachable by it (see :func:`shared_tmp`).
    """
    if not hasattr(os, "geteuid") or os.geteuid() != 0:
        return {}
    import pwd

    try:
        nobody = pwd.getpwnam("nobody")
    except KeyError:
        pytest.skip("running as root and there is no user 'nobody' to drop to")
    kw = {"user": nobody.pw_uid, "group": nobody.pw_gid, "extra_groups": []}
    try:
        ok = subprocess.run([sys.executable, "-c", "import missionplan.cli"], capture_output=True, timeout=300,
                            **kw).returncode == 0
    except OSError:
        ok = False
    if not ok:
        pytest.skip(f"running as root, and 'nobody' cannot run this Python ({sys.executable} or its packages are "
                    f"not readable by other users), so no permission can be refused here")
    return kw


@contextmanager
def shared_tmp() -> Iterator[Path]:
    """A temporary folder every user can enter (pytest's own tmp_path is private to its user)."""
    d = Path(tempfile.mkdtemp(prefix="missionplan-faults-"))
    os.chmod(d, 0o755)
    try:
        yield d
    finally:
        shutil.rmtree(d, ignore_errors=True)


#: Hook code: a function that fills the file system holding ``path`` (its argument) to the last byte.
FILL_DISK = """
def fill_disk(path):
    import errno
    with open(Path(path).parent / "filler.bin", "wb", buffering=0) as fh:
        block = bytes(1 << 16)
        while True:
            try:
                fh.write(block)
            except OSError as exc:
                if exc.errno != errno.ENOSPC:
                    raise
                if len(block) == 1:
                    return
                block = block[: len(block) // 2]
"""
