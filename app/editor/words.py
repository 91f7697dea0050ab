"""The methods and figures in plain words, for the panels and the compare view."""
from __future__ import annotations

#: What each deformation method does, by its name.
DEFORM_WORDS = {
    "ebd": "Energy-based: detail stays rigid, flat parts give way, never folding over "
           "(default)",
    "ebd-paper": "Energy-based, the paper's exact energy",
    "arap": "As rigid as possible, everywhere",
    "arap-imh05": "Conformal, then one rigid step",
    "lscm": "Conformal (angles kept)",
    "mls": "Moving least squares",
}

#: What each resizing method does, by its name.
RESIZE_WORDS = {
    "ebd": "Energy-based: detail keeps its shape (default)",
    "ebd-global": "Energy-based in one step (can fold over)",
    "uniform": "Uniform scaling",
    "oss": "Optimized scale-and-stretch",
    "seam": "Seam carving",
}

#: The compare view's figures: their headers and what each means.
FIGURE_WORDS = {
    "input": ("Input", "The image or project compared"),
    "method": ("Method", "The method's name"),
    "output": ("Output size", "Width x height of the result (px)"),
    "foldovers": ("Folded triangles", "Triangles turned inside out (0 is clean)"),
    "iterations": ("Iterations", "Solver steps to convergence"),
    "time_s": ("Time (s)", "Solve time"),
    "distortion": ("Distortion of detail",
                   "How far detailed regions deviate from a pure scaling (lower is better)"),
    "rigidity": ("Stretch of detail",
                 "How far detailed regions deviate from a pure rotation (lower is better)"),
}


def counted(n: int, noun: str) -> str:
    """``n`` and ``noun``, agreeing ("1 iteration", "2 iterations")."""
    return f"{n} {noun}{'' if n == 1 else 's'}"


def method_words(kind: str, method: str) -> str:
    """A method in words, for a deformation (``kind`` "deform") or a resize."""
    words = DEFORM_WORDS if kind == "deform" else RESIZE_WORDS
    return words.get(method, method)


def methods_tip(kind: str, methods: tuple[str, ...]) -> str:
    """A rich-text tooltip naming each of ``methods`` (of ``kind``) on a line of its own
    (Qt wraps rich text, so it stays narrow)."""
    lines = "".join(f"<br><b>{m}</b>: {method_words(kind, m)}" for m in methods)
    return f"How the shape gives way:{lines}"
