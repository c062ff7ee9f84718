"""report.html in a real browser: headless Chromium, driven by Playwright.
Every image loads, every video's metadata loads, every link resolves, the
console stays quiet, and the claims matrix is the first screen at 1280x800,
its marks what report.json says.

Chromium is Debian's ``chromium`` package (.ci/run installs it where it is
missing); without it, or without Playwright, these tests are skipped, unless
LYAPMJ_REQUIRE_BROWSER is set (as CI sets it), where a missing browser or
Playwright fails them."""

import json
import os
import shutil
from pathlib import Path
from urllib.parse import unquote, urlparse

import pytest
from helpers import lyapmj

from lyapmj.output import report
from lyapmj.scenarios import scenario
from lyapmj.claims import registry as claims

CHROMIUM = os.environ.get("LYAPMJ_CHROMIUM") or next(
    (p for p in map(shutil.which, ("chromium", "chromium-browser", "google-chrome")) if p), None)
if CHROMIUM is None and not os.environ.get("LYAPMJ_REQUIRE_BROWSER"):
    pytest.skip("no Chromium (apt-get install chromium, or set LYAPMJ_CHROMIUM)", allow_module_level=True)
try:
    from playwright.sync_api import sync_playwright
except ImportError:
    if os.environ.get("LYAPMJ_REQUIRE_BROWSER"):
        raise                     # CI asks for the browser test: a missing Playwright fails it, never skips it
    pytest.skip("no Playwright (pip install \".[test]\")", allow_module_level=True)

# Headless, no sandbox (CI runs as root), nothing fetched from the network.
FLAGS = ["--disable-gpu", "--no-first-run", "--disable-background-networking", "--disable-component-update",
         "--disable-sync", "--disable-quic"]
SCREEN = {"width": 1280, "height": 800}


@pytest.fixture(scope="module")
def browser():
    assert CHROMIUM, "LYAPMJ_REQUIRE_BROWSER is set and no Chromium was found"
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        yield b
        b.close()


def _open(browser, page_path: Path):
    """The page loaded at 1280x800, with everything the console and the network
    complained of while it loaded and its media read their metadata."""
    page = browser.new_page(viewport=SCREEN)
    complaints = []
    page.on("console", lambda m: complaints.append(f"console {m.type}: {m.text}") if m.type in ("error", "warning")
            else None)
    page.on("pageerror", lambda e: complaints.append(f"page error: {e}"))
    page.on("requestfailed", lambda r: complaints.append(f"request failed: {r.url} {r.failure}"))
    page.goto(page_path.resolve().as_uri(), wait_until="load")
    # a video's metadata (duration, size) is read after "load": wait for every one, or its error
    page.wait_for_function("[...document.querySelectorAll('video')].every(v => v.readyState >= 1 || v.error)",
                           timeout=30_000)
    return page, complaints


def _media(page):
    images = page.evaluate("[...document.images].map(i => [i.currentSrc, i.complete, i.naturalWidth])")
    videos = page.evaluate("[...document.querySelectorAll('video')].map(v => "
                           "[v.currentSrc, v.readyState, v.error && v.error.code, v.duration, v.videoWidth])")
    return images, videos


def test_the_report_in_chromium(browser, validated):
    runs = json.loads((validated / "report.json").read_text())
    page, complaints = _open(browser, validated / "report.html")
    images, videos = _media(page)
    assert images and all(ok and width > 0 for _, ok, width in images), [i for i in images if not i[2]]
    pairs = {(m["scenario"], m["variant"]) for m in runs}
    assert len(videos) == len(pairs)
    assert all(state >= 1 and err is None and dur > 0 and w > 0 for _, state, err, dur, w in videos), videos
    # every link resolves: a file beside the page, or an element of the page
    for href in page.evaluate("[...document.querySelectorAll('a[href]')].map(a => a.href)"):
        url = urlparse(href)
        if url.fragment:
            assert page.evaluate("id => !!document.getElementById(id)", unquote(url.fragment)), href
        else:
            assert url.scheme == "file" and Path(unquote(url.path)).is_file(), href
    assert complaints == []

    # the first screen is the claims matrix, whole, with no sideways scrolling
    box = page.evaluate("(() => { const r = document.getElementById('claims').getBoundingClientRect();"
                        " return [r.top, r.bottom, r.right, document.documentElement.scrollWidth]; })()")
    assert 0 <= box[0] < box[1] <= SCREEN["height"] and box[2] <= SCREEN["width"] >= box[3], box
    # ...and its coloured marks, as drawn, are what report.json says of each run
    drawn = page.evaluate("[...document.querySelectorAll('#claims tr')].slice(1).map(tr => "
                          "[...tr.querySelectorAll('td:not(.name)')].map(td => "
                          "[...td.querySelectorAll('.mark')].map(s => [s.className.split(' ')[1], "
                          "getComputedStyle(s).color])))")
    shown = [(c.name, c.words.claim, c.words.number) for c in claims.BUILTIN
             if any(report.state(m["verdicts"][c.name]) != "na" for m in runs)]
    groups = {}
    for m in runs:
        groups.setdefault((m["scenario"], m["variant"]), []).append(m)
    assert len(drawn) == len(groups)
    colours = {}
    for row, ms in zip(drawn, groups.values()):
        for (k, _, _), cell in zip(shown, row, strict=True):
            assert [c for c, _ in cell] == [report.state(m["verdicts"][k]) for m in ms]
            for c, colour in cell:
                colours.setdefault(c, set()).add(colour)
    # one colour per kind of mark, a different one for each
    assert all(len(v) == 1 for v in colours.values()) and len(set.union(*colours.values())) == len(colours)
    page.close()


def test_a_standalone_report_is_one_file(browser, tmp_path):
    r = lyapmj("validate", "arm-wall", "--duration", "0.2", "--video", "--no-search", "--standalone",
               "--out", str(tmp_path / "out"))
    assert r.returncode == 0, r.stderr
    alone = tmp_path / "elsewhere" / "report.html"           # the page alone, nothing beside it
    alone.parent.mkdir()
    shutil.copy(tmp_path / "out" / "report.html", alone)
    page, complaints = _open(browser, alone)
    images, videos = _media(page)
    assert images and all(src.startswith("data:image/png") and ok and w > 0 for src, ok, w in images)
    assert len(videos) == len(scenario.variant_names("arm-wall")) and all(src.startswith("data:video/mp4") and state >= 1 and dur > 0
                                    for src, state, _, dur, _ in videos), videos
    assert page.evaluate("[...document.querySelectorAll('a[href]')].every(a => a.getAttribute('href')[0] == '#')")
    assert complaints == []
    page.close()
