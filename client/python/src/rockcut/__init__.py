"""Python client of the rockcut server (HTTP API described by /openapi.json).

Only the standard library talks HTTP; pandas holds tables and the official
`mcap` reader reads snapshot files.
"""
from __future__ import annotations

import base64
import io
import json
import os
import tempfile
import time
import urllib.error
import urllib.request
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Iterator, Optional, Union

import numpy as np
import pandas as pd

__all__ = ["Client", "Job", "JobProgress", "ApiError", "JobFailed"]


class ApiError(Exception):
    """An error answer of the server, an RFC 9457 problem (application/problem+json):
    HTTP `status`, the stable `code`, `detail` (what went wrong), the offending
    input's `field` and the problem `type` URI."""

    def __init__(self, status: int, code: str, detail: str, field_: Optional[str] = None, type_: str = ""):
        super().__init__(f"{status} {code}: {detail}" + (f" (field {field_})" if field_ else ""))
        self.status, self.code, self.detail, self.field, self.type = status, code, detail, field_, type_

    @property
    def message(self) -> str:
        """The `detail`, under the name of the former error shape."""
        return self.detail


class JobFailed(Exception):
    """The job ended in another state than `succeeded`."""

    def __init__(self, job: "Job"):
        super().__init__(f"job {job.id} {job.state}" + (f": {job.error}" if job.error else ""))
        self.job = job


def _from_dict(cls, d: dict):
    names = {f.name for f in fields(cls)}
    known = {k: v for k, v in d.items() if k in names and k != "extra"}
    obj = cls(**known)
    obj.extra = {k: v for k, v in d.items() if k not in names}
    return obj


@dataclass
class JobProgress:
    """`components.schemas.JobProgress`: times in s."""

    fraction: float = 0.0
    step: int = 0
    total_steps: int = 0
    simulated_time_s: float = 0.0
    wall_time_s: float = 0.0
    eta_s: Optional[float] = None
    energy_error: float = 0.0
    bonds_broken: int = 0
    force_samples: int = 0
    snapshots: int = 0
    extra: dict = field(default_factory=dict)


@dataclass
class Job:
    """`components.schemas.Job`: times are Unix seconds."""

    id: int
    state: str
    name: str = ""
    kind: str = ""
    priority: int = 0
    created_unix_s: float = 0.0
    started_unix_s: Optional[float] = None
    finished_unix_s: Optional[float] = None
    progress: JobProgress = field(default_factory=JobProgress)
    error: Optional[str] = None
    extra: dict = field(default_factory=dict)

    @staticmethod
    def from_json(d: dict) -> "Job":
        d = dict(d)
        d["progress"] = _from_dict(JobProgress, d.get("progress") or {})
        return _from_dict(Job, d)

    @property
    def finished(self) -> bool:
        return self.state in ("succeeded", "failed", "cancelled")


JobRef = Union[int, Job]


def _id(job: JobRef) -> int:
    return job.id if isinstance(job, Job) else int(job)


