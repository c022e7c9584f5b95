"""Finished trials as small JSON files, so a stopped sweep resumes where it stopped.

Layout: CACHE/<figure>/<code hash>/<trial key>.json, where the code hash covers the trial's code (codehash.py)
and the trial key its identity: the trial function, its config, seed and CPUs. A change to the code a trial runs
moves its trials to a new folder (the old one is never read again and can be deleted); a new seed adds one file.
Each folder also holds code.json, the hash of every module that went into its code hash, so two folders can be
compared to see which edit invalidated them. Files are written whole (a temporary file renamed), so a killed
sweep leaves finished trials or none, never half of one.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from dataclasses import dataclass
from typing import Any

from .codehash import FORMAT, CodeHash

log = logging.getLogger(__name__)
KEY_HEX = 16  # hex digits of a trial key (64 bits); the file also holds the identity, which is checked on read
MISSING = object()  # what read() returns for a trial that is not cached
CODE_FILE = "code.json"  # in each folder: the hash of every module that went into its code hash


def write_whole(path: str, text: str) -> None:
    """Write a file whole: a temporary file, renamed (a killed writer leaves the old file or the new, never half)."""
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)


def manifest(figure: str, code: CodeHash) -> str:
    """The text of a folder's CODE_FILE."""
    return json.dumps({"format": FORMAT, "figure": figure, "code_hash": code.digest, "modules": code.modules},
                      indent=1, sort_keys=True) + "\n"


def canonical(value: Any) -> str:
    """One JSON text per value: sorted keys, no spaces (floats as repr, which round-trips exactly)."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=True)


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
        self._manifest_written = False

    def path(self, ident: Identity) -> str:
        return os.path.join(self.folder, ident.key() + ".json")

    def read(self, ident: Identity) -> Any:
        """The cached result of this trial, or MISSING (also for a damaged file or one of another trial)."""
        path = self.path(ident)
        try:
            with open(path) as fh:
                record = json.load(fh)
        except FileNotFoundError:
            return MISSING
        except (OSError, ValueError) as exc:
            log.warning("%s: unreadable cached trial %s (%s); computing it again", self.figure, path, exc)
            return MISSING
        stored = {k: record.get(k) for k in ("function", "config", "seed", "cpus")}
        if record.get("format") != FORMAT or canonical(stored) != canonical(ident.as_dict()) or "result" not in record:
            log.warning("%s: %s holds another trial or format; computing this one again", self.figure, path)
            return MISSING
        return record["result"]

    def write(self, ident: Identity, result_json: str, seconds: float, host: str) -> None:
        """Store one finished trial; `result_json` is the result's JSON text (what the sweep hands the figure)."""
        os.makedirs(self.folder, exist_ok=True)
        if not self._manifest_written:
            write_whole(os.path.join(self.folder, CODE_FILE), manifest(self.figure, self.code))
            self._manifest_written = True
        head = json.dumps({"format": FORMAT, "figure": self.figure, "code_hash": self.code.digest,
                           **ident.as_dict(), "seconds": round(seconds, 3), "host": host}, allow_nan=True)
        write_whole(self.path(ident), head[:-1] + ', "result": ' + result_json + "}\n")

