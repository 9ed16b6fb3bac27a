"""Single-token mutation testing of the physics, control, estimation and metrics modules.

    python benchmarks/mutation_score.py --coverage       # the line -> tests map (one suite run)
    python benchmarks/mutation_score.py                  # every mutant, 2 jobs (resumes)
    python benchmarks/mutation_score.py --module slung_drake.physics --jobs 2
    python benchmarks/mutation_score.py --file slung_drake/simulation/metrics.py
    python benchmarks/mutation_score.py --list           # the mutants and their tests, none run
    python benchmarks/mutation_score.py --report         # the tables from the results, none run

A *site* is one token inside the body of any function (docstrings excluded) of the modules of
:data:`TARGETS`: an arithmetic operator (``+`` and ``-``, ``*`` and ``/``, ``**`` to ``*``), a
comparison (``<`` and ``<=``, ``>`` and ``>=``, ``==`` and ``!=``) or a number (``0`` to ``1``,
any other ``n`` to ``n + 1``, so an index points at another component); a change that is not
valid Python (``f(*args)`` made ``f(/args)``) is no site. Each *mutant* (one site changed) is
written into a worker's own copy of the package (the worktree is never changed) and the tests
that cover the site's statement run against it with ``pytest -x``; the mutant is *caught* when
they fail (or do not finish within their time limit), and *survives* when they pass or when no
test covers the site ("not covered").

Which tests cover which line: ``--coverage`` runs the suite under coverage.py with per-test
contexts (pytest-cov's ``--cov-context=test``), one test file per process on ``--jobs``
processes, with ``NUMBA_DISABLE_JIT=1`` so that the lines inside the ``@njit`` kernels are
seen too (coverage cannot look into compiled code) and a per-test limit of
:data:`NO_JIT_LIMIT_S`; the tests that fail or run out of time that way (pure-Python team NMPC
flights would take an hour) run again with the kernels compiled, and are given the kernels
through their calls: a kernel's mutant also runs the tests that cover a line calling it. A
line run while a test's fixtures were set up (a module-scoped flight) counts for every later
test of that file, which may check the flight.

Speed: ``--jobs`` worker processes (``concurrent.futures``), each with its own copy of the
package and its numba cache (in the copy's ``__pycache__``, warmed once in a template copy by
one covering test per kernel, then copied: an entry is keyed by its source's content), kept
across its mutants: only the mutated module's kernels and, for a mutant inside a kernel, those
of the modules importing it (which may have compiled it in) are set aside and recompiled.
Each mutant's tests run file by file, the cheapest first, and stop at the first failure.

Results: one JSON line per mutant, appended to ``--results`` as each finishes; a run that is
stopped resumes where it was (a mutant whose file changed since is run again).
"""

from __future__ import annotations

import argparse
import ast
import concurrent.futures
import datetime
import hashlib
import io
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import tokenize
import xml.etree.ElementTree as ElementTree
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: The coverage map and the default results file (git-ignored).
STATE = ROOT / ".mutation"
COVERAGE_MAP = STATE / "coverage.json"
RESULTS = STATE / "results.jsonl"
#: The mutated modules, in the order they are run (the most important first).
TARGETS = ("slung_drake/physics", "slung_drake/simulation/metrics.py", "slung_drake/estimation",
           "slung_drake/control/allocation.py", "slung_drake/control/nmpc",
           "slung_drake/control", "slung_drake/simulation/team_metrics.py")
#: Each test's time limit under a mutant: TIME_BASE_S (and COMPILE_S more for the first, when
#: kernels recompile) plus TIME_FACTOR x its time in the map's run (a mutant that makes it hang
#: is caught); the whole run's limit is the sum.
TIME_BASE_S = 10.0
COMPILE_S = 30.0
TIME_FACTOR = 2.0
#: A test's time limit under NUMBA_DISABLE_JIT=1 [s] (pure-Python team NMPC flights take an
#: hour): one that runs out is mapped again with the kernels compiled.
NO_JIT_LIMIT_S = 60.0
_SWAPS = {"+": "-", "-": "+", "*": "/", "/": "*", "**": "*", "<": "<=", "<=": "<",
          ">": ">=", ">=": ">", "==": "!=", "!=": "=="}