class Client:
    """One server. `token` (or $ROCKCUT_TOKEN) is sent as a bearer token."""

    def __init__(self, url: str = "http://127.0.0.1:8080", token: Optional[str] = None, timeout_s: float = 30.0):
        self.url = url.rstrip("/")
        self.token = token if token is not None else os.environ.get("ROCKCUT_TOKEN")
        self.timeout_s = timeout_s

    # --- HTTP -----------------------------------------------------------
    def _request(self, method: str, path: str, body: Optional[bytes] = None, timeout_s: Optional[float] = None):
        req = urllib.request.Request(self.url + path, data=body, method=method)
        if body is not None:
            req.add_header("Content-Type", "application/json")
        if self.token:
            req.add_header("Authorization", f"Bearer {self.token}")
        try:
            return urllib.request.urlopen(req, timeout=timeout_s or self.timeout_s)
        except urllib.error.HTTPError as e:
            try:
                p = json.loads(e.read())
                raise ApiError(e.code, p["code"], p.get("detail", ""), p.get("field"), p.get("type", "")) from None
            except (ValueError, KeyError, TypeError):
                raise ApiError(e.code, "http", str(e)) from None

    def _json(self, method: str, path: str, body: Optional[bytes] = None) -> Any:
        with self._request(method, path, body) as r:
            return json.loads(r.read())

    # --- jobs -----------------------------------------------------------
    def submit(self, scenario: Union[str, Path, dict]) -> Job:
        """Queue a scenario: a path to a JSON file, JSON text or a dict."""
        if isinstance(scenario, dict):
            body = json.dumps(scenario).encode()
        elif isinstance(scenario, Path) or (isinstance(scenario, str) and not scenario.lstrip().startswith("{")):
            body = Path(scenario).read_bytes()
        else:
            body = scenario.encode()
        return Job.from_json(self._json("POST", "/v1/jobs", body))

    def job(self, job: JobRef) -> Job:
        return Job.from_json(self._json("GET", f"/v1/jobs/{_id(job)}"))

    def jobs(self, limit: Optional[int] = None) -> list:
        """Jobs newest first: all of them, or the first `limit`; follows the list's `next` links."""
        out, path = [], "/v1/jobs" + (f"?limit={min(limit, 1000)}" if limit else "")
        while path and (limit is None or len(out) < limit):
            page = self._json("GET", path)
            out += [Job.from_json(j) for j in page["jobs"]]
            path = page.get("next")
        return out[:limit] if limit else out

    def cancel(self, job: JobRef) -> Job:
        return Job.from_json(self._json("POST", f"/v1/jobs/{_id(job)}/cancel"))

    def wait(self, job: JobRef, timeout_s: Optional[float] = None, poll_s: float = 0.5) -> Job:
        """Until the job ends; raises JobFailed unless it succeeded."""
        end = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            j = self.job(job)
            if j.finished:
                if j.state != "succeeded":
                    raise JobFailed(j)
                return j
            if end is not None and time.monotonic() > end:
                raise TimeoutError(f"job {j.id} is still {j.state} after {timeout_s} s")
            time.sleep(poll_s)

    def follow(self, job: JobRef, poll_s: float = 0.5) -> Iterator[JobProgress]:
        """The job's progress until it ends (then its final state is in `self.job`)."""
        while True:
            j = self.job(job)
            yield j.progress
            if j.finished:
                return
            time.sleep(poll_s)

    # --- results --------------------------------------------------------
    def forces(self, job: JobRef, format: str = "csv") -> pd.DataFrame:
        """The force history: time_s, tool, fx_n … tz_nm (forces.csv).
        `format="parquet"` fetches the same table as Parquet (needs pyarrow):
        the floats exact, the types those of the file."""
        return self._table(f"/v1/jobs/{_id(job)}/forces", format)

    def breaks(self, job: JobRef, format: str = "csv") -> pd.DataFrame:
        """Every bond break: time_s, x_m, y_m, z_m, mode, particle_i,
        particle_j, released_j (breaks.csv, written when the job ends)."""
        return self._table(f"/v1/jobs/{_id(job)}/breaks.csv", format)

    def cutters(self, job: JobRef) -> pd.DataFrame:
        """Per rolling cutter and force interval: time_s, tool, cutter,
        normal_n, rolling_n, side_n (interval means in the cutter's frame),
        spin_rad_s (cutters.csv; only scenes with rolling cutters have one)."""
        with self._request("GET", f"/v1/jobs/{_id(job)}/cutters.csv") as r:
            return pd.read_csv(io.BytesIO(r.read()))

    def _table(self, path: str, format: str) -> pd.DataFrame:
        if format not in ("csv", "parquet"):
            raise ValueError(f"format must be 'csv' or 'parquet', not {format!r}")
        with self._request("GET", f"{path}?format={format}") as r:
            body = io.BytesIO(r.read())
        if format == "parquet":
            return pd.read_parquet(body)
        # float_precision="round_trip": the exact f64 the server wrote.
        return pd.read_csv(body, float_precision="round_trip")

    def result(self, job: JobRef) -> dict:
        """result.json: the run summary."""
        return self._json("GET", f"/v1/jobs/{_id(job)}/result")

    def download_mcap(self, job: JobRef, path: Union[str, Path]) -> Path:
        path = Path(path)
        with self._request("GET", f"/v1/jobs/{_id(job)}/snapshots.mcap", timeout_s=600) as r, open(path, "wb") as f:
            while chunk := r.read(1 << 20):
                f.write(chunk)
        return path

    def particles(self, job: JobRef, k: int, mcap_path: Optional[Union[str, Path]] = None) -> pd.DataFrame:
        """Snapshot k (0-based) of the job's MCAP as a DataFrame, one row per
        particle, one column per recorded field (x, y, z, radius, … in SI)."""
        if mcap_path is None:
            with tempfile.TemporaryDirectory() as d:
                return read_particles(self.download_mcap(job, Path(d) / "job.mcap"), k)
        return read_particles(mcap_path, k)


_NUMPY_OF_FOXGLOVE = {1: "u1", 2: "u2", 3: "u2", 4: "i2", 5: "u4", 6: "i4", 7: "<f4", 8: "<f8"}


def read_particles(mcap_path: Union[str, Path], k: int, topic: str = "/particles") -> pd.DataFrame:
    """Snapshot k of a `foxglove.PointCloud` topic of an MCAP file."""
    from mcap.reader import make_reader

    with open(mcap_path, "rb") as f:
        seen = 0
        for _schema, _channel, message in make_reader(f).iter_messages(topics=[topic]):
            if seen == k:
                cloud = json.loads(message.data)
                raw = base64.b64decode(cloud["data"])
                dtype = np.dtype({
                    "names": [fl["name"] for fl in cloud["fields"]],
                    "formats": [_NUMPY_OF_FOXGLOVE[fl["type"]] for fl in cloud["fields"]],
                    "offsets": [fl["offset"] for fl in cloud["fields"]],
                    "itemsize": cloud["point_stride"],
                })
                df = pd.DataFrame(np.frombuffer(raw, dtype=dtype))
                df.attrs["time_s"] = message.log_time * 1e-9
                df.attrs["step"] = message.publish_time
                return df
            seen += 1
    raise IndexError(f"{mcap_path} has {seen} snapshot(s), not {k + 1}")
