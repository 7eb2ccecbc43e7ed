"""A table's results: evaluation reports aggregated over seeds (`aggregate`), the paper's
orderings read against them (`orderings`) and the Markdown of it all (`table_markdown`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass

from core.experiments.table_file import PAPER_COLUMNS, TableConfig


@dataclass(frozen=True)
class Metric:
    """One column of our results: ``key`` in the table JSON, read by ``read(report, side)``
    from an evaluation report for ``side`` "generated" or "real". An ``optional`` column is
    shown only when some finished report has it."""

    key: str
    label: str
    digits: int
    read: Callable[[dict, str], float | None]
    optional: bool = False


def _score(read: Callable[[dict], float | None]) -> Callable[[dict, str], float | None]:
    """A recogniser score, read from the report's ``generated`` / ``real`` section."""
    return lambda report, side: read(report[side])


def _median_distance(block: str) -> Callable[[dict, str], float | None]:
    """The median distance in metres of a report's distance block (``memorisation``: to the
    nearest training clip; ``separation``: between the closest two persons) for one side;
    None in reports from before the block was written."""
    return lambda report, side: (report.get(block) or {}).get(f"{side}_median_m")


METRICS = (
    Metric("accuracy", "Accuracy (%) ↑", 2, _score(lambda m: 100.0 * m["accuracy"])),
    Metric("fid_w", "FID_w ↓", 3, _score(lambda m: m["fid_w"])),
    Metric("fid_m", "FID_m ↓", 3, _score(lambda m: m["fid_m"])),
    Metric("fid_a", "FID^a ↓", 3, _score(lambda m: m.get("fid_a")), optional=True),
    Metric("diversity", "Diversity →", 3, _score(lambda m: m["diversity"]["mean"])),
    Metric("multimodality", "Multimodality →", 3, _score(lambda m: m["multimodality"]["mean"])),
    Metric(
        "nearest_clip", "Nearest clip (m) →", 3, _median_distance("memorisation"), optional=True
    ),
    Metric("closest_pair", "Closest pair (m) →", 3, _median_distance("separation"), optional=True),
)


def summarise(values: list[float]) -> dict:
    """Mean, sample standard deviation (ddof 1; None for one value) and n."""
    n = len(values)
    if n == 0:
        return {"mean": None, "std": None, "n": 0, "values": []}
    mean = math.fsum(values) / n
    std = math.sqrt(math.fsum((v - mean) ** 2 for v in values) / (n - 1)) if n > 1 else None
    return {"mean": mean, "std": std, "n": n, "values": list(values)}


def _metric_values(reports: list[dict], section: str, metric: Metric) -> list[float]:
    values = [metric.read(report, section) for report in reports]
    return [float(v) for v in values if v is not None]


def aggregate(
    config: TableConfig,
    evaluations: dict[str, dict[int, dict]],
    costs: dict[str, dict[int, dict]] | None = None,
) -> dict:
    """The table as JSON: per row, each metric's mean / std / n over the finished seeds,
    the paper's numbers, what the finished runs cost (``costs``: `finished_costs`), and
    the real reference rows (``references``: one per number of persons and recogniser the
    rows are evaluated with, over those rows' finished reports)."""
    costs = costs or {}
    done_reports = {row.name: [r for _, r in sorted(evaluations.get(row.name, {}).items())]
                    for row in config.rows}  # fmt: skip
    every = [r for row in config.rows for r in done_reports[row.name]]
    metrics = [m for m in METRICS if not m.optional or any(
        m.read(r, "generated") is not None for r in every)]  # fmt: skip
    rows = []
    for row in config.rows:
        done = evaluations.get(row.name, {})
        reports = [done[seed] for seed in sorted(done)]
        rows.append({
            "name": row.name,
            "label": row.label,
            "model": row.model,
            "flags": list(config.train_flags(row)),
            "persons": config.persons_of(row),
            "row_hash": config.row_hash(row),
            "seeds": sorted(done),
            "metrics": {m.key: summarise(_metric_values(reports, "generated", m)) for m in metrics},
            "paper": dict(row.paper),
            "cost": _cost_summary(list(costs.get(row.name, {}).values())),
        })  # fmt: skip
    table = {
        "table": config.name,
        "title": config.title,
        "config": config.path.as_posix(),
        "data": config.data,
        "persons": config.persons,
        "iterations": config.iterations,
        "seeds": list(config.seeds),
        "evaluation": asdict(config.evaluation),
        "paper_source": config.paper_source,
        "metrics": [{"key": m.key, "label": m.label} for m in metrics],
        "references": _references(config, done_reports, metrics),
        "rows": rows,
    }
    table["recognizers"] = _recognizers_used(every)
    table["cost"] = _cost_summary([c for row in costs.values() for c in row.values()])
    table["cost"]["finished_runs"] = sum(len(r["seeds"]) for r in rows)
    table["orderings"] = orderings(table)
    return table


