"""The documentation's results tables, rendered from benchmark JSON (never typed by hand).

Input files follow the schema of ``coordar bench``'s ``results.json`` (``{"config": {...},
"rows": [...]}``, rows with the keys of :data:`coordar.bench.report.ROW_KEYS`, scores in percent),
or a subset of it: a key may be missing or null, and renders as ``-``. Optional keys that bench
does not write:

- ``config["title"]``, ``config["command"]`` (the command that produced the figures),
  ``config["note"]``; ``config["weights_sha256"]`` (bench writes it: the weights measured)
  renders under the command;
- per row: ``label`` (its name in the tables; default ``method (N step)``), ``commit`` (the code
  it was measured with) and ``role`` (a name of :data:`ROLES`: its line in the
  summary table; when absent, :func:`row_role` infers it from method and selector);
- ``"confidence"``: rows as :func:`coordar.bench.report.confidence_rows` makes them.

A file with ``"kind": "table"`` holds the figures of another command (pick-and-place trials,
tracking, latency) as ``{"kind": "table", "title", "command", "columns": [...], "rows": [[...]]}``
and renders as it is; its ``command`` may be a list when several runs made the figures.

:func:`summary_table` is the README's table; :func:`results_markdown` is ``docs/results.md``;
:func:`replace_block` puts a rendered table between two marker lines of a Markdown file.
"""

from __future__ import annotations

import json
import math
import os
from typing import Iterable, Sequence

from coordar.bench.report import ROTATION_BINS
from coordar.errors import InputError

BEGIN_MARKER = "<!-- results:begin -->"
END_MARKER = "<!-- results:end -->"

#: Summary lines, in table order, and what each is called there.
ROLES = (("fast", "CoordAR, `fast` preset"), ("default", "CoordAR, default pipeline"),
         ("thorough", "CoordAR, `thorough` preset"), ("network", "CoordAR network alone"),
         ("o3d", "Open3D FPFH + RANSAC + ICP"))

#: The estimator's presets, the methods of the same names (their rows take their role).
PRESET_ROLES = ("fast", "default", "thorough")


# -- loading ------------------------------------------------------------------------------------
def load_results(path: str | os.PathLike) -> dict:
    """One results file (see the module docstring), checked for the keys the tables need."""
    with open(path) as f:
        data = json.load(f)
    check_results(data, name=os.fspath(path))
    return data


def check_results(data: dict, name: str = "results") -> dict:
    """``data`` if it is a bench results dict or a ``"table"`` dict, else InputError naming it."""
    if not isinstance(data, dict):
        raise InputError(f"{name}: expected a JSON object, got {type(data).__name__}")
    if data.get("kind") == "table":
        columns, rows = data.get("columns"), data.get("rows")
        if not isinstance(columns, list) or not columns or not isinstance(rows, list):
            raise InputError(f"{name}: a table needs a non-empty 'columns' list and 'rows'")
        for i, row in enumerate(rows):
            if not isinstance(row, list) or len(row) != len(columns):
                raise InputError(f"{name}: rows[{i}]: expected {len(columns)} cells")
        return data
    if not isinstance(data.get("config"), dict) or not isinstance(data.get("rows"), list):
        raise InputError(f"{name}: expected {{'config': {{...}}, 'rows': [...]}} as bench writes")
    for i, row in enumerate(data["rows"]):
        missing = [k for k in ("method", "refs", "selector") if k not in row]
        if missing:
            raise InputError(f"{name}: rows[{i}] lacks {', '.join(missing)}")
        if row.get("role") not in (None, *(r for r, _ in ROLES)):
            raise InputError(f"{name}: rows[{i}]: unknown role {row['role']!r}")
    return data


# -- cells --------------------------------------------------------------------------------------
def _cell(x, digits: int = 1) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    if isinstance(x, (int, float)) and not isinstance(x, bool):
        return f"{x:.{digits}f}"
    return str(x)


def row_label(row: dict) -> str:
    """The row's ``label``, else its method and generation steps."""
    if row.get("label"):
        return row["label"]
    steps = row.get("steps")
    if steps is None:
        return row["method"]
    return f"{row['method']} ({steps} step{'s' if steps > 1 else ''})"


