#!/usr/bin/env python3
"""Drives the installed `rockcut` Python package against a live server:
python_client.py URL SCENARIO.json → one JSON summary on stdout (checked by
the e2e test `python_client_against_a_real_server`)."""
import json
import sys

import rockcut


def same_table(a, b):
    """The same columns and, value for value, the same values (floats exactly)."""
    return list(a.columns) == list(b.columns) and len(a) == len(b) and all(
        list(a[c]) == list(b[c]) for c in a.columns
    )


def main(url, scenario):
    c = rockcut.Client(url)
    job = c.submit(scenario)
    seen = [p.fraction for p in c.follow(job, poll_s=0.2)]
    done = c.wait(job, timeout_s=300)
    forces = c.forces(job)
    forces_pq = c.forces(job, format="parquet")
    breaks = c.breaks(job)
    breaks_pq = c.breaks(job, format="parquet")
    first = c.particles(job, 0)
    result = c.result(job)
    try:
        c.job(10**12)
        missing = (None, None)
    except rockcut.ApiError as e:
        missing = (e.status, e.code)
    print(json.dumps({
        "id": done.id,
        "state": done.state,
        "fractions_increasing": all(a <= b for a, b in zip(seen, seen[1:])),
        "snapshots": done.progress.snapshots,
        "force_rows": len(forces),
        "force_columns": list(forces.columns),
        "parquet_forces_same": same_table(forces, forces_pq),
        "parquet_breaks_same": same_table(breaks, breaks_pq),
        "break_rows": len(breaks_pq),
        "parquet_dtypes": {k: str(v) for k, v in breaks_pq.dtypes.items()},
        "particle_rows": len(first),
        "particle_columns": list(first.columns),
        "min_radius": float(first["radius"].min()),
        "result_particles": result["particles"],
        "missing_job_status": missing[0],
        "missing_job_code": missing[1],
        "listed_ids": [j.id for j in c.jobs(limit=5)],
    }))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
