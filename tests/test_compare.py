"""The comparison with the paper: its figures quoted once, ours beside them."""

from __future__ import annotations

from slung_drake.physics.envelope import StopReason
from slung_drake.report.compare import PAPER, comparison_table
from slung_drake.simulation.metrics import METRIC_KEYS


def _metrics(**values) -> dict:
    m = dict.fromkeys(METRIC_KEYS, 0)
    m.update(ground_contact_s=None, load_settling_s=None)
    m.update(values)
    return m


def test_table_pairs_our_figures_with_the_papers() -> None:
    results = {"waypoint_square": {"nmpc": _metrics(rmsd_quad_m=0.25, rmsd_load_m=0.2),
                                   "lqr": _metrics(rmsd_quad_m=0.6, ground_contact_s=1.5)}}
    left = StopReason(kind="gimbal_lock", time=1.984, block="load",
                      message="SlungLoad: load offset (r, s) = (1.5, 0) m ...")
    stopped = {"waypoint_square": {"nmpc": None, "lqr": left}}
    table = comparison_table(results, stopped).splitlines()
    assert len(table) == 4
    assert "0.250 (0.064)" in table[2] and "| yes |" in table[2]
    assert "0.600 (0.569)" in table[3] and "at 1.50 s" in table[3]
    assert "left the envelope at 1.984 s" in table[3]


def test_paper_figures_are_those_of_spec_section_4() -> None:
    assert PAPER[("waypoint_square", "nmpc")] == {"rmsd_quad_m": 0.064, "rmsd_load_m": 0.091}
    assert PAPER[("load_circle", "lqr")]["rmsd_load_m"] == 0.924


def test_publish_writes_the_same_table_to_docs_and_readme(tmp_path) -> None:
    from slung_drake.report.compare import README_MARKERS, publish_table

    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n{README_MARKERS[0]}\nold table\n{README_MARKERS[1]}\nrest\n")
    docs = tmp_path / "compare.md"
    publish_table("| a | b |\n|---|---|", docs, readme)
    text = readme.read_text()
    assert "old table" not in text and text.startswith("intro\n") and text.endswith("rest\n")
    assert "| a | b |" in text and "| a | b |" in docs.read_text()


def test_readme_results_table_is_the_generated_one() -> None:
    """The README's table is docs/compare.md's, copied by `compare --publish`, not hand-kept."""
    from pathlib import Path

    from slung_drake.report.compare import README_MARKERS

    root = Path(__file__).resolve().parents[1]
    readme = (root / "README.md").read_text(encoding="utf-8")
    begin, end = README_MARKERS
    block = readme[readme.index(begin) + len(begin):readme.index(end)].strip()
    generated = (root / "docs" / "compare.md").read_text(encoding="utf-8")
    table = "\n".join(line for line in generated.splitlines() if line.startswith("|"))
    assert block == table
