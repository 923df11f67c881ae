"""How the numba kernels are built, called and compiled ahead: the first run after install.

numba compiles a kernel the first time it is called with a new combination of
argument types and keeps the machine code in its cache (``cache=True``: files
``*.nbi`` / ``*.nbc`` in ``__pycache__`` next to the sources, or under
``NUMBA_CACHE_DIR``). On a fresh install every kernel a run calls is compiled
once; this module keeps that first run short and visible.

A public kernel is a :class:`Kernel`, made with the :func:`kernel` decorator
in place of ``@njit(cache=True, parallel=...)``. It is the one front of the
kernel's numba compilations:

* **One specialisation per kernel.** A read-only array is a different numba
  type from a writable one, and a non-contiguous one from a contiguous one:
  callers passing the frozen arrays of a result object in one place and fresh
  arrays in another made numba compile the same kernel up to three times. The
  front passes every input array as a read-only C-contiguous view (no copy
  when it is contiguous already); only the arguments named in ``writes`` (the
  kernel writes into them) go through writable.
* **Serial unless parallel pays.** A ``parallel=True`` kernel compiles about
  twice as slowly as the same loop serial. A kernel declared with
  ``parallel=s`` gets both versions from one source: the serial one is used
  while numba runs one thread (``thread_count(1)``, ``NUMBA_NUM_THREADS=1``)
  and until one serial call (not counting a call that compiled) took at least
  ``s`` seconds; from then on, in this process, the parallel one. Rows are
  independent and every float sum is sequential within a row, so both give
  the same results bit for bit; only which versions get compiled depends on
  the run. ``parallel=0.0`` means "parallel whenever more than one thread".
* **Declared signatures.** ``sig`` lists the argument types the package calls
  the kernel with (as the front normalises them). Nothing is compiled at
  import; :func:`warm_kernels` compiles (or loads from the cache) the declared
  specialisations of a set of kernels before a stage, with progress, so that
  the stage itself then only loads them.
* **Compile notice.** :func:`warm_kernels` and :func:`compile_notice` report
  the first cache miss (through callbacks; the library never prints), so the
  command line can say "compiling the numba kernels for the first run after
  install (about N s, cached afterwards) ..." instead of seeming to hang.

Signature strings name one type per parameter, separated by spaces: scalars
``f8 f4 i8 i4 i2 u8 b1`` (float64, float32, int64, int32, int16, uint64,
boolean) and C-contiguous arrays ``f8[:]``, ``i4[:,:]``, ... (read-only,
except the parameters in ``writes``).
"""

from __future__ import annotations

import inspect
import logging
import time
import types as _pytypes
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from numba import types as nbtypes

__all__ = ["Kernel", "kernel", "kernels", "warm_kernels", "compile_notice", "WarmReport", "FIRST_RUN_NOTICE"]

log = logging.getLogger(__name__)

Progress = Callable[[str, float], None]
Notice = Callable[[str], None]

#: The one line shown before the first compilation (``{seconds}``: the estimate for what is left to compile).
FIRST_RUN_NOTICE = ("compiling the numba kernels for the first run after install "
                    "(about {seconds:.0f} s, cached afterwards) ...")

#: Label of the progress callback while :func:`warm_kernels` compiles.
PROGRESS_LABEL = "compiling numba kernels"

_SCALARS = {
    "f8": nbtypes.float64, "f4": nbtypes.float32, "i8": nbtypes.int64, "i4": nbtypes.int32,
    "i2": nbtypes.int16, "u8": nbtypes.uint64, "b1": nbtypes.boolean,
}

_REGISTRY: dict[str, Kernel] = {}


def _parse_sig(text: str, params: Sequence[str], writes: frozenset[str], where: str) -> tuple[Any, ...]:
    """Numba argument types of one signature string (module docstring)."""
    toks = text.split()
    if len(toks) != len(params):
        raise ValueError(f"{where}: signature {text!r} has {len(toks)} types for {len(params)} parameters")
    out = []
    for tok, name in zip(toks, params):
        base, _, rest = tok.partition("[")
        if base not in _SCALARS:
            raise ValueError(f"{where}: unknown type {tok!r} for {name!r}; use one of {sorted(_SCALARS)}")
        if not rest:
            out.append(_SCALARS[base])
            continue
        if not rest.endswith("]") or set(rest[:-1]) - {":", ","}:
            raise ValueError(f"{where}: bad array type {tok!r} for {name!r}; write e.g. f8[:,:]")
        ndim = rest.count(":")
        out.append(nbtypes.Array(_SCALARS[base], ndim, "C", readonly=name not in writes))
    return tuple(out)


def _copy_function(fn: _pytypes.FunctionType, suffix: str) -> _pytypes.FunctionType:
    """The same function under another name: numba caches it in its own files (named by qualname)."""
    g = _pytypes.FunctionType(fn.__code__, fn.__globals__, fn.__name__ + suffix, fn.__defaults__, fn.__closure__)
    g.__qualname__ = fn.__qualname__ + suffix
    g.__module__ = fn.__module__
    g.__doc__ = fn.__doc__
    g.__kwdefaults__ = fn.__kwdefaults__
    return g


