"""The paper's tables as Markdown (and as column dicts for MLflow), and flat metrics keys."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = [
    "README_BEGIN",
    "README_END",
    "flat_metrics",
    "format_value",
    "markdown_tables",
    "readme_results",
    "table_columns",
]

# (key, label, unit) rows of Tables I and II; "{c}" is the selection criterion
_ROWS = [
    ("time_ms_mean", "Inference time (mean)", "ms"),
    ("time_ms_p95", "Inference time (p95)", "ms"),
    ("success_paper", "Success rate (paper: 5 cm / 10°)", "%"),
    ("success_strict", "Success rate (strict: + collision-free, limits, start)", "%"),
    ("pass_rate_strict", "Candidate pass rate (strict)", "%"),
    ("manipulability_{c}", "Manipulability", "–"),
    ("joint_jerk_{c}", "Joint jerk", "rad²/s⁶"),
    ("joint_jerk_median_{c}", "Joint jerk, per-scene median", "rad²/s⁶"),
    ("ee_jerk_{c}", "EE jerk", "m²/s⁶"),
    ("ee_jerk_median_{c}", "EE jerk, per-scene median", "m²/s⁶"),
    ("ee_path_{c}", "EE path length", "m"),
    ("min_clearance_{c}", "Minimum clearance", "m"),
]


def format_value(v: Any) -> str:
    """3 significant digits; scientific (paper style) for large or small magnitudes."""
    if v is None or (isinstance(v, float) and v != v):
        return "–"
    if isinstance(v, bool):
        return str(v)
    v = float(v)
    if v != 0 and (abs(v) >= 1e4 or abs(v) < 1e-3):
        m, e = f"{v:.2e}".split("e")
        return f"{m}×10^{int(e)}"
    return f"{v:.4g}" if abs(v) < 100 else f"{v:.1f}"


def _pair_table(title: str, summary: Mapping[str, Mapping[str, Any]], a: str, b: str) -> str:
    lines = [f"### {title}", "", "| | w/ jerk | w/o jerk | Unit |", "|---|---:|---:|---|"]
    sa, sb = summary.get(a, {}), summary.get(b, {})
    for crit in ("paper", "strict"):
        for key, label, unit in _ROWS:
            if "{c}" not in key and crit == "strict":
                continue
            k = key.format(c=crit)
            lab = f"{label} ({crit} selection)" if "{c}" in key else label
            lines.append(
                f"| {lab} | {format_value(sa.get(k))} | {format_value(sb.get(k))} | {unit} |"
            )
    n = (sa.get("scenes", 0), sb.get("scenes", 0))
    lines += ["", f"Test scenes: {n[0]} / {n[1]}.", ""]
    return "\n".join(lines)


def _method_table(
    summary: Mapping[str, Mapping[str, Any]],
    methods: list[str],
    cols: list[tuple[str, str]],
    labels: Mapping[str, str],
) -> list[str]:
    """Markdown lines of a table: one row per method of ``methods``, one column per
    ``(key, title)`` of ``cols`` (preceded by a blank line)."""
    lines = ["", "| Method | " + " | ".join(t for _, t in cols) + " |"]
    lines.append("|---|" + "---:|" * len(cols))
    for m in methods:
        vals = [summary[m].get(k) for k, _ in cols]
        lines.append(f"| {labels.get(m, m)} | " + " | ".join(format_value(v) for v in vals) + " |")
    return lines


def table_columns(summary: Mapping[str, Mapping[str, Any]], labels: Mapping[str, str]):
    """Table III as columns (one row per method, strict selection) for ``mlflow.log_table``."""
    cols: dict[str, list[Any]] = {"method": []}
    keys = [
        "scenes",
        "time_ms_mean",
        "time_ms_median",
        "time_ms_p95",
        "success_paper",
        "success_strict",
        "pass_rate_paper",
        "pass_rate_strict",
        "manipulability_strict",
        "joint_jerk_strict",
        "joint_jerk_median_strict",
        "ee_jerk_strict",
        "ee_jerk_median_strict",
        "ee_path_strict",
        "min_clearance_strict",
    ]
    for k in keys:
        cols[k] = []
    for m, s in summary.items():
        cols["method"].append(labels.get(m, m))
        for k in keys:
            cols[k].append(s.get(k))
    return cols


def _jerk_claim_table(claims: Mapping[str, Any]) -> list[str]:
    """The paper's jerk claim judged on the learned distribution (each scene's median
    candidate and median strictly valid candidate, paired across scenes), at the 40 ms
    waypoint clock and at the executed timing, for teacher and student; the selected
    trajectory's comparison beside it, labelled as the product's."""
    cols = [
        ("candidate_joint_jerk", "median candidate, 40 ms"),
        ("valid_joint_jerk", "median valid candidate, 40 ms"),
        ("exec_candidate_joint_jerk", "median candidate, executed"),
        ("exec_valid_joint_jerk", "median valid candidate, executed"),
    ]
    lines = [
        "",
        "### The paper's jerk claim: on the learned distribution",
        "",
        "Jerk variant vs no-jerk variant on the same scenes: share of scenes on which the jerk "
        "variant is smoother (50 = no difference) / median per-scene reduction (%). Executed: "
        "each candidate timed by the time law within the UR5's limits (no SSM bound), jerk "
        "at the controller period, `evaluate.exec_jerk_candidates` per scene. The last "
        "column compares the selected trajectories (the product's choice: the smoothest "
        "valid one after refinement; decided by the few refined scenes).",
        "",
        "| model | " + " | ".join(c[1] for c in cols) + " | selected (product) |",
        "|---|" + "---:|" * (len(cols) + 1),
    ]
    for fam, label in (("diffusion", "teacher (diffusion)"), ("consistency", "student")):
        cells = []
        for key, _ in cols:
            share = claims.get(f"{fam}_jerk_{key}_smoother_scenes_pct")
            red = claims.get(f"{fam}_jerk_{key}_scene_reduction_pct")
            cells.append(f"{format_value(share)} / {format_value(red)}")
        share = claims.get(f"{fam}_jerk_joint_jerk_smoother_scenes_pct_strict")
        red = claims.get(f"{fam}_joint_jerk_median_reduction_pct_strict")
        cells.append(f"{format_value(share)} / {format_value(red)}")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines


def markdown_tables(
    summary: Mapping[str, Mapping[str, Any]],
    claims: Mapping[str, Any],
    labels: Mapping[str, str],
    device: str,
    dynamic: Mapping[str, Mapping[str, Any]] | None = None,
    shifted: Mapping[str, Mapping[str, Any]] | None = None,
) -> str:
    """Tables I (diffusion), II (consistency), III (all methods), IV (learned planners),
    V (the executed motion), the jerk claim on the learned distribution, VI (moving humans,
    ``dynamic``: ``reports/dynamic.json`` of the follow stage), VII (the new-scene families,
    ``shifted``) and the relative claims."""
    out = [
        "# hatraj evaluation",
        "",
        f"Device: {device}. Quality rows average the selected (max-manipulability passing) "
        "trajectory over successful scenes; jerk = mean over waypoints of the squared third "
        "finite difference / Δt³ (see README).",
        "",
        _pair_table(
            "Table I — Diffusion inference (200 guided steps)",
            summary,
            "diffusion_jerk",
            "diffusion_nojerk",
        ),
        _pair_table(
            "Table II — Consistency inference (few-step, guided)",
            summary,
            "consistency_jerk",
            "consistency_nojerk",
        ),
        "### Table III — All methods (strict selection)",
        "",
        "| Method | Scenes | Time mean (ms) | Time p95 (ms) | Success paper (%) | "
        "Success strict (%) | Manipulability | Joint jerk | Joint jerk median | EE jerk | "
        "EE path (m) | "
        "Min clearance (m) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for m, s in summary.items():
        vals = [
            s.get(k)
            for k in (
                "scenes",
                "time_ms_mean",
                "time_ms_p95",
                "success_paper",
                "success_strict",
                "manipulability_strict",
                "joint_jerk_strict",
                "joint_jerk_median_strict",
                "ee_jerk_strict",
                "ee_path_strict",
                "min_clearance_strict",
            )
        ]
        out.append(f"| {labels.get(m, m)} | " + " | ".join(format_value(v) for v in vals) + " |")
    diag = [
        ("success_strict_unrefined", "Strict before refinement (%)"),
        *(
            (f"success_strict_at_{n}", f"Strict @{n} (%)")
            for n in sorted(
                {
                    int(k.rsplit("_", 1)[1])
                    for v in summary.values()
                    for k in v
                    if k.startswith("success_strict_at_")
                }
            )
        ),
        ("pass_rate_strict", "Candidate pass rate strict (%)"),
        ("raw_position_error_median", "Raw final pos. error (m)"),
        ("raw_orientation_error_deg_median", "Raw final orient. error (deg)"),
        ("candidate_joint_jerk_median", "Candidate joint jerk, median (rad²/s⁶)"),
        ("valid_joint_jerk_median", "Valid-candidate joint jerk, median (rad²/s⁶)"),
        ("exec_candidate_joint_jerk_median", "Candidate joint jerk executed, median"),
        ("exec_valid_joint_jerk_median", "Valid-candidate joint jerk executed, median"),
        ("timing_ik_ms", "IK (ms)"),
        ("timing_sampling_ms", "Sampling (ms)"),
        ("timing_guidance_ms", "of which guidance (ms)"),
        ("timing_refinement_ms", "Refinement (ms)"),
        ("timing_checks_ms", "Checks + selection (ms)"),
    ]
    learned = [m for m in summary if m.startswith(("diffusion_", "consistency_"))]
    if learned:
        out += ["", "### Table IV — Learned planners: where success comes from, where time goes"]
        out += _method_table(summary, learned, diag, labels)
    timed = [m for m in summary if "exec_duration_s" in summary[m]]
    if timed:
        ex_cols = [
            ("exec_duration_s", "Duration mean (s)"),
            ("exec_duration_s_median", "Duration median (s)"),
            ("exec_duration_unbounded_s", "Duration w/o SSM (s)"),
            ("exec_velocity_ratio_max", "Peak vel. / limit"),
            ("exec_acceleration_ratio_max", "Peak acc. / limit"),
            ("exec_jerk_ratio_max", "Peak jerk / limit"),
            ("exec_joint_jerk", "Joint jerk (rad²/s⁶)"),
            ("exec_joint_jerk_median", "Joint jerk median"),
            ("exec_ee_jerk", "EE jerk (m²/s⁶)"),
            ("exec_valid", "Executed motion strictly valid (share)"),
            ("exec_ssm_ok_pct", "Strict SSM everywhere (%)"),
            ("exec_time_law_ms", "Time law (ms)"),
            ("sim_max_error_rad_max", "MuJoCo max tracking error (rad)"),
            ("sim_contact_scenes", "MuJoCo scenes with contact"),
        ]
        out += [
            "",
            "### Table V — The executed motion (every method's selected path, one time law)",
            "",
            "TOPP-RA within the UR5's velocity and acceleration limits, its profile averaged "
            "over a window for the jerk limit (`execution.jerk_filter`, "
            "`acceleration_scaling`), with the speed-and-separation bound near the human "
            "(`execution.*`), sampled at the controller rate; jerk from the executed positions "
            "at that period (Tables I-III use the fixed 40 ms waypoint clock).",
        ]
        out += _method_table(summary, timed, ex_cols, labels)
    out += _jerk_claim_table(claims)
    if dynamic:
        from hatraj.evaluation.follow import dynamic_table

        out += [
            "",
            "### Table VI — Moving humans: closed-loop replanning (the follow stage)",
            "",
            *dynamic_table(dict(dynamic)),
        ]
    if shifted:
        out += ["", *shifted_table(shifted)]
    out += ["", "### Relative claims (this run; paper values in brackets)", ""]
    paper = {
        "diffusion_joint_jerk_reduction_pct_paper": "36.89",
        "diffusion_ee_jerk_reduction_pct_paper": "36.25",
        "inference_time_reduction_pct_jerk": "98",
        "consistency_jerk_vs_teacher_joint_jerk_change_pct_paper": "+9.6",
        "consistency_nojerk_vs_teacher_joint_jerk_change_pct_paper": "+264",
    }
    for k, v in claims.items():
        ref = f" [{paper[k]}]" if k in paper else ""
        out.append(f"- `{k}`: {format_value(v)} %{ref}")
    out += [
        "",
        "`*_reduction_pct_*`: from the means over successful scenes (the paper's definition); "
        "`*_median_reduction_pct_*`: from per-scene medians; `*_smoother_scenes_pct_*`: share "
        "of the scenes both variants solved on which the jerk variant is the smoother one "
        "(paired; 50 = no difference); `*_candidate_joint_jerk_smoother_scenes_pct`: the "
        "same on each scene's median candidate (the network's own smoothness, before checks "
        "and selection); `*_valid_joint_jerk_smoother_scenes_pct`: on each scene's median "
        "strictly valid candidate (what the paper's max-manipulability rule returns when "
        "every candidate ends at the same inpainted goal; the product takes the smoothest).",
    ]
    out.append("")
    return "\n".join(out)


def shifted_table(shifted: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """Table VII: per new-scene family, the straight line and the product planner learned
    alone, RRTConnect alone and by default (strict success, hard subset, time)."""
    out = [
        "### Table VII — New-scene families: the planner on scenes it was not trained on",
        "",
        "Scenes drawn by `evaluate.shifted_*` from the `families:` ranges; strict = returned, "
        "and the trajectory and its executed positions pass the strict verdict on the meshes; "
        "hard = the straight joint line start → IK goal fails it.",
        "",
        "| Family | Scenes | Hard | Line (%) | Learned alone (%) (hard) | RRTConnect alone (%) "
        "(hard) | Default (%) (hard) | Fallback (%) | Learned ms median / p95 | RRTConnect ms "
        "median / p95 | Default ms median / p95 |",
        "|---|" + "---:|" * 10,
    ]
    for fam, r in shifted.items():
        la, rc, df = r["learned_alone"], r["rrtconnect_alone"], r["default"]

        def pair(c: Mapping[str, Any], a: str, b: str) -> str:
            return f"{format_value(c[a])} ({format_value(c[b])})"

        out.append(
            f"| {fam} | {r['scenes']} | {r['hard']} | {format_value(r['line'])} | "
            + " | ".join(pair(c, "success_strict", "success_strict_hard") for c in (la, rc, df))
            + f" | {format_value(df['fallback'])} | "
            + " | ".join(
                f"{format_value(c['time_ms_median'])} / {format_value(c['time_ms_p95'])}"
                for c in (la, rc, df)
            )
            + " |"
        )
    return out


def flat_metrics(
    summary: Mapping[str, Mapping[str, Any]],
    claims: Mapping[str, Any],
    dynamic: Mapping[str, Mapping[str, Any]] | None = None,
    shifted: Mapping[str, Mapping[str, Any]] | None = None,
):
    """``{"consistency_jerk.success_strict": ..., "claims.<name>": ...,
    "dynamic.success": ..., "shifted.wide.learned_alone.success_strict": ...}`` (None kept;
    ``dynamic``: the follow stage's summaries; ``shifted``: the new-scene families')."""
    out: dict[str, Any] = {}
    for m, s in {**summary, **(dynamic or {})}.items():
        for k, v in s.items():
            out[f"{m}.{k}"] = v
    for k, v in claims.items():
        out[f"claims.{k}"] = v
    for fam, s in (shifted or {}).items():
        for k, v in s.items():
            if isinstance(v, Mapping):
                out.update({f"shifted.{fam}.{k}.{kk}": vv for kk, vv in v.items()})
            else:
                out[f"shifted.{fam}.{k}"] = v
    return out


README_BEGIN = "<!-- results: benchmarks/readme_results.py writes this from metrics.json -->"
README_END = "<!-- results: end -->"
_README_METHODS = [
    ("consistency_jerk", "consistency, jerk-regularized (the product)"),
    ("consistency_nojerk", "consistency, no jerk term"),
    ("diffusion_jerk", "diffusion teacher w/ jerk, 200 guided steps"),
    ("diffusion_nojerk", "diffusion teacher w/o jerk"),
    ("ik_line_refined", "IK + joint line + refinement (no network)"),
    ("rrtconnect", "IK + OMPL RRTConnect + shortcut"),
    ("rrtstar", "IK + OMPL RRT* (generation budget)"),
]


def readme_results(metrics: Mapping[str, Any]) -> str:
    """The README's results table (between :data:`README_BEGIN` and :data:`README_END`)
    from the flat ``reports/metrics.json`` of a run: one row per method present."""
    lines = [
        README_BEGIN,
        "",
        "| method | scenes | strict success | paper success | time median / p95 (ms) | "
        "joint jerk, per-scene median (rad²/s⁶, 40 ms clock) | executed duration median (s) "
        "| executed joint jerk, median (rad²/s⁶) | executed motion valid |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for key, label in _README_METHODS:
        if f"{key}.scenes" not in metrics:
            continue

        def g(k: str, key: str = key) -> Any:
            return metrics.get(f"{key}.{k}")

        valid = g("exec_valid")
        lines.append(
            f"| {label} | {g('scenes')} | {format_value(g('success_strict'))} % | "
            f"{format_value(g('success_paper'))} % | {format_value(g('time_ms_median'))} / "
            f"{format_value(g('time_ms_p95'))} | {format_value(g('joint_jerk_median_strict'))} "
            f"| {format_value(g('exec_duration_s_median'))} | "
            f"{format_value(g('exec_joint_jerk_median'))} | "
            f"{'–' if valid is None else format_value(100.0 * valid) + ' %'} |"
        )
    lines += ["", README_END]
    return "\n".join(lines)
