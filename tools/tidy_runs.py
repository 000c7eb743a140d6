#!/usr/bin/env python3
"""Run data as data: pack a results folder's run directories into a few tidy files, and back.

`smode train` and `smode ablate` leave one directory per run (config.yaml, result.csv,
progress.csv, eval/<protocol>/eval.csv, fluctuation/<protocol>/episodes.csv, ...). Under
docs/results each experiment keeps them as a few files instead, in each *root* (the experiment
folder itself and every folder below it that holds a grid.yaml):

  runs.csv    one row per run: `run` (its directory, relative to the root), every setting that
              differs between the root's runs (dotted YAML paths such as `nets.smode.lambda1`,
              lists written `[64, 64]`, an empty cell where that run's config lacks the key), then
              the columns of the run's result.csv (named `result.<col>` where a setting has that
              name).
  base.yaml   the settings every run of the root shares (the rest of each config.yaml).
  <name>.csv  every file called <name>.csv below the root, in long format: `run`, `part` (the
              folder between the run's directory and the file, e.g. `eval/gaussian-0.1`; left
              out when always empty), then the file's own columns, one row per row of each file.
              Files with another header go to <name>-2.csv, <name>-3.csv, ...; the loose CSV
              files that are a run's own (walker2d-dsac-smode-s0.csv beside its .config.yaml) go
              to curves.csv with `run` = the file's name (their progress curves).
  logs.csv    text logs: `run`, `part`, `file`, `text` (the whole file in one cell).
  grid.yaml   untouched: `smode ablate --config <root>/grid.yaml` plans the same runs
              (tests/run_data.rs checks this for a committed grid).

Figures, pages, scripts, notes (.txt) and single files stay as they are. layout.json in each
experiment folder says which original path each tidy file's rows came from, so that

  python3 tools/tidy_runs.py unpack docs/results/smoothing OUT

rebuilds every original file byte for byte under OUT (the scripts that read run directories
run on that copy). `pack` checks exactly that before it deletes anything:

  python3 tools/tidy_runs.py pack docs/results/smoothing

To add runs to a packed folder, copy their directories in and pack it again: `pack` rebuilds
the packed runs in place first and packs them all together.

Every value is kept as its text; nothing is parsed as a number. Standard library only.
"""

import csv
import io
import json
import os
import sys
from collections import OrderedDict, defaultdict

KEEP_EXT = (".png", ".md", ".py", ".sh", ".sbatch", ".txt", ".json")
LAYOUT = "layout.json"


# ---------------------------------------------------------------- YAML (serde's block style)


def flatten_yaml(text):
    """The (dotted path, value text) pairs of a config written by smode (serde_yaml block
    style: `key: scalar`, `key:` + indented block, `- item` lists of scalars at the key's
    indent). A list becomes `[a, b]`. None where the text is outside that subset."""
    out = []
    stack = []  # (indent, key)
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    i = 0
    while i < len(lines):
        line = lines[i]
        stripped = line.lstrip(" ")
        ind = len(line) - len(stripped)
        if not stripped or stripped.startswith("#") or stripped.startswith("- "):
            return None
        if ":" not in stripped:
            return None
        key, _, rest = stripped.partition(":")
        if not key or key != key.strip() or "." in key or key.startswith(("'", '"')):
            return None
        while stack and stack[-1][0] >= ind:
            stack.pop()
        if stack and ind != stack[-1][0] + 2:
            return None
        if not stack and ind != 0:
            return None
        path = ".".join([k for _, k in stack] + [key])
        if rest.startswith(" "):
            value = rest[1:]
            if value == "" or value.startswith("[") and value != "[]":
                return None
            out.append((path, value))
            i += 1
            continue
        if rest != "":
            return None
        # A block: a list at the same indent, or a mapping deeper.
        items = []
        j = i + 1
        while j < len(lines) and lines[j].startswith(" " * ind + "- "):
            item = lines[j][ind + 2 :]
            if item == "" or ", " in item or item.startswith(("[", "- ")) or ": " in item:
                return None
            items.append(item)
            j += 1
        if items:
            out.append((path, "[" + ", ".join(items) + "]"))
            i = j
            continue
        if j < len(lines) and lines[j].startswith(" " * (ind + 2)) and not lines[j][ind + 2 :].startswith(" "):
            stack.append((ind, key))
            i += 1
            continue
        return None
    return out


