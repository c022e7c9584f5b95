"""`murk trials compact --cache DIR`: every sweep folder of a trial cache moved to the compact form (store.py): its
<key>.json files (the layout before) and a stopped sweep's journal folded into its trials.jsonl.xz, which is read
back and compared before they are removed. A folder already compact is left byte for byte as it is. A folder of
the cache that holds no code-hash folders (another tool's files) is left alone and named."""

from __future__ import annotations

import os
from dataclasses import dataclass

from .errors import SweepError
from .store import Compacted, CompactError, TrialStore

MIB = 1024 * 1024  # bytes in the sizes the report prints


@dataclass(frozen=True)
class FolderReport:
    sweep: str
    digest: str
    done: Compacted

    def line(self) -> str:
        d = self.done
        line = (f"{self.sweep}/{self.digest}: {d.trials} trials ({d.from_json} from JSON files, {d.from_journal} "
                f"journal lines, {d.shadowed} shadowed JSON files removed): {d.bytes_before / MIB:.2f} MiB -> "
                f"{d.bytes_after / MIB:.2f} MiB")
        return line + "".join(f"\n  left in place, unreadable: {u}" for u in d.unreadable)


def compact_cache(cache: str, sweeps: tuple[str, ...] = ()) -> tuple[list[FolderReport], list[str]]:
    """Compact every code-hash folder of the named sweeps (default: every sweep in the cache); the reports, and
    the sweeps' folders left alone (no code-hash folder in them). SweepError for a cache or sweep not there, or a
    compact file that does not read back as written (nothing of that folder removed)."""
    if not os.path.isdir(cache):
        raise SweepError(f"no trial cache at {cache}")
    names = sweeps or tuple(sorted(n for n in os.listdir(cache) if os.path.isdir(os.path.join(cache, n))))
    reports, alone = [], []
    for sweep in names:
        root = os.path.join(cache, sweep)
        if not os.path.isdir(root):
            raise SweepError(f"no sweep {sweep!r} in {cache}")
        digests = sorted(d for d in os.listdir(root) if os.path.isdir(os.path.join(root, d)))
        if not digests:
            alone.append(sweep)
        for digest in digests:
            try:
                done = TrialStore(os.path.join(root, digest)).compact(legacy=True)
            except CompactError as exc:
                raise SweepError(str(exc)) from None
            reports.append(FolderReport(sweep, digest, done))
    return reports, alone
