"""`momo eval foreign`: what an animator sees in transfers of clips nobody tuned on.

Leaders and followers come from `../shared/data/foreign/` (rigs and studios the project was not built against; held
out) and the repository's `examples/`; the pairs and their captions are `assets/eval/foreign_pairs.json`; with
`bandai`, also the 60 held-out pairs of Bandai-Namco's dataset-1 (`assets/eval/bandai_heldout_pairs.json`). Every
pair is transferred with each of SETTINGS (the three `--direction`s, `path` with the feet planted while denoising,
`--plant`, and that output smoothed, `--smooth`: `momo transfer`'s defaults), with and without the followers' bent
copies (`--rotations`), through the same code as `momo transfer`. Per setting the report gives the paper's two
similarity figures and the usability figures of `eval/usability.py`: path length and speed against the leader, step
count (of the contact labels, and of the feet's motion), leader-trajectory distance, planted-foot speed of the BVH
as written without and with the foot lock (driven by the output's own contacts or the leader's), skating, jitter,
and the seam jitter of leaders longer than the model's training crops.
"""

from __future__ import annotations

import json
import logging
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from momo_tools import __version__
from momo_tools.diffusion.windows import window_edges
from momo_tools.errors import InputError, SettingError
from momo_tools.eval import metrics, usability
from momo_tools.io.atomic import save_text
from momo_tools.io.motion_files import MotionFile, read_motion
from momo_tools.io.motion_in import LoadOptions
from momo_tools.model.motion_model import ASSETS
from momo_tools.motion.bend import DEFAULT_RATES
from momo_tools.motion.features import ROTATIONS, Joint, frames_of
from momo_tools.pipeline.bandai import PAIRS as BANDAI_PAIRS
from momo_tools.pipeline.bandai import bandai_motion, clip_file
from momo_tools.pipeline.export import leader_guide, prepared_motion
from momo_tools.pipeline.report_figures import pictures_markdown, report_pictures
from momo_tools.pipeline.runtime import Runtime
from momo_tools.pipeline.transfer.jobs import MemberSpec, TransferJob
from momo_tools.pipeline.transfer.run import run_missing
from momo_tools.pipeline.transfer.settings import TransferMethod, TransferSettings

log = logging.getLogger(__name__)

PAIRS = ASSETS / "eval" / "foreign_pairs.json"
SETTINGS = {  # name -> how the outputs are made (fields of TransferMethod)
    "none": {"direction": "none", "plant": False, "smooth": 0.0},
    "copy": {"direction": "copy", "plant": False, "smooth": 0.0},
    "path": {"direction": "path", "plant": False, "smooth": 0.0},
    "path+plant": {"direction": "path", "plant": True, "smooth": 0.0},
    "path+plant+smooth": {"direction": "path", "plant": True, "smooth": TransferMethod.smooth},
}
DEFAULT = "path+plant+smooth"  # momo transfer's defaults
LOCKS = ("none", "own", "leader")  # the foot lock off, driven by the output's contacts, or by the leader's
LEGS = (Joint.LEFT_KNEE, Joint.RIGHT_KNEE, Joint.LEFT_ANKLE, Joint.RIGHT_ANKLE, Joint.LEFT_FOOT, Joint.RIGHT_FOOT)
FIGURES = (
    "leader_contact",
    "leader_contact_motion",
    "follower_rotation_nn",
    "path_ratio",
    "speed_ratio",
    "step_difference",
    "step_difference_motion",
    "trajectory_m",
    "foot_speed",
    "foot_speed_lock_own",
    "foot_speed_lock_leader",
    "knee_moved_cm_lock_own",
    "knee_moved_cm_lock_leader",
    "skating",
    "jitter_m_s3",
    "jitter_bvh_m_s3",
    "seam_jitter",
    "seam_jitter_leader",
)
LONG = frames_of(6.0)  # leaders of 6 s and more: the "any length" targets are set on them
PLOTTED = (
    ("leader_contact", "leader foot-contact similarity"),
    ("path_ratio", "path length / leader's"),
    ("step_difference_motion", "steps of the feet: difference from the leader's"),
    ("trajectory_m", "distance from the leader's trajectory m"),
    ("foot_speed_lock_leader", "planted-foot speed m/s (locked)"),
    ("jitter_bvh_m_s3", "jitter of the BVH m/s³"),
)
RATIOS = ("path_ratio", "speed_ratio")  # summed up by their median: a leader that hardly moves gives a huge ratio


