"""The ten-seed tables the docs print are what the shipped sweep CSVs hold (every Table III row of every trial)."""
import csv
from pathlib import Path

import pytest

from mjfrontal.training.sweep import SWEEP_FIELDS, summarize

ROOT = Path(__file__).resolve().parents[1]
# the CSV, its trials' recipe, the name its table rows carry in docs/results.md
SWEEPS = [("dqn-default-hpid.sweep.csv", "default", "default"),
          ("dqn-default-hpid-trunk.sweep.csv", "hpid-trunk", "default, pose trunk")]


@pytest.mark.parametrize("name, recipe, label", SWEEPS)
def test_the_docs_ten_seed_table_is_the_shipped_sweep(name, recipe, label):
    with open(ROOT / "models" / name, newline="") as f:
        reader = csv.DictReader(f)
        assert tuple(reader.fieldnames) == SWEEP_FIELDS
        rows = [{k: (v if k == "recipe" else int(v) if k in ("seed", "step") else float(v)) for k, v in r.items()}
                for r in reader]
    seeds = sorted({r["seed"] for r in rows})
    assert seeds == list(range(1, 11)) and {r["recipe"] for r in rows} == {recipe}
    table = summarize(rows, [recipe], seeds).splitlines()[4:]
    results = (ROOT / "docs" / "results.md").read_text()
    for line in table:  # every checkpoint's mean ± std and the best-on-train row
        assert line.replace(f"| {recipe} |", f"| {label} |") in results, line
