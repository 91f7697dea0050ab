"""The docs' figure and figures of a limb swung half a turn over 24 frames: turned by a bone,
and dragged by positional keys on a handle at its tip (two keys, and three with a
Catmull-Rom through a quarter turn). Prints the limb's length (between the midpoints of its
two ends) at its shortest against its rest length, and writes the figure; then the
inverse kinematics' errors and times on random reachable targets.

    .venv/bin/python -m scripts.limb_swing [docs/limb-bone-vs-handles.jpg]
"""
from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from PIL import Image

from ebd.jobs import animating, compare, deforming
from ebd.project.bones import Bone, end_point, solve_ik
from ebd.project.document import load_project
from ebd.project.timeline import project_animation

ROOT = Path(__file__).resolve().parent.parent
#: The limb: 120 x 20 px along y = 150 of a 300 x 300 image, its root at x = 160.
LIMB = [[150, 140], [270, 140], [270, 160], [150, 160]]
PIVOT, TIP = [160.0, 150.0], [260.0, 150.0]
HELD = {"rest": PIVOT, "target": PIVOT}
SWINGS = {
    "bone": {"bones": [{"name": "arm", "head": PIVOT, "tail": TIP}],
             "keys": [{"channel": "bone", "bone": "arm", "frame": 0, "value": 0.0,
                       "turn": "as-written"},
                      {"channel": "bone", "bone": "arm", "frame": 24, "value": 180.0}]},
    "handle, 2 keys": {"handles": [HELD, {"rest": TIP, "target": TIP}],
                       "keys": [{"channel": "handle", "handle": 1, "frame": 0, "value": TIP},
                                {"channel": "handle", "handle": 1, "frame": 24,
                                 "value": [60.0, 150.0]}]},
    "handle, 3 keys": {"handles": [HELD, {"rest": TIP, "target": TIP}],
                       "keys": [{"channel": "handle", "handle": 1, "frame": f, "value": v,
                                 "easing": "catmull-rom"}
                                for f, v in ((0, TIP), (12, [160.0, 50.0]), (24, [60.0, 150.0]))]},
}
SHOWN = (6, 12, 18)


def limb_image(folder: Path) -> None:
    """A checkered limb on white, so that a bend or a squash shows."""
    img = np.full((300, 300, 3), 255, np.uint8)
    y, x = np.mgrid[140:160, 150:270]
    img[140:160, 150:270] = np.where((((x - 150) // 10 + (y - 140) // 10) % 2)[..., None] == 0,
                                     (40, 90, 200), (240, 180, 40))
    Image.fromarray(img).save(folder / "limb.png")


def swing(folder: Path, name: str, rig: dict) -> tuple[list[float], dict[int, np.ndarray]]:
    """The limb's length at every frame of one swing, and the frames shown."""
    doc = {"image": "limb.png", "contour": LIMB, "mesh": {"max_area": 12},
           "animation": {"fps": 24, "frames": 25}, **rig}
    path = folder / f"{name.replace(' ', '').replace(',', '-')}.ebd.json"
    path.write_text(json.dumps(doc))
    project = load_project(path)
    job = deforming.prepare_project(project)
    anim = project_animation(project)
    render = animating.frame_renderer(job, None, "transparent")
    rest = job.mesh.points
    ends = [[int(np.argmin(np.linalg.norm(rest - c, axis=1))) for c in pair]
            for pair in ((LIMB[0], LIMB[3]), (LIMB[1], LIMB[2]))]
    lengths, shown = [], {}
    for f in range(anim.frames):
        v = job.prepared.solve(anim.targets(f)).vertices
        a, b = (v[pair].mean(axis=0) for pair in ends)
        lengths.append(float(np.linalg.norm(b - a)))
        if f in SHOWN:
            rgba = render(v).astype(np.float64) / 255
            white = rgba[..., :3] * rgba[..., 3:] + (1 - rgba[..., 3:])
            shown[f] = (white[20:280, 30:290] * 255).astype(np.uint8)
    return lengths, shown


def ik_errors(bones: list[Bone], reach: tuple[float, float], count: int, seed: int = 0
              ) -> tuple[np.ndarray, np.ndarray]:
    """The end's distance (px) from ``count`` random targets ``reach`` px from the root,
    and the seconds each solve took."""
    rng = np.random.default_rng(seed)
    errors, times = [], []
    for r, a in zip(rng.uniform(*reach, count), rng.uniform(0, 2 * np.pi, count)):
        goal = (r * np.cos(a), r * np.sin(a))
        bent = {bones[-1].name: float(rng.uniform(-90, 90))}
        t0 = time.perf_counter()
        pose = solve_ik(bones, bones[-1].name, goal, bent)
        times.append(time.perf_counter() - t0)
        errors.append(float(np.linalg.norm(end_point(bones, bones[-1].name, pose) - goal)))
    return np.array(errors), np.array(times)


def report_ik() -> None:
    arm = [Bone("upper", (0.0, 0.0), (10.0, 0.0)),
           Bone("lower", (10.0, 0.0), (18.0, 0.0), parent="upper")]
    chain = [Bone(f"b{i}", (10.0 * i, 0.0), (10.0 * (i + 1), 0.0),
                  parent=f"b{i - 1}" if i else None) for i in range(4)]
    for name, bones, reach, count in (("two bones", arm, (2.5, 17.9), 1000),
                                      ("four bones", chain, (5.0, 39.0), 200)):
        errors, times = ik_errors(bones, reach, count)
        print(f"ik, {name}: {count} targets, error median {np.median(errors):.2g} px, at most "
              f"{errors.max():.2g} px; {1e3 * np.median(times):.1f} ms median, at most "
              f"{times.max():.2f} s")


def main() -> int:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "limb-bone-vs-handles.jpg"
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        limb_image(folder)
        for name, rig in SWINGS.items():
            lengths, shown = swing(folder, name, rig)
            ratios = np.array(lengths) / lengths[0]
            worst = int(np.argmax(np.abs(ratios - 1)))
            print(f"{name}: length {ratios.min():.4f} to {ratios.max():.4f} of its rest length "
                  f"(furthest at frame {worst}: {100 * (ratios[worst] - 1):+.2f}%)")
            rows.append((name, [(f"frame {f}", shown[f], f"length {100 * ratios[f]:.1f}%")
                                for f in SHOWN]))
    compare.figure(rows, cell_height=150).save(out, quality=80)
    print(out)
    report_ik()
    return 0


if __name__ == "__main__":
    sys.exit(main())
