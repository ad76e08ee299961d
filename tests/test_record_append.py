"""`ppmp grid --record DIR`: a results record that grows cell by cell, resumes without the store, never tears."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

from reports.record import PROVENANCE, TABLE, read_record
from tests.conftest import ROOT, run_cli, run_main

GRID = ("agents: [ddpg]\nenvs: [Pendulum-v1]\nerror_rates: [0.0]\nseeds: [0, 1]\nepisodes: 2\n"
        "max_episode_steps: 20\noverrides: {ddpg: {hidden: [16, 16], batch_size: 8, learning_starts: 8}}\n")


def test_a_record_grows_as_cells_finish_and_resumes_on_a_machine_without_the_store(tmp_path, new_store):
    grid, record = tmp_path / "g.yaml", tmp_path / "record"
    grid.write_text(GRID)
    first = new_store(tmp_path / "a.db")
    res = run_main("grid", str(grid), "-j", "2", "--record", str(record), "--tracking-uri", first)
    assert res.returncode == 0, res.stderr
    rec = read_record(record)
    assert rec.frame["run_id"].nunique() == 2 and sorted(set(rec.frame["seed"])) == [0, 1]
    assert len(rec.provenance["grids"]) == 1 and rec.provenance["grids"][0]["wall_seconds"] > 0  # noted at the end
    assert rec.provenance["runs"] == 2 and len(rec.provenance["run_tags"]) == 2
    before = (record / TABLE).read_bytes()
    # A fresh store (another machine): the record alone says both cells are done.
    second = f"sqlite:///{tmp_path / 'b.db'}"
    dry = run_main("grid", str(grid), "--dry-run", "--record", str(record), "--tracking-uri", second)
    assert "2 cells: 2 done" in dry.stdout, dry.stdout
    res = run_main("grid", str(grid), "-j", "2", "--record", str(record), "--tracking-uri", second)
    assert res.returncode == 0 and "2 already done" in res.stderr, res.stderr
    assert (record / TABLE).read_bytes() == before
    # One more seed: only it runs, and the record holds all three, from two grids.
    grid.write_text(GRID.replace("seeds: [0, 1]", "seeds: [0, 1, 2]"))
    res = run_main("grid", str(grid), "-j", "2", "--record", str(record), "--tracking-uri", second)
    assert res.returncode == 0 and "1 finished" in res.stderr, res.stderr
    rec = read_record(record)
    assert sorted(set(rec.frame["seed"])) == [0, 1, 2] and rec.provenance["runs"] == 3
    assert len(rec.provenance["grids"]) == 2


APPENDER = """
import dataclasses, sys, uuid
from pathlib import Path
from reports.record import append_record, read_record
out = Path(sys.argv[1])
base = read_record(out).run_frame()
first = base.selection.runs[0]
one = base.frame[base.frame["run_id"] == first.run_id]
while True:  # one new run per round, as a grid's cells end
    run_id = str(uuid.uuid4())
    base.frame = one.assign(run_id=run_id)
    base.selection.runs = [dataclasses.replace(first, run_id=run_id)]
    append_record(out, base, [], sys.argv[2])
    print("appended", flush=True)
"""


def test_a_kill_during_an_append_leaves_the_record_as_it_was_or_complete(tmp_path, new_store):
    grid, record = tmp_path / "g.yaml", tmp_path / "record"
    grid.write_text(GRID.replace("seeds: [0, 1]", "seeds: [0]"))
    store = new_store(tmp_path / "a.db")
    res = run_main("grid", str(grid), "-j", "1", "--record", str(record), "--tracking-uri", store)
    assert res.returncode == 0, res.stderr
    episodes = len(read_record(record).frame)
    for delay in (0.05, 0.4, 0.9):
        proc = subprocess.Popen([sys.executable, "-c", APPENDER, str(record), store], cwd=ROOT, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        proc.stdout.readline()  # at least one append went through: the kill lands in later ones
        time.sleep(delay)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        rec = read_record(record)  # never torn: it reads, and every run in it is whole
        per_run = rec.frame.groupby("run_id").size()
        assert (per_run == episodes).all() and len(per_run) >= 2
        prov = json.loads((record / PROVENANCE).read_text())
        assert set(per_run.index) <= set(prov["run_tags"])  # provenance is written first: it covers the table


def test_record_verify_reruns_cells_bit_for_bit_and_names_the_first_episode_that_differs(tmp_path, new_store):
    import gzip

    import pandas as pd

    grid, record = tmp_path / "g.yaml", tmp_path / "record"
    grid.write_text(GRID.replace("episodes: 2", "episodes: 3").replace("ddpg]", "ddpg, ppmp]")
                    .replace("seeds: [0, 1]", "seeds: [0]")
                    .replace("{ddpg: {", "{ppmp: {hidden: [16, 16], batch_size: 8, learning_starts: 8}, ddpg: {"))
    res = run_main("grid", str(grid), "-j", "2", "--record", str(record), "--tracking-uri",
                   new_store(tmp_path / "a.db"))
    assert res.returncode == 0, res.stderr
    ok = run_cli("record", "verify", str(record), "--cells", "2")
    assert ok.returncode == 0, ok.stderr
    assert ok.stdout.count(": bit-identical") == 2 and "ppmp Pendulum-v1 teacher=oracle" in ok.stdout
    # A recorded number that this code does not produce: the cell is named with the episode where it parts.
    frame = pd.read_csv(record / TABLE, float_precision="round_trip")
    victim = frame.loc[frame["agent"] == "ppmp", "run_id"].iloc[0]
    frame.loc[(frame["run_id"] == victim) & (frame["episode"] == 2), "train_return"] += 1e-9
    with gzip.open(record / TABLE, "wt") as f:
        frame.to_csv(f, index=False)
    bad = run_main("record", "verify", str(record), "--cells", "2")
    assert bad.returncode == 1
    line = next(ln for ln in bad.stdout.splitlines() if victim in ln)
    assert "differs from episode 2 (train_return: recorded" in line
    # the first episode alone, before the altered one: a prefix of the cell, bit-identical
    prefix = run_main("record", "verify", str(record), "--cells", "2", "--episodes", "1")
    assert prefix.returncode == 0, prefix.stdout
    line = next(ln for ln in prefix.stdout.splitlines() if victim in ln)
    assert line.endswith(": bit-identical (the first 1 of 3)"), line
    # a record from before verify existed keeps no settings: one line, exit 2
    (record / "configs.json.gz").unlink()
    old = run_main("record", "verify", str(record))
    assert old.returncode == 2 and "keeps no run settings (configs.json.gz)" in old.stderr