@dataclass(frozen=True)
class Mutant:
    """One token of one file replaced."""

    file: str
    line: int
    column: int
    original: str
    replacement: str
    kernel: bool  # inside an @njit function: the modules importing this one recompile too
    source: str  # sha256 of the unmutated file: a result is stale once the file changed

    @property
    def key(self) -> str:
        return (f"{self.file}:{self.line}:{self.column}:{self.original}:{self.replacement}:"
                f"{self.source[:16]}")

    def apply(self, source: str) -> str:
        lines = source.splitlines(keepends=True)
        text = lines[self.line - 1]
        assert text[self.column:self.column + len(self.original)] == self.original
        lines[self.line - 1] = (text[:self.column] + self.replacement
                                + text[self.column + len(self.original):])
        return "".join(lines)

    def __str__(self) -> str:
        return f"{self.file}:{self.line}: {self.original!r} -> {self.replacement!r}"


# --- the sites --------------------------------------------------------------------------------

def target_files(chosen: tuple[str, ...] = TARGETS) -> list[str]:
    """The .py files of ``chosen`` (folders recursively), each once, in order."""
    files: list[str] = []
    for target in chosen:
        path = ROOT / target
        found = sorted(path.rglob("*.py")) if path.is_dir() else [path]
        files += [str(p.relative_to(ROOT)) for p in found if str(p.relative_to(ROOT)) not in files]
    return files


def _docstring_lines(node: ast.AST) -> set[int]:
    body = getattr(node, "body", None)
    if (isinstance(body, list) and body and isinstance(body[0], ast.Expr)
            and isinstance(body[0].value, ast.Constant) and isinstance(body[0].value.value, str)):
        return set(range(body[0].lineno, body[0].end_lineno + 1))
    return set()


def _is_kernel(node: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    for decorator in node.decorator_list:
        target = decorator.func if isinstance(decorator, ast.Call) else decorator
        name = target.attr if isinstance(target, ast.Attribute) else getattr(target, "id", "")
        if name in ("njit", "jit", "vectorize", "guvectorize", "register_jitable", "overload"):
            return True
    return False


def _has_kernels(file: str) -> bool:
    """Whether ``file`` has numba kernels (compiled when its tests first call them)."""
    return bool(re.search(r"^\s*@(njit|jit|numba\.)", (ROOT / file).read_text("utf-8"), re.M))


def _number_mutation(text: str) -> str | None:
    try:
        value = int(text, 0) if text.isdigit() else float(text)
    except ValueError:  # complex literals
        return None
    return repr(type(value)(1) if value == 0 else value + 1)


def mutants(file: str) -> list[Mutant]:
    """Every valid single-token mutant of the function bodies of ``file``."""
    source = (ROOT / file).read_text(encoding="utf-8")
    digest = hashlib.sha256(source.encode()).hexdigest()
    tree = ast.parse(source)
    body: set[int] = set()
    kernel: set[int] = set()
    docs = _docstring_lines(tree)
    for node in ast.walk(tree):
        docs |= _docstring_lines(node) if isinstance(
            node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) else set()
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            if "pragma: no cover" in source.splitlines()[node.lineno - 1]:
                continue  # declared untested (a docs table printed by __main__)
            for statement in node.body:
                body.update(range(statement.lineno, statement.end_lineno + 1))
            if _is_kernel(node):
                kernel.update(range(node.lineno, node.end_lineno + 1))
    body -= docs
    found = []
    for token in tokenize.generate_tokens(io.StringIO(source).readline):
        row, column = token.start
        if row not in body:
            continue
        if token.type == tokenize.OP and token.string in _SWAPS:
            replacement = _SWAPS[token.string]
        elif token.type == tokenize.NUMBER:
            replacement = _number_mutation(token.string)
        else:
            continue
        if replacement is None:
            continue
        mutant = Mutant(file, row, column, token.string, replacement, row in kernel, digest)
        if token.string in ("*", "**"):  # the only swaps that can make invalid Python
            try:
                compile(mutant.apply(source), file, "exec")
            except SyntaxError:  # f(*args) made f(/args): not a program
                continue
        found.append(mutant)
    return found


def _statement_lines(tree: ast.Module, line: int) -> range:
    """The lines of the innermost statement holding ``line`` (a compound one's header only):
    coverage records a multi-line statement on any of its lines."""
    best: ast.stmt | None = None
    for node in ast.walk(tree):
        if (isinstance(node, ast.stmt) and node.lineno <= line <= node.end_lineno
                and (best is None or node.lineno >= best.lineno
                     and node.end_lineno <= best.end_lineno)):
            best = node
    if best is None:
        return range(line, line + 1)
    inner = [s.lineno for f in ("body", "orelse", "finalbody", "handlers")
             for s in getattr(best, f, []) or []]
    end = min(inner) - 1 if inner and min(inner) > line else best.end_lineno
    return range(best.lineno, max(end, line) + 1)


def _module_name(file: str) -> str:
    return file.removesuffix(".py").removesuffix("/__init__").replace("/", ".")


def importers(files: list[str]) -> dict[str, set[str]]:
    """file -> every package file that imports it, directly or through others."""
    package = [str(p.relative_to(ROOT)) for p in sorted((ROOT / "slung_drake").rglob("*.py"))]
    by_module = {_module_name(f): f for f in package}
    imported_by: dict[str, set[str]] = {f: set() for f in package}
    for file in package:
        module = _module_name(file)
        for node in ast.walk(ast.parse((ROOT / file).read_text(encoding="utf-8"))):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parts = module.split(".")
                    parts = parts[:len(parts) - node.level + file.endswith("__init__.py")]
                    base = ".".join(parts + ([base] if base else []))
                names = [base] + [f"{base}.{alias.name}" for alias in node.names]
            for name in names:
                if name in by_module and by_module[name] != file:
                    imported_by[by_module[name]].add(file)
    closure: dict[str, set[str]] = {}
    for file in files:
        seen, todo = set(), [file]
        while todo:
            for other in imported_by.get(todo.pop(), ()):
                if other not in seen:
                    seen.add(other)
                    todo.append(other)
        closure[file] = seen
    return closure


# --- the coverage map -------------------------------------------------------------------------

def _commit() -> str:
    return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                          capture_output=True, text=True).stdout.strip()


