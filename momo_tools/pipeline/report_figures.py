"""The pictures of an evaluation report: per-pair distributions of each figure by method or setting (one PNG), and
leader | follower | output GIFs of the best and worst pairs by a stated score.

Both are remade only when missing or older than what they show, so a resumed evaluation redraws nothing new.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from momo_tools.io.atomic import write_atomically
from momo_tools.motion.humanml3d import recover_with_next_frame
from momo_tools.pipeline.render import Clip, render

PALETTE = ("#2ca02c", "#1f77b4", "#ff7f0e", "#9467bd", "#d62728", "#8c564b")


def distribution_plot(
    rows: Sequence[dict], group: str, figures: Sequence[tuple[str, str]], out: Path, title: str
) -> Path:
    """One panel per figure (key, label): each group's per-pair values as points over a box, its mean as a bar
    tick, groups in the order they first appear."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = list(dict.fromkeys(row[group] for row in rows))
    columns = min(3, len(figures))
    lines = -(-len(figures) // columns)
    figure, axes = plt.subplots(lines, columns, figsize=(4.2 * columns, 3.2 * lines), dpi=100, squeeze=False)
    spread = np.random.default_rng(0)  # horizontal jitter of the points, the same every time
    for axis, (key, label) in zip(axes.ravel(), figures):
        values = [
            np.array([row[key] for row in rows if row[group] == name and row.get(key) is not None], float)
            for name in groups
        ]
        axis.boxplot(
            [v[np.isfinite(v)] for v in values], showfliers=False, widths=0.5, medianprops={"color": "#444444"}
        )
        for i, v in enumerate(values, 1):
            colour = PALETTE[(i - 1) % len(PALETTE)]
            axis.scatter(i + spread.uniform(-0.15, 0.15, len(v)), v, s=10, color=colour, alpha=0.7, zorder=3)
            if np.isfinite(v).any():
                axis.hlines(np.nanmean(v), i - 0.3, i + 0.3, color=colour, linewidth=2.5, zorder=4)
        axis.set_xticks(range(1, len(groups) + 1), groups, rotation=20, fontsize=8, ha="right")
        axis.set_title(label, fontsize=9)
        axis.grid(axis="y", alpha=0.3)
    for axis in axes.ravel()[len(figures) :]:
        axis.axis("off")
    figure.suptitle(f"{title} (points: pairs; box: quartiles and median; bar: mean)", fontsize=10)
    return _saved(figure, out)


def curve_plot(summary: dict, figures: Sequence[tuple[str, str]], out: Path, title: str) -> Path:
    """One panel per figure (key, label): its mean over the pairs against a dial's values (`summary`'s keys, as
    numbers written out, or names, each holding the figures)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = list(summary)
    numeric = all(_is_number(label) for label in labels)
    values = [float(v) for v in labels] if numeric else list(range(len(labels)))  # names (body parts) in order
    columns = min(3, len(figures))
    lines = -(-len(figures) // columns)
    figure, axes = plt.subplots(lines, columns, figsize=(4.0 * columns, 3.0 * lines), dpi=100, squeeze=False)
    for axis, (key, label) in zip(axes.ravel(), figures):
        axis.plot(values, [summary[v][key] for v in summary], marker="o", color=PALETTE[1])
        axis.set_title(label, fontsize=9)
        axis.grid(alpha=0.3)
        if not numeric:  # long names (several blocks) slanted, so that they do not run into each other
            slant = {"rotation": 20, "ha": "right"} if max(len(label) for label in labels) > 12 else {}
            axis.set_xticks(values, [label.replace(",", " + ") for label in labels], fontsize=8, **slant)
    for axis in axes.ravel()[len(figures) :]:
        axis.axis("off")
    figure.suptitle(f"{title} (means over the pairs)", fontsize=10)
    return _saved(figure, out)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _saved(figure, out: Path) -> Path:
    """The figure laid out and written to `out` as a PNG (atomically), then closed."""
    import matplotlib.pyplot as plt

    figure.tight_layout()
    try:
        write_atomically(out, lambda tmp: figure.savefig(tmp, format="png"), ".png")
    finally:
        plt.close(figure)
    return out


def best_and_worst(
    rows: Sequence[dict],
    score: Callable[[dict], float],
    count: int = 3,
) -> tuple[list[dict], list[dict]]:
    """The `count` rows of highest and of lowest score (fewer when there are fewer rows; none in both)."""
    ranked = sorted(rows, key=score, reverse=True)
    count = min(count, len(ranked) // 2) if len(ranked) > 1 else len(ranked)
    return ranked[:count], ranked[len(ranked) - count :][::-1] if len(ranked) > 1 else []


def pair_gif(leader: np.ndarray, follower: np.ndarray, output: Path, captions: Sequence[str], out: Path) -> Path:
    """leader | follower | output (features) side by side; redrawn only when the output is newer than the GIF."""
    if out.is_file() and out.stat().st_mtime >= output.stat().st_mtime:
        return out
    shown = [leader, follower, np.load(output)]
    render([Clip(recover_with_next_frame(f.astype(np.float64)), c) for f, c in zip(shown, captions)], out)
    return out


def report_pictures(
    out: Path,
    rows: Sequence[dict],
    group: str,
    figures: Sequence[tuple[str, str]],
    title: str,
    chosen_rows: Sequence[dict],
    score: Callable[[dict], float],
    score_name: str,
    show: Callable[[dict], tuple[np.ndarray, np.ndarray, Path, list[str]]],
) -> dict:
    """The plot of every row, and GIFs (out/gifs/) of the best and worst three of `chosen_rows` by `score`;
    `show(row)` gives (leader features, follower features, output file, captions). Returns the report's record."""
    plot = distribution_plot(rows, group, figures, out / "pairs.png", title)
    best, worst = best_and_worst(chosen_rows, score)
    folder = out / "gifs"
    record: dict = {"plot": plot.name, "score": score_name, "best": [], "worst": []}
    wanted = set()
    for kind, picked in (("best", best), ("worst", worst)):
        for rank, row in enumerate(picked, 1):
            leader, follower, output, captions = show(row)
            gif = folder / f"{kind}{rank}_{output.stem}.gif"
            wanted.add(gif)
            pair_gif(leader, follower, output, captions, gif)
            record[kind].append(
                {
                    "gif": str(gif.relative_to(out)),
                    "leader": row["leader"],
                    "follower": row["follower"],
                    "score": float(score(row)),
                }
            )
    for stale in folder.glob("*.gif") if folder.is_dir() else ():
        if stale not in wanted:  # a pair that has left the ranking since an earlier run
            stale.unlink()
    return record


def pictures_markdown(record: dict) -> list[str]:
    """report.md's lines for the pictures."""
    lines = [
        "",
        "## Pictures",
        "",
        f"![per-pair figures]({record['plot']})",
        "",
        f"Best and worst pairs by {record['score']} (leader | follower | output):",
        "",
    ]
    for kind in ("best", "worst"):
        for entry in record[kind]:
            lines.append(
                f"- {kind}: {entry['leader']} -> {entry['follower']}, {entry['score']:.3f}: "
                f"[{entry['gif']}]({entry['gif']})"
            )
    return lines
