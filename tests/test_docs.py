"""The repository documents itself: citations stay inside it, docs/model.md agrees with the code.

* No tracked file may cite documents that live outside the repository (the team's private
  reading of the paper, its notes folder, its measured-facts file).
* Every ``docs/model.md#<anchor>`` link, in code or docs, names a heading of docs/model.md.
* docs/model.md's parameter table and its list of the paper's results equal the values the
  code uses (``VehicleParams`` etc., ``slung_drake.report.compare.PAPER``).
"""

from __future__ import annotations

import dataclasses
import os
import re
import subprocess
from pathlib import Path

import pytest

from slung_drake.params import EnvironmentParams, LoadParams, VehicleParams
from slung_drake.report.compare import PAPER

ROOT = Path(__file__).resolve().parent.parent
MODEL = ROOT / "docs" / "model.md"

# Citations of documents outside the repository. Spelled in pieces so this file does not cite
# them itself.
OUTSIDE_CITATIONS = {
    "the paper-reading document": re.compile(r"\b" + "SP" + r"EC\b"),
    "the team's shared folder": re.compile(re.escape("shared" + "/")),
    "the measured-facts file": re.compile(re.escape("FACTS" + ".md")),
}
MODEL_LINK = re.compile(r"model\.md#([A-Za-z0-9_\-]+)")
SKIPPED_DIRS = {".git", ".venv", "__pycache__", ".pytest_cache", "runs", "build", "dist"}


def tracked_files() -> list[Path]:
    """The files git tracks (a plain walk of the tree when git is not available)."""
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, check=True,
                             capture_output=True).stdout
        return [ROOT / name for name in out.decode().split("\0") if name]
    except (OSError, subprocess.CalledProcessError):
        files = []
        for folder, dirs, names in os.walk(ROOT):
            dirs[:] = [d for d in dirs if d not in SKIPPED_DIRS and not d.endswith(".egg-info")]
            files.extend(Path(folder) / name for name in names)
        return files


def text_files() -> dict[Path, str]:
    """Tracked text files and their contents (binary files such as PNGs are left out)."""
    texts = {}
    for path in tracked_files():
        if not path.is_file():
            continue
        data = path.read_bytes()
        if b"\0" in data:
            continue
        try:
            texts[path] = data.decode("utf-8")
        except UnicodeDecodeError:
            continue
    return texts


