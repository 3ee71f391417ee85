"""The user documentation: the generated pages match the committed tables, links resolve, the
README stays short and free of development history."""

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from safeinit.pipeline import docs_pages

REPO = Path(__file__).resolve().parents[2]
USER_DOCS = ["README.md", "docs/configuration.md", "docs/results.md", "docs/selectors.md",
             "docs/studies.md", "docs/operations.md"]
LINK = re.compile(r"\]\(([^)#\s]+)(#[^)\s]*)?\)")


def _copy_sources(tmp_path: Path) -> Path:
    """The generator's inputs and outputs in a fresh folder: results/, docs/, README.md."""
    root = tmp_path / "repo"
    for table in (REPO / "results").rglob("*.csv"):  # only the tables (a rebuild leaves more)
        target = root / table.relative_to(REPO)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(table, target)
    shutil.copytree(REPO / "docs", root / "docs", ignore=shutil.ignore_patterns("*.png"))
    shutil.copy2(REPO / "README.md", root / "README.md")
    return root


def test_committed_pages_are_what_the_generator_writes_now():
    stale = docs_pages.stale_pages(REPO)
    assert not stale, f"{stale} out of date: run `python -m safeinit.pipeline.docs_pages`"


def test_a_changed_number_in_a_table_makes_the_check_fail_and_names_the_page(tmp_path):
    root = _copy_sources(tmp_path)
    assert docs_pages.main(["--root", str(root), "--check"]) == 0
    cells = root / "results" / "tables" / "v6_r4_cells.csv"
    df = pd.read_csv(cells)
    df.loc[0, "gap_closed"] = 0.987654
    df.to_csv(cells, index=False)
    assert "docs/results.md" in docs_pages.stale_pages(root)
    out = subprocess.run([sys.executable, "-m", "safeinit.pipeline.docs_pages", "--root", str(root),
                          "--check"], capture_output=True, text=True)
    assert out.returncode == 1
    assert "docs/results.md" in out.stderr
    # writing the pages makes the check pass again, and the new number is on the page
    assert docs_pages.main(["--root", str(root)]) == 0
    assert docs_pages.stale_pages(root) == []
    assert "0.987654" not in (root / "docs" / "results.md").read_text()  # shown rounded
    assert docs_pages.results_page(root) != docs_pages.results_page(REPO)


def test_a_changed_paper_layout_entry_changes_the_readme_headline(tmp_path):
    root = _copy_sources(tmp_path)
    comparison = root / "results" / "tables" / "v5_r5_comparison.csv"
    df = pd.read_csv(comparison)
    df.loc[0, "ours_learned_p_s"] = 10.0  # learned now loses this cell
    df.to_csv(comparison, index=False)
    stale = docs_pages.stale_pages(root)
    assert "README.md" in stale


def test_the_headline_gives_set_net_any_from_its_own_cells(tmp_path):
    """The mean closure of set_net_any over the evaluation cells of both settings (not the
    pooled rows, not the zero-shot cells) is in the headline, and follows its table."""
    root = _copy_sources(tmp_path)
    frames = [pd.read_csv(root / "results" / "tables" / f"{s}_any_n.csv",
                          dtype={"n_vehicles": str, "n_fixed": str}) for s in ("v6_r4", "v5_r5")]
    cells = pd.concat(frames)
    own = cells[(cells["selector"] == "set_net_any") & (cells["n_fixed"] != "all")
                & ~cells["zero_shot"]]
    assert f"(`set_net_any`) {own['gap_closed'].mean():.2f}" in docs_pages.headline_block(root)
    path = root / "results" / "tables" / "v6_r4_any_n.csv"
    df = frames[0]
    df.loc[(df["selector"] == "set_net_any") & (df["n_fixed"] != "all"), "gap_closed"] = 0.0
    df.to_csv(path, index=False)
    assert "README.md" in docs_pages.stale_pages(root)
    v5 = frames[1]
    v5_cells = v5[(v5["selector"] == "set_net_any") & (v5["n_fixed"] != "all") & ~v5["zero_shot"]]
    # the same number of cells in each setting: the zeroed setting halves the mean
    assert len(v5_cells) * 2 == len(own)
    halved = v5_cells["gap_closed"].mean() / 2
    assert f"(`set_net_any`) {halved:.2f}" in docs_pages.headline_block(root)