def _junit_tests(path: Path) -> tuple[dict[str, float], list[str]]:
    """The node ids of a junit (xunit1) file in run order with their times, and the failed."""
    durations: dict[str, float] = {}
    failed = []
    for case in ElementTree.parse(path).iter("testcase"):
        file = case.get("file", "")
        module = file.removesuffix(".py").replace("/", ".")
        classes = case.get("classname", "").removeprefix(module).strip(".")
        name = case.get("name", "")
        node = (file if name == module  # the file's collection failed: the whole file
                else "::".join([file, *([classes] if classes else []), name]))
        durations[node] = durations.get(node, 0.0) + float(case.get("time", 0.0))
        if case.find("failure") is not None or case.find("error") is not None:
            failed.append(node)
    return durations, failed


def _coverage_chunk(name: str, tests: list[str], jit: bool) -> tuple[Path, Path]:
    """One test file's (or some tests') run under coverage with per-test contexts: its data
    and junit files (kept: an interrupted --coverage resumes with the next file)."""
    folder = STATE / "coverage"
    data, junit, rc = (folder / f"{name}.data", folder / f"{name}.xml", folder / f"{name}.rc")
    if junit.exists():
        return data, junit
    rc.write_text(f"[run]\nsource = slung_drake\ndata_file = {data}\n", encoding="utf-8")
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1",
           "PYTHONSAFEPATH": "1", "NUMBA_DISABLE_JIT": "0" if jit else "1"}
    subprocess.run(
        [sys.executable, "-P", "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "no:xdist",
         "--cov=slung_drake", f"--cov-config={rc}", "--cov-context=test", "--cov-report=",
         f"--junitxml={junit}.part", "-o", "junit_family=xunit1",
         *([] if jit else [f"--timeout={NO_JIT_LIMIT_S:.0f}"]), *tests],
        cwd=ROOT, env=env, capture_output=True)
    if Path(f"{junit}.part").exists():
        Path(f"{junit}.part").rename(junit)
    return data, junit


