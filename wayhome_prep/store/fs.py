"""Where a store lives: a local directory (fast paths: os.pread, atomic renames) or any
fsspec URL (``memory://``, ``s3://``, ``gs://``, ...). Paths are '/'-joined keys under the
store root."""

from __future__ import annotations

import json
import os
import shutil
import uuid

from ..errors import StoreError


def is_remote(url: str) -> bool:
    return "://" in str(url) and not str(url).startswith("file://")


class StoreFS:
    """Minimal key/value file access under a root, local or fsspec."""

    def __init__(self, root: str):
        root = str(root)
        self.remote = is_remote(root)
        if self.remote:
            try:
                import fsspec  # noqa: PLC0415 - only for URLs
            except ImportError:  # pragma: no cover - fsspec is a dependency
                raise StoreError(f"{root}: fsspec is needed for URL stores") from None
            try:
                self.fs, self.root = fsspec.core.url_to_fs(root)
            except (ImportError, ValueError) as e:
                raise StoreError(f"{root}: unsupported store URL ({e})") from None
            self.root = self.root.rstrip("/")
        else:
            self.fs = None
            self.root = os.path.abspath(root[len("file://"):] if root.startswith("file://") else root)
        self.url = root

    def path(self, key: str) -> str:
        return f"{self.root}/{key}" if key else self.root

    # ----------------------------------------------------------------- reads
    def exists(self, key: str) -> bool:
        return self.fs.exists(self.path(key)) if self.remote else os.path.exists(self.path(key))

    def read(self, key: str) -> bytes:
        try:
            if self.remote:
                return self.fs.cat_file(self.path(key))
            with open(self.path(key), "rb") as f:
                return f.read()
        except (OSError, FileNotFoundError) as e:
            raise StoreError(f"{self.url}: cannot read {key} ({e})") from None

    def read_json(self, key: str) -> dict:
        try:
            return json.loads(self.read(key))
        except json.JSONDecodeError as e:
            raise StoreError(f"{self.url}: {key} is not valid JSON ({e})") from None

    def listdir(self, key: str) -> list[str]:
        """Names of the entries directly under ``key`` (empty if it does not exist)."""
        if self.remote:
            p = self.path(key)
            if not self.fs.exists(p):
                return []
            return sorted(e.rstrip("/").rsplit("/", 1)[-1] for e in self.fs.ls(p, detail=False))
        p = self.path(key)
        return sorted(os.listdir(p)) if os.path.isdir(p) else []

    def size(self, key: str) -> int:
        return self.fs.size(self.path(key)) if self.remote else os.path.getsize(self.path(key))

    def tree_size(self, key: str) -> int:
        """Total bytes of the files under ``key``."""
        if self.remote:
            return int(sum(self.fs.du(self.path(key), total=False).values()))
        total = 0
        for d, _, files in os.walk(self.path(key)):
            total += sum(os.path.getsize(os.path.join(d, f)) for f in files)
        return total

    # ---------------------------------------------------------------- writes
    def write(self, key: str, data: bytes) -> None:
        """Write a whole file; locally via a temporary name and an atomic rename."""
        p = self.path(key)
        if self.remote:
            self.fs.pipe_file(p, data)
            return
        os.makedirs(os.path.dirname(p), exist_ok=True)
        tmp = f"{p}.tmp-{uuid.uuid4().hex[:8]}"
        with open(tmp, "wb") as f:
            f.write(data)
        os.replace(tmp, p)

    def write_json(self, key: str, obj: dict) -> None:
        self.write(key, json.dumps(obj, indent=2, sort_keys=True).encode())

    def remove_tree(self, key: str) -> None:
        p = self.path(key)
        if self.remote:
            if self.fs.exists(p):
                self.fs.rm(p, recursive=True)
        elif os.path.isdir(p):
            shutil.rmtree(p)
        elif os.path.exists(p):
            os.remove(p)

    def rename(self, src: str, dst: str) -> bool:
        """Atomically move a directory (local only); False where the file system cannot."""
        if self.remote:
            return False
        os.replace(self.path(src), self.path(dst))
        return True
