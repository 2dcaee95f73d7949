"""Plain-English captions for Bandai-Namco Research Motion clips, from their file names.

`dataset-2_walk-turn-left_elderly_041` -> "an elderly person walks while turning left", and a few other phrasings,
so that a text encoder sees varied wording for each (content, style). A mirrored copy (`M` + name, as
`momo convert --mirror` writes it) gets the same captions with left and right swapped.
"""

from __future__ import annotations

import re
from pathlib import Path

from momo_tools.errors import MomoError
from momo_tools.io.atomic import save_text
from momo_tools.motion.mirror import mirror_caption

# content -> (present tense, gerund) phrases
CONTENTS = {
    "walk": ("walks forward", "walking forward"),
    "walk-turn-left": ("walks while turning left", "walking and turning left"),
    "walk-turn-right": ("walks while turning right", "walking and turning right"),
    "run": ("runs forward", "running forward"),
    "wave-both-hands": ("waves both hands", "waving both hands"),
    "wave-left-hand": ("waves the left hand", "waving the left hand"),
    "wave-right-hand": ("waves the right hand", "waving the right hand"),
    "raise-up-both-hands": ("raises both hands up", "raising both hands up"),
    "raise-up-left-hand": ("raises the left hand up", "raising the left hand up"),
    "raise-up-right-hand": ("raises the right hand up", "raising the right hand up"),
    "walk-back": ("walks backwards", "walking backwards"),
    "walk-left": ("walks to the left", "walking to the left"),
    "walk-right": ("walks to the right", "walking to the right"),
    "dash": ("dashes forward", "dashing forward"),
    # dataset-1 (held out) contents
    "bow": ("bows", "bowing"),
    "bye": ("waves goodbye", "waving goodbye"),
    "byebye": ("waves goodbye with both hands", "waving goodbye with both hands"),
    "guide": ("gestures to guide someone", "guiding someone with a gesture"),
    "respond": ("responds with a gesture", "responding with a gesture"),
    "call": ("calls someone over", "calling someone over"),
    "punch": ("punches", "punching"),
    "kick": ("kicks", "kicking"),
    "slash": ("slashes with a sword", "slashing with a sword"),
    "dance-short": ("dances", "dancing"),
    "dance-long": ("dances", "dancing"),
}
# style -> (subject phrases, adverb phrase)
STYLES = {
    "active": (("an energetic person", "an active person"), "energetically"),
    "elderly": (("an elderly person", "an old person"), "like an elderly person"),
    "exhausted": (("an exhausted person", "a tired person"), "wearily"),
    "feminine": (("a person", "a woman"), "in a feminine way"),
    "masculine": (("a person", "a man"), "in a masculine way"),
    "normal": (("a person", "someone"), "normally"),
    "youthful": (("a youthful person", "a young person"), "youthfully"),
    # dataset-1 (held out) styles
    "happy": (("a happy person", "a cheerful person"), "happily"),
    "sad": (("a sad person", "an unhappy person"), "sadly"),
    "angry": (("an angry person", "a furious person"), "angrily"),
    "proud": (("a proud person", "a confident person"), "proudly"),
    "not-confident": (("an insecure person", "a shy person"), "timidly"),
    "masculinity": (("a person", "a man"), "in a masculine way"),
    "childish": (("a childish person", "a child"), "like a child"),
    "old": (("an old person", "an elderly person"), "like an old person"),
    "tired": (("a tired person", "an exhausted person"), "wearily"),
    "musical": (("a person", "a performer"), "like in a musical"),
    "giant": (("a giant", "a huge person"), "heavily like a giant"),
    "chimpira": (("a thug", "a street punk"), "like a thug"),
}
NAME = re.compile(r"dataset-\d+_(?P<content>[a-z-]+)_(?P<style>[a-z-]+)_\d+")


def captions_for(name: str) -> list[str]:
    """Three phrasings for a clip name; raises ValueError for a name or label this table does not know."""
    if name.startswith("M"):
        return [mirror_caption(caption) for caption in captions_for(name[1:])]
    match = NAME.fullmatch(name)
    if not match or match["content"] not in CONTENTS or match["style"] not in STYLES:
        raise MomoError(f"{name}: not a known dataset-N_<content>_<style>_<take> name")
    present, gerund = CONTENTS[match["content"]]
    (subject, other_subject), adverb = STYLES[match["style"]]
    return [f"{subject} {present}", f"{other_subject} {present} {adverb}", f"a person {gerund} {adverb}"]


def write_captions(folder: str | Path) -> int:
    """Write `texts/<name>.txt` for every Bandai clip (`dataset-N_...`, `Mdataset-N_...`) of a converted folder;
    returns how many. Clips of other corpora in the same folder are left alone."""
    folder = Path(folder)
    count = 0
    for path in sorted((folder / "new_joint_vecs").glob("*.npy")):
        if not path.stem.removeprefix("M").startswith("dataset-"):
            continue
        save_text(folder / "texts" / f"{path.stem}.txt", "\n".join(captions_for(path.stem)) + "\n")
        count += 1
    return count


if __name__ == "__main__":
    import sys

    if len(sys.argv) != 2:
        sys.exit("usage: python -m momo_tools.train.bandai_captions FOLDER   (a folder `momo convert` wrote)")
    print(f"captioned {write_captions(sys.argv[1])} clips in {sys.argv[1]}/texts", file=sys.stderr)
