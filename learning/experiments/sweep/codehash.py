"""Which code a trial runs, as one hash: the trial function's module and every `learning` module it imports,
transitively, read from disk and walked by their import statements (function-local imports included).

The walk follows only modules of the `learning` package (numpy, torch and the rest are not ours to hash; a new
library version is a reason for `--fresh`), and it does not enter the sweep machinery (ENGINE_MODULES: the
figure plumbing, this engine and the figures' presentation in `learning/experiments/figures/` decide which trials
run and how they are shown, not what a trial computes; a change to how the engine
encodes results bumps FORMAT instead). A parent package's `__init__.py` is hashed only where a trial's code
imports a name from it, so adding a figure to `learning/experiments/__init__.py` keeps every cached trial.
An edit to another figure's file, or to anything in `autonomy/`, changes nothing here.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import importlib.util
import os
import sys
from dataclasses import dataclass

PACKAGE = "learning"
ENGINE_MODULES = ("learning.experiments.common", "learning.experiments.sweep", "learning.experiments.figures")
FORMAT = "murk-trial-1"  # the cache files' format and the result encoding; bump it when either changes
DIGEST_HEX = 16  # hex digits of the code hash kept in folder names (64 bits)


@dataclass(frozen=True)
class CodeHash:
    digest: str  # DIGEST_HEX hex digits over FORMAT and every module below
    modules: dict[str, str]  # module name -> sha256 of its source (line endings normalised)


def package_root() -> str:
    """The folder that holds the `learning` package the interpreter imports."""
    spec = importlib.util.find_spec(PACKAGE)
    if spec is None or not spec.submodule_search_locations:
        raise ImportError(f"the {PACKAGE!r} package is not importable")
    return os.path.dirname(os.path.abspath(list(spec.submodule_search_locations)[0]))


def _ours(name: str) -> bool:
    return name == PACKAGE or name.startswith(PACKAGE + ".")


def _engine(name: str) -> bool:
    return any(name == m or name.startswith(m + ".") for m in ENGINE_MODULES)


def _learning_file(name: str, root: str) -> str | None:
    base = os.path.join(root, *name.split("."))
    for path in (base + ".py", os.path.join(base, "__init__.py")):
        if os.path.isfile(path):
            return path
    return None


def _start_file(module: str, root: str) -> str:
    if _ours(module):
        path = _learning_file(module, root)
    else:  # a trial function outside `learning` (a script, a test): the file it was imported from
        mod = sys.modules.get(module)
        path = getattr(mod, "__file__", None)
        if path is None:
            spec = importlib.util.find_spec(module)
            path = spec.origin if spec else None
    if path is None or not os.path.isfile(path):
        raise ImportError(f"no source file for module {module!r} (under {root})")
    return path


def _imported(tree: ast.AST, module: str, is_package: bool, root: str) -> set[str]:
    """The `learning` modules that the import statements of one module name (resolved to files)."""
    package = module if is_package else module.rpartition(".")[0]
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".") if package else []
                if node.level - 1 > len(parts):
                    continue  # a relative import beyond the top: Python itself would fail on it
                base = ".".join(parts[:len(parts) - (node.level - 1)])
                base = f"{base}.{node.module}" if node.module else base
            else:
                base = node.module or ""
            for a in node.names:  # `from X import y`: the submodule X.y where it is one, else X itself
                sub = f"{base}.{a.name}"
                names.add(sub if _ours(sub) and _learning_file(sub, root) else base)
    return {n for n in names if _ours(n) and not _engine(n) and _learning_file(n, root)}


def _read(path: str) -> bytes:
    with open(path, "rb") as fh:
        return fh.read().replace(b"\r\n", b"\n")


def closure(module: str, root: str | None = None) -> dict[str, str]:
    """Module name -> source file of `module` and every `learning` module it imports, transitively."""
    root = root or package_root()
    files = {module: _start_file(module, root)}
    todo = [module]
    while todo:
        name = todo.pop()
        path = files[name]
        tree = ast.parse(_read(path), filename=path)
        for dep in _imported(tree, name, os.path.basename(path) == "__init__.py", root):
            if dep not in files:
                files[dep] = _learning_file(dep, root)
                todo.append(dep)
    return files


def code_hash(module: str, root: str | None = None) -> CodeHash:
    modules = {name: hashlib.sha256(_read(path)).hexdigest() for name, path in closure(module, root).items()}
    h = hashlib.sha256(FORMAT.encode())
    for name in sorted(modules):
        h.update(f"\n{name} {modules[name]}".encode())
    return CodeHash(h.hexdigest()[:DIGEST_HEX], modules)


@functools.cache
def code_hash_once(module: str) -> CodeHash:
    """This process's hash of a module's code, computed on first use: what a worker reports it ran."""
    return code_hash(module)
