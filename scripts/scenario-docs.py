#!/usr/bin/env python3
"""Write the field reference of docs/scenarios.md from scenarios/schema.json:
python3 scripts/scenario-docs.py > docs/scenarios-reference.md"""
import json
import sys
from pathlib import Path

schema = json.loads((Path(__file__).parent.parent / "scenarios/schema.json").read_text())
defs = schema["$defs"]


def kind(p):
    if "$ref" in p:
        return p["$ref"].split("/")[-1]
    for key in ("anyOf", "oneOf"):
        if key in p:
            return " or ".join(kind(x) for x in p[key])
    t = p.get("type", "")
    if isinstance(t, list):
        t = " or ".join(t)
    if t == "array" and "items" in p:
        return f"array of {kind(p['items'])}"
    if "enum" in p:
        return " / ".join(f"`{e}`" for e in p["enum"])
    if "const" in p:
        return f"`{p['const']}`"
    return t


def table(name, s, out):
    props = s.get("properties")
    if not props:
        return
    req = set(s.get("required", []))
    out.append(f"\n### `{name}`\n")
    if s.get("description"):
        out.append(s["description"].replace("\n", " ") + "\n")
    out.append("| field | type | default | meaning |\n|---|---|---|---|")
    for k, p in props.items():
        default = "required" if k in req else f"`{json.dumps(p['default'])}`" if "default" in p else "optional"
        desc = (p.get("description") or "").replace("\n", " ").replace("|", "\\|")
        out.append(f"| `{k}` | {kind(p)} | {default} | {desc} |")


out = ["# Scenario field reference (generated from scenarios/schema.json)"]
table("Scenario", schema, out)
for name, s in defs.items():
    if "properties" in s:
        table(name, s, out)
    for variant in s.get("oneOf", []) + s.get("anyOf", []):
        k = variant.get("properties", {}).get("kind", {})
        tag = k.get("const") or (k.get("enum") or [None])[0]
        if tag:
            table(f"{name}: kind = {tag}", variant, out)
print("\n".join(out))