def build_coverage_map(jobs: int) -> None:
    """Run the suite under coverage with per-test contexts, file by file on ``jobs`` processes:
    with NUMBA_DISABLE_JIT=1 (the kernels' lines seen), then the tests that failed or ran out
    of time that way with the kernels compiled (their Python lines seen); write COVERAGE_MAP."""
    (STATE / "coverage").mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    files = sorted(str(p.relative_to(ROOT)) for p in (ROOT / "tests").glob("test_*.py"))
    chunks = []
    with concurrent.futures.ProcessPoolExecutor(jobs) as pool:
        futures = {pool.submit(_coverage_chunk, Path(f).stem, [f], False): f for f in files}
        for n, future in enumerate(concurrent.futures.as_completed(futures), 1):
            chunks.append(future.result())
            print(f"coverage [{n}/{len(files)}] {futures[future]} "
                  f"({_clock(time.perf_counter() - start)})", flush=True)
        retry: dict[str, list[str]] = {}
        for _, junit in chunks:
            for node in _junit_tests(junit)[1] if junit.exists() else ():
                retry.setdefault(node.split("::")[0], []).append(node)
        futures = {pool.submit(_coverage_chunk, Path(f).stem + ".jit", nodes, True): f
                   for f, nodes in retry.items()}
        for future in concurrent.futures.as_completed(futures):
            chunks.append(future.result())
            print(f"coverage with kernels compiled: {futures[future]} "
                  f"({_clock(time.perf_counter() - start)})", flush=True)
    write_coverage_map(chunks, time.perf_counter() - start)


def write_coverage_map(chunks: list[tuple[Path, Path]], seconds: float) -> None:
    """The coverage data and junit files of the suite's chunks as COVERAGE_MAP: line -> tests
    (a test that failed in a chunk counts only from the chunk it passed in)."""
    from coverage import CoverageData

    order: list[str] = []
    durations: dict[str, float] = {}
    passed: dict[str, Path] = {}
    failed_in: dict[str, Path] = {}
    for _, junit in chunks:
        if not junit.exists():
            print(f"  {junit.stem}: no junit file (the run died), left out")
            continue
        times, failed = _junit_tests(junit)
        for node, duration in times.items():
            if node not in durations:
                order.append(node)
            if node in failed:
                failed_in[node] = junit
            else:
                passed[node] = junit
                durations[node] = duration
            durations.setdefault(node, duration)
    failed = [node for node in order if node not in passed and not (  # a file that failed
        "::" not in node and any(n.startswith(node + "::") for n in passed))]  # to collect
    no_jit = [node for node in order if node in passed and node in failed_in]
    index = {node: i for i, node in enumerate(order)}
    lines: dict[str, dict[str, list[int]]] = {}
    wanted = {str(p.relative_to(ROOT)) for p in (ROOT / "slung_drake").rglob("*.py")}
    for data_file, junit in chunks:
        if not junit.exists() or not data_file.exists():
            continue
        data = CoverageData(basename=str(data_file))
        data.read()
        for measured in data.measured_files():
            file = os.path.relpath(measured, ROOT)
            if file not in wanted:
                continue
            by_line = lines.setdefault(file, {})
            for line, contexts in data.contexts_by_lineno(measured).items():
                tests: set[int] = set()
                for context in contexts:
                    node, _, phase = context.rpartition("|")
                    if passed.get(node) != junit:
                        continue
                    tests.add(index[node])
                    if phase == "setup":  # a fixture (a flight) that later tests may check
                        test_file = node.split("::")[0]
                        tests.update(i for i in range(index[node], len(order))
                                     if order[i].startswith(test_file + "::"))
                if tests:
                    by_line[str(line)] = sorted(set(by_line.get(str(line), ())) | tests)
    sources = {f: hashlib.sha256((ROOT / f).read_bytes()).hexdigest() for f in wanted}
    COVERAGE_MAP.write_text(json.dumps({
        "date": datetime.date.today().isoformat(), "commit": _commit(),
        "seconds": round(seconds, 1), "tests": order,
        "durations": [round(durations[n], 3) for n in order], "failed": failed,
        "compiled": no_jit,
        "sources": sources, "lines": lines}), encoding="utf-8")
    print(f"coverage map: {len(order)} tests in {seconds / 60:.1f} min -> {COVERAGE_MAP}; "
          f"{len(no_jit)} failed or ran out of time under NUMBA_DISABLE_JIT=1 and were mapped "
          f"with the kernels compiled, {len(failed)} failed both ways (left out)")
    for node in failed:
        print(f"  failed: {node}")


