#!/usr/bin/env python3
"""The layered-cutting comparison of docs/materials.md: the scenario
scenarios/layered-linear-cutting-small.json as it is (soft bed over hard),
all hard (no layers, no materials) and all soft, each over seeds 1..N, run
with `rockcut-server run`; prints the mean normal and rolling force of the
cutter per configuration as mean ± standard error over the seeds.

    python3 scripts/layered-study.py [--server target/debug/rockcut-server] [--seeds 4] [--out DIR]
"""
import argparse, copy, json, math, subprocess
from pathlib import Path

root = Path(__file__).resolve().parent.parent
ap = argparse.ArgumentParser()
ap.add_argument("--server", default=str(root / "target/debug/rockcut-server"))
ap.add_argument("--seeds", type=int, default=4)
ap.add_argument("--out", default="/tmp/layered-study")
a = ap.parse_args()
base = json.loads((root / "scenarios/layered-linear-cutting-small.json").read_text())
out = Path(a.out)
out.mkdir(parents=True, exist_ok=True)


def variant(name, seed):
    s = copy.deepcopy(base)
    s["seed"] = seed
    rock = s["scene"]["rock"]
    if name == "hard":
        rock.pop("layers"), rock.pop("materials")
    elif name == "soft":
        rock["layers"][0]["from_m"] = -1.0
    return s


def mean_se(x):
    m = sum(x) / len(x)
    if len(x) < 2:
        return m, float("nan")
    sd = math.sqrt(sum((v - m) ** 2 for v in x) / (len(x) - 1))
    return m, sd / math.sqrt(len(x))


for name in ("hard", "layered", "soft"):
    fn, fr = [], []
    for seed in range(1, a.seeds + 1):
        run = out / f"{name}-{seed}"
        if not (run / "result.json").exists():
            f = out / f"{name}-{seed}.json"
            f.write_text(json.dumps(variant(name, seed)))
            subprocess.run([a.server, "run", str(f), "--out", str(run)], check=True,
                           stdout=subprocess.DEVNULL)
        r = json.loads((run / "result.json").read_text())
        n = r["tools"][0]["natural"]["mean_force_n"]
        fr.append(n[0])
        fn.append(n[2])
    (mn, sn), (mr, sr) = mean_se(fn), mean_se(fr)
    print(f"{name:8s} normal {mn:7.0f} ± {sn:4.0f} N   rolling {mr:5.0f} ± {sr:4.0f} N"
          f"   normal per seed {[round(v) for v in fn]}")