class Kernel:
    """A public numba kernel: argument normalisation and the choice of its serial or parallel version.

    Made by :func:`kernel`; see the module docstring. Calling it calls the
    chosen numba dispatcher (``.serial`` or ``.parallel``, both plain numba
    dispatchers with ``cache=True``).
    """

    def __init__(self, py_func: _pytypes.FunctionType, *, parallel: float | None, writes: Sequence[str],
                 sig: str | Sequence[str], stages: Sequence[str], compile_s: float) -> None:
        where = f"{py_func.__module__}.{py_func.__name__}"
        params = list(inspect.signature(py_func).parameters)
        bad = [w for w in writes if w not in params]
        if bad:
            raise ValueError(f"{where}: writes names unknown parameters {bad}; parameters are {params}")
        if parallel is not None and not parallel >= 0.0:
            raise ValueError(f"{where}: parallel must be None or a number of seconds >= 0, got {parallel!r}")
        self.__name__ = py_func.__name__
        self.__qualname__ = py_func.__qualname__
        self.__module__ = py_func.__module__
        self.__doc__ = py_func.__doc__
        self.__wrapped__ = py_func
        self.name = f"{py_func.__module__.rsplit('.', 1)[-1]}.{py_func.__name__}"
        self.stages = tuple(stages)
        self.compile_s = float(compile_s)
        self._writes = frozenset(params.index(w) for w in writes)
        sigs = [sig] if isinstance(sig, str) else list(sig)
        self.signatures = tuple(_parse_sig(s, params, frozenset(writes), where) for s in sigs)
        self.parallel_after_s = parallel
        if parallel is None:
            self.serial = numba.njit(cache=True)(py_func)
            self.parallel = None
        else:
            self.serial = numba.njit(cache=True, error_model="numpy")(_copy_function(py_func, "__serial"))
            self.parallel = numba.njit(cache=True, parallel=True)(py_func)
        # performance memo only (never changes a result): a serial call was slow enough for the parallel version
        self._parallel_pays = parallel == 0.0

    def __repr__(self) -> str:
        return f"<Kernel {self.name}{' (serial + parallel)' if self.parallel is not None else ''}>"

    def _normalise(self, args: tuple[Any, ...]) -> list[Any]:
        out = list(args)
        for i, a in enumerate(args):
            if isinstance(a, np.ndarray) and i not in self._writes:
                if not a.flags.c_contiguous:
                    a = np.ascontiguousarray(a)
                if a.flags.writeable:
                    a = a.view()
                    a.flags.writeable = False
                out[i] = a
        return out

    def __call__(self, *args: Any) -> Any:
        a = self._normalise(args)
        par = self.parallel
        if par is None:
            return self.serial(*a)
        if self._parallel_pays and numba.config.NUMBA_NUM_THREADS > 1 and numba.get_num_threads() > 1:
            return par(*a)
        d = self.serial
        n = len(d.overloads)
        t0 = time.perf_counter()
        out = d(*a)
        if not self._parallel_pays and len(d.overloads) == n and \
                time.perf_counter() - t0 >= float(self.parallel_after_s):  # type: ignore[arg-type]
            self._parallel_pays = True
        return out

    @property
    def dispatchers(self) -> tuple[Any, ...]:
        """The numba dispatchers behind this kernel (serial first)."""
        return (self.serial,) if self.parallel is None else (self.serial, self.parallel)


def kernel(*, sig: str | Sequence[str], stages: Sequence[str] = (), parallel: float | None = None,
           writes: Sequence[str] = (), compile_s: float = 1.0) -> Callable[[Any], Kernel]:
    """Decorator making a public :class:`Kernel` of a function written for numba.

    Parameters
    ----------
    sig : str or sequence of str
        The declared argument types (module docstring), one string per specialisation.
    stages : sequence of str
        The stages whose calls these signatures are ("grid", "visibility", ...): what
        :func:`warm_kernels` compiles for them.
    parallel : float or None
        None: serial only. Seconds: also a ``parallel=True`` version, used once more than
        one thread runs and a serial call took at least this long (0: at once).
    writes : sequence of str
        Parameters the kernel writes into (passed through writable, as given).
    compile_s : float
        Typical cold compile seconds of the declared signatures (serial), for the notice's
        estimate and the progress weights.
    """

    def deco(fn: Any) -> Kernel:
        k = Kernel(fn, parallel=parallel, writes=writes, sig=sig, stages=stages, compile_s=compile_s)
        _REGISTRY[k.name] = k
        return k

    return deco


