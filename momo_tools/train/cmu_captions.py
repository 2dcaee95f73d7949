"""Plain-English captions for the CMU clips of `cmu-extra`, from CMU's one-line description of each trial.

CMU describes a trial tersely ("walk", "jump up to grab, reach for, tiptoe", "basketball - forward dribble"); a
text encoder trained on full sentences reads "a person jumps up to grab, reaches for and tiptoes" better. Each clip gets
three phrasings, as the Bandai clips do, and a mirrored copy (`M` + name) the same with left and right swapped.
"""

from __future__ import annotations

import csv
from pathlib import Path

from momo_tools.io.atomic import save_text
from momo_tools.motion.mirror import mirror_caption

# Descriptions that start with a noun (an activity) rather than a verb: activity -> (present, gerund).
ACTIVITIES = {
    "salsa dance": ("dances salsa", "dancing salsa"),
    "martial arts": ("does martial arts", "doing martial arts"),
    "swordplay": ("fights with a sword", "fighting with a sword"),
    "basketball": ("plays basketball", "playing basketball"),
    "dance": ("dances", "dancing"),
}
# Activities whose details are verb phrases ("playground - climb, sit"): activity -> where the verbs happen.
PLACES = {"playground": "on a playground"}
# Adverbs CMU puts before the verb ("forward jump" -> "jump forward").
ADVERBS = {"forward", "backward", "sideways"}
# Verbs whose gerund doubles the last consonant.
DOUBLING = {"run", "jog", "sit", "grab", "hop", "step", "swim", "skip"}


def _verb_and_rest(phrase: str) -> tuple[str, str]:
    """'forward jumps' -> ('jump', 'forward'); 'punch/strike' -> ('punch', ''); 'wash self' -> ('wash', 'themself')."""
    words = phrase.split()
    if len(words) > 1 and words[0] in ADVERBS:
        words = [words[1].removesuffix("s")] + words[2:] + words[:1]
    verb, rest = words[0].split("/")[0], " ".join(words[1:]).replace("self", "themself")
    return verb, rest


def _present(phrase: str) -> str:
    """'reach for' -> 'reaches for'; a word already ending in s ('legs push off') is left as it is."""
    verb, rest = _verb_and_rest(phrase)
    if verb.endswith(("sh", "ch", "x")):
        verb += "es"
    elif not verb.endswith("s"):
        verb += "s"
    return f"{verb} {rest}".strip()


def _gerund(phrase: str) -> str:
    """'dangle legs' -> 'dangling legs'; 'run/jog' -> 'running'; 'tiptoe' -> 'tiptoeing'."""
    verb, rest = _verb_and_rest(phrase)
    if verb in DOUBLING:
        verb = verb + verb[-1] + "ing"
    elif verb.endswith("e") and not verb.endswith(("ee", "oe")):
        verb = verb[:-1] + "ing"
    elif not verb.endswith("s"):
        verb = verb + "ing"
    return f"{verb} {rest}".strip()


def _listed(items: list[str]) -> str:
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def captions_for_description(description: str) -> list[str]:
    """Three phrasings of a CMU trial description; raises ValueError for an empty one."""
    description = description.strip().lower()
    if not description:
        raise ValueError("an empty description")
    head, _, details = (part.strip() for part in description.partition(" - "))
    if head in ACTIVITIES:
        present, gerund = ACTIVITIES[head]
        if details:
            detail = _listed([item.strip() for item in details.split(",")])
            present, gerund = f"{present}: {detail}", f"{gerund}: {detail}"
    elif head in PLACES and details:
        phrases = [item.strip() for item in details.split(",")]
        present = f"{_listed([_present(phrase) for phrase in phrases])} {PLACES[head]}"
        gerund = f"{_listed([_gerund(phrase) for phrase in phrases])} {PLACES[head]}"
    else:
        phrases = [item.strip() for item in description.replace(" - ", ", ").split(",")]
        present = _listed([_present(phrase) for phrase in phrases])
        gerund = _listed([_gerund(phrase) for phrase in phrases])
    return [f"a person {present}", f"someone {present}", f"a person {gerund}"]


def read_descriptions(manifest: str | Path) -> dict[str, str]:
    """`MANIFEST.tsv` of cmu-extra (columns file, source, release, description) -> {clip name: description}."""
    with open(manifest, newline="", encoding="utf-8") as stream:
        rows = csv.DictReader(stream, delimiter="\t")
        return {Path(row["file"]).stem: row["description"] for row in rows}


def write_captions(folder: str | Path, manifest: str | Path) -> int:
    """Write `texts/<name>.txt` for every converted clip of `folder` the manifest describes (and its mirrored copy
    `M<name>`); returns how many. A converted clip the manifest does not know is left alone."""
    folder = Path(folder)
    descriptions = read_descriptions(manifest)
    count = 0
    for path in sorted((folder / "new_joint_vecs").glob("*.npy")):
        mirrored = path.stem.startswith("M") and path.stem[1:] in descriptions
        description = descriptions.get(path.stem[1:] if mirrored else path.stem)
        if description is None:
            continue
        captions = captions_for_description(description)
        if mirrored:
            captions = [mirror_caption(caption) for caption in captions]
        save_text(folder / "texts" / f"{path.stem}.txt", "\n".join(captions) + "\n")
        count += 1
    return count


if __name__ == "__main__":
    import sys

    if len(sys.argv) != 3:
        sys.exit("usage: python -m momo_tools.train.cmu_captions FOLDER MANIFEST.tsv   (a folder `momo convert` wrote)")
    print(f"captioned {write_captions(sys.argv[1], sys.argv[2])} clips in {sys.argv[1]}/texts", file=sys.stderr)
