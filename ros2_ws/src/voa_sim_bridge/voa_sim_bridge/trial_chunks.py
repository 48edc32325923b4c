"""Grasp trials in chunks: one task per chunk of (pose, grasp) pairs, kept on disk, resumable.

The pairs of a run are cut, in their given order, into chunks of ``chunk_pairs``; chunk ``i``
is one task (:func:`voa_sim_bridge.grasp_trials.run_chunk`), run in this process, in a local
process pool or on a Dask cluster. Every attempt is seeded by its own ``(seed, pose, grasp,
trial)`` (:func:`voa_sim_bridge.trial_model.trial_seed`), so a chunk's result does not
depend on where, when or next to what it ran: the matrix is identical for any number of
workers and any scheduler.

Resume. With ``chunk_dir``, every finished chunk is written as soon as it arrives to
``chunk_dir/<key>/c<index>.npz`` (rows ``[pose, grasp, successes, trials, skipped]``, written
to a temporary name and renamed, so a file is complete or absent), with ``settings.json``
describing the run. ``<key>`` is a hash of everything that decides the results (the trial
model's arrays, the parameters, trials, noise, seed, method, adaptive width, pairs and chunk
size): a rerun with the same settings after a crash or a lost worker reads the finished
chunks back and runs only the others; different settings never mix.

A Dask cluster reschedules the tasks of a worker that died on the others (Dask's own
``allowed-failures`` rule); the chunk files make even the loss of the client recoverable.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from voa_sim_bridge.grasp_trials import run_chunk
from voa_sim_bridge.trial_model import TrialModel, TrialParams

__all__ = ["run_chunks", "chunk_key", "load_finished"]


def chunk_key(
    model: TrialModel,
    pairs: NDArray[np.int64],
    trials: int,
    noise: float,
    seed: int,
    params: TrialParams,
    method: str,
    adaptive: float | None,
    chunk_pairs: int,
) -> str:
    """Hex digest naming a run's chunk folder (see the module docstring)."""
    h = hashlib.sha256()
    h.update(model.token.encode())
    for a in (model.poses, model.grasps, model.widths, pairs):
        arr = np.ascontiguousarray(a)
        h.update(str(arr.shape).encode())
        h.update(arr.tobytes())
    h.update(repr((params, int(trials), float(noise), int(seed), method, adaptive)).encode())
    h.update(str(int(chunk_pairs)).encode())
    return h.hexdigest()[:20]


def load_finished(folder: Path, n_chunks: int) -> dict[int, NDArray[np.int64]]:
    """Finished chunks of a run folder: index -> (k, 5) rows (unreadable files are ignored
    and rerun)."""
    out: dict[int, NDArray[np.int64]] = {}
    if not folder.is_dir():
        return out
    for f in folder.glob("c*.npz"):
        try:
            idx = int(f.stem[1:])
            with np.load(f) as z:
                rows = np.asarray(z["rows"], dtype=np.int64)
        except (ValueError, OSError, KeyError, EOFError):
            continue
        if 0 <= idx < n_chunks and rows.ndim == 2 and rows.shape[1] == 5:
            out[idx] = rows
    return out


def _save_chunk(folder: Path, idx: int, rows: NDArray[np.int64]) -> None:
    tmp = folder / f".c{idx:06d}.{os.getpid()}.tmp.npz"
    np.savez(tmp, rows=rows)
    os.replace(tmp, folder / f"c{idx:06d}.npz")


# ----------------------------------------------------------------------------- process pool
_POOL_MODEL: TrialModel | None = None


def _pool_init(model: TrialModel) -> None:
    global _POOL_MODEL
    _POOL_MODEL = model


def _pool_chunk(idx: int, pairs: NDArray[np.int64], args: tuple) -> tuple[int, NDArray]:
    assert _POOL_MODEL is not None
    return idx, run_chunk(_POOL_MODEL, pairs, *args)


def _dask_chunk(model: TrialModel, idx: int, pairs: NDArray[np.int64], args: tuple):
    return idx, run_chunk(model, pairs, *args)


def run_chunks(
    model: TrialModel,
    pairs: NDArray[np.int64],
    trials: int,
    noise: float,
    seed: int,
    params: TrialParams,
    method: str,
    adaptive: float | None,
    record: Callable[[NDArray[np.int64]], None],
    *,
    workers: int = 1,
    scheduler: Any = None,
    chunk_pairs: int = 16,
    chunk_dir: str | os.PathLike[str] | None = None,
    progress: bool = True,
    min_trials: int = 10,
) -> tuple[int, int]:
    """Run every chunk of ``pairs`` (M, 2) not already finished; ``record`` gets each chunk's
    (k, 5) rows (finished ones first). Returns ``(resumed chunks, all chunks)``."""
    from tqdm.auto import tqdm

    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    chunks = [pairs[i : i + chunk_pairs] for i in range(0, len(pairs), chunk_pairs)]
    folder: Path | None = None
    done: dict[int, NDArray[np.int64]] = {}
    if chunk_dir is not None:
        key = chunk_key(model, pairs, trials, noise, seed, params, method, adaptive, chunk_pairs)
        folder = Path(chunk_dir) / key
        folder.mkdir(parents=True, exist_ok=True)
        settings = {
            "trials": int(trials),
            "noise": float(noise),
            "seed": int(seed),
            "method": method,
            "adaptive": adaptive,
            "chunk_pairs": int(chunk_pairs),
            "n_pairs": int(len(pairs)),
            "n_chunks": len(chunks),
            "params": repr(params),
            "model_token": model.token,
        }
        (folder / "settings.json").write_text(json.dumps(settings, indent=1))
        done = load_finished(folder, len(chunks))
    bar = tqdm(
        total=len(pairs),
        initial=sum(len(r) for r in done.values()),
        desc="grasp trials",
        unit="pair",
        disable=not progress,
        smoothing=0.05,
    )
    for idx in sorted(done):
        record(done[idx])
    todo = [i for i in range(len(chunks)) if i not in done]
    args = (trials, noise, seed, params, method, adaptive, min_trials)

    def finish(idx: int, rows: NDArray[np.int64]) -> None:
        if folder is not None:
            _save_chunk(folder, idx, rows)
        record(rows)
        bar.update(len(rows))

    try:
        if scheduler is not None:
            _run_dask(scheduler, model, chunks, todo, args, finish)
        elif workers == 1 or len(todo) <= 1:
            for i in todo:
                finish(i, run_chunk(model, chunks[i], *args))
        else:
            with ProcessPoolExecutor(
                max_workers=workers, initializer=_pool_init, initargs=(model,)
            ) as ex:
                futs = [ex.submit(_pool_chunk, i, chunks[i], args) for i in todo]
                for f in as_completed(futs):
                    finish(*f.result())
    finally:
        bar.close()
    return len(done), len(chunks)


def _run_dask(
    scheduler: Any,
    model: TrialModel,
    chunks: list[NDArray[np.int64]],
    todo: list[int],
    args: tuple,
    finish: Callable[[int, NDArray[np.int64]], None],
) -> None:
    from distributed import Client
    from distributed import as_completed as dask_as_completed

    own = not isinstance(scheduler, Client)
    client = Client(scheduler) if own else scheduler
    try:
        model_f = client.scatter(model, broadcast=True)
        futs = [client.submit(_dask_chunk, model_f, i, chunks[i], args, pure=False) for i in todo]
        for f in dask_as_completed(futs):
            finish(*f.result())
    finally:
        if own:
            client.close()
