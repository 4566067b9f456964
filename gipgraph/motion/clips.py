"""The real motion clips kept for validation (shared/motions, see its README).

Four clips are validation only: nothing trains, tunes or calibrates on them. They were chosen
before any result on them was seen, one per kind of motion the others also show (a jump beside
the backflip, a punch beside the kick, a roll beside the crawl and cartwheel, getting up face up
beside face down), so that validation asks whether the network generalises to an unseen
recording of a kind of motion, not to a kind it never saw at all.
"""

from __future__ import annotations

from pathlib import Path

VALIDATION_CLIPS: tuple[str, ...] = ("jump", "punch", "roll", "getup_faceup")


def split_clips(folder: str | Path) -> tuple[list[Path], list[Path]]:
    """(training, validation) `.npz` files of a folder of clips; validation = VALIDATION_CLIPS."""
    files = sorted(Path(folder).glob("*.npz"))
    if not files:
        raise FileNotFoundError(f"{folder}: no .npz motion files")
    val = [f for f in files if f.stem in VALIDATION_CLIPS]
    return [f for f in files if f.stem not in VALIDATION_CLIPS], val
