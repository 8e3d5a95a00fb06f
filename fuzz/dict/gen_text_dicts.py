#!/usr/bin/env python3
"""Writes libFuzzer dictionaries of the keys and section names found in the
committed TOML and JSON seeds (fuzz/corpus/<target>/), so mutations insert
names the parsers know. Run from the repository root after make_fuzz_corpus."""
import json, pathlib, re

root = pathlib.Path(__file__).resolve().parents[1]
def words_toml(text):
    keys = set(re.findall(r'^\s*\[{1,2}\s*([A-Za-z0-9_.]+)\s*\]{1,2}', text, re.M))
    keys |= set(re.findall(r'^\s*([A-Za-z0-9_]+)\s*=', text, re.M))
    return keys
def words_json(obj, out):
    if isinstance(obj, dict):
        for k, v in obj.items():
            out.add(k); words_json(v, out)
    elif isinstance(obj, list):
        for v in obj: words_json(v, out)
    elif isinstance(obj, str) and len(obj) < 40:
        out.add(obj)
for target, kind in [("topics_toml", "toml"), ("node_config", "toml"),
                     ("mechanism_file", "toml"), ("weights_json", "json"),
                     ("catalogue_file", "json"), ("wrist_csv", "csv")]:
    words = set()
    for f in sorted((root / "corpus" / target).iterdir()):
        text = f.read_text()
        if kind == "toml":
            words |= words_toml(text)
        elif kind == "csv":
            words |= set(text.splitlines()[0].split(","))
        else:
            words_json(json.loads(text), words)
    lines = [f"# {target}: names from the seeds (gen_text_dicts.py)"]
    lines += ['"%s"' % w.replace("\\", "\\\\").replace('"', '\\"') for w in sorted(words)]
    if kind == "toml":
        lines += ['"[["', '"]]"', '" = "', '"true"', '"false"', '"nan"', '"inf"', '"-0.0"', '"1e308"']
    elif kind == "csv":
        lines += ['","', '"\\x22"', '"NaN"', '"inf"', '"-0.0"', '"1e308"', '"VC A1"', '"B C2"']
    else:
        lines += ['"null"', '"1e308"', '"-0.0"', '"[]"', '"{}"']
    (root / "dict" / f"{target}.dict").write_text("\n".join(lines) + "\n")
