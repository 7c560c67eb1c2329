"""Writes docs/file_reference.md, the scenario and drive file reference, from the records the files are
checked against (sofntsm.file_reference).

    .venv/bin/python scripts/file_reference.py            # writes the document
    .venv/bin/python scripts/file_reference.py --check    # exit 1 if the shipped one differs
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sofntsm.file_reference import generate  # noqa: E402

DOC = ROOT / "docs" / "file_reference.md"

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if the document is not current")
    text = generate()
    if parser.parse_args().check:
        sys.exit(0 if DOC.read_text() == text else "docs/file_reference.md is not current: rerun scripts/file_reference.py")
    DOC.write_text(text)
