"""Split the HIT-UAV frames (`../shared/realdata/hit-uav-trainval/`) into a training and a held-out
folder by flight altitude, so that no held-out frame has a near-twin in training: HIT-UAV's frames
are consecutive captures of one flight, and a flight keeps one altitude. Writes two YOLO folders of
symbolic links (images/, labels/, data.yaml naming `person`), nothing copied:

    python3 weights/train/split_hit_uav.py ../shared/realdata/hit-uav-trainval data/hit
    # -> data/hit/train (altitudes 60, 70, 90, 100, 120, 130 m) and data/hit/val (80 and 110 m)

A file name is `<day 0 | night 1>_<altitude m>_<pitch deg>_<weather>_<frame>.jpg`. The held-out
altitudes (default 80 and 110 m: 225 of 1,336 frames, 93 by day and 132 by night) are flights of
the same sites and camera as training, so the split measures new frames, not a new camera.
"""
import argparse
import os
import sys

HELD_OUT = (80, 110)


def altitude(name):
    """The flight altitude in a HIT-UAV file name, or None where the name does not follow it."""
    parts = name.split("_")
    return int(parts[1]) if len(parts) == 5 and parts[1].isdigit() else None


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("src", help="the HIT-UAV folder (images/, labels/)")
    ap.add_argument("out", help="where train/ and val/ are written")
    ap.add_argument("--hold-out", default=",".join(map(str, HELD_OUT)), help="altitudes (m) held out, comma-separated")
    args = ap.parse_args(argv)
    held = {int(a) for a in args.hold_out.split(",") if a.strip()}
    images = sorted(os.listdir(os.path.join(args.src, "images")))
    counts = {"train": 0, "val": 0}
    for split in counts:
        for sub in ("images", "labels"):
            os.makedirs(os.path.join(args.out, split, sub), exist_ok=True)
        with open(os.path.join(args.out, split, "data.yaml"), "w") as f:
            f.write("names: [person]\n")
    for image in images:
        name = os.path.splitext(image)[0]
        alt = altitude(name)
        if alt is None:
            sys.exit(f"{image}: not a HIT-UAV file name (day_altitude_pitch_weather_frame)")
        split = "val" if alt in held else "train"
        counts[split] += 1
        for sub, file in (("images", image), ("labels", name + ".txt")):
            src = os.path.abspath(os.path.join(args.src, sub, file))
            dst = os.path.join(args.out, split, sub, file)
            if os.path.exists(src) and not os.path.lexists(dst):
                os.symlink(src, dst)
    print(f"{counts['train']} frames to {args.out}/train, {counts['val']} held out in {args.out}/val (altitudes {sorted(held)} m)")


if __name__ == "__main__":
    main()