def row_role(row: dict) -> str | None:
    """The row's line in the summary: its ``role``, else by method and selector (a preset alone
    or with ``fused+color``; the network alone, ``coordar``, alone or with the paper's ``miou``;
    Open3D alone or by its ``fitness``), else None."""
    if row.get("role"):
        return row["role"]
    single = row["selector"] == "single"
    if row["method"] in PRESET_ROLES and (single or row["selector"] == "fused+color"):
        return row["method"]
    if row["method"] == "coordar" and (single or row["selector"] == "miou"):
        return "network"
    if row["method"] == "o3d" and (single or row["selector"] == "fitness"):
        return "o3d"
    return None


def _command(config: dict) -> list[str]:
    """The command line under a section's title: one in a code span, several (a list) in a
    shell block, one a line."""
    command = config.get("command")
    if not command:
        return []
    if isinstance(command, list):
        return ["```bash", *command, "```", ""]
    return [f"`{command}`", ""]


def _commit_cells(rows: Sequence[dict]) -> tuple[str, str, callable]:
    """Head, rule and cell of a "code" column, empty when no row names its commit."""
    if not any(r.get("commit") for r in rows):
        return "", "", lambda r: ""
    return " code |", "---|", lambda r: f" {r.get('commit') or '-'} |"


# -- tables -------------------------------------------------------------------------------------
def summary_rows(results: dict) -> list[dict]:
    """The rows of :func:`summary_table`: per reference count (ascending), one row per role of
    :data:`ROLES` in that order, the last such row of the file."""
    chosen: dict[tuple[int, str], dict] = {}
    for row in results["rows"]:
        role = row_role(row)
        if role is not None:
            chosen[(int(row["refs"]), role)] = row
    order = [r for r, _ in ROLES]
    return [chosen[key] for key in sorted(chosen, key=lambda k: (k[0], order.index(k[1])))]


def summary_table(results: dict) -> str:
    """References, pipeline, ADD(-S) and AR at 0.1 d, ms per query (mean and median), and the
    command."""
    names = dict(ROLES)
    lines = ["| references | method | ADD(-S) | AR | ms/query | median ms |",
             "|---:|---|---:|---:|---:|---:|"]
    for row in summary_rows(results):
        selector = "" if row["selector"] == "single" else f" (`{row['selector']}`)"
        lines.append(f"| {row['refs']} | {names[row_role(row)]}{selector} | "
                     f"{_cell(row.get('add_s_01d'))} | {_cell(row.get('ar'))} | "
                     f"{_cell(row.get('ms_per_query'), 0)} | {_cell(row.get('ms_median'), 0)} |")
    return "\n".join(lines + [""] + _command(results["config"])).rstrip() + "\n"


def single_reference_table(rows: Sequence[dict]) -> str:
    """Recalls at 0.1 d, AUC, AR, ADD by rotation bin of the single reference, ms per query."""
    if not rows:
        return ""
    bins = [name for name, _, _ in ROTATION_BINS]
    code_head, code_rule, code = _commit_cells(rows)
    lines = ["| method | ADD(-S) | ADD-S | AUC ADD | AR | " + " | ".join(
                 f"ADD {b}°" for b in bins) + " | ms/query |" + code_head,
             "|---" + "|---:" * (5 + len(bins)) + "|" + code_rule]
    for r in rows:
        by_bin = r.get("by_rotation_bin") or {}
        cells = " | ".join(_cell((by_bin.get(b) or {}).get("add_01d"), 0) for b in bins)
        lines.append(f"| {row_label(r)} | {_cell(r.get('add_s_01d'))} | {_cell(r.get('adds_01d'))} "
                     f"| {_cell(r.get('add_auc'))} | {_cell(r.get('ar'))} | {cells} | "
                     f"{_cell(r.get('ms_per_query'), 0)} |" + code(r))
    return "\n".join(lines) + "\n"


def multi_reference_table(rows: Sequence[dict]) -> str:
    """Per method and selector: ADD(-S), AR, ms per query."""
    if not rows:
        return ""
    code_head, code_rule, code = _commit_cells(rows)
    lines = ["| method | selector | ADD(-S) | AR | ms/query |" + code_head,
             "|---|---|---:|---:|---:|" + code_rule]
    for r in rows:
        lines.append(f"| {row_label(r)} | `{r['selector']}` | {_cell(r.get('add_s_01d'))} | "
                     f"{_cell(r.get('ar'))} | {_cell(r.get('ms_per_query'), 0)} |" + code(r))
    return "\n".join(lines) + "\n"


