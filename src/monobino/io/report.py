"""Self-contained HTML reports: one page per run (images embedded) and one per evaluation (tables,
per-sample rows linking to the error maps, plots). They open from disk, with no network access."""

from __future__ import annotations

import base64
import html
import io
import math
from pathlib import Path

import cv2
import numpy as np

from monobino.atomic import atomic_write_text
from monobino.io.images import PNG_COMPRESSION

STYLE = """
body { font-family: system-ui, sans-serif; margin: 1.5em; color: #222; }
h1 { font-size: 1.4em; } h2 { font-size: 1.15em; margin-top: 1.6em; }
.grid { display: flex; flex-wrap: wrap; gap: 12px; }
figure { margin: 0; } figcaption { font-size: 0.85em; color: #555; }
figure img.panel { max-width: 420px; height: auto; display: block; border: 1px solid #ccc; }
figure img.bar { max-width: 420px; display: block; }
figure img.plot { max-width: 1000px; height: auto; display: block; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.5em 0; }
td, th { border: 1px solid #ccc; padding: 2px 6px; text-align: right; }
th { background: #f3f3f3; } td:first-child, th:first-child { text-align: left; }
"""
"""The reports' stylesheet (inline, so a page is one file)."""

_ERRORS = """<script>
// Counts script errors and resources that fail to load, from the start, on the page's root element.
window.addEventListener("error", () => {
  const d = document.documentElement.dataset; d.pageErrors = (+d.pageErrors || 0) + 1;
}, true);
</script>"""

_CHECK = """
<script>
// Marks the page once every image has loaded (or failed), so a headless browser can check it.
window.addEventListener("load", () => {
  const imgs = [...document.images];
  document.body.dataset.images = imgs.length;
  document.body.dataset.imagesBroken = imgs.filter(i => !(i.complete && i.naturalWidth > 0)).length;
});
</script>
"""


def image_uri(img: np.ndarray, max_width: int = 640) -> str:
    """A ``data:`` URI of a float image in [0, 1] ((H, W) or (H, W, 3) RGB) for a page: reduced to at
    most ``max_width`` pixels wide (a page shows it at that size; the files keep full size) and
    JPEG-encoded (quality 92: a third of PNG's encoding time and size, for pictures to look at)."""
    q = np.clip(np.rint(np.where(np.isnan(img), 0, img) * 255), 0, 255).astype(np.uint8)
    if q.shape[1] > max_width:
        q = cv2.resize(q, (max_width, round(q.shape[0] * max_width / q.shape[1])), interpolation=cv2.INTER_AREA)
    ok, buf = cv2.imencode(".jpg", q[..., ::-1] if q.ndim == 3 else q, [cv2.IMWRITE_JPEG_QUALITY, 92])
    if not ok:
        raise OSError("JPEG encoding failed")
    return "data:image/jpeg;base64," + base64.b64encode(buf.tobytes()).decode()


