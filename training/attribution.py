#!/usr/bin/env python3
"""Writes the ATTRIBUTION list of a weights file: every furniture model that appears in any pair of its training
pools (igasa_synth meta.json "attribution"), grouped by Sweet Home 3D catalogue with the catalogue's licence.

    python3 training/attribution.py [--base weights/igasa_indoor.ATTRIBUTION.md] POOL [POOL ...] > weights/igasa_<kind>.ATTRIBUTION.md
A model fine-tuned from another lists the pools of both (its weights carry what both saw); when those pools are
gone, --base FILE takes the parent's list (a file this script wrote) instead."""
import glob
import json
import os
import re
import sys


def read_base(path):
    """(models, catalogues, pairs) of an ATTRIBUTION.md written by this script."""
    models, cats, pairs, cat = {}, {}, 0, None
    for line in open(path, encoding="utf-8"):
        line = line.rstrip("\n")
        m = re.search(r"seen in (\d+) training pairs", line)
        if m:
            pairs = int(m.group(1))
        if line.startswith("## "):
            cat = line[3:].strip()
        elif line.startswith("Licence: ") and cat:
            lic, _, notice = line[len("Licence: "):].partition(" -- ")
            cats[cat] = {"catalogue": cat, "licence": lic, "notice": notice}
        elif line.startswith("- ") and cat:
            m = re.match(r"- (.*) \(`(.*)`\) by (.*), ([^,]+)$", line)
            if not m:
                sys.exit(f"{path}: cannot read the line {line!r}")
            models[m.group(2)] = {"id": m.group(2), "name": m.group(1), "creator": m.group(3),
                                  "licence": m.group(4), "catalogue": cat}
    if not models:
        sys.exit(f"{path}: no models listed")
    return models, cats, pairs


def main(roots, base=None):
    models, cats, pairs = read_base(base) if base else ({}, {}, 0)
    for root in roots:
        metas = sorted(glob.glob(os.path.join(root, "*", "meta.json")))
        if not metas:
            sys.exit(f"no igasa_synth pairs (*/meta.json) under {root}")
        for p in metas:
            m = json.load(open(p, encoding="utf-8"))
            pairs += 1
            models.update({a["id"]: a for a in m.get("attribution", [])})
            cats.update({c["catalogue"]: c for c in m.get("catalogue_licences", [])})
    if not pairs:
        sys.exit("no igasa_synth pairs (*/meta.json) under " + ", ".join(roots))
    out = ["# Furniture models in the training data of these weights", "",
           f"{len(models)} models from the Sweet Home 3D furniture libraries (Debian package sweethome3d-furniture), "
           f"seen in {pairs} training pairs; used under their catalogue licences. The models were rescaled and "
           "simplified for ray casting and only rendered into synthetic depth and LiDAR scans.", ""]
    for c in sorted(cats):
        sel = sorted((a for a in models.values() if a["catalogue"] == c), key=lambda a: (a["name"], a["id"]))
        if not sel:
            continue
        out += [f"## {c}", "", f"Licence: {cats[c]['licence']} -- {cats[c]['notice']}", ""]
        out += [f"- {a['name']} (`{a['id']}`) by {a['creator']}, {a['licence']}" for a in sel]
        out.append("")
    sys.stdout.write("\n".join(out))


if __name__ == "__main__":
    args = sys.argv[1:]
    base = None
    if len(args) >= 2 and args[0] == "--base":
        base, args = args[1], args[2:]
    if not args:
        sys.exit(__doc__)
    main(args, base)