def render_yaml(pairs):
    """The text flatten_yaml read `pairs` from."""
    out = []
    open_path = []
    for path, value in pairs:
        keys = path.split(".")
        common = 0
        while common < min(len(open_path), len(keys) - 1) and open_path[common] == keys[common]:
            common += 1
        open_path = open_path[:common]
        for d in range(common, len(keys) - 1):
            out.append("  " * d + keys[d] + ":")
            open_path.append(keys[d])
        d = len(keys) - 1
        if value.startswith("[") and value != "[]":
            out.append("  " * d + keys[d] + ":")
            for item in value[1:-1].split(", "):
                out.append("  " * d + "- " + item)
        else:
            out.append("  " * d + keys[d] + ": " + value)
    return "".join(line + "\n" for line in out)


# ---------------------------------------------------------------- CSV


def read_csv_exact(text):
    """(header, rows) where writing them back gives `text` again; None otherwise."""
    eol = "\r\n" if text.endswith("\r\n") else "\n"
    if not text.endswith("\n") or "\r" in text.replace("\r\n", ""):
        return None
    rows = list(csv.reader(io.StringIO(text, newline="")))
    if not rows:
        return None
    header, body = rows[0], rows[1:]
    if any(len(r) != len(header) for r in body):
        return None
    if write_csv([header] + body, eol) != text:
        return None
    return header, body, eol


def write_csv(rows, eol="\n"):
    buf = io.StringIO(newline="")
    w = csv.writer(buf, lineterminator=eol)
    w.writerows(rows)
    return buf.getvalue()


# ---------------------------------------------------------------- packing


def read_text(path):
    with open(path, "rb") as f:
        data = f.read()
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return None


def roots_of(files):
    """The experiment folder and every folder below it with a grid.yaml."""
    roots = {""}
    for f in files:
        d, b = os.path.split(f)
        if b == "grid.yaml":
            roots.add(d)
    return roots


def root_of(rel, roots):
    d = os.path.dirname(rel)
    while True:
        if d in roots:
            return d
        if d == "":
            return ""
        d = os.path.dirname(d)


def sub(path, root):
    return path[len(root) + 1 :] if root else path


