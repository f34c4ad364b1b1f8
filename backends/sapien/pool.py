"""Run world shards in this process or in spawned worker processes, one call fanned out to all of them.

Shard 0 lives in the calling process and works while the worker processes work on theirs, so K shards
keep K cores busy with K - 1 extra processes. Workers are started with the 'spawn' method (PhysX
and torch threads do not survive fork), so scripts that build a multi-process backend need the
usual `if __name__ == "__main__":` guard.
"""

from __future__ import annotations

import multiprocessing as mp
import traceback
import warnings

import numpy as np

from bgr.backends.sapien.shard import WorldShard
from bgr.scene import SceneSpec


def _serve(conn, scene: SceneSpec, env_ids: np.ndarray, robot_urdf: str | None, pd_mode: str) -> None:
    """Worker loop: build a shard, then answer (method, args) messages until None arrives."""
    warnings.simplefilter("ignore")   # the parent has already warned about engine differences
    try:
        shard = WorldShard(scene, env_ids, robot_urdf, pd_mode)
    except Exception:
        conn.send(("err", traceback.format_exc()))
        return
    conn.send(("ok", None))
    while True:
        try:
            msg = conn.recv()
        except EOFError:
            return
        if msg is None:
            return
        method, args = msg
        try:
            conn.send(("ok", getattr(shard, method)(*args)))
        except Exception:
            conn.send(("err", traceback.format_exc()))


class ShardPool:
    """`num_shards` contiguous blocks of worlds 0..num_envs-1; shard 0 in-process, the others in workers."""

    def __init__(self, scene: SceneSpec, num_envs: int, num_shards: int, robot_urdf: str | None,
                 pd_mode: str = "drive"):
        num_shards = max(1, min(int(num_shards), int(num_envs)))
        blocks = np.array_split(np.arange(num_envs), num_shards)
        self.starts = np.array([b[0] for b in blocks], dtype=np.int64)
        self.sizes = np.array([len(b) for b in blocks], dtype=np.int64)
        self._conns, self._procs = [], []
        ctx = mp.get_context("spawn")
        try:
            for b in blocks[1:]:
                parent, child = ctx.Pipe()
                proc = ctx.Process(target=_serve, args=(child, scene, b, robot_urdf, pd_mode), daemon=True,
                                   name="bgr-sapien-worker")
                proc.start()
                child.close()
                self._conns.append(parent)
                self._procs.append(proc)
            self.local = WorldShard(scene, blocks[0], robot_urdf, pd_mode)   # builds while the workers build
            for i, conn in enumerate(self._conns):
                self._check(i + 1, "build", self._recv(i + 1, conn))
        except BaseException:
            self.close()
            raise

    @property
    def num_shards(self) -> int:
        return len(self.starts)

    def _recv(self, shard: int, conn):
        try:
            return conn.recv()
        except EOFError:
            return "err", f"worker process of shard {shard} exited unexpectedly"

    @staticmethod
    def _check(shard: int, method: str, reply):
        status, value = reply
        if status != "ok":
            raise RuntimeError(f"SAPIEN shard {shard} failed in {method}:\n{value}")
        return value

    def call(self, method: str, args: list[tuple | None]) -> list:
        """Call `method(*args[i])` on shard i (skipped where args[i] is None), the shards in parallel."""
        if len(args) != self.num_shards:
            raise ValueError(f"ShardPool.call: expected {self.num_shards} argument tuples, got {len(args)}")
        sent = []
        for i in range(1, self.num_shards):
            if args[i] is not None:
                self._conns[i - 1].send((method, args[i]))
                sent.append(i)
        results: list = [None] * self.num_shards
        error = None
        if args[0] is not None:
            try:
                results[0] = getattr(self.local, method)(*args[0])
            except Exception as exc:   # collect the workers' replies first so the pipes stay in step
                error = exc
        replies = {i: self._recv(i, self._conns[i - 1]) for i in sent}
        if error is not None:
            raise error
        for i, reply in replies.items():
            results[i] = self._check(i, method, reply)
        return results

    def call_all(self, method: str, *args) -> list:
        return self.call(method, [args] * self.num_shards)

    def close(self) -> None:
        for conn in self._conns:
            try:
                conn.send(None)
            except (OSError, BrokenPipeError):
                pass
        for proc in self._procs:
            proc.join(timeout=5.0)
            if proc.is_alive():
                proc.terminate()
                proc.join(timeout=1.0)
        for conn in self._conns:
            conn.close()
        self._conns, self._procs = [], []