def github_anchor(heading: str) -> str:
    """GitHub's anchor for a heading: lowercase, punctuation except hyphens dropped, spaces to
    hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def model_headings() -> list[str]:
    """The headings of docs/model.md, outside fenced code blocks."""
    headings, fenced = [], False
    for line in MODEL.read_text(encoding="utf-8").splitlines():
        if line.lstrip().startswith("```"):
            fenced = not fenced
        elif not fenced and (match := re.match(r"#{1,6}\s+(.*)", line)):
            headings.append(match.group(1))
    return headings


def model_section(heading: str) -> str:
    """The text of one section of docs/model.md, up to the next heading of the same level."""
    lines = MODEL.read_text(encoding="utf-8").splitlines()
    for i, line in enumerate(lines):
        match = re.match(r"(#{1,6})\s+(.*)", line)
        if match and match.group(2) == heading:
            level = len(match.group(1))
            end = next((j for j in range(i + 1, len(lines))
                        if re.match(rf"#{{1,{level}}}\s", lines[j])), len(lines))
            return "\n".join(lines[i + 1:end])
    raise AssertionError(f"docs/model.md has no heading {heading!r}")


def test_no_file_cites_documents_outside_the_repository() -> None:
    hits = [f"{path.relative_to(ROOT)}:{number}: cites {what}: {line.strip()}"
            for path, text in text_files().items()
            for number, line in enumerate(text.splitlines(), start=1)
            for what, pattern in OUTSIDE_CITATIONS.items() if pattern.search(line)]
    assert not hits, ("cite docs/model.md (or the measured fact itself) instead:\n"
                      + "\n".join(hits))


def test_model_headings_have_distinct_anchors() -> None:
    anchors = [github_anchor(h) for h in model_headings()]
    assert len(anchors) == len(set(anchors)), sorted(a for a in anchors if anchors.count(a) > 1)


def test_every_model_link_names_a_heading() -> None:
    anchors = {github_anchor(h) for h in model_headings()}
    links = [(path, number, anchor) for path, text in text_files().items()
             for number, line in enumerate(text.splitlines(), start=1)
             for anchor in MODEL_LINK.findall(line)]
    # Links inside docs/model.md itself are written "(#anchor)".
    model_text = MODEL.read_text(encoding="utf-8")
    links += [(MODEL, 0, anchor) for anchor in re.findall(r"\]\(#([A-Za-z0-9_\-]+)\)", model_text)]
    assert links, "expected the code to cite docs/model.md sections"
    broken = [f"{path.relative_to(ROOT)}:{number}: #{anchor}" for path, number, anchor in links
              if anchor not in anchors]
    assert not broken, "links to missing docs/model.md headings:\n" + "\n".join(broken)


def test_github_anchor_rules() -> None:
    assert github_anchor("Table 1: constraints") == "table-1-constraints"
    assert github_anchor("Where the paper is silent or unreadable") == \
        "where-the-paper-is-silent-or-unreadable"
    assert github_anchor("Frames, units and signs") == "frames-units-and-signs"
    assert github_anchor("Paper-era attitude gains") == "paper-era-attitude-gains"


PARAMETER_CLASSES = {"VehicleParams": VehicleParams, "LoadParams": LoadParams,
                     "EnvironmentParams": EnvironmentParams}


def test_parameter_table_equals_the_code_defaults() -> None:
    rows = {}
    for line in model_section("Parameters").splitlines():
        cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
        match = len(cells) >= 3 and re.fullmatch(r"`(\w+)\.(\w+)`", cells[1])
        if match:
            rows[(match.group(1), match.group(2))] = [float(v) for v in cells[2].split(",")]
    expected = {(name, f.name) for name, cls in PARAMETER_CLASSES.items()
                for f in dataclasses.fields(cls)}
    assert set(rows) == expected, ("fields missing from / unknown to the table",
                                   sorted(expected - set(rows)), sorted(set(rows) - expected))
    for (name, field), values in rows.items():
        default = getattr(PARAMETER_CLASSES[name](), field)
        default = list(default) if isinstance(default, tuple) else [default]
        assert values == pytest.approx(default, rel=1e-5), (name, field)


def test_reported_results_equal_compare_paper_figures() -> None:
    section = model_section("Scenarios and reported results")
    for key, figures in PAPER.items():
        for name in ("rmsd_quad_m", "rmsd_load_m"):
            if name in figures:
                assert f"{figures[name]:.3f} m" in section, (key, name, figures[name])


def test_make_docs_redraws_the_pictures_the_readme_shows() -> None:
    """slung_drake.report.docs (make docs) knows every generated README picture: each it writes is
    shown by the README, and each picture the README shows is generated or listed here."""
    from slung_drake.report.docs import PLAN_PICTURES, README_PICTURES

    readme = (ROOT / "README.md").read_text()
    shown = set(re.findall(r"!\[[^\]]*\]\((docs/[^)]+\.(?:png|svg))\)", readme))
    drawn = set(README_PICTURES) | set(PLAN_PICTURES)
    assert drawn <= shown
    # diagram.svg: python -m slung_drake.report.diagram_figure; the replay frame is a Chromium
    # screenshot; the sweep figures are `slung-drake sweep load_robustness` (80 flights, half an
    # hour) and `slung-drake sweep model_robustness` (36 flights): the README names the commands and
    # runs.
    assert shown - drawn == {"docs/diagram.svg", "docs/replay_waypoint_square.png",
                             "docs/sweep_load_robustness_mass.png",
                             "docs/sweep_model_robustness_adaptive.png"}
    makefile = (ROOT / "Makefile").read_text()
    for step in ("slung_drake.report.docs notebooks",
                 "slung_drake.report.loop_analysis docs/attitude_loop.md",
                 "slung_drake.report.diagram_figure", "slung_drake.report.docs pictures"):
        assert step in makefile
