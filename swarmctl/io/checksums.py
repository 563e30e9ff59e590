"""``checksums.json``: the SHA-256 and size of every dataset file that compaction wrote.

Written atomically (``swarmctl.io.atomic``) beside ``manifest.json``::

    {"version": 1,
     "files":   {"steps/part-00000.parquet": {"sha256": "...", "bytes": 1234}, ...},
     "pending": {"steps/part-00000.parquet": {"sha256": "...", "bytes": 1250}}}

While compaction replaces a file, the new file's sum is first written under ``pending`` and
moved to ``files`` once the rename is done, so a process killed at any moment leaves a file
that matches one of the two: a mismatch is damage, never a half-finished compaction.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from swarmctl.core.errors import SwarmctlError
from swarmctl.io.atomic import write_bytes

NAME = "checksums.json"


def sha256_of(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def entry_of(path: Path) -> dict:
    return {"sha256": sha256_of(path), "bytes": path.stat().st_size}


class ChecksumsError(SwarmctlError):
    """checksums.json is there but is not what compaction writes."""

    code = 1


class Checksums:
    """The checksums of one results directory (``relative path -> {sha256, bytes}``)."""

    def __init__(self, root: Path):
        self.root = Path(root)
        self.path = self.root / NAME
        self.files: dict[str, dict] = {}
        self.pending: dict[str, dict] = {}

    @classmethod
    def load(cls, root: Path) -> Checksums:
        """The directory's checksums (none when it has no checksums.json); raises ChecksumsError."""
        sums = cls(root)
        if not sums.path.is_file():
            return sums
        try:
            data = json.loads(sums.path.read_text())
        except (OSError, ValueError) as exc:
            raise ChecksumsError(f"expected JSON, got unreadable text ({type(exc).__name__})") from None
        if not isinstance(data, dict) or not all(isinstance(data.get(k, {}), dict) for k in ("files", "pending")):
            raise ChecksumsError(f"expected a JSON object with files and pending, got {type(data).__name__}")
        for table in (data.get("files", {}), data.get("pending", {})):
            for name, entry in table.items():
                if not (isinstance(entry, dict) and isinstance(entry.get("sha256"), str)
                        and isinstance(entry.get("bytes"), int)):
                    raise ChecksumsError(f"expected {name}: {{sha256, bytes}}, got {str(entry)[:40]!r}")
        sums.files, sums.pending = dict(data.get("files", {})), dict(data.get("pending", {}))
        return sums

    def save(self) -> None:
        document = {"version": 1, "files": self.files, **({"pending": self.pending} if self.pending else {})}
        write_bytes(self.path, (json.dumps(document, indent=1, sort_keys=True) + "\n").encode())

    def expect(self, name: str, entry: dict) -> None:
        """About to rename a file whose sum is ``entry`` into ``name``: either file is fine until :meth:`settle`."""
        self.pending[name] = entry
        self.save()

    def settle(self, name: str) -> None:
        self.files[name] = self.pending.pop(name)
        self.save()

    def forget(self, name: str) -> None:
        if self.files.pop(name, None) is not None or self.pending.pop(name, None) is not None:
            self.save()

    def has(self, name: str) -> bool:
        """Whether a sum is recorded for the file ``name``."""
        return name in self.files or name in self.pending

    def matches(self, name: str) -> bool | None:
        """Whether the file ``name`` has a sum it matches; None when no sum is recorded for it."""
        known = [e for e in (self.files.get(name), self.pending.get(name)) if e is not None]
        if not known:
            return None
        path = self.root / name
        size = path.stat().st_size
        if not any(e["bytes"] == size for e in known):
            return False
        digest = sha256_of(path)
        return any(e["sha256"] == digest and e["bytes"] == size for e in known)
