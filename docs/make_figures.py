"""Run every example and copy the figures its page shows into docs/examples/img/<example>/.

Run: python docs/make_figures.py [EXAMPLE ...]   (default: all; the two rendezvous examples take minutes)
"""
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAGES = ROOT / "docs" / "examples"

for page in sorted(PAGES.glob("*.md")):
    name = page.stem
    if len(sys.argv) > 1 and name not in sys.argv[1:]:
        continue
    figures = re.findall(rf"\(img/{name}/([^)]+\.png)\)", page.read_text())
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([sys.executable, str(ROOT / "examples" / f"{name}.py"), tmp], check=True, cwd=ROOT)
        target = PAGES / "img" / name
        target.mkdir(parents=True, exist_ok=True)
        for f in figures:
            shutil.copyfile(Path(tmp) / f, target / f)
            print(f"docs/examples/img/{name}/{f}")