def plan_root(root, files, texts):
    """The tidy files of one root: {name: text}, layout entries, the files they replace."""
    cfg_dirs = set()
    configs = OrderedDict()  # run -> (orig path, pairs)
    for f in files:
        b = os.path.basename(f)
        if b == "config.yaml" or b.endswith(".config.yaml"):
            t = texts.get(f)
            pairs = flatten_yaml(t) if t is not None else None
            if pairs is None or render_yaml(pairs) != t:
                continue
            rel = sub(f, root)
            run = os.path.dirname(rel) if b == "config.yaml" else rel[: -len(".config.yaml")]
            if run == "":
                continue
            configs[run] = (f, pairs)
            if b == "config.yaml":
                cfg_dirs.add(os.path.dirname(rel))

    def run_part(rel):
        """The run a file below the root belongs to, and the folder between them."""
        d = os.path.dirname(rel)
        probe = d
        while probe:
            if probe in cfg_dirs:
                return probe, d[len(probe) + 1 :]
            probe = os.path.dirname(probe)
        parts = d.split("/")
        for k in range(len(parts) - 1, 0, -1):
            if parts[k - 1] in ("runs", "traces") or parts[k - 1].startswith("traces-"):
                return "/".join(parts[: k + 1]), "/".join(parts[k + 1 :])
        return d, ""

    tidy = OrderedDict()
    layout = []
    replaced = []

    # Results joined to their run's row where every run's result.csv is one row of one header.
    results = {}
    for f in files:
        rel = sub(f, root)
        if os.path.basename(f) == "result.csv" and os.path.dirname(rel) in configs:
            t = texts.get(f)
            parsed = read_csv_exact(t) if t is not None else None
            results[os.path.dirname(rel)] = (f, parsed)
    join_results = (
        bool(results)
        and all(p is not None and len(p[1]) == 1 and p[2] == "\n" for _, p in results.values())
        and len({tuple(p[0]) for _, p in results.values()}) == 1
    )

    if configs:
        runs = list(configs)
        order = []
        seen = set()
        for run in runs:
            for k, _ in configs[run][1]:
                if k not in seen:
                    seen.add(k)
                    order.append(k)
        # A run whose keys come in another order than the union's (configs of older builds
        # beside newer ones) has its own order in the layout.
        own_order = {}
        for r in runs:
            keys = [k for k, _ in configs[r][1]]
            if keys != [k for k in order if k in set(keys)]:
                own_order[r] = keys
        values = {r: dict(configs[r][1]) for r in runs}
        differ = [
            k
            for k in order
            if len({values[r].get(k, None) for r in runs}) > 1 or k == "seed"
        ]
        common = [(k, values[runs[0]][k]) for k in order if k not in differ]
        res_header = []
        if join_results:
            res_header = next(iter(results.values()))[1][0]
        res_names = ["result." + c if c in differ or c in ("run",) else c for c in res_header]
        header = ["run"] + differ + res_names
        rows = [header]
        for r in runs:
            row = [r] + [values[r].get(k, "") for k in differ]
            if join_results:
                if r in results:
                    row += results[r][1][1][0]
                else:
                    row += [""] * len(res_header)
            rows.append(row)
        # An empty cell means "no such key", so a config with an empty value stays a file.
        usable = not any(v == "" for r in runs for v in values[r].values())
        if usable:
            tidy["runs.csv"] = write_csv(rows)
            tidy["base.yaml"] = render_yaml(common)
            layout.append(
                {
                    "tidy": "runs.csv",
                    "kind": "runs",
                    "base": "base.yaml",
                    "keys": order,
                    "own_order": own_order,
                    "configs": {r: sub(configs[r][0], root) for r in runs},
                    "results": (
                        {r: sub(results[r][0], root) for r in runs if r in results}
                        if join_results
                        else {}
                    ),
                    "result_columns": res_names,
                }
            )
            replaced += [configs[r][0] for r in runs]
            if join_results:
                replaced += [results[r][0] for r in runs if r in results]

    done = set(replaced)
    # CSV groups: by file name below run folders, by header for a root's loose files.
    groups = OrderedDict()
    logs = []
    for f in files:
        if f in done:
            continue
        rel = sub(f, root)
        b = os.path.basename(f)
        if b.endswith(".log") and texts.get(f) is not None:
            logs.append(f)
            continue
        if not b.endswith(".csv") or texts.get(f) is None:
            continue
        parsed = read_csv_exact(texts[f])
        if parsed is None or not parsed[1] or "run" in parsed[0] or "part" in parsed[0]:
            continue
        loose = os.path.dirname(rel) == ""
        # A loose CSV is packed only as a run's own (its name starts with a config's run name):
        # the grid's aggregates (ablation.csv, mpc.csv) stay where the pages link them.
        if loose and not any(rel.startswith(r) for r in configs if "/" not in r):
            continue
        key = ("curves" if loose else b[: -len(".csv")], tuple(parsed[0]), parsed[2])
        groups.setdefault(key, []).append((f, parsed))

    by_name = defaultdict(list)
    for (name, hdr, eol), members in groups.items():
        if len(members) >= 2:
            by_name[name].append((hdr, eol, members))
    taken = {os.path.basename(f) for f in files if os.path.dirname(sub(f, root)) == ""}
    for name, variants in by_name.items():
        variants.sort(key=lambda v: -sum(len(p[1]) for _, p in v[2]))
        for n, (hdr, eol, members) in enumerate(variants):
            out = f"{name}.csv" if n == 0 else f"{name}-{n + 1}.csv"
            while out in taken or out in tidy:
                out = out[: -len(".csv")] + "-tidy.csv"
            entries = []
            for f, (h, body, _) in members:
                rel = sub(f, root)
                if name == "curves":
                    run, part = rel[: -len(".csv")], ""
                else:
                    run, part = run_part(rel)
                entries.append((f, rel, run, part, body))
            with_part = any(e[3] for e in entries)
            rows = [["run"] + (["part"] if with_part else []) + list(hdr)]
            files_map = []
            for f, rel, run, part, body in entries:
                for r in body:
                    rows.append([run] + ([part] if with_part else []) + r)
                files_map.append([run, part, rel, len(body)])
            tidy[out] = write_csv(rows)
            entry = {"tidy": out, "kind": "csv", "part": with_part, "files": files_map}
            if eol != "\n":
                entry["eol"] = eol
            layout.append(entry)
            replaced += [e[0] for e in entries]

    if len(logs) >= 2:
        rows = [["run", "part", "file", "text"]]
        files_map = []
        for f in logs:
            rel = sub(f, root)
            run, part = run_part(rel)
            rows.append([run, part, os.path.basename(f), texts[f]])
            files_map.append([run, part, rel])
        out = "logs.csv"
        while out in taken or out in tidy:
            out = out[: -len(".csv")] + "-tidy.csv"
        tidy[out] = write_csv(rows)
        layout.append({"tidy": out, "kind": "logs", "files": files_map})
        replaced += logs
    return tidy, layout, replaced


