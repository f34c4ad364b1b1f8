"""Worker processes that each own a block of worlds: commands go down a pipe, state comes back in shared memory.

PyBullet holds the GIL while it steps, so worlds run in parallel only in separate processes. Each
worker builds a `WorldGroup` over its rows of one shared state buffer; the backend sends the
same request to every worker first and then collects the replies, so the blocks step concurrently.
"""

from __future__ import annotations

import multiprocessing as mp
import traceback

import numpy as np

from bgr.backends.pybullet.group import WorldGroup, state_arrays

# Methods of WorldGroup a worker accepts.
_METHODS = frozenset({"step", "reset", "set_gains", "apply_object_velocity", "set_object", "set_object_mass",
                      "set_object_friction", "contacts", "track", "layout"})


class WorkerError(RuntimeError):
    """A worker process failed; the message carries its traceback."""


def _worker_main(conn, scene, robot_urdf, object_indices, buffer, layout, start, stop) -> None:
    """Entry point of a worker: build the block, then serve requests until 'close' or the pipe closes."""
    try:
        group = WorldGroup(scene, robot_urdf, object_indices, state_arrays(buffer, layout).rows(start, stop))
    except BaseException:
        conn.send(("err", traceback.format_exc()))
        return
    conn.send(("ok", None))
    try:
        while True:
            try:
                method, args = conn.recv()
            except (EOFError, OSError):
                break
            if method == "close":
                conn.send(("ok", None))
                break
            try:
                if method not in _METHODS:
                    raise ValueError(f"worker: unknown request {method!r}")
                conn.send(("ok", getattr(group, method)(*args)))
            except BaseException:
                conn.send(("err", traceback.format_exc()))
    finally:
        group.close()


class WorkerPool:
    """K processes, worker i owning worlds blocks[i] = (start, stop) of the shared state buffer."""

    def __init__(self, scene, robot_urdf, object_indices: np.ndarray, blocks: list[tuple[int, int]],
                 buffer, layout, start_method: str | None = None):
        if start_method is None:
            start_method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
        ctx = mp.get_context(start_method)
        self.blocks = blocks
        self._conns, self._procs = [], []
        try:
            for start, stop in blocks:
                parent, child = ctx.Pipe()
                proc = ctx.Process(
                    target=_worker_main, name=f"bgr-pybullet-{start}-{stop}", daemon=True,
                    args=(child, scene, robot_urdf, object_indices[start:stop], buffer, layout, start, stop))
                proc.start()
                child.close()
                self._conns.append(parent)
                self._procs.append(proc)
            for i in range(len(blocks)):
                self._recv(i)
        except BaseException:
            self.close()
            raise

    def _recv(self, i: int):
        conn, proc = self._conns[i], self._procs[i]
        while not conn.poll(1.0):
            if not proc.is_alive():
                raise WorkerError(f"PyBullet worker {i} (worlds {self.blocks[i]}) died with exit code {proc.exitcode}")
        try:
            status, value = conn.recv()
        except (EOFError, OSError) as exc:
            raise WorkerError(f"PyBullet worker {i} (worlds {self.blocks[i]}) closed its pipe") from exc
        if status != "ok":
            raise WorkerError(f"PyBullet worker {i} (worlds {self.blocks[i]}) failed:\n{value}")
        return value

    def call(self, method: str, args_per_worker: dict[int, tuple]) -> dict[int, object]:
        """Send `method(*args)` to each listed worker, then wait for all; their results by worker."""
        for i, args in args_per_worker.items():
            self._conns[i].send((method, args))
        errors, out = [], {}
        for i in args_per_worker:
            try:
                out[i] = self._recv(i)
            except WorkerError as exc:
                errors.append(str(exc))
        if errors:
            raise WorkerError("\n".join(errors))
        return out

    def close(self) -> None:
        for conn, proc in zip(self._conns, self._procs):
            try:
                if proc.is_alive():
                    conn.send(("close", ()))
            except (BrokenPipeError, OSError):
                pass
        for conn, proc in zip(self._conns, self._procs):
            proc.join(timeout=5.0)
            if proc.is_alive():
                proc.terminate()
                proc.join(timeout=5.0)
            conn.close()
        self._conns, self._procs = [], []