def confidence_table(rows: Sequence[dict]) -> str:
    """AUROC of the confidence (and of confidence x margin) as a test of ADD(-S) < 0.1 d, and
    the percent right (of n) per confidence bin."""
    if not rows:
        return ""
    edges = [(lo, hi) for lo, hi, _, _ in rows[0]["bins"]]
    head = " | ".join(f"conf {lo:g}-{hi:g}" for lo, hi in edges)
    lines = [f"| method | refs | selector | right % | AUROC | AUROC x margin | {head} |",
             "|---|---:|---|---:|---:|---:" + "|---:" * len(edges) + "|"]
    for c in rows:
        cells = " | ".join(f"{_cell(acc, 0)} ({n})" for _, _, n, acc in c["bins"])
        lines.append(f"| {row_label(c)} | {c['refs']} | `{c['selector']}` | "
                     f"{_cell(c.get('correct'))} | {_cell(c.get('auroc'), 3)} | "
                     f"{_cell(c.get('auroc_margin'), 3)} | {cells} |")
    return "\n".join(lines) + "\n"


def plain_table(table: dict) -> str:
    """A ``"kind": "table"`` file as a Markdown table (numbers as written in the file)."""
    lines = ["| " + " | ".join(table["columns"]) + " |",
             "|---" + "|---:" * (len(table["columns"]) - 1) + "|"]
    for row in table["rows"]:
        lines.append("| " + " | ".join(_cell(x) if x is None else str(x) for x in row) + " |")
    return "\n".join(lines) + "\n"


def results_section(results: dict, shipped_sha256: str | None = None) -> str:
    """One file's section of ``docs/results.md``: title, note, command, its tables.

    ``shipped_sha256``: the SHA-256 of the checkpoint shipped now; a section that measured the
    shipped name's weights under another digest says it measured an earlier checkpoint."""
    if results.get("kind") == "table":
        config = results
    else:
        config = results["config"]
    lines = [f"## {config.get('title', 'Results')}", ""]
    if config.get("note"):
        lines += [config["note"], ""]
    lines += _command(config)
    if config.get("weights_sha256"):
        name = os.path.basename(config.get("checkpoint") or "coordar_small (shipped)")
        if (not config.get("checkpoint") and shipped_sha256
                and config["weights_sha256"] != shipped_sha256):
            name = "coordar_small (an earlier shipped checkpoint)"
        lines += [f"Weights: {name}, SHA-256 `{config['weights_sha256'][:12]}`.", ""]
    if results.get("kind") == "table":
        return "\n".join(lines + [plain_table(results)])
    single = [r for r in results["rows"] if r["refs"] == 1]
    multi = [r for r in results["rows"] if r["refs"] > 1]
    parts = ["\n".join(lines)]
    if single:
        parts.append(f"**One reference** ({single[0].get('n', '?')} queries)\n\n"
                     + single_reference_table(single))
    if multi:
        parts.append(f"**{multi[0]['refs']} references** ({multi[0].get('n', '?')} queries)\n\n"
                     + multi_reference_table(multi))
    if results.get("confidence"):
        parts.append('**How sure it is** (confidence against correctness)\n\n'
                     + confidence_table(results["confidence"]))
    return "\n".join(parts)


def results_markdown(files: Iterable[dict], preamble: str = "",
                     shipped_sha256: str | None = None) -> str:
    """``docs/results.md``: a generated-file notice, ``preamble``, then one section per file
    (:func:`results_section`, told the shipped checkpoint's ``shipped_sha256``)."""
    notice = ("<!-- Generated by scripts/results_tables.py from docs/results/NN_*.json: "
              "edit those. -->")
    out = ["# Results", "", notice, ""]
    if preamble:
        out += [preamble.strip(), ""]
    for results in files:
        out.append(results_section(results, shipped_sha256))
    return "\n".join(out).rstrip() + "\n"


def replace_block(text: str, block: str, begin: str = BEGIN_MARKER,
                  end: str = END_MARKER) -> str:
    """``text`` with what lies between the lines ``begin`` and ``end`` replaced by ``block``."""
    lines = text.split("\n")
    try:
        i = lines.index(begin)
        j = lines.index(end, i + 1)
    except ValueError:
        raise InputError(f"text: expected a line {begin!r} followed by a line {end!r}") from None
    return "\n".join(lines[:i + 1] + block.rstrip("\n").split("\n") + lines[j:])