def unpack_root(root_dir, entries, read):
    """{path below the root: text} rebuilt from the root's tidy files (`read(name)` -> text)."""
    out = {}
    for e in entries:
        rows = list(csv.reader(io.StringIO(read(e["tidy"]), newline="")))
        header, body = rows[0], rows[1:]
        if e["kind"] == "runs":
            base = dict(flatten_yaml(read(e["base"])) or [])
            ncfg = len(header) - 1 - len(e["result_columns"])
            cfg_cols = header[1 : 1 + ncfg]
            res_cols = [c[len("result.") :] if c.startswith("result.") and c[7:] in cfg_cols + ["run"] else c
                        for c in header[1 + ncfg :]]
            for row in body:
                run = row[0]
                vals = dict(base)
                for k, v in zip(cfg_cols, row[1 : 1 + ncfg]):
                    if v != "":
                        vals[k] = v
                keys = e.get("own_order", {}).get(run, e["keys"])
                pairs = [(k, vals[k]) for k in keys if k in vals]
                out[e["configs"][run]] = render_yaml(pairs)
                if run in e["results"]:
                    out[e["results"][run]] = write_csv([res_cols, row[1 + ncfg :]])
        elif e["kind"] == "csv":
            skip = 2 if e["part"] else 1
            at = 0
            for run, part, rel, n in e["files"]:
                chunk = body[at : at + n]
                at += n
                if any(r[0] != run or (e["part"] and r[1] != part) for r in chunk):
                    raise ValueError(f"{e['tidy']}: rows of {rel} out of order")
                out[rel] = write_csv([header[skip:]] + [r[skip:] for r in chunk], e.get("eol", "\n"))
        elif e["kind"] == "logs":
            for (run, part, rel), row in zip(e["files"], body):
                out[rel] = row[3]
    return out


def folder_files(folder):
    """Every file below `folder`, relative to it (caches left out)."""
    out = []
    for d, dirs, names in os.walk(folder):
        dirs[:] = sorted(x for x in dirs if x not in ("__pycache__", ".git"))
        out += [os.path.relpath(os.path.join(d, n), folder) for n in names]
    # Byte order of the whole path, as git lists files: the tidy files' row order.
    return sorted(out)