def kernels(which: str | Sequence[str] = "all") -> list[Kernel]:
    """The kernels of the named stages or kernel names (``"geometry.visibility_candidates"``), in declaration order.

    Imports both kernel modules first. ``"all"``: every kernel.
    """
    from . import ga, geometry  # noqa: F401  (registers their kernels)

    names = [which] if isinstance(which, str) else list(which)
    known_stages = {s for k in _REGISTRY.values() for s in k.stages}
    for n in names:
        if n != "all" and n not in known_stages and n not in _REGISTRY and \
                not any(k.__name__ == n for k in _REGISTRY.values()):
            raise ValueError(f"unknown kernel stage or name {n!r}; stages are {sorted(known_stages)}, "
                             f"kernels {sorted(_REGISTRY)}")
    return [k for k in _REGISTRY.values()
            if "all" in names or k.name in names or k.__name__ in names or set(k.stages) & set(names)]


# --------------------------------------------------------------------------- compile events


class _CompileWatch(numba.core.event.Listener):
    """Counts the outermost numba compilations (cache misses) of this package's kernels."""

    def __init__(self, on_first: Callable[[str], None] | None = None) -> None:
        self.depth = 0
        self.compiled: list[str] = []
        self.seconds = 0.0
        self._t0 = 0.0
        self._on_first = on_first

    def on_start(self, event: Any) -> None:
        if self.depth == 0:
            fn = event.data["dispatcher"].py_func
            name = f"{fn.__module__}.{fn.__name__}"
            if not self.compiled and self._on_first is not None:
                self._on_first(name)
            self.compiled.append(name)
            self._t0 = time.perf_counter()
        self.depth += 1

    def on_end(self, event: Any) -> None:
        self.depth -= 1
        if self.depth == 0:
            self.seconds += time.perf_counter() - self._t0


@contextmanager
def _watching(watch: _CompileWatch) -> Iterator[_CompileWatch]:
    numba.core.event.register("numba:compile", watch)
    try:
        yield watch
    finally:
        numba.core.event.unregister("numba:compile", watch)


@contextmanager
def compile_notice(notice: Notice, estimate_s: float | None = None) -> Iterator[None]:
    """Call ``notice(message)`` once, at the first numba compilation inside the block.

    Catches every compilation, declared or not (a kernel called with an
    undeclared type, a stage not warmed up): wrap a whole command in it.
    ``estimate_s`` goes into the message (default: the declared compile
    seconds of every kernel; an upper bound for one command).
    """
    est = sum(k.compile_s for k in kernels("all")) if estimate_s is None else float(estimate_s)

    def first(name: str) -> None:
        log.info("first numba compilation (cache miss): %s", name)
        notice(FIRST_RUN_NOTICE.format(seconds=est))

    with _watching(_CompileWatch(first)):
        yield


@dataclass(frozen=True)
class WarmReport:
    """What :func:`warm_kernels` did: kernels compiled (cache misses) and loaded from the cache, seconds."""

    compiled: tuple[str, ...]
    loaded: tuple[str, ...]
    seconds: float

    @property
    def cold(self) -> bool:
        return bool(self.compiled)


def warm_kernels(which: str | Sequence[str] = "all", progress: Progress | None = None,
                 notice: Notice | None = None) -> WarmReport:
    """Load the declared specialisations of some kernels from numba's cache, compiling those missing.

    Call it before a stage: the stage then finds its kernels ready. On a
    warm cache it only loads them (a few milliseconds each) and calls
    neither callback. Serial versions only (the parallel ones compile when
    a run shows they pay; module docstring).

    Parameters
    ----------
    which : str or sequence of str
        Stage names ("grid", "visibility", "safety", "ga", ...), kernel names, or "all".
    progress : callable(label, fraction), optional
        Once compiling has started, called after each kernel with
        ``PROGRESS_LABEL`` and the share done (weighted by ``compile_s``); 1.0 last.
    notice : callable(message), optional
        Called once before the first compilation, with :data:`FIRST_RUN_NOTICE`
        filled in with the estimated seconds left.

    Returns
    -------
    WarmReport
    """
    ks = kernels(which)
    total = sum(k.compile_s for k in ks) or 1.0
    done = 0.0
    compiled: list[str] = []
    loaded: list[str] = []
    t0 = time.perf_counter()
    state = {"cold": False}

    def first(_name: str) -> None:
        state["cold"] = True
        if notice is not None:
            notice(FIRST_RUN_NOTICE.format(seconds=total - done))
        if progress is not None:
            progress(PROGRESS_LABEL, done / total)

    watch = _CompileWatch(first)
    with _watching(watch):
        for k in ks:
            n0 = len(watch.compiled)
            t = time.perf_counter()
            for s in k.signatures:
                k.serial.compile(s)
            if len(watch.compiled) > n0:
                compiled.append(k.name)
                log.info("compiled %s in %.1f s", k.name, time.perf_counter() - t)
            else:
                loaded.append(k.name)
            done += k.compile_s
            if state["cold"] and progress is not None:
                progress(PROGRESS_LABEL, min(done / total, 1.0))
    if state["cold"] and progress is not None and done < total:
        progress(PROGRESS_LABEL, 1.0)
    return WarmReport(tuple(compiled), tuple(loaded), time.perf_counter() - t0)