@dataclass(frozen=True)
class ForeignSettings:
    limit: int | None = None  # at most this many pairs (a quick look)
    rotations: bool = True  # also run every direction with the followers' bent copies
    setting: tuple[str, ...] = tuple(SETTINGS)  # the settings run, names of SETTINGS


def evaluate_foreign(
    runtime: Runtime,
    foreign: Path,
    examples: Path | None,
    out: Path,
    cache_dir: Path | None,
    settings: ForeignSettings = ForeignSettings(),
    bandai: Path | None = None,
) -> dict:
    """Every figure of the suite, written to `out/report.json` and `out/report.md`; returns the report."""
    unknown = [name for name in settings.setting if name not in SETTINGS]
    if unknown or not settings.setting:
        raise SettingError("setting", unknown[0] if unknown else "", f"takes {', '.join(SETTINGS)}")
    suite = json.loads(PAIRS.read_text())
    roots = {"foreign": Path(foreign), "examples": examples, "bandai": bandai}
    pairs = suite["pairs"] + [
        [f"bandai/{name}" for name in pair] for pair in json.loads(BANDAI_PAIRS.read_text())["pairs"]
    ]
    pairs = [pair for pair in pairs if all(roots[name.split("/")[0]] is not None for name in pair)]
    pairs = pairs[: settings.limit]
    motions = {
        name: suite_motion(roots, name, suite["clips"].get(name)) for name in sorted({n for p in pairs for n in p})
    }
    clips = {name: clip_file(out / "clips", motion) for name, motion in motions.items()}
    rows = []
    for bent in (False, True) if settings.rotations else (False,):
        for name, fields in ((name, SETTINGS[name]) for name in SETTINGS if name in settings.setting):
            setting = f"{name}{' +rotations' if bent else ''}"
            method = TransferMethod(**fields, bend_rates=(0.0,) + DEFAULT_RATES if bent else ())
            paths = _transfer(
                runtime,
                clips,
                pairs,
                out / "outputs" / setting.replace(" +", "-"),
                TransferSettings(method, cache_dir=cache_dir, batch_rows=48),
            )
            for (leader, follower), path in zip(pairs, paths):
                figures = pair_figures(
                    path, motions[leader].features, motions[follower].features, runtime.model.training_frames
                )
                rows.append(
                    {
                        "setting": setting,
                        "leader": leader,
                        "follower": follower,
                        "output": str(path.relative_to(out)),
                        **figures,
                    }
                )
    settings_run = list(dict.fromkeys(row["setting"] for row in rows))
    report = {
        "suite": "foreign",
        "toolkit_version": __version__,
        "model": runtime.model_description,
        "clips": {
            name: {"caption": m.caption, "frames": len(m.features), "hash": m.content_hash}
            for name, m in motions.items()
        },
        "settings": asdict(settings),
        "summary": {setting: summary_of([r for r in rows if r["setting"] == setting]) for setting in settings_run},
        "summary_long_leaders": {
            setting: summary_of(
                [r for r in rows if r["setting"] == setting and len(motions[r["leader"]].features) >= LONG]
            )
            for setting in settings_run
        },
        "summary_bandai": {
            setting: summary_of([r for r in rows if r["setting"] == setting and is_bandai_pair(r)])
            for setting in settings_run
        }
        if bandai is not None
        else {},
        "summary_foreign": {
            setting: summary_of([r for r in rows if r["setting"] == setting and not is_bandai_pair(r)])
            for setting in settings_run
        },
        "pairs": rows,
    }
    out.mkdir(parents=True, exist_ok=True)
    report["pictures"] = _pictures(rows, motions, out)
    save_text(out / "report.json", json.dumps(report, indent=2) + "\n")
    save_text(out / "report.md", report_markdown(report))
    return report


BANDAI_FOLDERS = ("bandai", "dataset-2")  # a suite's folders of Bandai-Namco clips, captioned from their names


def suite_motion(roots: dict[str, Path | None], name: str, caption: str | None) -> MotionFile:
    """A clip of a suite (`folder/file`, the folder one of `roots`), captioned by the suite (a Bandai clip: from its
    name, as `momo eval bandai` does)."""
    folder, _, rest = name.partition("/")
    root = roots[folder]
    assert root is not None  # a suite only names clips of the folders it was given
    path = root / rest
    if not path.is_file():
        raise InputError(root, f"lacks {rest}, a clip of the suite's pairs")
    if folder in BANDAI_FOLDERS:
        return bandai_motion(path)
    motion = read_motion(str(path), LoadOptions())
    return MotionFile(motion.path, motion.features, caption, motion.content_hash)


