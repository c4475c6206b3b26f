"""Every figure in README.md and docs/ comes from scripts/figures.py (nothing heavy is run here)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def figures():
    spec = importlib.util.spec_from_file_location("figures_script", REPO / "scripts" / "figures.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up while the class is made
    spec.loader.exec_module(module)
    yield module
    del sys.modules[spec.name]


def page_markers(figures) -> dict[str, list[str]]:
    return {
        str(p.relative_to(REPO)): figures.markers_in(p.read_text(encoding="utf-8"))
        for p in figures.doc_files()
    }


def test_every_marker_in_the_pages_has_exactly_one_producer_and_every_producer_a_marker(figures):
    produced: dict[str, str] = {figures.INDEX_KEY: "(index)"}
    for sec in figures.SECTIONS.values():
        for key in sec.produces:
            assert key not in produced, f"{key} is produced by {produced[key]} and {sec.name}"
            produced[key] = sec.name
    in_pages = {key: page for page, keys in page_markers(figures).items() for key in keys}
    orphans = sorted(set(in_pages) - set(produced))
    unused = sorted(set(produced) - set(in_pages))
    assert not orphans, (
        f"markers nothing in scripts/figures.py produces: {[(k, in_pages[k]) for k in orphans]}"
    )
    assert not unused, f"produced by scripts/figures.py but in no page: {[(k, produced[k]) for k in unused]}"


def test_markers_are_closed_and_not_nested(figures):
    for path in figures.doc_files():
        text = path.read_text(encoding="utf-8")
        inline = list(figures.INLINE.finditer(text))
        blocks = list(figures.BLOCK.finditer(text))
        assert text.count("<!-- figure:") == len(inline), f"{path.name}: an inline marker is not closed"
        assert text.count("<!-- figures:") == len(blocks), f"{path.name}: a block marker is not closed"
        assert text.count("<!-- /figure -->") == len(inline), f"{path.name}: a stray <!-- /figure -->"
        for m in inline:
            assert "<!--" not in m.group(2) and "\n\n" not in m.group(2), f"{path.name}: {m.group(0)[:80]}"
        for m in blocks:
            assert "<!-- figures:" not in m.group(2), f"{path.name}: nested block in figures:{m.group(1)}"


def test_the_pages_say_what_figures_json_says(figures):
    store = figures.load_store()
    never = [name for name in figures.SECTIONS if name not in store["sections"]]
    assert not never, f"sections never run: python scripts/figures.py --only {' --only '.join(never)}"
    values = figures.render_all(store)
    values[figures.INDEX_KEY] = figures.render_index(store)
    for path in figures.doc_files():
        text = path.read_text(encoding="utf-8")
        assert figures.rewrite_text(text, values) == text, (
            f"{path.relative_to(REPO)} differs from docs/img/figures.json: "
            "run python scripts/figures.py --rewrite-only (or rerun the section)"
        )


def test_every_section_names_its_machine_and_kind(figures):
    store = figures.load_store()
    for name, rec in store["sections"].items():
        assert rec["kind"] == figures.SECTIONS[name].kind
        assert {"host", "cpu", "cores", "commit"} <= set(rec["machine"]), name
        line = figures.provenance(name, rec)
        assert rec["machine"]["host"] in line or rec["kind"] == "seeded", line
        assert ("Seeded" in line) == (rec["kind"] == "seeded"), line


def test_every_image_a_section_writes_is_in_docs_img(figures):
    for sec in figures.SECTIONS.values():
        for image in sec.images:
            assert (REPO / "docs" / "img" / image).exists(), f"{sec.name}: docs/img/{image}"


def test_rewrite_replaces_only_what_lies_between_markers(figures):
    text = (
        "a <!-- figure:x -->old<!-- /figure --> b <!-- figure:y -->kept<!-- /figure -->\n"
        "<!-- figures:t -->\nold block\n<!-- /figures:t -->\n"
    )
    new = figures.rewrite_text(text, {"figure:x": "1.5 s", "figures:t": "| a |\n|---|"})
    assert new == (
        "a <!-- figure:x -->1.5 s<!-- /figure --> b <!-- figure:y -->kept<!-- /figure -->\n"
        "<!-- figures:t -->\n| a |\n|---|\n<!-- /figures:t -->\n"
    )
    assert figures.markers_in(new) == ["figure:x", "figure:y", "figures:t"]