class Selection:
    """The tests each mutant runs, from the coverage map."""

    def __init__(self, path: Path = COVERAGE_MAP) -> None:
        if not path.exists():
            raise SystemExit(f"no coverage map at {path}: run with --coverage first")
        self.map = json.loads(path.read_text(encoding="utf-8"))
        self.tests = self.map["tests"]
        self.durations = self.map["durations"]
        self.failed = {self.tests.index(n) for n in self.map["failed"]}
        self._trees: dict[str, ast.Module] = {}
        self._calls: dict[str, list[tuple[str, int]]] | None = None

    def tests_for(self, mutant: Mutant) -> list[str]:
        """The node ids covering the mutant's statement: file by file, cheapest file first."""
        if self.map["sources"].get(mutant.file) != mutant.source:
            raise SystemExit(f"{mutant.file} changed since the coverage map: run --coverage")
        chosen = self._covering(mutant.file, mutant.line)
        if mutant.kernel:  # and the tests that call it with the kernels compiled only
            chosen |= self._calling(mutant.file, mutant.line, set())
        files: dict[str, list[int]] = {}
        for i in sorted(chosen):
            files.setdefault(self.tests[i].split("::")[0], []).append(i)
        ordered = sorted(files.values(), key=lambda ids: sum(self.durations[i] for i in ids))
        return [self.tests[i] for ids in ordered for i in ids]

    def _tree(self, file: str) -> ast.Module:
        if file not in self._trees:
            self._trees[file] = ast.parse((ROOT / file).read_text("utf-8"))
        return self._trees[file]

    def _covering(self, file: str, line: int) -> set[int]:
        by_line = self.map["lines"].get(file, {})
        chosen: set[int] = set()
        for number in _statement_lines(self._tree(file), line):
            chosen.update(by_line.get(str(number), ()))
        return chosen - self.failed

    def _calling(self, file: str, line: int, seen: set[str]) -> set[int]:
        """The tests covering the calls of the kernel holding ``file:line``: those mapped with
        the kernels compiled (too slow without) never show the kernel's own lines."""
        kernels = [node for node in ast.walk(self._tree(file))
                   if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
                   and _is_kernel(node) and node.lineno <= line <= node.end_lineno]
        if not kernels:
            return set()
        kernel = max(kernels, key=lambda node: node.lineno)
        name = kernel.name
        for decorator in kernel.decorator_list:  # @overload(f): its callers call f
            if (isinstance(decorator, ast.Call) and getattr(decorator.func, "id", "") == "overload"
                    and decorator.args and isinstance(decorator.args[0], ast.Name)):
                name = decorator.args[0].id
        if name in seen:
            return set()
        seen.add(name)
        if self._calls is None:
            self._calls = {}
            for path in sorted((ROOT / "slung_drake").rglob("*.py")):
                other = str(path.relative_to(ROOT))
                for node in ast.walk(self._tree(other)):
                    if isinstance(node, ast.Call):
                        callee = getattr(node.func, "id", None) or getattr(node.func, "attr", "")
                        self._calls.setdefault(callee, []).append((other, node.lineno))
        chosen: set[int] = set()
        for other, number in self._calls.get(name, ()):
            chosen |= self._covering(other, number) | self._calling(other, number, seen)
        return chosen

    def warm_up(self) -> list[str]:
        """The cheapest covering test of every kernel of the package: run once unmutated, they
        compile all of them into the copy the workers start from."""
        chosen: set[int] = set()
        for path in sorted((ROOT / "slung_drake").rglob("*.py")):
            file = str(path.relative_to(ROOT))
            for node in ast.walk(self._tree(file)):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and _is_kernel(node):
                    tests: set[int] = set()
                    for line in range(node.body[0].lineno, node.end_lineno + 1):
                        tests |= self._covering(file, line)
                    tests = tests or self._calling(file, node.body[0].lineno, set())
                    if tests and not chosen & tests:
                        chosen.add(min(tests, key=lambda i: self.durations[i]))
        return [self.tests[i] for i in sorted(chosen)]

    def seconds(self, tests: list[str]) -> float:
        index = {n: i for i, n in enumerate(self.tests)}
        return sum(self.durations[index[n]] for n in tests)