def test_write_is_atomic_and_leaves_no_temporary_file(tmp_path):
    target = tmp_path / "docs" / "page.md"
    docs_pages.write_atomic(target, "one\n")
    docs_pages.write_atomic(target, "two\n")
    assert target.read_text() == "two\n"
    assert [p.name for p in target.parent.iterdir()] == ["page.md"]


def test_mcnemar_matches_the_evaluation_module():
    from safeinit.evaluation.statistics import mcnemar_exact

    for b, c in [(0, 0), (3, 0), (15, 43), (100, 160), (1200, 2400)]:
        assert docs_pages.mcnemar_exact(b, c) == pytest.approx(mcnemar_exact(b, c), rel=1e-9,
                                                               abs=1e-300)


def test_readme_is_at_most_250_lines():
    lines = (REPO / "README.md").read_text().splitlines()
    assert len(lines) <= 250, f"README.md has {len(lines)} lines"


def test_readme_keeps_the_install_and_test_commands():
    readme = (REPO / "README.md").read_text()
    assert "python3.11 -m venv .venv && .venv/bin/pip install -r environment.txt" in readme
    assert ".venv/bin/pip install --no-deps -e ." in readme
    assert "\n.venv/bin/python -m pytest\n" in readme
    assert "snakemake --cores 2" in readme


@pytest.mark.parametrize("page", USER_DOCS)
def test_every_link_to_a_file_points_to_an_existing_file(page):
    text = (REPO / page).read_text()
    base = (REPO / page).parent
    missing = []
    for target, _anchor in LINK.findall(text):
        if target.startswith(("http://", "https://", "mailto:")):
            continue
        if target == "docs/benchmarks.md" or (page.startswith("docs/") and target == "benchmarks.md"):
            continue  # written by the benchmark runner, on another branch
        if not (base / target).exists():
            missing.append(target)
    assert not missing, f"{page} links to missing files: {missing}"


def test_readme_links_every_docs_page():
    readme = (REPO / "README.md").read_text()
    for page in ["docs/configuration.md", "docs/results.md", "docs/selectors.md",
                 "docs/studies.md", "docs/operations.md", "docs/benchmarks.md",
                 "docs/method.md"]:
        assert f"]({page})" in readme, page


def _anchors(text: str) -> set:
    anchors = set()
    for heading in re.findall(r"^#+ (.+)$", text, flags=re.M):
        slug = re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")
        anchors.add(slug)
    return anchors


@pytest.mark.parametrize("page", USER_DOCS)
def test_links_to_sections_of_user_pages_point_to_a_heading(page):
    base = (REPO / page).parent
    missing = []
    for target, anchor in LINK.findall((REPO / page).read_text()):
        path = (base / target).resolve()
        if not anchor or not path.exists() or path.suffix != ".md":
            continue
        if anchor[1:] not in _anchors(path.read_text()):
            missing.append(f"{target}{anchor}")
    assert not missing, f"{page}: links to missing sections {missing}"


HISTORY = re.compile(r"before ->|-> now|this round|last round|earlier machine|\bissue \d+|"
                     r"\bbefore this change\b|\bwas `|first default", re.I)


@pytest.mark.parametrize("page", USER_DOCS)
def test_user_pages_hold_no_development_history(page):
    hits = [line for line in (REPO / page).read_text().splitlines() if HISTORY.search(line)]
    assert not hits, f"{page}: development history belongs in CHANGELOG.md: {hits}"
