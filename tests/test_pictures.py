"""The pictures README.md and docs/ show are made by
``benchmarks/pictures/make_pictures.py`` from the current code: each is known to it,
carries its alt text, and was remade since the files whose output it shows last changed
(``docs/pictures.json`` holds their hash)."""

import json
import re
from pathlib import Path

import pytest

from benchmarks.pictures.make_pictures import MANIFEST, PICTURES, command, sources_hash

ROOT = Path(__file__).resolve().parents[1]

IMAGE = re.compile(r"!\[([^\]]*)\]\(([^)\s]+\.(?:png|jpg|jpeg|gif|svg))\)")
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def _shown() -> list[tuple[Path, str, str]]:
    """(page, alt text, picture's path in the repository) of every picture a page shows."""
    out = []
    for page in PAGES:
        for alt, target in IMAGE.findall(page.read_text()):
            out.append((page, alt, str((page.parent / target).resolve().relative_to(ROOT))))
    return out


def test_every_picture_a_page_shows_is_made_by_the_script_and_carries_its_alt_text():
    known = {p.path: p for p in PICTURES}
    shown = _shown()
    assert shown, "the pages show no picture: the pattern is wrong"
    for page, alt, path in shown:
        where = f"{page.relative_to(ROOT)} shows {path}"
        assert path in known, f"{where}, which make_pictures.py does not make"
        assert (ROOT / path).is_file(), f"{where}, which does not exist"
        assert alt == known[path].alt, (f"{where} with the alt text {alt!r}; the picture's "
                                        f"is {known[path].alt!r}")
    assert {path for _, _, path in shown} == set(known), "a picture no page shows"


@pytest.mark.parametrize("picture", PICTURES, ids=lambda p: p.name)
def test_each_picture_was_remade_since_the_code_it_shows_changed(picture):
    entry = json.loads(MANIFEST.read_text()).get(picture.path)
    remake = f"remake it: {command(picture)}"
    assert entry is not None, f"{picture.path} was never made by the script; {remake}"
    assert entry["sources"] == list(picture.sources), f"its sources changed; {remake}"
    assert entry["sources_sha256"] == sources_hash(picture.sources), (
        f"{picture.path} shows the output of {', '.join(picture.sources)}, which changed "
        f"since it was made; {remake}")


def test_the_hash_follows_a_source_byte_for_byte(tmp_path):
    (tmp_path / "a.py").write_text("x = 1\n")
    before = sources_hash(("a.py",), tmp_path)
    (tmp_path / "a.py").write_text("x = 2\n")
    assert sources_hash(("a.py",), tmp_path) != before


def test_a_viewer_layout_opens_on_the_tab_asked_for(tmp_path):
    from ompp.viz.recording.blueprint import LOWER_TABS, default_blueprint
    for tab in LOWER_TABS:
        default_blueprint(tab, recordings_panel=True).save("ompp", str(tmp_path / "b.rbl"))
        assert (tmp_path / "b.rbl").stat().st_size > 0
    with pytest.raises(ValueError, match="expected one of"):
        default_blueprint("losses")
