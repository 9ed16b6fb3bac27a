"""Single-token mutation testing of the physics and reporting formulas.

    python benchmarks/mutation_score.py                 # every mutant (about 40 minutes)
    python benchmarks/mutation_score.py --every 4       # every 4th mutation site of each file
    python benchmarks/mutation_score.py --list          # the mutants, none run
    python benchmarks/mutation_score.py --file slung_drake/simulation/metrics.py   # one file's
    mutants

A *mutant* changes one token inside the functions listed in :data:`TARGETS`: an arithmetic
operator (``+`` and ``-``, ``*`` and ``/``, ``**`` to ``*``), a comparison (``<`` and ``<=``,
``>`` and ``>=``, ``==`` and ``!=``) or a number (``0`` to ``1``, any other ``n`` to ``n + 1``,
so an index points at another component). Each mutant is written into a copy of the package
(the worktree is never changed) and the tests that own the file are run against it with
``pytest -x``; the mutant is *caught* when they fail (or do not finish within
:data:`TIMEOUT_S`). The score is caught / mutants, per file and overall; the mutants that
survived are listed (some are equivalent: the change cannot alter any result, e.g. ``0.0 * x``
made ``1.0 * x`` where x is 0 by construction, or a bound's ``<`` made ``<=``).
"""

from __future__ import annotations

import argparse
import ast
import io
import os
import shutil
import subprocess
import sys
import tempfile
import time
import tokenize
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: Wall-clock limit of one mutant's tests [s]: a mutant that makes them hang is caught.
TIMEOUT_S = 600.0
KNOWN = "tests/test_known_answers.py"
#: file -> (the functions whose tokens are mutated, the tests run against each mutant)
TARGETS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "slung_drake/physics/aero.py": (("drag_gain", "gained_drag", "drag_force"),
                            (KNOWN, "tests/test_aero.py")),
    "slung_drake/physics/rotor.py": (("rotor_positions", "rotor_wrench", "__post_init__"),
                                     (KNOWN,)),
    "slung_drake/physics/dynamics.py": (("thrust_direction", "load_depth", "load_offset",
                                 "load_positions", "cable_coupling", "rhs_components"),
                                (KNOWN, "tests/test_dynamics.py")),
    "slung_drake/simulation/metrics.py": (("rmsd", "settling_time", "_violations", "_ms",
                                "compute_metrics", "_estimation_errors"),
                               (KNOWN, "tests/test_metrics.py")),
    "slung_drake/sweep/report.py": (("is_success", "_number", "_quantiles", "summary_table"),
                                    (KNOWN,)),
    "slung_drake/systems/slung_load.py": (("_coupling",), (KNOWN,)),
    "slung_drake/systems/quadrotor.py": (("_wrench",), (KNOWN,)),
    "slung_drake/params/physical.py": (("disc_area", "torque_coeff", "thrust_constant",
                                        "torque_constant", "blade_inertia", "lock_number"),
                                       (KNOWN,)),
}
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

    def apply(self, source: str) -> str:
        lines = source.splitlines(keepends=True)
        text = lines[self.line - 1]
        assert text[self.column:self.column + len(self.original)] == self.original
        lines[self.line - 1] = (text[:self.column] + self.replacement
                                + text[self.column + len(self.original):])
        return "".join(lines)

    def __str__(self) -> str:
        return f"{self.file}:{self.line}: {self.original!r} -> {self.replacement!r}"


def _number_mutation(text: str) -> str | None:
    try:
        value = int(text, 0) if text.isdigit() else float(text)
    except ValueError:  # complex or other literals: not in these formulas
        return None
    return repr(type(value)(1) if value == 0 else value + 1)


def _function_lines(tree: ast.Module, names: tuple[str, ...]) -> set[int]:
    """The lines of the bodies (docstrings excepted) of the functions named ``names``."""
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.name in names:
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                body = body[1:]
            for statement in body:
                lines.update(range(statement.lineno, statement.end_lineno + 1))
    return lines


def mutants(file: str, functions: tuple[str, ...]) -> list[Mutant]:
    """Every single-token mutant of ``file`` inside ``functions`` (module docstring)."""
    source = (ROOT / file).read_text(encoding="utf-8")
    lines = _function_lines(ast.parse(source), functions)
    found = []
    for token in tokenize.generate_tokens(io.StringIO(source).readline):
        row, column = token.start
        if row not in lines:
            continue
        if token.type == tokenize.OP and token.string in _SWAPS:
            replacement = _SWAPS[token.string]
        elif token.type == tokenize.NUMBER:
            replacement = _number_mutation(token.string)
        else:
            continue
        if replacement is not None:
            found.append(Mutant(file, row, column, token.string, replacement))
    return found


def caught(mutant: Mutant, copy: Path, tests: tuple[str, ...]) -> bool:
    """Whether ``tests`` fail with ``mutant`` written into the package copy at ``copy``."""
    target = copy / mutant.file
    original = target.read_text(encoding="utf-8")
    target.write_text(mutant.apply(original), encoding="utf-8")
    env = {**os.environ, "PYTHONPATH": str(copy), "OPENBLAS_NUM_THREADS": "1"}
    try:
        # -P: the working folder (the worktree) is not put before PYTHONPATH (the copy).
        result = subprocess.run(
            [sys.executable, "-P", "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
             "-p", "no:xdist", *tests], cwd=ROOT, env=env, capture_output=True,
            timeout=TIMEOUT_S)
        return result.returncode != 0
    except subprocess.TimeoutExpired:
        return True
    finally:
        target.write_text(original, encoding="utf-8")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--every", type=int, default=1,
                        help="run every n-th mutant of each file (default 1: all)")
    parser.add_argument("--list", action="store_true", help="list the mutants, run none")
    parser.add_argument("--file", action="append", choices=sorted(TARGETS), default=None,
                        help="mutate only this file (repeatable; default: every target)")
    args = parser.parse_args()
    chosen = {file: mutants(file, functions)[::args.every]
              for file, (functions, _) in TARGETS.items() if file in (args.file or TARGETS)}
    if args.list:
        for group in chosen.values():
            print("\n".join(map(str, group)))
        print(f"{sum(map(len, chosen.values()))} mutants")
        return 0
    survivors: list[Mutant] = []
    total = killed = 0
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as folder:
        copy = Path(folder)
        shutil.copytree(ROOT / "slung_drake", copy / "slung_drake",
                        ignore=shutil.ignore_patterns("__pycache__"))
        imported = subprocess.run(
            [sys.executable, "-P", "-c", "import slung_drake; print(slung_drake.__file__)"],
            cwd=ROOT, env={**os.environ, "PYTHONPATH": str(copy)}, capture_output=True,
            text=True, check=True).stdout.strip()
        if not imported.startswith(str(copy)):
            raise SystemExit(f"the tests would import {imported}, not the mutated copy")
        for file, group in chosen.items():
            tests = TARGETS[file][1]
            if caught(Mutant(file, 1, 0, "", ""), copy, tests):
                raise SystemExit(f"the tests of {file} fail without any mutation")
            hits = 0
            for mutant in group:
                if caught(mutant, copy, tests):
                    hits += 1
                else:
                    survivors.append(mutant)
                    print(f"  survived: {mutant}", flush=True)
            print(f"{file}: {hits}/{len(group)} caught", flush=True)
            total += len(group)
            killed += hits
    minutes = (time.perf_counter() - start) / 60.0
    print(f"mutation score: {killed}/{total} caught ({killed / max(total, 1):.0%}) "
          f"in {minutes:.1f} min; {len(survivors)} survived")
    return 0


if __name__ == "__main__":
    sys.exit(main())
