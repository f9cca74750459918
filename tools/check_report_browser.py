"""Check the reproduction report (``report.html``) in headless Chromium at a desktop's and
a phone's width, and take screenshots to look at.

    python tools/check_report_browser.py [--page docs/reproduction/report.html]
                                         [--widths 1400,390] [--out DIR] [--chromium PATH]

For each width it loads the page in a frame of exactly that width (a Chromium window is
never narrower than 500 px, a frame is) inside a wrapper page. A copy of the page with a
small script added measures, once it has loaded: whether the page is wider than the
frame (a table or a picture running off the edge); every picture's right edge (it may
pass the edge only inside a box that scrolls sideways) and whether a picture is shown
larger than its pixels; every table's box (a table must sit in a ``div.table`` that
scrolls sideways, and that box must fit); the smallest font size of the text; the
viewport declaration. It prints one line per width and exits 1 when a check fails (0
otherwise; 2 when no Chromium is found). It writes ``report-<width>.png`` (the top of
the page) and ``report-<width>-claims.png`` (the claims table, section 6) into ``DIR``
(default: a temporary folder): look at them.

Chromium: ``apt-get install chromium`` (Debian) or any Chrome; run without a sandbox, a
GPU, the network or a profile (the flags below), so it works as root in a container.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--hide-scrollbars", "--force-device-scale-factor=1"]
HEIGHT = 2000

# Runs in the page once it has loaded; writes its findings as JSON into <pre id="browser-check">.
PROBE = """
<script>
window.addEventListener('load', function () {
  var w = document.documentElement.clientWidth, r = {width: w};
  r.page_width = document.documentElement.scrollWidth;
  r.viewport = !!document.querySelector('meta[name=viewport][content*="width=device-width"]');
  r.images = document.images.length;
  var scrolls = function (e) {  // inside a box that scrolls sideways (and that fits the window)
    for (var p = e.parentElement; p; p = p.parentElement) {
      if (getComputedStyle(p).overflowX === 'auto') return p.getBoundingClientRect().right <= w + 1; }
    return false; };
  r.images_off = Array.from(document.images).filter(function (i) {
    return i.getBoundingClientRect().right > w + 1 && !scrolls(i); }).length;
  r.images_scrolling = Array.from(document.images).filter(function (i) {
    return i.getBoundingClientRect().right > w + 1 && scrolls(i); }).length;
  r.images_upscaled = Array.from(document.images).filter(function (i) {
    return i.clientWidth > i.naturalWidth + 0.5; }).length;
  var tables = Array.from(document.querySelectorAll('table'));
  r.tables = tables.length;
  r.tables_unwrapped = tables.filter(function (t) {
    var p = t.parentElement;
    return !(p && p.classList.contains('table') && getComputedStyle(p).overflowX === 'auto'); }).length;
  r.table_boxes_off = tables.filter(function (t) {
    return t.parentElement.getBoundingClientRect().right > w + 1; }).length;
  r.tables_scrolling = tables.filter(function (t) {
    return t.parentElement.scrollWidth > t.parentElement.clientWidth + 1; }).length;
  var sizes = Array.from(document.querySelectorAll('p, li, td, th, figcaption')).map(function (e) {
    return parseFloat(getComputedStyle(e).fontSize); });
  r.min_font_px = Math.min.apply(null, sizes);
  parent.postMessage(JSON.stringify(r), '*');
});
</script>
"""

# The wrapper: the page in a frame of the width to check; the probe's message written out
WRAPPER = """<!DOCTYPE html><html><head><meta charset="utf-8"></head><body style="margin:0">
<iframe src="{src}" style="border:0; display:block; width:{width}px; height:{height}px"></iframe>
<script>window.addEventListener('message', function (e) {{
  var pre = document.createElement('pre'); pre.id = 'browser-check'; pre.textContent = e.data;
  document.body.appendChild(pre); }});</script>