def _references(config: TableConfig, reports: dict[str, list[dict]],
                metrics: list[Metric]) -> list[dict]:  # fmt: skip
    """The real reference of each group of rows evaluated alike (the same number of persons
    and recogniser, so the same held-out windows and features), in table order: its label,
    persons, recogniser, rows and each metric's summary over those rows' reports."""
    groups: dict[tuple[int, str], list[str]] = {}
    for row in config.rows:
        groups.setdefault((config.persons_of(row), config.recognizer_of(row)), []).append(row.name)
    persons_seen = [persons for persons, _ in groups]
    references = []
    for (persons, recognizer), names in groups.items():
        label = "Real (reference)"
        if len(groups) > 1:
            label += f", {persons}P"
            if persons_seen.count(persons) > 1:
                label += f", {recognizer}"
        mine = [r for name in names for r in reports[name]]
        references.append({
            "label": label,
            "persons": persons,
            "recognizer": recognizer,
            "rows": names,
            "metrics": {m.key: summarise(_metric_values(mine, "real", m)) for m in metrics},
        })  # fmt: skip
    return references


def reference_of(table: dict, row_name: str) -> dict:
    """The real reference (an entry of ``table["references"]``) that ``row_name`` is read
    against."""
    return next(ref for ref in table["references"] if row_name in ref["rows"])


def _recognizers_used(reports: list[dict]) -> list[dict]:
    """Each (recogniser, single-person recogniser) pair of weights the reports were scored
    with (by sha256; None in reports from before it was recorded), and how many reports
    used it: more than one pair means the runs are not comparable as they are."""
    names = ("recognizer", "recognizer_sha256", "single_person_recognizer",
             "single_person_recognizer_sha256")  # fmt: skip
    used: dict[tuple, dict] = {}
    for report in reports:
        pair = {name: report.get(name) for name in names}
        entry = used.setdefault(tuple(pair.values()), {**pair, "reports": 0})
        entry["reports"] += 1
    return list(used.values())


def _recognizers_that_changed(used: list[dict]) -> list[str]:
    """The recogniser paths that scored the reports with more than one set of weights."""
    digests: dict[str, set[str]] = {}
    for entry in used:
        for key in ("recognizer", "single_person_recognizer"):
            if entry.get(key) and entry.get(f"{key}_sha256"):
                digests.setdefault(entry[key], set()).add(entry[f"{key}_sha256"])
    return sorted(path for path, found in digests.items() if len(found) > 1)


def _cost_summary(costs: list[dict]) -> dict:
    """CPU hours of training and of evaluation summed over runs, and how many had costs."""
    return {
        "train_cpu_h": math.fsum(c["train_cpu_s"] for c in costs) / 3600,
        "evaluate_cpu_h": math.fsum(c["evaluate_cpu_s"] for c in costs) / 3600,
        "recorded_runs": len(costs),
        "cpus": sorted({c["cpu"] for c in costs if c["cpu"]}),
        "precisions": sorted({c.get("precision", "") for c in costs} - {""}),
    }


def _cell(summary: dict, digits: int) -> str:
    if summary["n"] == 0:
        return "—"
    if summary["std"] is None:
        return f"{summary['mean']:.{digits}f} (n = 1)"
    return f"{summary['mean']:.{digits}f} ± {summary['std']:.{digits}f}"


# the paper's column each of our metrics is compared with, and whether higher is better
PAPER_COUNTERPART = {
    "accuracy": ("accuracy", True),
    "fid_w": ("fid_w", False),
    "fid_m": ("fid_m", False),
    "fid_a": ("fid_a_w", False),  # ours is over all samples: the paper's FID^a_w
}


def orderings(table: dict) -> list[dict]:
    """Every pair of rows (with the same number of persons) that the paper ranks on a
    metric we measure, and what our seeds say about that ranking: ``holds`` or
    ``reversed`` when the two means differ by more than the sum of the two sample standard
    deviations, ``within spread`` when they do not, ``not measured`` below two seeds."""
    found = []
    keys = {m["key"] for m in table["metrics"]}
    for key, (paper_key, higher) in PAPER_COUNTERPART.items():
        if key not in keys:
            continue
        rows = [r for r in table["rows"] if paper_key in r["paper"] or (
            paper_key == "fid_a_w" and "fid_a" in r["paper"])]  # fmt: skip
        for i, first in enumerate(rows):
            for second in rows[i + 1 :]:
                if first["persons"] != second["persons"]:
                    continue
                paper = [
                    r["paper"].get(paper_key, r["paper"].get("fid_a")) for r in (first, second)
                ]
                if paper[0] == paper[1]:
                    continue
                better, worse = (
                    (first, second) if (paper[0] > paper[1]) == higher else (second, first)
                )
                a, b = better["metrics"][key], worse["metrics"][key]
                if a["n"] < 2 or b["n"] < 2:
                    verdict = "not measured"
                else:
                    gap = (a["mean"] - b["mean"]) * (1 if higher else -1)
                    if abs(gap) <= a["std"] + b["std"]:
                        verdict = "within spread"
                    else:
                        verdict = "holds" if gap > 0 else "reversed"
                found.append({"metric": key, "better": better["name"], "worse": worse["name"],
                              "verdict": verdict})  # fmt: skip
    return found


