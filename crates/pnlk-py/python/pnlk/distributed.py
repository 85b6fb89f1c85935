"""Batch registration over a Ray cluster: one Ray task per pair, the model shared once.

>>> import ray, pnlk.distributed
>>> ray.init()                                  # local; ray.init(address="ray://head:10001")
>>> results = pnlk.distributed.register_pairs(pairs, refine="icp")

``pairs`` holds ``(source, template)`` tuples of arrays or file paths (paths are read by the
workers, so they must be reachable from every node). The model goes into Ray's object store
once and each worker process loads it once. Every result equals :func:`pnlk.register`'s for
that pair. A worker that dies is retried by Ray (``max_retries``); a pair that still fails,
or whose input is bad, is named in a :class:`PairError`, which keeps every result that
succeeded.

Ray is not a dependency of ``pnlk``: ``pip install ray`` (or ``pip install pnlk[ray]``).
"""

from __future__ import annotations

import os
from typing import Any, Dict, List, Optional, Sequence, Tuple

import pnlk

__all__ = ["PairError", "register_pairs"]


class PairError(RuntimeError):
    """Some pairs failed. ``failures`` lists ``(index, message)``; ``results`` holds every
    pair's result, ``None`` where it failed, so the work that succeeded is not lost."""

    def __init__(self, failures: List[Tuple[int, str]], results: List[Any]):
        self.failures = failures
        self.results = results
        lines = [f"pair {i}: {message}" for i, message in failures]
        super().__init__(f"{len(failures)} of {len(results)} pairs failed:\n" + "\n".join(lines))


def _ray() -> Any:
    try:
        import ray
    except ImportError:
        raise ImportError(
            "pnlk.distributed needs Ray: pip install ray (or pip install 'pnlk[ray]')"
        ) from None
    return ray


# A worker's models, by object-store id: each worker process parses a model once.
_MODELS: Dict[str, pnlk.Model] = {}


def _register_pair(
    model_ref: List[Any], threads: int, source: Any, template: Any, options: Dict[str, Any]
) -> pnlk.Registration:
    ray = _ray()
    # The registration's thread pool starts at the worker's first one: as many threads as the
    # task has CPUs, so that workers do not each take every core of their node.
    os.environ.setdefault("RAYON_NUM_THREADS", str(threads))
    key = model_ref[0].hex()
    model = _MODELS.get(key)
    if model is None:
        model = _MODELS[key] = ray.get(model_ref[0])
    return pnlk.register(source, template, model=model, **options)


def register_pairs(
    pairs: Sequence[Tuple[Any, Any]],
    *,
    model: pnlk.ModelLike = None,
    address: Optional[str] = None,
    num_cpus: int = 1,
    max_retries: int = 3,
    **options: Any,
) -> List[pnlk.Registration]:
    """Registers every ``(source, template)`` pair as a Ray task, with :func:`pnlk.register`'s
    keyword arguments (``options``), and returns the results in the order of ``pairs``.

    Connects to ``address`` (``ray.init(address=...)``) when Ray is not initialised yet;
    without one, starts a local instance with one worker per core. ``num_cpus``: the CPUs
    each task reserves, and the threads its registration uses. ``max_retries``: how
    often Ray reruns a task whose worker died. Raises :class:`PairError` naming the pairs
    that failed (with the others' results), ``ValueError``/``TypeError`` at once for bad
    options.
    """
    ray = _ray()
    pnlk._register_options(**options)  # bad options fail here, not in every task
    pairs = list(pairs)
    for i, pair in enumerate(pairs):
        if not (isinstance(pair, (tuple, list)) and len(pair) == 2):
            raise ValueError(f"pair {i}: a (source, template) pair is needed")
    if not ray.is_initialized():
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    model_ref = ray.put(pnlk._model(model))
    task = ray.remote(_register_pair).options(num_cpus=num_cpus, max_retries=max_retries)
    refs = [task.remote([model_ref], num_cpus, s, t, options) for s, t in pairs]
    results: List[Any] = [None] * len(refs)
    failures: List[Tuple[int, str]] = []
    for i, ref in enumerate(refs):
        try:
            results[i] = ray.get(ref)
        except ray.exceptions.RayTaskError as e:
            cause = e.cause if getattr(e, "cause", None) is not None else e
            failures.append((i, f"{type(cause).__name__}: {cause}"))
        except ray.exceptions.RayError as e:
            failures.append((i, f"{type(e).__name__}: {e}"))
    if failures:
        raise PairError(failures, results)
    return results
