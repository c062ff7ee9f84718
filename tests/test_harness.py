"""The test suite's own rules: under LYAPMJ_REQUIRE_BROWSER (as CI sets it)
a missing browser or Playwright fails the browser test instead of skipping
it; without it, it skips."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).parent


@pytest.mark.parametrize("required, fails", [("1", True), ("", False)])
def test_the_browser_test_fails_without_playwright_only_where_it_is_required(tmp_path, required, fails):
    fake = tmp_path / "site" / "playwright"
    fake.mkdir(parents=True)
    (fake / "__init__.py").write_text("raise ImportError('no playwright here')\n")
    env = dict(os.environ, PYTHONPATH=str(tmp_path / "site"), LYAPMJ_CHROMIUM="/bin/true",
               LYAPMJ_REQUIRE_BROWSER=required)
    r = subprocess.run([sys.executable, "-m", "pytest", str(HERE / "test_browser.py"), "-q", "-p", "no:xdist",
                        "-p", "no:cacheprovider", "--collect-only", "-o", "addopts="],
                       capture_output=True, text=True, env=env, cwd=tmp_path)
    said = r.stdout + r.stderr
    if fails:
        assert r.returncode != 0 and "no playwright here" in said, said
    else:
        assert r.returncode == 5 and "no tests collected" in said and "no playwright here" not in said, said
