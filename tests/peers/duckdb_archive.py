"""Queries Parquet archives written by `srxcan convert LOG... DIR --to parquet`
with DuckDB (in-process) and prints what DuckDB answers, as one JSON object,
for the caller to compare with `srxcan decode` (srxcan/tests/it/parquet_duckdb_peer.rs).

ARCHIVE holds one directory per run, named run=NAME (hive partitioning: DuckDB
gives each row a `run` column). For every message file name found in the runs,
and for frames.parquet, it asks across all runs at once:

- rows per run of ARCHIVE/*/<Message>.parquet;
- rows per run and message name of ARCHIVE/*/frames.parquet;
- per run: count and mean of TorqueCmd.Tau1, count of EcuStatus rows whose
  State_label is 'Enabled', and the first and last time (ns since the epoch).

Usage: duckdb_archive.py ARCHIVE
"""

import glob
import json
import os
import sys

import duckdb


def main():
    archive = sys.argv[1]
    con = duckdb.connect()
    runs = os.path.join(archive, "*")
    names = sorted(
        {
            os.path.basename(p)[: -len(".parquet")]
            for p in glob.glob(os.path.join(runs, "*.parquet"))
        }
        - {"frames"}
    )
    out = {"message_rows": {}, "frames": {}, "torque": {}, "enabled": {}, "span": {}}
    for name in names:
        rows = con.execute(
            "SELECT run, count(*) FROM read_parquet(?, hive_partitioning = true) GROUP BY run",
            [os.path.join(runs, name + ".parquet")],
        ).fetchall()
        out["message_rows"][name] = {str(run): n for run, n in rows}
    rows = con.execute(
        "SELECT run, coalesce(message, '(unknown)'), count(*) "
        "FROM read_parquet(?, hive_partitioning = true) GROUP BY ALL",
        [os.path.join(runs, "frames.parquet")],
    ).fetchall()
    for run, message, n in rows:
        out["frames"].setdefault(str(run), {})[message] = n
    # The README's query.
    rows = con.execute(
        "SELECT run, count(*) AS frames, avg(Tau1) AS mean_tau1, "
        "epoch_ns(min(t)) AS first_ns, epoch_ns(max(t)) AS last_ns "
        "FROM read_parquet(?, hive_partitioning = true) GROUP BY run ORDER BY run",
        [os.path.join(runs, "TorqueCmd.parquet")],
    ).fetchall()
    for run, n, mean, first, last in rows:
        out["torque"][str(run)] = {"count": n, "mean_tau1": mean}
        out["span"][str(run)] = [first, last]
    rows = con.execute(
        "SELECT run, count(*) FROM read_parquet(?, hive_partitioning = true) "
        "WHERE State_label = 'Enabled' GROUP BY run",
        [os.path.join(runs, "EcuStatus.parquet")],
    ).fetchall()
    out["enabled"] = {str(run): n for run, n in rows}
    out["duckdb"] = duckdb.__version__
    print(json.dumps(out, sort_keys=True))


if __name__ == "__main__":
    main()