def _orderings_markdown(table: dict) -> list[str]:
    found = table["orderings"]
    if not found:
        return []
    labels = {row["name"]: row["label"] for row in table["rows"]}
    names = {m["key"]: m["label"] for m in table["metrics"]}
    lines = [
        "The paper's orderings, pair by pair: *holds* / *reversed* where our two means differ",
        "by more than the sum of their sample standard deviations, *within spread* where not.",
        "",
        "| metric | the paper ranks better | than | here |",
        "|---|---|---|---|",
    ]
    for o in found:
        lines.append(f"| {names[o['metric']]} | {labels[o['better']]} | {labels[o['worse']]} | "
                     f"{o['verdict']} |")  # fmt: skip
    counts = {v: sum(o["verdict"] == v for o in found) for v in
              ("holds", "reversed", "within spread", "not measured")}  # fmt: skip
    lines += ["", "Of " + f"{len(found)} pairs: " + ", ".join(
        f"{n} {v}" for v, n in counts.items() if n) + ".", ""]  # fmt: skip
    return lines


def _persons_text(table: dict) -> str:
    counts = sorted({row["persons"] for row in table["rows"]}) or [table["persons"]]
    if len(counts) == 1:
        return f"{counts[0]} person(s)"
    return ", ".join(map(str, counts[:-1])) + f" and {counts[-1]} persons (per row)"


def table_markdown(table: dict) -> str:
    """The table JSON of `aggregate` as Markdown: ours (mean ± sample std over seeds, n)
    next to the paper's numbers."""
    digits = {m.key: m.digits for m in METRICS}
    metrics = table["metrics"]
    paper_keys = [k for k in PAPER_COLUMNS if any(k in row["paper"] for row in table["rows"])]
    header = ["row", "n", *(m["label"] for m in metrics), *(PAPER_COLUMNS[k] for k in paper_keys)]
    lines = [
        f"### {table['title']}",
        "",
        f"`{table['config']}`: data `{table['data']}`, {_persons_text(table)}, "
        f"{table['iterations']:,} iterations per run, seeds {', '.join(map(str, table['seeds']))}; "
        "mean ± sample standard deviation over the finished seeds (n). "
        f"Paper's numbers: {table['paper_source'] or 'none given'}.",
        "",
        "| " + " | ".join(header) + " |",
        "|---|" + "---:|" * (len(header) - 1),
    ]
    for reference in table["references"]:
        real = reference["metrics"]
        n_real = max((s["n"] for s in real.values()), default=0)
        cells = [_cell(real[m["key"]], digits[m["key"]]) for m in metrics]
        lines.append(
            f"| {reference['label']} | "
            + " | ".join([str(n_real), *cells, *([""] * len(paper_keys))])
            + " |"
        )
    missing = []
    for row in table["rows"]:
        n = len(row["seeds"])
        if n == 0:
            missing.append(row["label"])
        cells = [_cell(row["metrics"][m["key"]], digits[m["key"]]) for m in metrics]
        paper = [f"{row['paper'][k]:g}" if k in row["paper"] else "" for k in paper_keys]
        lines.append(f"| {row['label']} | {n} | " + " | ".join([*cells, *paper]) + " |")
    lines.append("")
    if missing:
        lines += [f"Not yet measured in this repository: {', '.join(missing)}.", ""]
    cost = table.get("cost")
    if cost and cost["recorded_runs"]:
        lines += [
            f"What the finished runs cost: training {cost['train_cpu_h']:.2f} CPU-hours, "
            f"evaluation {cost['evaluate_cpu_h']:.2f} CPU-hours, recorded for "
            f"{cost['recorded_runs']} of {cost['finished_runs']} finished runs (a run another "
            f"table shares is counted in each), on {', '.join(cost['cpus']) or 'an unnamed CPU'}"
            + (f", trained in {', '.join(cost['precisions'])}" if cost.get("precisions") else "")
            + ".",
            "",
        ]
    changed = _recognizers_that_changed(table.get("recognizers", []))
    if changed:
        lines += [
            f"**Warning:** the finished runs were scored with different weights under the same "
            f"recogniser path ({', '.join(changed)}; sha256 in the JSON, `recognizers`): a "
            "recogniser retrained on another machine is not the same one, so their rows are "
            "not comparable as they are.",
            "",
        ]
    lines += _orderings_markdown(table)
    return "\n".join(lines)
