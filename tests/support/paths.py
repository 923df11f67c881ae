"""Where things are, for the tests (this folder is on sys.path: pyproject's ``pythonpath``)."""

from pathlib import Path

#: the repository
ROOT = Path(__file__).resolve().parents[2]
#: tests/
TESTS = ROOT / "tests"
#: tests/data: committed meshes, golden files, the tiny site, the SITL calibration missions
DATA = TESTS / "data"
#: examples/: site files and models users start from
EXAMPLES = ROOT / "examples"
