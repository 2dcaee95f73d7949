"""The noise cache folder: list its entries, and remove old ones (and parts left by killed runs)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from momo_tools.errors import InputError, SettingError
from momo_tools.io.atomic import remove_stale_parts
from momo_tools.io.noise_cache import read_noise_cache


@dataclass(frozen=True)
class CacheEntry:
    path: Path
    bytes: int
    age_days: float
    prompt: str | None  # None: the entry is damaged (it would be recomputed, never used)
    model_hash: str | None


def cache_entries(folder: Path) -> list[CacheEntry]:
    """Every `.h5` in the folder, oldest first."""
    if not folder.is_dir():
        return []
    now = time.time()
    entries = []
    for path in sorted(folder.glob("*.h5"), key=lambda p: p.stat().st_mtime):
        try:
            record = read_noise_cache(path)
            prompt, model = record.prompt, record.provenance.model_hash
        except InputError:
            prompt = model = None
        stat = path.stat()
        entries.append(CacheEntry(path, stat.st_size, (now - stat.st_mtime) / 86400, prompt, model))
    return entries


def clean_cache(folder: Path, older_than_days: float | None = None, damaged_only: bool = False) -> list[CacheEntry]:
    """Remove entries older than `older_than_days` (all when None), or only damaged ones; returns what went."""
    if older_than_days is not None and older_than_days < 0:
        raise SettingError("older_than", older_than_days, "takes days >= 0")
    remove_stale_parts(folder)
    removed = []
    for entry in cache_entries(folder):
        damaged = entry.prompt is None
        old = older_than_days is None or entry.age_days > older_than_days
        if (damaged_only and damaged) or (not damaged_only and (old or damaged)):
            entry.path.unlink(missing_ok=True)
            removed.append(entry)
    return removed
