"""A strip of a run's rendered rows at given mass losses, labelled: the picture of a fruit shrivelling.

    .venv/bin/python benchmarks/shrivel_figure.py RUN RENDER --loss 0,2,4,6,10,20,30 --out docs/images/apple_shrivel.png

``RUN`` is a ``wither simulate`` folder, ``RENDER`` what ``wither render RUN`` wrote (its
``timelapse/frame_*.png``, one per saved row); each panel is the row nearest the asked mass
loss, labelled with the row's own mass loss, day and the skin shell's measured amplitude and
wavelength ("smooth" where the RMS deflection is below 2 % of h; "unconverged" where the row is).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run")
    ap.add_argument("render")
    ap.add_argument("--loss", default="0,2,4,6,10,20,30", help="mass losses, %% (comma list)")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    summary = json.loads((Path(args.run) / "summary.json").read_text())
    rows = summary["skin"]["solver"]["per_row"]
    loss = np.array([r["mass_loss_percent"] for r in rows])
    frames = sorted((Path(args.render) / "timelapse").glob("frame_*.png"))
    if len(frames) != len(rows):
        raise SystemExit(f"{len(frames)} frames for {len(rows)} rows")
    times = np.loadtxt(Path(args.run) / "curve.csv", delimiter=",", skiprows=1, usecols=1, ndmin=1)
    panels = []
    for want in (float(x) for x in args.loss.split(",")):
        i = int(np.argmin(np.abs(loss - want)))
        r = rows[i]
        im = Image.open(frames[i]).convert("RGB")
        draw = ImageDraw.Draw(im)
        # A wavelength is a pattern's: below the "no wrinkles" line (RMS < 2 % of h) there is none to read.
        smooth = r["converged"] and r["amplitude_m"] / np.sqrt(2.0) < 0.02 * summary["skin"]["thickness_m"]
        pattern = ("unconverged" if not r["converged"] else
                   f"amplitude {1e3 * r['amplitude_m']:.2f} mm, smooth" if smooth else
                   f"amplitude {1e3 * r['amplitude_m']:.2f} mm, wavelength finer than the mesh" if r["wavelength_m"] is None else
                   f"amplitude {1e3 * r['amplitude_m']:.2f} mm, wavelength {1e3 * r['wavelength_m']:.1f} mm")
        day = times[i] / 86400.0 if len(times) == len(rows) else float("nan")
        draw.text((8, 8), f"{r['mass_loss_percent']:.1f} % mass lost, day {day:.0f}", fill=(0, 0, 0))
        draw.text((8, 22), pattern, fill=(0, 0, 0))
        panels.append(im)
    w, h = panels[0].size
    strip = Image.new("RGB", (w * len(panels), h), (255, 255, 255))
    for k, im in enumerate(panels):
        strip.paste(im, (k * w, 0))
    strip.save(args.out)
    print(f"wrote {args.out} ({len(panels)} panels)")


if __name__ == "__main__":
    main()
