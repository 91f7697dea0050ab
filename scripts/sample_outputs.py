"""Write the command line's outputs on the bundled samples, or compare them with a folder
written earlier, byte for byte (a refactoring must not change a single output).

    .venv/bin/python -m scripts.sample_outputs write OUT_DIR
    .venv/bin/python -m scripts.sample_outputs compare OUT_DIR   # exit 1 on any difference

A file that differs is measured: a picture by its largest difference of a channel
and the share of pixels that differ, a mesh by its largest vertex move in pixels.

It runs the installed ``ebd`` command beside this Python, so what is compared is
what a user runs.
"""
from __future__ import annotations

import filecmp
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ASSETS = ROOT / "assets"
IMAGES = ("chelsea.png", "coffee.jpg", "rocket.jpg")
PROJECTS = ("rocket-bend.ebd.json", "chelsea-tilt.ebd.json")
RESIZE_METHODS = ("ebd", "ebd-global", "uniform", "oss")
DEFORM_METHODS = ("ebd", "ebd-paper", "arap", "arap-imh05", "lscm", "mls")


def runs() -> list[tuple[str, list[str]]]:
    """(output name, ebd arguments with {out} standing for the output folder)."""
    from PIL import Image

    jobs = []
    for image in IMAGES:
        stem = Path(image).stem
        w, h = Image.open(ASSETS / image).size
        for method in RESIZE_METHODS:
            for rule in (["--width", str(round(1.5 * w))], ["--height", str(round(0.7 * h))]):
                name = f"resize-{stem}-{method}-{rule[0][2:]}"
                jobs.append((name, ["resize", str(ASSETS / image), "-o", f"{{out}}/{name}.png",
                                    "--method", method, "--mesh-out", f"{{out}}/{name}.json",
                                    *rule]))
    for project in PROJECTS:
        stem = project.removesuffix(".ebd.json")
        for method in DEFORM_METHODS:
            name = f"deform-{stem}-{method}"
            jobs.append((name, ["deform", str(ASSETS / project), "-o", f"{{out}}/{name}.png",
                                "--method", method, "--background", "original",
                                "--mesh-out", f"{{out}}/{name}.json"]))
    jobs.append(("animate-rocket-sway", ["animate", str(ASSETS / "rocket-sway.ebd.json"),
                                         "-o", "{out}/animate-rocket-sway.gif", "--mesh-out",
                                         "{out}/animate-rocket-sway.json"]))
    return jobs


def write(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    ebd = str(Path(sys.executable).parent / "ebd")
    for name, args in runs():
        run = subprocess.run([ebd, *(a.replace("{out}", str(out)) for a in args)],
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        if run.returncode:
            raise SystemExit(f"ebd {' '.join(args)} failed: {run.stderr.strip()}")
        print("wrote", name, flush=True)


def difference(old: Path, new: Path) -> str:
    """How much two versions of one output differ, in words."""
    import numpy as np
    from PIL import Image

    if old.suffix == ".json":
        a, b = json.loads(old.read_text()), json.loads(new.read_text())
        if "deformed" not in a or np.shape(a["deformed"]) != np.shape(b["deformed"]):
            return "another mesh"
        move = np.abs(np.asarray(a["deformed"]) - np.asarray(b["deformed"])).max(initial=0.0)
        return f"vertices move up to {move:.3g} px"
    frames_a, frames_b = Image.open(old), Image.open(new)
    if frames_a.size != frames_b.size or getattr(frames_a, "n_frames", 1) != getattr(
            frames_b, "n_frames", 1):
        return "another size or frame count"
    largest, share = 0, 0.0
    for frame in range(getattr(frames_a, "n_frames", 1)):
        frames_a.seek(frame)
        frames_b.seek(frame)
        a = np.asarray(frames_a.convert("RGBA"), np.int16)
        b = np.asarray(frames_b.convert("RGBA"), np.int16)
        largest = max(largest, int(np.abs(a - b).max()))
        share = max(share, float((a != b).any(axis=2).mean()))
    return f"up to {largest} grey levels, {100 * share:.3f}% of the pixels"


def main() -> int:
    if len(sys.argv) != 3 or sys.argv[1] not in ("write", "compare"):
        print(__doc__, file=sys.stderr)
        return 2
    folder = Path(sys.argv[2])
    if sys.argv[1] == "write":
        write(folder)
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        write(Path(tmp))
        names = sorted(p.name for p in folder.iterdir())
        fresh = sorted(p.name for p in Path(tmp).iterdir())
        differ = [n for n in names if n not in fresh or not filecmp.cmp(
            folder / n, Path(tmp) / n, shallow=False)]
        differ += [n for n in fresh if n not in names]
        for n in differ:
            both = n in names and n in fresh
            print("differs:", n, f"({difference(folder / n, Path(tmp) / n)})" if both else "")
    print(f"{len(names) - len(differ)} of {len(names)} outputs identical, byte for byte")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