def _figure_uri(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def nice_ticks(vmin: float, vmax: float, most: int = 6) -> np.ndarray:
    """Round tick values (1, 2 or 5 × 10^k apart) inside ``[vmin, vmax]``, at most ``most`` of them."""
    span = max(vmax - vmin, 1e-9)
    for step in (m * 10.0 ** e for e in range(math.floor(math.log10(span / most)), 20) for m in (1, 2, 5)):
        ticks = np.arange(math.ceil(vmin / step) * step, vmax + 1e-9 * span, step)
        if len(ticks) <= most:
            return ticks
    return np.array([vmin, vmax])


def colour_bar_uri(vmin: float, vmax: float, label: str, width: int = 420) -> str:
    """A horizontal turbo colour bar from ``vmin`` to ``vmax`` (the previews' own colour map, so the
    colours match exactly) with round ticks and a label, as a data URI."""
    pad, bar_h, h = 16, 14, 52
    img = np.full((h, width + 2 * pad, 3), 255, np.uint8)
    ramp = np.linspace(0, 255, width).astype(np.uint8)[None, :].repeat(bar_h, 0)
    img[2:2 + bar_h, pad:pad + width] = cv2.applyColorMap(ramp, cv2.COLORMAP_TURBO)
    font, scale = cv2.FONT_HERSHEY_SIMPLEX, 0.38
    ticks = nice_ticks(vmin, vmax)
    digits = max(0, -math.floor(math.log10(ticks[1] - ticks[0]))) if len(ticks) > 1 else 2
    for t in ticks:
        x = pad + int(round((t - vmin) / max(vmax - vmin, 1e-9) * (width - 1)))
        cv2.line(img, (x, 2 + bar_h), (x, 5 + bar_h), (0, 0, 0), 1)
        text = f"{t:.{digits}f}"
        (tw, _), _ = cv2.getTextSize(text, font, scale, 1)
        cv2.putText(img, text, (x - tw // 2, 17 + bar_h), font, scale, (0, 0, 0), 1, cv2.LINE_AA)
    (lw, _), _ = cv2.getTextSize(label, font, scale, 1)
    cv2.putText(img, label, ((width + 2 * pad - lw) // 2, h - 4), font, scale, (0, 0, 0), 1, cv2.LINE_AA)
    ok, buf = cv2.imencode(".png", img, PNG_COMPRESSION)
    if not ok:
        raise OSError("PNG encoding failed")
    return "data:image/png;base64," + base64.b64encode(buf.tobytes()).decode()


def _page(title: str, body: str) -> str:
    return (f"<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
            f"<style>{STYLE}</style>{_ERRORS}</head><body>\n<h1>{html.escape(title)}</h1>\n{body}\n{_CHECK}</body></html>\n")


def _figure(uri: str, caption: str, bar: str | None = None, cls: str = "panel") -> str:
    bar_img = f"<img class='bar' src='{bar}' alt='colour bar'>" if bar else ""
    return f"<figure><img class='{cls}' src='{uri}' alt='{html.escape(caption)}'>{bar_img}" \
           f"<figcaption>{html.escape(caption)}</figcaption></figure>"


def _table(head: list[str], rows: list[list[str]], cls: str = "") -> str:
    out = [f"<table class='{cls}'><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head) + "</tr>"]
    for r in rows:
        out.append("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>")
    return "\n".join(out) + "</table>"


def link_if_exists(root: Path, rel: str) -> str | None:
    """``rel`` if the file ``root / rel`` exists (a link a report may show), else None."""
    return rel if (Path(root) / rel).exists() else None


def fmt(x: float | None, pct: bool = False) -> str:
    """A metric as the tables print it: 2 decimals for percentages, 3 for EPE, '-' for none."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{x:.2f}" if pct else f"{x:.3f}"


def fmt_mm(x: float) -> str:
    """Millimetres as the tables print them: 1 decimal, '-' for none."""
    return "-" if math.isnan(x) else f"{x:.1f}"


def write_run_report(path: Path, title: str, panels: list[tuple[str, np.ndarray, str | None]],
                     facts: list[tuple[str, str]], metrics: dict | None = None,
                     depth_metrics: dict | None = None) -> None:
    """Write ``report.html`` for one run.

    Args:
        path: the file to write (atomically).
        title: page title.
        panels: (caption, (H, W) or (H, W, 3) float image in [0, 1], colour-bar data URI or None).
        facts: (name, value) rows: method, rig summary, timings.
        metrics: against ground truth: {row name: :class:`~monobino.evaluation.metrics.DisparityMetrics`
            as a dict} (a row of the dense answer, where a missing pixel counts as bad, and one of the
            trusted pixels, scored on themselves, with their density).
        depth_metrics: against ground-truth depth: {row name: :class:`~monobino.evaluation.metrics.DepthMetrics`
            as a dict}.
    """
    body = "<div class='grid'>" + "".join(_figure(image_uri(img), cap, bar) for cap, img, bar in panels) + "</div>"
    body += "<h2>Run</h2>" + _table(["", ""], [[html.escape(k), html.escape(v)] for k, v in facts], "facts")
    if metrics:
        body += "<h2>Against the ground truth, disparity pixels</h2>" + _table(
            ["", "EPE px", "Bad0.5 %", "Bad1 %", "Bad2 %", "density %"],
            [[html.escape(name), fmt(m["epe"]), fmt(m["bad_0_5"], True), fmt(m["bad_1"], True),
              fmt(m["bad_2"], True), fmt(m["density"], True)] for name, m in metrics.items()], "metrics")
    if depth_metrics:
        body += "<h2>Against the true depth, depth units</h2>" + _table(
            ["", "AbsRel", "MAE mm", "RMSE mm", "δ<1.25 %", "off >2% %", "off >5% %", "off >10% %", "density %"],
            [[html.escape(name), fmt(d["abs_rel"]), fmt_mm(d["mae_mm"]), fmt_mm(d["rmse_mm"]),
              fmt(d["delta_1_25"], True),
              fmt(d["off_2pct"], True), fmt(d["off_5pct"], True), fmt(d["off_10pct"], True),
              fmt(d["density"], True)] for name, d in depth_metrics.items()], "metrics")
    atomic_write_text(path, _page(title, body))


def table2_html(pooled: dict, subset: str, methods: tuple[str, ...], conditions: tuple[str, ...]) -> str:
    """The Table-2 layout as HTML (same numbers and rounding as the markdown table)."""
    head = ["method"] + [f"{name} ({c})" for c in conditions
                         for name in ("EPE", "Bad0.5 %", "Bad1 %", "Bad2 %", "density %")]
    rows = []
    for m in methods:
        row = [html.escape(m)]
        for c in conditions:
            r = pooled.get(subset, {}).get(m, {}).get(c)
            row += ["-"] * 5 if r is None else [fmt(r["epe"]), fmt(r["bad_0_5"], True), fmt(r["bad_1"], True),
                                                 fmt(r["bad_2"], True), fmt(r["density"], True)]
        rows.append(row)
    return _table(head, rows, f"table2 {subset}")


def method_styles(methods: tuple[str, ...], default: str | None = None) -> dict[str, dict]:
    """Matplotlib line settings per method: each its own colour (tab20 has 20, in pairs of a dark and a
    light shade; the dark ones come first), the default method black, thick and named so in the legend."""
    plt = _pyplot()
    cmap = plt.get_cmap("tab20")
    order = [2 * i for i in range(10)] + [2 * i + 1 for i in range(10)]
    styles, k = {}, 0
    for m in methods:
        if m == default:
            styles[m] = {"color": "black", "linewidth": 2.6, "zorder": 5, "label": f"{m} (default)"}
        else:
            styles[m] = {"color": cmap(order[k % 20]), "linewidth": 1.3, "zorder": 2, "label": m}
            k += 1
    return styles


def _bad_curve_uri(pooled: dict, methods: tuple[str, ...], conditions: tuple[str, ...],
                   styles: dict[str, dict]) -> str:
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(conditions), figsize=(5 * len(conditions), 3.2), squeeze=False)
    for ax, c in zip(axes[0], conditions):
        for m in methods:
            r = pooled.get("all", {}).get(m, {}).get(c)
            if r is not None and not math.isnan(r["bad_2"]):
                ax.plot([0.5, 1, 2], [r["bad_0_5"], r["bad_1"], r["bad_2"]], marker="o", **styles[m])
        ax.set(xlabel="threshold x, px", ylabel="Bad x, %", title=f"projector {c}", ylim=(0, 100), xticks=[0.5, 1, 2])
        ax.grid(alpha=0.3)
    if axes[0][-1].get_legend_handles_labels()[0]:  # nothing scored: no curve to name
        axes[0][-1].legend(fontsize=7, loc="upper right")
    return _figure_uri(fig)


def _by_depth_uri(by_depth: dict, edges: list[float], styles: dict[str, dict]) -> str:
    """EPE against depth per method (projector on), and structured light's density against depth."""
    plt = _pyplot()
    centres = [(a + b) / 2 for a, b in zip(edges[:-1], edges[1:])]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.2))
    for m, bins in by_depth.items():
        epe = [b["abs_err"] / b["n_scored"] if b["n_scored"] else np.nan for b in bins]
        ax1.plot(centres, epe, marker="o", **styles.get(m, {"label": m}))
        if m == "msl":
            ax2.plot(centres, [100 * b["n_pred"] / b["n_gt"] if b["n_gt"] else np.nan for b in bins], marker="o")
    ax1.set(xlabel="depth, m", ylabel="EPE, px", title="error against depth (projector on)")
    ax1.set_yscale("symlog", linthresh=1.0)
    ax1.grid(alpha=0.3)
    ax1.legend(fontsize=7)
    ax2.set(xlabel="depth, m", ylabel="density, %", title="structured light: density against depth", ylim=(0, 100))
    ax2.grid(alpha=0.3)
    return _figure_uri(fig)


def _sparsification_uri(trust: dict, methods: tuple[str, ...], conditions: tuple[str, ...],
                        styles: dict[str, dict]) -> str:
    """Bad2 of the k % most confident pixels against k, per method and condition, with the default's
    oracle (dotted) and its "measured = 1, filled = 0" curve (dashed)."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(conditions), figsize=(5.5 * len(conditions), 3.6), squeeze=False)
    for ax, c in zip(axes[0], conditions):
        for m in methods:
            r = trust.get(m, {}).get(c)
            if r is None:
                continue
            k = 100 * np.asarray(r["curve"]["steps"])
            ax.plot(k, r["curve"]["bad"], **styles[m])
            if styles[m]["color"] == "black":
                ax.plot(k, r["baseline_curve"]["bad"], color="black", linestyle="--", linewidth=1,
                        label="default, measured = 1 / filled = 0")
                ax.plot(k, r["curve"]["oracle"], color="black", linestyle=":", linewidth=1, label="default, oracle")
        ax.set(xlabel="k: share of the most confident pixels kept, %", ylabel="Bad2 of those, %",
               title=f"projector {c}", xlim=(10, 100), ylim=(0, None))
        ax.grid(alpha=0.3)
    axes[0][-1].legend(fontsize=6.5, loc="upper left")
    return _figure_uri(fig)


def _depth_range_uri(trust: dict, methods: tuple[str, ...], edges: list[float], styles: dict[str, dict]) -> str:
    """AbsRel of the trusted depth and its density against the true depth (projector on)."""
    plt = _pyplot()
    centres = [(a + b) / 2 for a, b in zip(edges[:-1], edges[1:])]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 3.4))
    for m in methods:
        bins = trust.get(m, {}).get("on", {}).get("depth_by_range")
        if bins:
            ax1.plot(centres, [100 * b["abs_rel"] for b in bins], marker="o", markersize=3, **styles[m])
            ax2.plot(centres, [b["density"] for b in bins], marker="o", markersize=3, **styles[m])
    ax1.set(xlabel="true depth, m", ylabel="AbsRel, % of depth", title="trusted depth: error against range (projector on)")
    ax1.grid(alpha=0.3)
    ax2.set(xlabel="true depth, m", ylabel="trusted pixels, %", title="trusted depth: density against range", ylim=(0, 100))
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=6.5)
    return _figure_uri(fig)


def _trust_html(trust: dict, methods: tuple[str, ...], conditions: tuple[str, ...]) -> str:
    head = ["method"] + [f"{h} ({c})" for c in conditions for h in
                         ("trusted %", "trusted Bad2 %", "AUSE", "AUSE measured/filled")]
    rows = []
    for m in methods:
        row = [html.escape(m)]
        for c in conditions:
            r = trust.get(m, {}).get(c)
            row += ["-"] * 4 if r is None else [fmt(r["trusted_density"], True), fmt(r["trusted_bad_2"], True),
                                                 fmt(r["ause"], True), fmt(r["ause_baseline"], True)]
        rows.append(row)
    return _table(head, rows, "trust")


def _depth_html(trust: dict, methods: tuple[str, ...], conditions: tuple[str, ...], key: str) -> str:
    rows = []
    for m in methods:
        for c in conditions:
            d = trust.get(m, {}).get(c, {}).get(key)
            if d is not None:
                rows.append([html.escape(m), c, fmt(d["abs_rel"]), fmt_mm(d["mae_mm"]), fmt_mm(d["rmse_mm"]),
                             fmt(d["delta_1_25"], True), fmt(d["off_2pct"], True), fmt(d["off_5pct"], True),
                             fmt(d["off_10pct"], True), fmt(d["density"], True)])
    if not rows:
        return ""
    return _table(["method", "projector", "AbsRel", "MAE mm", "RMSE mm", "δ<1.25 %", "off >2% %", "off >5% %",
                   "off >10% %", "density %"], rows, f"depth {key}")


def write_evaluation_report(path: Path, title: str, intro: str, pooled: dict, methods: tuple[str, ...],
                            conditions: tuple[str, ...], samples: list[tuple[str, dict]], map_name,
                            table1: dict | None = None, by_depth: dict | None = None,
                            depth_edges: list[float] | None = None, trust: dict | None = None,
                            min_confidence: float = 0.5, default: str | None = None) -> None:
    """Write ``report.html`` beside an evaluation's ``results.md``.

    Args:
        path: the file to write (atomically).
        title, intro: heading and a sentence on what was evaluated.
        pooled: :func:`~monobino.evaluation.tables.pool_sums` output.
        methods: row labels. conditions: column groups (``"on"``, ``"off"``).
        samples: (name, that sample's pooled metrics) for the per-sample rows.
        map_name: ``(sample, method, condition) -> relative path`` of an error map, or None when none.
        table1: pooled Table 1, where there is one.
        by_depth: ``{method: [bin sums]}`` (projector on) for the plots against depth.
        depth_edges: the bins' edges, metres.
        trust: :func:`~monobino.evaluation.tables.pool_trust` output: the trusted-depth and
            confidence tables, the sparsification plot and, with depths, the depth-unit tables.
        min_confidence: what the trusted depth kept.
        default: the default method (drawn black and thick, and named so).
    """
    styles = method_styles(methods, default)
    body = f"<p>{html.escape(intro)}</p>"
    if default in methods:
        body += f"<p>The default method is <b>{html.escape(default)}</b>.</p>"
    body += "<h2>Table 2, all ground-truth pixels</h2>"
    body += table2_html(pooled, "all", methods, conditions)
    body += "<h2>Pixels without a hint</h2>" + table2_html(pooled, "no_hint", methods, conditions)
    if table1:
        rows = [[html.escape(m), fmt(r.get("passive", {}).get("epe")), fmt(r.get("speckled", {}).get("epe")),
                 fmt(r.get("passive", {}).get("bad_2"), True), fmt(r.get("speckled", {}).get("bad_2"), True)]
                for m, r in table1.items()]
        body += "<h2>Table 1, passive vs speckled right image</h2>" + _table(
            ["network", "EPE (passive)", "EPE (speckled)", "Bad2 % (passive)", "Bad2 % (speckled)"], rows, "table1")
    if trust:
        body += (f"<h2>Trusted depth and confidence</h2><p>Trusted: what depth.png keeps (confidence ≥ "
                 f"{min_confidence:g}), as a share of the ground-truth pixels, and the share of those off by more "
                 "than 2 px. AUSE: the mean gap, in percentage points, between the sparsification curve (Bad2 of the "
                 "k % most confident pixels, k = 10 … 100) and the oracle's (the pixels ranked by their true error); "
                 "lower is better. 'measured/filled': the same for a confidence of 1 where the method measured and "
                 "0 where it filled.</p>" + _trust_html(trust, methods, conditions)
                 + _figure(_sparsification_uri(trust, methods, conditions, styles),
                           "sparsification: Bad2 falls as the least confident pixels are dropped", cls="plot"))
        for key, what in (("depth", "the trusted pixels (depth.png)"), ("depth_dense", "every answer (depth_dense.png)")):
            table = _depth_html(trust, methods, conditions, key)
            if table:
                body += f"<h2>In depth units: {what}</h2>" + table
        if depth_edges and any("depth_by_range" in r for t in trust.values() for r in t.values()):
            body += "<h2>Depth error against range</h2>" + _figure(
                _depth_range_uri(trust, methods, depth_edges, styles), "trusted pixels, projector on", cls="plot")
    body += "<h2>Bad x against the threshold</h2>" + _figure(_bad_curve_uri(pooled, methods, conditions, styles),
                                                             "pooled over all pixels", cls="plot")
    if by_depth and depth_edges:
        body += "<h2>Against depth</h2>" + _figure(_by_depth_uri(by_depth, depth_edges, styles), "projector on",
                                                   cls="plot")
    head = ["sample"] + [f"{m} Bad2 % ({c})" for m in methods for c in conditions]
    rows = []
    for name, metrics in samples:
        row = [html.escape(name)]
        for m in methods:
            for c in conditions:
                r = metrics.get("all", {}).get(m, {}).get(c)
                cell = "-" if r is None else fmt(r["bad_2"], True)
                link = map_name(name, m, c)
                row.append(f"<a href='{html.escape(link)}'>{cell}</a>" if link and r is not None else cell)
        rows.append(row)
    body += "<h2>Per sample (links: error maps)</h2>" + _table(head, rows, "samples")
    atomic_write_text(path, _page(title, body))


def write_index(path: Path, title: str, rows: list[tuple[str, str, str]],
                failed: list[tuple[str, str]] = ()) -> None:
    """An index page linking the reports of a run over several captures: (name, link, density),
    then the captures that failed: (name, the one-line reason)."""
    body = _table(["capture", "pixels with depth"],
                  [[f"<a href='{html.escape(link)}'>{html.escape(name)}</a>", html.escape(density)]
                   for name, link, density in rows]
                  + [[html.escape(name), f"failed: {html.escape(why)}"] for name, why in failed], "index")
    atomic_write_text(path, _page(title, body))
