"""The main job's closing step: analyse the run folder's archives, write the report, and
format the comparison the user sees (archive figures, the live service's beside them)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from valvebench.analysis.acceptance import default_spec
from valvebench.analysis.batch import analyse
from valvebench.analysis.comparison import aggregate, format_table
from valvebench.analysis.report import write_report
from valvebench.analysis.report_text import verdict_lines
from valvebench.analysis.report_pdf import pdf_beside
from valvebench.controller.choices import DEFAULT_PROFILE, DEFAULT_TUNING


def report(folder: Path, live: dict[str, dict | None], args: argparse.Namespace) -> str:
    """Analyse ``folder`` (recorded archives), write ``folder/report`` (Markdown, HTML and, if
    WeasyPrint is installed, PDF, with the verdicts against the packaged acceptance
    criteria), return the text."""
    result = analyse([folder], figures_dir=folder / "report", spec=default_spec())
    md, page = write_report(result, folder / "report", title=f"valvebench run {folder.name}")
    pdf, pdf_warning = pdf_beside(page, None)  # if WeasyPrint is installed, else a warning
    per_law: dict[str, list[dict[str, Any]]] = {}
    for r in result.results:
        if r.ok:
            per_law.setdefault(r.metrics["law"], []).append(r.metrics)
    scenario = ("Paper scenario (sine 7.5 mm, 20 s period)" if args.profile == DEFAULT_PROFILE
                else f"Profile {args.profile}")
    bench = f", bench config {args.bench_config}" if args.bench_config else ""
    lines = [f"{scenario}, tuning {args.tuning or DEFAULT_TUNING}{bench}, {args.mode}, seed "
             f"{args.seed}, {args.duration:.0f} s per controller; figures from the recorded "
             "archives:", ""]
    order = [x.strip() for x in args.laws.split(",")]
    table = {law: aggregate(per_law[law]) for law in sorted(per_law, key=_rank(order))}
    lines.append(format_table(table) if table else "no run could be analysed")
    lines += ["", _live_agreement(table, live)]
    if result.judgement is not None:
        lines += verdict_lines(result.judgement)
    lines += [f"warning: {w}" for w in [*result.warnings, *filter(None, [pdf_warning])]]
    lines += [f"error: {r.row['file']}: {r.row['error']}" for r in result.results if not r.ok]
    lines.append(f"report: {md}" + (f", {pdf}" if pdf else ""))
    return "\n".join(lines)


def _rank(order: list[str]):
    return lambda law: order.index(law) if law in order else len(order)


def _live_agreement(table: dict[str, dict], live: dict[str, dict | None]) -> str:
    """Whether the live analysis service published the same bands as the archives give."""
    same, missing = [], []
    for law, agg in table.items():
        m = live.get(law)
        if not m or "error_band_m" not in m:
            missing.append(law)
        else:
            same.append(all(abs(a - b) < 1e-12 for a, b in
                            zip(m["error_band_m"], agg["error_band_m"])))
    text = f"live analysis over zenoh: {sum(same)}/{len(same)} runs give the same error band"
    return text + (f"; no live figures for {', '.join(missing)}" if missing else "")
