"""A user's pytest on a fresh clone (no ../shared, no CI) is green: the real data is reached only through
conftest's fixtures, which skip there (and fail under CI=true). .ci/run runs every test they mark `shared`
with MJFRONTAL_SHARED pointing nowhere; this checks that no test reaches ../shared another way, which that pass
would not see."""
import re
from pathlib import Path

TESTS = Path(__file__).resolve().parent
# code that finds ../shared itself: the variable, conftest's SHARED, or a path ending in "shared"
DIRECT = re.compile(r"MJFRONTAL_SHARED|\bSHARED\b|/\s*[\"']shared[\"']|[\"']\.\./shared")


def test_only_conftest_finds_the_shared_data():
    offenders = [f"{path.name}:{n}: {line.strip()}" for path in sorted(TESTS.glob("*.py"))
                 if path.name not in ("conftest.py", Path(__file__).name)
                 for n, line in enumerate(path.read_text().splitlines(), 1)
                 if DIRECT.search(line.split("#")[0]) and not line.lstrip().startswith(('"""', "'''"))]
    assert not offenders, "use conftest's hpid_path / reference_model / faces fixtures:\n" + "\n".join(offenders)


def test_the_pattern_sees_a_direct_use():
    for line in ('hpid = Path("../shared/hpid")', 'root = REPO.parent / "shared"',
                 'os.environ["MJFRONTAL_SHARED"]', "from conftest import SHARED"):
        assert DIRECT.search(line), line