</body></html>
"""


def find_chromium(given: str | None) -> str | None:
    if given:
        return given
    for name in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        if shutil.which(name):
            return shutil.which(name)
    return None


def _chromium(chromium: str, width: int, extra: list[str], src: str, work: Path, name: str) -> subprocess.CompletedProcess:
    """Chromium on a wrapper page holding ``src`` in a frame ``width`` CSS pixels wide."""
    wrapper = work / f"wrapper-{name}.html"
    wrapper.write_text(WRAPPER.format(src=src, width=width, height=HEIGHT), encoding="utf-8")
    return subprocess.run([chromium, *FLAGS, f"--user-data-dir={work / ('profile-' + name)}",
                           f"--window-size={max(width, 500)},{HEIGHT}", *extra, wrapper.as_uri()],
                          capture_output=True, text=True, timeout=120)


def measure(chromium: str, page: Path, width: int, work: Path) -> dict:
    """The probe's findings for ``page`` at ``width`` CSS pixels."""
    probed = page.with_name(f".probe-{width}-{page.name}")  # beside the page: its relative links as they are
    probed.write_text(page.read_text(encoding="utf-8").replace("</body>", PROBE + "</body>"), encoding="utf-8")
    try:
        done = _chromium(chromium, width, ["--virtual-time-budget=10000", "--dump-dom"], probed.as_uri(), work,
                         f"probe-{width}")
    finally:
        probed.unlink()
    m = re.search(r'<pre id="browser-check">(.*?)</pre>', done.stdout, flags=re.S)
    if not m:
        raise RuntimeError(f"chromium gave no measurement at {width} px:\n{done.stderr[-2000:]}")
    return json.loads(m.group(1).replace("&quot;", '"'))


ANCHORS = {"claims": "6-every-claim-of-the-paper"}


def screenshot(chromium: str, page: Path, width: int, out: Path, work: Path, anchor: str = "") -> Path:
    """``out/report-<width>[-<anchor>].png``: the window at ``width`` (cropped to it), at the
    top of the page or at one of :data:`ANCHORS`."""
    from PIL import Image

    name = f"report-{width}" + (f"-{anchor}" if anchor else "") + ".png"
    src = page.as_uri() + (f"#{ANCHORS[anchor]}" if anchor else "")
    _chromium(chromium, width, ["--virtual-time-budget=5000", f"--screenshot={out / name}"], src, work, name)
    with Image.open(out / name) as im:
        im.crop((0, 0, width, im.height)).save(out / name)
    return out / name


def problems(r: dict) -> list[str]:
    """What fails in one measurement."""
    bad = []
    if not r["viewport"]:
        bad.append("no <meta name=viewport content=width=device-width>")
    if r["page_width"] > r["width"] + 1:
        bad.append(f"the page is {r['page_width']} px wide in a {r['width']} px window")
    if r["images_off"]:
        bad.append(f"{r['images_off']} picture(s) run off the right edge")
    if r["images_upscaled"]:
        bad.append(f"{r['images_upscaled']} picture(s) shown larger than their pixels")
    if r["tables_unwrapped"]:
        bad.append(f"{r['tables_unwrapped']} table(s) not in a sideways-scrolling box")
    if r["table_boxes_off"]:
        bad.append(f"{r['table_boxes_off']} table box(es) wider than the window")
    if r["min_font_px"] < 11:
        bad.append(f"text as small as {r['min_font_px']} px")
    return bad


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--page", default=str(ROOT / "docs" / "reproduction" / "report.html"))
    ap.add_argument("--widths", default="1400,390")
    ap.add_argument("--out", default=None, help="folder for the screenshots (default: a temporary one)")
    ap.add_argument("--chromium", default=None)
    args = ap.parse_args(argv)
    chromium = find_chromium(args.chromium)
    if chromium is None:
        print("no chromium found: apt-get install chromium, or --chromium PATH", file=sys.stderr)
        return 2
    page = Path(args.page).resolve()
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="report-browser-"))
    out.mkdir(parents=True, exist_ok=True)
    failed = False
    with tempfile.TemporaryDirectory() as work:
        for width in (int(w) for w in args.widths.split(",")):
            r = measure(chromium, page, width, Path(work))
            shots = [screenshot(chromium, page, width, out, Path(work)),
                     screenshot(chromium, page, width, out, Path(work), "claims")]
            bad = problems(r)
            failed |= bool(bad)
            print(f"{width} px: {'FAIL: ' + '; '.join(bad) if bad else 'ok'} (page {r['page_width']} px, "
                  f"{r['images']} pictures ({r['images_scrolling']} scroll sideways), {r['tables']} tables of which {r['tables_scrolling']} scroll sideways, "
                  f"smallest text {r['min_font_px']:g} px); screenshots {', '.join(str(s) for s in shots)}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