# --- one mutant, in a worker ------------------------------------------------------------------

_SLOT: Path | None = None
_RUNS = 0


def _env(copy: Path) -> dict[str, str]:
    # The copy before the worktree (whose tests/ some tests import as a package); safe path:
    # subprocesses (python -m ...) import the copy too, not the working folder's package.
    env = {**os.environ, "PYTHONPATH": f"{copy}{os.pathsep}{ROOT}", "OPENBLAS_NUM_THREADS": "1",
           "PYTHONSAFEPATH": "1"}
    # numba's cache in the copy's own __pycache__ folders: copied with it, still valid (an
    # entry is keyed by its source file's content, not its path).
    env.pop("NUMBA_CACHE_DIR", None)
    env.pop("NUMBA_DISABLE_JIT", None)
    return env


def warm_template(base: Path, tests: list[str]) -> Path:
    """A copy of the package whose kernels are compiled (``tests`` run on it once), for the
    workers to copy; fails if the tests import another copy or fail unmutated."""
    template = base / "template"
    shutil.copytree(ROOT / "slung_drake", template / "slung_drake",
                    ignore=shutil.ignore_patterns("*.pyc"))
    imported = subprocess.run(
        [sys.executable, "-P", "-c", "import slung_drake; print(slung_drake.__file__)"],
        cwd=ROOT, env=_env(template), capture_output=True, text=True, check=True).stdout.strip()
    if not imported.startswith(str(template)):
        raise SystemExit(f"the tests would import {imported}, not the mutated copy")
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-P", "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           "-p", "no:xdist", *tests], cwd=ROOT, env=_env(template),
                          capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit("the warm-up tests fail without any mutation:\n" + done.stdout[-3000:])
    print(f"kernels compiled: {len(tests)} tests in {time.perf_counter() - start:.0f} s",
          flush=True)
    return template


def _start_worker(template: str) -> None:
    """A worker's copy of the package and its numba cache, kept across its mutants."""
    global _SLOT
    _SLOT = Path(tempfile.mkdtemp(prefix="worker-", dir=Path(template).parent))
    shutil.copytree(Path(template) / "slung_drake", _SLOT / "slung_drake")


def _cache_files(file: str) -> list[Path]:
    """The numba cache files of ``file``'s kernels in this worker's copy (numba's layout)."""
    return [p for p in (_SLOT / file).parent.glob(f"__pycache__/{Path(file).stem}.*")
            if p.suffix in (".nbi", ".nbc")]


def run_mutant(mutant: Mutant, tests: list[str], limits: list[float],
               recompiled: list[str]) -> dict:
    """Run ``tests`` against ``mutant`` in this worker's copy, each within its limit [s]; the
    result record."""
    global _RUNS
    _RUNS += 1
    timeout = sum(limits) + TIME_BASE_S
    limits_file = _SLOT / "limits.json"
    limits_file.write_text(json.dumps(dict(zip(tests, limits))), encoding="utf-8")
    target = _SLOT / mutant.file
    original = target.read_bytes()
    stat = target.stat()
    aside = _SLOT / "aside"
    aside.mkdir(exist_ok=True)
    moved = []
    for file in recompiled:  # set aside the kernels the mutant changes; restored afterwards
        for path in _cache_files(file):
            moved.append((path, aside / path.name))
            path.rename(aside / path.name)
    target.write_text(mutant.apply(original.decode("utf-8")), encoding="utf-8")
    # A new whole-second mtime: a stale .pyc of an earlier mutant of the same size is not used.
    os.utime(target, ns=(stat.st_atime_ns, stat.st_mtime_ns + _RUNS * 10**9))
    start = time.perf_counter()
    record = {**asdict(mutant), "key": mutant.key, "tests": len(tests), "failed": None}
    try:
        done = subprocess.run(
            [sys.executable, "-P", "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
             "-p", "no:xdist", "-p", "benchmarks.mutation_timeouts", *tests], cwd=ROOT,
            env={**_env(_SLOT), "MUTATION_TIMEOUTS": str(limits_file)}, capture_output=True,
            text=True, timeout=timeout)
        failure = re.search(r"^(?:FAILED|ERROR) (\S+)", done.stdout, re.MULTILINE)
        record["failed"] = failure.group(1) if failure else None
        collection = re.search(r"^ERROR tests/\S+\.py( - .*)?$", done.stdout, re.MULTILINE)
        if done.returncode in (1, 2, 3) or collection:  # failed, a test file no longer
            record["status"] = "caught"  # collects (rc 4 then: its tests are not found)
        elif done.returncode == 0:
            record["status"] = "survived"
        else:  # 4 usage error (a test not found), 5 none collected: the tool's fault
            record["status"] = "error"
            record["output"] = (done.stdout + done.stderr)[-2000:]
    except subprocess.TimeoutExpired:
        record["status"] = "caught"
        record["failed"] = f"timeout {timeout:.0f} s"
    finally:
        record["seconds"] = round(time.perf_counter() - start, 2)
        target.write_bytes(original)
        os.utime(target, ns=(stat.st_atime_ns, stat.st_mtime_ns))
        for file in recompiled:  # the mutant's kernels go, the unmutated ones come back
            for path in _cache_files(file):
                path.unlink()
        for path, kept in moved:
            kept.rename(path)
    return record


