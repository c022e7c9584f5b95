"""Finished trials, one compact file per sweep folder, so a stopped sweep resumes where it stopped.

Layout: CACHE/<sweep>/<code hash>/, where the code hash covers the trial's code (codehash.py) and each trial is
filed under its key, a hash of its identity: the trial function, its config, seed and CPUs. A change to the code
a trial runs moves its trials to a new folder (the old one is never read again and can be deleted); a new seed adds
one trial. Each folder holds code.json, the hash of every module that went into its code hash (two folders'
code.json say which edit invalidated them), and its trials (store.py): trials.jsonl.xz, every trial compacted, and
trials.jsonl, the journal a running sweep appends each finished trial to, folded into trials.jsonl.xz when the
sweep ends; <key>.json files of the layout before them are read too, until `murk trials compact` folds them in.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from dataclasses import dataclass
from typing import Any

from .codehash import FORMAT, CodeHash
from .store import (  # noqa: F401 - canonical is part of cache's interface (the engine, rekey, the tests)
    CODE_FILE,
    IDENTITY_FIELDS,
    CompactError,
    Contents,
    TrialStore,
    canonical,
    record_of,
    write_bytes_whole,
)

log = logging.getLogger(__name__)
KEY_HEX = 16  # hex digits of a trial key (64 bits); the record also holds the identity, which is checked on read
MISSING = object()  # what read() returns for a trial that is not cached


def write_whole(path: str, text: str) -> None:
    """Write a file whole: a temporary file, renamed (a killed writer leaves the old file or the new, never half)."""
    write_bytes_whole(path, text.encode("utf-8"))


def manifest(figure: str, code: CodeHash) -> str:
    """The text of a folder's CODE_FILE."""
    return json.dumps({"format": FORMAT, "figure": figure, "code_hash": code.digest, "modules": code.modules},
                      indent=1, sort_keys=True) + "\n"


@dataclass(frozen=True)
class Identity:
    function: str  # module.qualname of the trial function
    config: Any  # plain data (worker.to_plain)
    seed: int
    cpus: int

    def as_dict(self) -> dict:
        return {"function": self.function, "config": self.config, "seed": self.seed, "cpus": self.cpus}

    def key(self) -> str:
        return hashlib.sha256(canonical(self.as_dict()).encode()).hexdigest()[:KEY_HEX]


class TrialCache:
    def __init__(self, root: str, figure: str, code: CodeHash):
        self.folder = os.path.join(root, figure, code.digest)
        self.figure, self.code = figure, code
        self.store = TrialStore(self.folder)
        self._contents: Contents | None = None
        self._manifest_written = False

    def _held(self) -> Contents:
        """The folder's trials, read once (on the first read); each damaged file said in one line."""
        if self._contents is None:
            self._contents = self.store.load()
            for problem in self._contents.problems:
                log.warning("%s: %s", self.figure, problem)
        return self._contents

    def read(self, ident: Identity) -> Any:
        """The cached result of this trial, or MISSING (also for a damaged record or one of another trial)."""
        key, held = ident.key(), self._held()
        if key in held.lines:
            where, record = self.folder, record_of(held.lines[key])
        elif key in held.legacy:
            where = held.legacy[key]
            try:
                with open(where) as fh:
                    record = json.load(fh)
            except FileNotFoundError:
                return MISSING
            except (OSError, ValueError) as exc:
                log.warning("%s: unreadable cached trial %s (%s); computing it again", self.figure, where, exc)
                return MISSING
        else:
            return MISSING
        stored = {k: record.get(k) for k in IDENTITY_FIELDS} if isinstance(record, dict) else None
        if (stored is None or record.get("format") != FORMAT or canonical(stored) != canonical(ident.as_dict())
                or "result" not in record):
            log.warning("%s: %s holds another trial or format under %s; computing this one again", self.figure,
                        where, key)
            return MISSING
        return record["result"]

    def write(self, ident: Identity, result_json: str, seconds: float, host: str) -> None:
        """Store one finished trial at once (a line appended to the journal); `result_json` is the result's JSON
        text (what the sweep hands the figure)."""
        os.makedirs(self.folder, exist_ok=True)
        if not self._manifest_written:
            write_whole(os.path.join(self.folder, CODE_FILE), manifest(self.figure, self.code))
            self._manifest_written = True
        head = json.dumps({"key": ident.key(), "format": FORMAT, "figure": self.figure, "code_hash": self.code.digest,
                           **ident.as_dict(), "seconds": round(seconds, 3), "host": host}, allow_nan=True)
        self.store.append(head[:-1] + ', "result": ' + result_json + "}")

    def finish(self) -> None:
        """Fold the journal into the compact file (the sweep ended; a stopped one's journal is folded by the next
        run). A failure to is said and leaves the journal, which the next run reads and folds."""
        if not self.store.journal_exists():
            return
        try:
            self.store.compact()
        except (OSError, CompactError) as exc:
            log.warning("%s: could not compact %s (%s); its journal keeps the trials", self.figure, self.folder, exc)
