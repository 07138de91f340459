#!/usr/bin/env python3
"""Lists every production file and function over the limits of ../shared/tools/rust_shape.py
(same counting rules, imported from it): `python3 tools/shape_list.py crates 700 120`."""
import importlib.util
import pathlib
import sys

spec = importlib.util.spec_from_file_location(
    "rust_shape", pathlib.Path(__file__).resolve().parents[2] / "shared/tools/rust_shape.py")
rs = importlib.util.module_from_spec(spec)
spec.loader.exec_module(rs)
root = pathlib.Path(sys.argv[1])
max_file = int(sys.argv[2]) if len(sys.argv) > 2 else 700
max_fn = int(sys.argv[3]) if len(sys.argv) > 3 else 120
for p in sorted(root.rglob("*.rs")):
    if "/tests/" in str(p) or "/target" in str(p) or "/benches/" in str(p):
        continue
    lines = rs.production_lines(p)
    if len(lines) > max_file:
        print(f"file {p.relative_to(root)} {len(lines)}")
    for name, start, n in rs.functions(lines):
        if n > max_fn:
            print(f"fn   {p.relative_to(root)}:{start} {name} {n}")