# --- the run ----------------------------------------------------------------------------------

def read_results(path: Path) -> dict[str, dict]:
    results = {}
    if path.exists():
        for line in path.read_text(encoding="utf-8").splitlines():
            if line.strip():
                try:
                    record = json.loads(line)
                except json.JSONDecodeError:  # a line cut short by a killed run
                    continue
                if record.get("status") != "error":
                    results[record["key"]] = record
    return results


def _clock(seconds: float) -> str:
    seconds = int(seconds)
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


def run(chosen: list[Mutant], selection: Selection, jobs: int, results_path: Path,
        retry: bool = False) -> None:
    done = read_results(results_path)
    todo = [m for m in chosen if m.key not in done]
    if retry:  # only the survivors, again (new tests in the map): their new results come later
        todo = [m for m in chosen if m.key in done and done[m.key]["status"] != "caught"]
    print(f"{len(chosen)} mutants, {len(chosen) - len(todo)} already done, {len(todo)} to run "
          f"on {jobs} workers", flush=True)
    spread = importers(sorted({m.file for m in todo}))
    results_path.parent.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="mutation-") as base:
        template = warm_template(Path(base), selection.warm_up())
        with (results_path.open("a", encoding="utf-8") as out,
              concurrent.futures.ProcessPoolExecutor(jobs, initializer=_start_worker,
                                                     initargs=(str(template),)) as pool):
            _run_in(pool, todo, selection, spread, out, start)


def _run_in(pool: concurrent.futures.Executor, todo: list[Mutant], selection: Selection,
            spread: dict[str, set[str]], out: io.TextIOBase, start: float) -> None:
    """Submit every mutant of ``todo`` to ``pool``; write each result as it comes."""
    caught = total = 0
    futures = {}
    for mutant in todo:
        tests = selection.tests_for(mutant)
        if not tests:
            record = {**asdict(mutant), "key": mutant.key, "tests": 0, "failed": None,
                      "status": "not covered", "seconds": 0.0}
            future: concurrent.futures.Future = concurrent.futures.Future()
            future.set_result(record)
        else:
            recompiled = [mutant.file] + (sorted(spread[mutant.file]) if mutant.kernel
                                          else [])
            limits = [TIME_BASE_S + TIME_FACTOR * selection.seconds([test]) for test in tests]
            limits[0] += COMPILE_S * any(map(_has_kernels, recompiled))
            future = pool.submit(run_mutant, mutant, tests, limits, recompiled)
        futures[future] = mutant
    try:
        for future in concurrent.futures.as_completed(futures):
            record = future.result()
            record["date"] = datetime.datetime.now().isoformat(timespec="seconds")
            record["commit"] = _commit()
            out.write(json.dumps(record) + "\n")
            out.flush()
            os.fsync(out.fileno())
            total += 1
            caught += record["status"] == "caught"
            elapsed = time.perf_counter() - start
            eta = elapsed / total * (len(todo) - total)
            print(f"[{total}/{len(todo)}] caught {caught}, elapsed {_clock(elapsed)}, "
                  f"eta {_clock(eta)}: {futures[future]} {record['status']} "
                  f"({record['tests']} tests, {record['seconds']:.1f} s"
                  f"{', ' + record['failed'] if record['failed'] else ''})", flush=True)
    except KeyboardInterrupt:
        pool.shutdown(wait=False, cancel_futures=True)
        raise


