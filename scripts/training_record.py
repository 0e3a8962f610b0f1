"""Pack a finished training folder `<out>.train/` into the small record kept in the repository.

A shipped expert keeps its weights `<out>` and a record `<out>.record/` beside them: the
training's `config.json` (verbatim), its learning curve `curve.csv` (floats to 4 significant
digits, steps exact) and `curve.png` (the plot `studio train` drew, in 32 colours): about 70 kB
where the training folder, with its `state.pt` of optimizer and RNG state, is 2.5 MB. The
state itself (what `studio train --resume` reads) is not kept: commit it while the training
is in progress, then remove it (the shipped experts' states are in git history at e14f7bc).

Run: `python scripts/training_record.py studio/policies/experts/v5.pt.train [...]`.
"""

from __future__ import annotations

import argparse
import io
import shutil
from pathlib import Path

import pandas as pd
from PIL import Image

COLOURS = 32
"""Palette size of the record's curve.png (the plot has 5 line colours, text and grid)."""


def record_folder(train: Path) -> Path:
    """`<out>.record/` for the training folder `<out>.train/`."""
    return train.with_name(train.name.removesuffix(".train") + ".record")


def pack(train: Path) -> Path:
    """Write the record of the training folder `train`; returns the record folder."""
    out = record_folder(train)
    out.mkdir(exist_ok=True)
    shutil.copyfile(train / "config.json", out / "config.json")
    curve = pd.read_csv(train / "curve.csv")
    curve["global_step"] = curve["global_step"].astype("int64")
    (out / "curve.csv").write_text(curve.to_csv(index=False, float_format="%.4g"))
    image = Image.open(train / "curve.png").convert("RGB")
    buf = io.BytesIO()
    image.quantize(colors=COLOURS, method=Image.Quantize.MEDIANCUT).save(
        buf, format="PNG", optimize=True)
    (out / "curve.png").write_bytes(buf.getvalue())
    return out


def main() -> None:
    """Pack each training folder named on the command line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("train", type=Path, nargs="+", help="training folders <out>.train/")
    for train in parser.parse_args().train:
        out = pack(train)
        size = sum(p.stat().st_size for p in out.iterdir())
        print(f"{out}: {size / 1000:.0f} kB")


if __name__ == "__main__":
    main()