def pack(folder):
    """Pack `folder`'s run directories. A folder packed already is unpacked in place first, so
    that runs copied in beside the tidy files are packed with the others."""
    folder = folder.rstrip("/")
    if os.path.exists(os.path.join(folder, LAYOUT)):
        with open(os.path.join(folder, LAYOUT)) as f:
            old = json.load(f)
        unpack(folder, folder)
        for root, entries in old.items():
            for e in entries:
                for name in (e["tidy"], e.get("base")):
                    if name and os.path.exists(os.path.join(folder, root, name)):
                        os.remove(os.path.join(folder, root, name))
        os.remove(os.path.join(folder, LAYOUT))
    files = folder_files(folder)
    texts = {}
    for f in files:
        if not f.endswith(KEEP_EXT):
            texts[f] = read_text(os.path.join(folder, f))
    roots = roots_of(files)
    by_root = defaultdict(list)
    for f in files:
        by_root[root_of(f, roots)].append(f)
    layout = {}
    writes = {}
    removed = []
    for root in sorted(by_root):
        tidy, entries, replaced = plan_root(root, by_root[root], texts)
        if not entries:
            continue
        # Exact: what unpack would rebuild from these texts equals every replaced file.
        rebuilt = unpack_root(root, entries, lambda n: tidy[n])
        for f in replaced:
            if rebuilt.get(sub(f, root)) != texts[f]:
                sys.exit(f"{folder}/{f}: the tidy files would not rebuild it exactly; no tidy file written")
        if set(rebuilt) != {sub(f, root) for f in replaced}:
            sys.exit(f"{folder}/{root}: tidy files rebuild other files than they replace")
        for name, text in tidy.items():
            p = os.path.join(root, name)
            if p in files:
                sys.exit(f"{folder}/{p} exists; no tidy file written")
            writes[p] = text
        layout[root] = entries
        removed += replaced
    for p, text in writes.items():
        with open(os.path.join(folder, p), "w", newline="") as f:
            f.write(text)
    if not layout:
        print(f"{folder}: nothing to pack")
        return
    with open(os.path.join(folder, LAYOUT), "w") as f:
        json.dump(layout, f, indent=1, sort_keys=True)
        f.write("\n")
    for f in removed:
        os.remove(os.path.join(folder, f))
    for d, _, _ in sorted(os.walk(folder), key=lambda w: -len(w[0])):
        if d != folder and not os.listdir(d):
            os.rmdir(d)
    print(f"{folder}: {len(removed)} files -> {len(writes)} tidy files + {LAYOUT}")


def unpack(folder, dest):
    folder = folder.rstrip("/")
    try:
        with open(os.path.join(folder, LAYOUT)) as f:
            layout = json.load(f)
    except FileNotFoundError:
        sys.exit(f"{folder} has no {LAYOUT}: it is not a packed results folder")
    n = 0
    for root, entries in layout.items():

        def read(name, root=root):
            with open(os.path.join(folder, root, name), newline="") as f:
                return f.read()

        for rel, text in unpack_root(root, entries, read).items():
            p = os.path.join(dest, root, rel)
            os.makedirs(os.path.dirname(p), exist_ok=True)
            with open(p, "w", newline="") as f:
                f.write(text)
            n += 1
    print(f"{folder}: {n} files rebuilt under {dest}")


def main(argv):
    if len(argv) >= 2 and argv[0] == "pack":
        for folder in argv[1:]:
            pack(folder)
    elif len(argv) == 3 and argv[0] == "unpack":
        unpack(argv[1], argv[2])
    else:
        sys.exit("usage: tidy_runs.py pack FOLDER... | tidy_runs.py unpack FOLDER DEST")


if __name__ == "__main__":
    main(sys.argv[1:])