def _transfer(
    runtime: Runtime, clips: dict[str, Path], pairs: list[list[str]], folder: Path, settings: TransferSettings
) -> list[Path]:
    """The pairs' outputs in `folder` for one setting; outputs whose sidecar matches are not made again."""
    paths = [folder / f"pair{index:02d}.npy" for index in range(len(pairs))]
    jobs = [
        TransferJob(MemberSpec(str(clips[leader])), (MemberSpec(str(clips[follower])),), (path,))
        for (leader, follower), path in zip(pairs, paths)
    ]
    run_missing(
        runtime,
        [(job, [{"source": spec.source} for spec in (job.leader, job.followers[0])]) for job in jobs],
        settings,
        f"{folder.name}: {len(jobs)} pairs",
    )
    return paths


def pair_figures(path: Path, leader: np.ndarray, follower: np.ndarray, training_frames: int) -> dict:
    """The figures of one output (features at `path`) against its leader's and follower's features."""
    output = np.load(path)
    feet, leader_feet = usability.motion_contacts(output), usability.motion_contacts(leader[: len(output)])
    figures = {
        "leader_contact": metrics.leader_contact_similarity(output, leader),
        "leader_contact_motion": float(np.mean((feet > 0.5) == (leader_feet > 0.5))),
        "follower_rotation_nn": metrics.follower_similarity(output, leader, follower, ROTATIONS),
        "path_ratio": usability.path_length_ratio(output, leader),
        "speed_ratio": usability.speed_ratio(output, leader),
        "step_difference": abs(usability.step_count(output) - usability.step_count(leader)),
        "step_difference_motion": abs(
            usability.step_count(output, feet, usability.MOTION_STEP_FRAMES)
            - usability.step_count(leader, leader_feet, usability.MOTION_STEP_FRAMES)
        ),
        "trajectory_m": metrics.leader_trajectory_distance(output, leader),
        "skating": metrics.foot_skating_ratio(output),
        "jitter_m_s3": metrics.jitter(output),
        "seam_jitter": usability.seam_jitter_ratio(output, window_edges(len(output), training_frames)),
        "seam_jitter_leader": usability.seam_jitter_ratio(
            leader[: len(output)], window_edges(len(output), training_frames)
        ),
    }
    free = prepared_motion(path, 20.0, False, None)
    figures["foot_speed"] = usability.contact_foot_speed(free.joints, free.contacts)
    for lock, guide in (("own", None), ("leader", leader_guide(leader[: len(output)]))):
        locked = prepared_motion(path, 20.0, True, None, guide)
        figures[f"foot_speed_lock_{lock}"] = usability.contact_foot_speed(locked.joints, locked.contacts)
        moved = np.linalg.norm(locked.joints - free.joints, axis=-1)
        figures[f"knee_moved_cm_lock_{lock}"] = float(moved[:, [Joint.LEFT_KNEE, Joint.RIGHT_KNEE]].mean() * 100)
        if lock == "leader":  # the BVH a transfer writes by default
            figures["jitter_bvh_m_s3"] = metrics.joints_jitter(locked.joints)
        others = [j for j in range(moved.shape[1]) if j not in LEGS]
        if moved[:, others].max() > 1e-9:
            raise AssertionError(f"{path}: the foot lock moved a joint outside the legs")
    return {name: float(figures[name]) for name in FIGURES}


def _pictures(rows: list[dict], motions: dict[str, MotionFile], out: Path) -> dict:
    """Per-pair distributions of every setting, and GIFs of the default setting's best and worst pairs by leader
    contact similarity."""

    def show(row: dict):
        leader, follower = motions[row["leader"]], motions[row["follower"]]
        return (
            leader.features,
            follower.features,
            out / row["output"],
            [f"leader: {leader.caption}", f"follower: {follower.caption}", f"output ({row['setting']})"],
        )

    return report_pictures(
        out,
        rows,
        "setting",
        PLOTTED,
        "Transfers between clips nobody tuned on, by setting",
        [row for row in rows if row["setting"] == DEFAULT],
        lambda row: row["leader_contact"],
        f"leader contact similarity ({DEFAULT})",
        show,
    )


