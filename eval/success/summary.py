"""Summaries of ``eval success``: the rates of Table 2 (and the selector's), failure reasons, selector choices and
per-attribute rates of a run's records, ``success.json``'s content and the run's ``report.md``."""

from __future__ import annotations

from collections import Counter, defaultdict

import numpy as np

from eval.success.names import CHOICE_LABELS, CHOICES, SELECTOR
from eval.tables import SUCCESS_KEYS

#: Paper, Table 2 (2,500 training images; 571 real drawings judged by eye), for the report.
PAPER_RATES = {"detection": 0.925, "segmentation_maskrcnn": 0.247, "segmentation_image_processing": 0.424,
               "pose": 0.902, "all_stages_maskrcnn": 0.233, "all_stages_image_processing": 0.394}


def _stage_values(record: dict) -> dict[str, bool]:
    """``{rate key: success}`` of one record (the keys of Table 2 plus the selector's)."""
    values = {"detection": record["detection"]["success"]}
    for choice, judged in record["segmentation"].items():
        values[f"segmentation_{choice}"] = judged["success"]
    if record.get("pose") is not None:
        values["pose"] = record["pose"]["success"]
    for choice, success in record.get("all_stages", {}).items():
        values[f"all_stages_{choice}"] = success
    return values


def _rates(records: list[dict]) -> dict[str, float]:
    sums: dict[str, list[bool]] = defaultdict(list)
    for record in records:
        for key, value in _stage_values(record).items():
            sums[key].append(bool(value))
    return {key: float(np.mean(values)) for key, values in sums.items()}


def _reason_counts(records: list[dict]) -> dict[str, dict[str, int]]:
    counts: dict[str, Counter] = defaultdict(Counter)
    for record in records:
        counts["detection"].update(r.split(":")[0] for r in record["detection"]["reasons"])
        for choice, judged in record["segmentation"].items():
            counts[f"segmentation_{choice}"].update(r.split(":")[0] for r in judged["reasons"])
        if record.get("pose") is not None:
            counts["pose"].update(r.split(":")[0] for r in record["pose"]["reasons"])
    return {stage: dict(sorted(c.items(), key=lambda item: (-item[1], item[0]))) for stage, c in counts.items()}


def summarize_records(records: list[dict]) -> dict:
    """Rates, reason counts, selector choices and per-attribute rates of a run's records."""
    choices = Counter(r["segmentation"][SELECTOR]["choice"] for r in records if "choice" in r["segmentation"].get(
        SELECTOR, {}))
    groups: dict[str, dict[str, list[dict]]] = defaultdict(lambda: defaultdict(list))
    for record in records:
        for attribute, value in record["attributes"].items():
            groups[attribute][str(value)].append(record)
    return {
        "num_images": len({r["image_id"] for r in records}), "num_figures": len(records), "rates": _rates(records),
        "reasons": _reason_counts(records), "selector_choices": dict(choices),
        "by_attribute": {attribute: {value: {"figures": len(members), "rates": _rates(members)}
                                     for value, members in sorted(values.items())}
                         for attribute, values in sorted(groups.items())},
    }


def success_rates(summary: dict) -> dict:
    """The ``success.json`` content: Table 2's rates (:data:`eval.tables.SUCCESS_KEYS`), the selector's beside."""
    rates = summary["rates"]
    return {"rates": {key: rates[key] for key in SUCCESS_KEYS if key in rates},
            "selector_rates": {key: rates[key] for key in ("segmentation_selector", "all_stages_selector")
                               if key in rates},
            "num_images": summary["num_images"], "num_figures": summary["num_figures"]}


def _pct(value: float | None) -> str:
    return "—" if value is None else f"{100 * value:.1f}%"


def markdown_report(summary: dict, evaluation: dict) -> str:
    rates = summary["rates"]
    lines = ["# Animation success (paper, Section 5, Table 2)", "",
             f"Detector `{evaluation['detector']}`, pose `{evaluation['pose']}`; {summary['num_figures']} figures "
             f"in {summary['num_images']} images of `{evaluation['annotations']}`.", "",
             "| stage | " + " | ".join(CHOICE_LABELS[c] for c in CHOICES) + " | paper (real data, 2,500 train) |",
             "|---|---|---|---|---|"]
    for stage, label in (("detection", "detection"), ("segmentation", "segmentation"), ("pose", "pose"),
                         ("all_stages", "all stages")):
        if stage in ("detection", "pose"):
            cells = [_pct(rates.get(stage))] * len(CHOICES)
            paper = _pct(PAPER_RATES.get(stage))
        else:
            cells = [_pct(rates.get(f"{stage}_{c}")) for c in CHOICES]
            paper = f"{_pct(PAPER_RATES[f'{stage}_maskrcnn'])} / {_pct(PAPER_RATES[f'{stage}_image_processing'])}"
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {paper} |")
    if summary["selector_choices"]:
        choices = sorted(summary["selector_choices"].items())
        lines += ["", "Selector choices: " + ", ".join(f"{k} {v}" for k, v in choices)]
    lines += ["", "## Failure reasons (figures failing for each; a figure can fail for several)", ""]
    for stage, counts in summary["reasons"].items():
        lines.append(f"- {stage}: " + (", ".join(f"{k} {v}" for k, v in counts.items()) or "none"))
    keys = [k for k in ("detection", "segmentation_maskrcnn", "segmentation_image_processing",
                        "segmentation_selector", "pose", "all_stages_maskrcnn", "all_stages_image_processing",
                        "all_stages_selector") if k in rates]
    lines += ["", "## By attribute", "", "| attribute | value | figures | " + " | ".join(keys) + " |",
              "|---|---|---|" + "---|" * len(keys)]
    for attribute, values in summary["by_attribute"].items():
        for value, entry in values.items():
            lines.append(f"| {attribute} | {value} | {entry['figures']} | "
                         + " | ".join(_pct(entry["rates"].get(k)) for k in keys) + " |")
    return "\n".join(lines) + "\n"