def report(chosen: list[Mutant], results_path: Path) -> None:
    """The score per module and the survivors, from the results file."""
    results = read_results(results_path)
    rows: dict[str, list[int]] = {}
    survivors = []
    seconds = []
    for mutant in chosen:
        row = rows.setdefault(mutant.file, [0, 0, 0, 0])  # sites, run, caught, not covered
        row[0] += 1
        record = results.get(mutant.key)
        if record is None:
            continue
        row[1] += 1
        row[2] += record["status"] == "caught"
        row[3] += record["status"] == "not covered"
        if record["status"] != "caught":
            survivors.append((mutant, record["status"]))
        if record["tests"]:
            seconds.append(record["seconds"])
    print("| module | sites | run | caught | survived (not covered) | score |")
    print("|---|---|---|---|---|---|")
    totals = [0, 0, 0, 0]
    for file, (sites, ran, hit, bare) in rows.items():
        totals = [a + b for a, b in zip(totals, (sites, ran, hit, bare))]
        score = f"{hit / ran:.1%}" if ran else "-"
        print(f"| `{file}` | {sites} | {ran} | {hit} | {ran - hit} ({bare}) | {score} |")
    sites, ran, hit, bare = totals
    print(f"| **all** | **{sites}** | **{ran}** | **{hit}** | **{ran - hit}** ({bare}) | "
          f"**{hit / max(ran, 1):.1%}** |")
    if seconds:
        seconds.sort()
        print(f"\nper mutant with tests: median {seconds[len(seconds) // 2]:.1f} s, "
              f"mean {sum(seconds) / len(seconds):.1f} s, max {seconds[-1]:.1f} s")
    print(f"\nsurvivors ({len(survivors)}):")
    for mutant, status in survivors:
        text = (ROOT / mutant.file).read_text("utf-8").splitlines()[mutant.line - 1].strip()
        print(f"  {mutant} [{status}]   {text}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--coverage", action="store_true",
                        help="(re)build the line -> tests map: the whole suite, once")
    parser.add_argument("--file", action="append", default=None,
                        help="mutate only this file (repeatable; default: every target)")
    parser.add_argument("--module", action="append", default=None,
                        help="mutate only this module or package, e.g. slung_drake.physics")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--results", type=Path, default=RESULTS,
                        help=f"results file, JSON lines, appended (default {RESULTS})")
    parser.add_argument("--limit", type=int, default=None, help="run at most this many mutants")
    parser.add_argument("--retry", action="store_true",
                        help="run the survivors again (after new tests and --coverage)")
    parser.add_argument("--list", action="store_true", help="list the mutants, run none")
    parser.add_argument("--report", action="store_true", help="only the tables, run none")
    args = parser.parse_args()
    files = target_files()
    if args.file or args.module:
        asked = [os.path.relpath(Path(f).resolve(), ROOT) for f in args.file or ()]
        asked += [m.replace(".", "/") for m in args.module or ()]
        files = list(dict.fromkeys(f for a in asked for f in files  # in the order asked
                                   if f in (a, a + ".py") or f.startswith(a + "/")))
        if not files:
            raise SystemExit("no target file matches --file / --module")
    if args.coverage:
        build_coverage_map(args.jobs)
        if not (args.file or args.module):
            return 0
    chosen = [m for f in files for m in mutants(f)]
    if args.list:
        selection = Selection() if COVERAGE_MAP.exists() else None
        for mutant in chosen:
            count = len(selection.tests_for(mutant)) if selection else "?"
            print(f"{mutant}  [{count} tests{', kernel' if mutant.kernel else ''}]")
        print(f"{len(chosen)} mutants in {len(files)} files")
        return 0
    if not args.report:
        run(chosen[:args.limit], Selection(), args.jobs, args.results, args.retry)
    report(chosen, args.results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