def is_bandai_pair(row: dict) -> bool:
    """Whether a pair's row is one of Bandai dataset-1's held-out pairs (the rest have a foreign or example clip)."""
    return row["leader"].startswith("bandai/")


def summary_of(rows: list[dict]) -> dict:
    """Means over the pairs (medians for the ratios; nan-aware: a leader that stands still has no path ratio, a leader
    within the training length no seam), and how many pairs meet the usability targets: path >= 0.8 of the leader's,
    steps within 1 (by the contact labels, and by the feet's motion), planted feet under 0.1 m/s."""
    summary = {"pairs": len(rows)}
    for name in FIGURES:
        values = np.array([row[name] for row in rows], dtype=np.float64)
        average = np.nanmedian if name in RATIOS else np.nanmean
        summary[name] = float(average(values)) if np.isfinite(values).any() else float("nan")
    summary["pairs_path_at_least_0.8"] = sum(row["path_ratio"] >= 0.8 for row in rows)
    summary["pairs_steps_within_1"] = sum(row["step_difference"] <= 1 for row in rows)
    summary["pairs_steps_within_1_motion"] = sum(row["step_difference_motion"] <= 1 for row in rows)
    for lock in LOCKS[1:]:
        summary[f"pairs_foot_speed_under_0.1_lock_{lock}"] = sum(row[f"foot_speed_lock_{lock}"] <= 0.1 for row in rows)
    return summary


def report_markdown(report: dict) -> str:
    """The report's tables, as a person reads them."""
    model = report["model"]
    lines = [
        f"# momo eval foreign — {Path(model['source']).name}",
        "",
        f"Model `{model['hash'][:12]}` ({model['text_encoder']}), {len(report['clips'])} clips, "
        f"toolkit {report['toolkit_version']}. Means over the pairs (ratios: medians); the targets' pair counts "
        "in brackets; seam jitter over the leaders longer than the model's training crops, the leader's own at "
        "the same frames beside it.",
    ]
    for title, summary in (
        ("All pairs", report["summary"]),
        ("Leaders of 6 s and more", report["summary_long_leaders"]),
        ("Bandai dataset-1's held-out pairs", report.get("summary_bandai", {})),
        ("The pairs of foreign clips", report.get("summary_foreign", {}) if report.get("summary_bandai") else {}),
    ):
        if not summary:
            continue
        lines += [
            "",
            f"## {title}",
            "",
            "| setting | pairs | leader contact: labels / feet | follower rotation NN | path ratio (>= 0.8) | "
            "speed ratio | step diff (<= 1): labels / feet | trajectory m | "
            "foot speed m/s: free / lock own / lock leader (<= 0.1) | knee moved cm: own / leader | skating | "
            "jitter m/s³: features / BVH | seam jitter (leader) |",
            "|---|---:|---|---:|---:|---:|---|---:|---|---|---:|---|---:|",
        ]
        lines += [_row(setting, row) for setting, row in summary.items()]
    if "pictures" in report:
        lines += pictures_markdown(report["pictures"])
    return "\n".join(lines) + "\n"


def _row(setting: str, row: dict) -> str:
    n = row["pairs"]
    return (
        f"| {setting} | {n} | {row['leader_contact']:.3f} / {row['leader_contact_motion']:.3f} | "
        f"{row['follower_rotation_nn']:.3f} | "
        f"{row['path_ratio']:.2f} ({row['pairs_path_at_least_0.8']}/{n}) | {row['speed_ratio']:.2f} | "
        f"{row['step_difference']:.1f} ({row['pairs_steps_within_1']}/{n}) / {row['step_difference_motion']:.1f} "
        f"({row['pairs_steps_within_1_motion']}/{n}) | {row['trajectory_m']:.2f} | "
        f"{row['foot_speed']:.2f} / {row['foot_speed_lock_own']:.2f} "
        f"({row['pairs_foot_speed_under_0.1_lock_own']}/{n}) / {row['foot_speed_lock_leader']:.2f} "
        f"({row['pairs_foot_speed_under_0.1_lock_leader']}/{n}) | {row['knee_moved_cm_lock_own']:.1f} / "
        f"{row['knee_moved_cm_lock_leader']:.1f} | {row['skating']:.3f} | {row['jitter_m_s3']:.1f} / "
        f"{row['jitter_bvh_m_s3']:.1f} | "
        f"{row['seam_jitter']:.2f} ({row['seam_jitter_leader']:.2f}) |"
    )
